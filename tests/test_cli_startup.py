"""Light commands start fast: ``--help`` of the vgdp-* tools and a whole ``vgdp-set-camera`` run import no torch
(a fresh interpreter importing torch and LeRobot takes 10-20 s on a loaded 2-core machine)."""

import json
import subprocess
import sys

import pytest

LIGHT_HELP = ["set_camera", "generate_demos", "study", "reliance", "viz", "demo", "calibrate_camera", "policy_server",
              "configs"]
PROBE = """
import sys
sys.argv = ["vgdp", *{argv!r}]
from lerobot_vgdp.cli import {module} as cli
try:
    cli.main({argv!r})
except SystemExit:
    pass
print("heavy:", sorted(name for name in ("torch", "lerobot", "mujoco") if name in sys.modules))
"""


def imported_heavy(module: str, argv: list[str]) -> list[str]:
    result = subprocess.run([sys.executable, "-c", PROBE.format(module=module, argv=argv)], capture_output=True,
                            text=True, timeout=120)
    line = [row for row in result.stdout.splitlines() if row.startswith("heavy:")]
    assert line, result.stdout[-2000:] + result.stderr[-2000:]
    return json.loads(line[-1].removeprefix("heavy:").replace("'", '"'))


@pytest.mark.parametrize("module", LIGHT_HELP)
def test_help_imports_neither_torch_lerobot_nor_mujoco(module):
    assert imported_heavy(module, ["--help"]) == []


def test_a_whole_set_camera_run_imports_no_torch(tmp_path):
    root = tmp_path / "dataset"
    (root / "meta").mkdir(parents=True)
    depth = {"dtype": "video", "shape": [4, 4, 1], "names": ["height", "width", "channels"],
             "info": {"is_depth_map": True}}
    (root / "meta" / "info.json").write_text(json.dumps({"features": {"observation.images.front_depth": depth}}))
    argv = ["--root", str(root), "--depth-key", "observation.images.front_depth", "--fovy", "45", "--width", "4",
            "--height", "4", "--extrinsics", json.dumps([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])]
    assert imported_heavy("set_camera", argv) == []
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["features"]["observation.images.front_depth"]["info"]["camera_intrinsics"]["width"] == 4


def test_calibrate_camera_help_lists_every_config_flag(capsys):
    from lerobot_vgdp.cli import calibrate_camera

    assert calibrate_camera.main(["--help"]) == 0
    printed = capsys.readouterr().out
    for flag in ("--robot:", "--mode:", "--num_poses:", "--max_residual_mm:", "--sim_board_pose:"):
        assert flag in printed, printed
    assert "--print_board=board.pdf" in printed  # the usage examples come first
