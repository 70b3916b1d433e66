"""``vgdp-calibrate-camera``: camera → robot-base (hand-eye) calibration with a ChArUco board; writes hand_eye.json.

Print the board (measure a square afterwards and pass it as ``--board.square_m`` if the printer scaled it)::

    vgdp-calibrate-camera --print_board=board.pdf

Board held by the hand, camera fixed (eye-to-hand): start with the board gripped and well visible; the arm visits
``--num_poses`` poses around the start pose (each joint within ``--pose_spread_rad`` of it, inside Franka's
limits, at most ``--robot.max_joint_step_rad`` per step) or the joint poses listed in ``--poses_path``::

    vgdp-calibrate-camera --mode=eye_to_hand --robot.type=franka --robot.backend=franky \\
        --robot.robot_ip=172.16.0.2 --robot.cameras='{front: {type: realsense_rgbd, \\
        serial_number_or_name: "<serial>", extrinsics: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}}' \\
        --output=hand_eye.json

Board lying at a known pose (board frame in the base frame, ``[x, y, z, roll, pitch, yaw]``, m and degrees)::

    vgdp-calibrate-camera --mode=board_on_table --board_pose='[0.3, -0.05, 0.004, 180, 0, 0]' --robot.type=franka ...

The camera's own ``extrinsics`` are not used (it is what is being measured): any valid placeholder will do.
``hand_eye.json`` holds ``camera_extrinsics`` (4x4 camera → base, OpenCV camera frame, metres), read by
``realsense_rgbd``'s ``extrinsics_path``, plus the residuals and the inputs; it is written atomically and only
when the residuals are within ``--max_residual_mm`` / ``--max_residual_deg``.
With ``--robot.backend=mujoco``, ``--sim_board=gripper|table`` puts the same board into the simulated scene.
"""

import sys

from lerobot_vgdp.cli import help_requested, print_light_help, register_plugin

PROG = "vgdp-calibrate-camera"


def main(argv: list[str] | None = None) -> int:
    """Console entry point: ``--help`` from this docstring and the config's Args (no torch import), else the
    procedure's own ``main`` (draccus flags, errors as one line with status 1) once ``--robot.type=franka`` and the
    RGB-D camera types are registered."""
    argv = sys.argv[1:] if argv is None else argv
    if help_requested(argv):
        print_light_help(PROG, __doc__, "calibration/procedure.py", "CalibrateCameraConfig")
        return 0
    register_plugin()
    from lerobot_vgdp.calibration.procedure import main as run_procedure

    return run_procedure(argv, PROG)


if __name__ == "__main__":
    sys.exit(main())
