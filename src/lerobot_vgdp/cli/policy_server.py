"""``vgdp-policy-server``: LeRobot's async-inference ``PolicyServer``, able to serve ``vgdp`` checkpoints.

    vgdp-policy-server --host=0.0.0.0 --port=8080 --fps=10 [--inference_latency=0 --obs_queue_timeout=2]

Same flags as ``python -m lerobot.async_inference.policy_server`` (its ``PolicyServerConfig``); the robot side is
LeRobot's own client, unchanged (``python -m lerobot.async_inference.robot_client --policy_type=vgdp ...``, which
imports the plugin by itself). See docs/real_robot.md, section 11 (LeRobot 0.7 serves through its own
``lerobot-policy-server`` instead, also described there).

LeRobot 0.6.1's server cannot serve a plugin policy as it stands, for two reasons this module works around at
runtime, without copying or subclassing any of LeRobot's server code (both go away with the upstream change
written down in docs/real_robot.md):

1. It never imports plugins and refuses every policy type outside ``constants.SUPPORTED_POLICIES``. Here the
   plugin is imported (which registers ``vgdp``) and ``"vgdp"`` is appended to that very list object, the one
   ``policy_server`` imported by name.
2. Its observation conversion (``helpers.raw_observation_to_observation``) bilinearly resizes every
   ``observation.images.*`` key, depth included, and ``torch`` has no bilinear resize for ``uint16``: a robot's
   depth map (uint16 mm, ``<cam>_depth``) fails every chunk. ``policy_server``'s reference to that function is
   wrapped: integer depth goes through LeRobot's conversion as float32 (exact for uint16) and comes out as
   integer millimetres again, which VGDP's preprocessor reads as mm whatever ``depth_unit`` the checkpoint was
   trained with. A depth map of another size than the checkpoint's is refused (a resized depth map no longer
   matches the camera intrinsics the cloud is computed with, and a bilinear one invents points between surfaces).

Everything else (gRPC, queues, timing, logging, loading the checkpoint and its saved pre/post-processors, which
compute the point cloud) is LeRobot's ``serve()`` as shipped.
"""

import contextlib
import functools
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from lerobot_vgdp.cli import help_requested, print_light_help
from lerobot_vgdp.lerobot_compat import is_lerobot_07

PROG = "vgdp-policy-server"
POLICY_TYPE = "vgdp"
IMAGES_PREFIX = "observation.images."
INSTALL_HINT = "pip install 'lerobot_policy_vgdp[server]'"

# The observation converter the policy server calls: (raw observation, lerobot features, policy image features).
ObservationConverter = Callable[[dict[str, Any], dict[str, dict], dict[str, Any]], dict[str, Any]]


def _require_grpc() -> None:
    """LeRobot's async package raises a hint naming its own extra; name this plugin's instead."""
    try:
        import grpc  # noqa: F401
    except ImportError as error:
        raise SystemExit(f"vgdp-policy-server needs grpcio, which a training install does not have: {INSTALL_HINT}") \
            from error


def depth_keys(lerobot_features: dict[str, dict]) -> list[str]:
    """The depth maps among the robot's camera features (``hw_to_dataset_features`` marks ``(H, W, 1)`` ones)."""
    return [key for key, feature in lerobot_features.items()
            if key.startswith(IMAGES_PREFIX) and (feature.get("info") or {}).get("is_depth_map")]


def _check_depth_size(key: str, depth: np.ndarray, policy_image_features: dict[str, Any]) -> None:
    if key not in policy_image_features:
        return  # LeRobot's converter names the key the checkpoint lacks
    expected = tuple(policy_image_features[key].shape[-2:])
    if depth.shape[:2] != expected:
        raise ValueError(
            f"VGDP: `{key}` arrives at {depth.shape[1]}x{depth.shape[0]} but the checkpoint was trained at "
            f"{expected[1]}x{expected[0]} (width x height); its point cloud uses the intrinsics of that size, so "
            "the depth map is not resized. Set the camera's width/height on the robot side (e.g. "
            "--robot.cameras='{front: {..., width: W, height: H}}') to the training resolution."
        )


def with_integer_depth(convert: ObservationConverter) -> ObservationConverter:
    """Wraps LeRobot's observation converter so that integer depth maps pass it unchanged (see module docstring)."""

    @functools.wraps(convert)
    def convert_with_integer_depth(raw_observation: dict[str, Any], lerobot_features: dict[str, dict],
                                   policy_image_features: dict[str, Any]) -> dict[str, Any]:
        raw_observation = dict(raw_observation)  # the caller keeps the original (it is compared with later ones)
        integer_keys = []
        for key in depth_keys(lerobot_features):
            name = key.removeprefix(IMAGES_PREFIX)
            depth = np.asarray(raw_observation[name])
            _check_depth_size(key, depth, policy_image_features)
            if np.issubdtype(depth.dtype, np.integer):
                raw_observation[name] = depth.astype(np.float32)  # uint16 mm: every value exact in float32
                integer_keys.append(key)
        observation = convert(raw_observation, lerobot_features, policy_image_features)
        for key in integer_keys:
            # Same-size bilinear resampling is the identity, so rounding restores the millimetres exactly.
            observation[key] = observation[key].round().int()
        return observation

    convert_with_integer_depth.vgdp_wrapped = True
    return convert_with_integer_depth


def enable_vgdp_serving() -> None:
    """Makes LeRobot's policy server accept ``vgdp`` checkpoints and robot depth maps (idempotent).

    Call it in the process that runs ``lerobot.async_inference.policy_server.serve`` (or a ``PolicyServer``),
    before the first client connects.
    """
    _require_grpc()
    from lerobot.async_inference import constants, policy_server

    import lerobot_vgdp

    lerobot_vgdp.register()  # registers the vgdp config, its processor steps, cameras and robot

    # In place: policy_server did `from .constants import SUPPORTED_POLICIES`, so rebinding would not reach it.
    if POLICY_TYPE not in constants.SUPPORTED_POLICIES:
        constants.SUPPORTED_POLICIES.append(POLICY_TYPE)
    if not getattr(policy_server.raw_observation_to_observation, "vgdp_wrapped", False):
        policy_server.raw_observation_to_observation = with_integer_depth(policy_server.raw_observation_to_observation)


LEROBOT_07_MESSAGE = (
    "vgdp-policy-server serves LeRobot 0.6's async inference, which LeRobot 0.7 removed. With LeRobot 0.7 serve the "
    "checkpoint with LeRobot's own lerobot-policy-server (its deployment file from python -m "
    "lerobot_vgdp.cli.remote_deployment) and run lerobot-rollout --inference.type=remote --robot.depth_format=packed "
    "on the robot (docs/real_robot.md, section 11)."
)


def main(argv: list[str] | None = None) -> None:
    """Parses LeRobot's ``PolicyServerConfig`` flags and runs LeRobot's ``serve()`` with VGDP enabled."""
    argv = sys.argv[1:] if argv is None else argv
    if help_requested(argv):  # LeRobot's own --help imports torch: the usage above names every flag
        print_light_help(PROG, __doc__)
        return
    if is_lerobot_07():
        raise SystemExit(f"vgdp-policy-server: {LEROBOT_07_MESSAGE}")
    enable_vgdp_serving()
    import draccus
    from lerobot.async_inference.configs import PolicyServerConfig
    from lerobot.async_inference.policy_server import serve

    config = draccus.parse(config_class=PolicyServerConfig, args=argv)
    with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C is how the server is stopped: no traceback for it
        serve(config)


if __name__ == "__main__":
    main()
