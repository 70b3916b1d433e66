"""What VGDP declares to LeRobot 0.7's remote inference server (``lerobot-policy-server``) and how it is described.

The server's ``PolicyRunner`` asks the policy for its chunk contract (``chunk_inference_spec``) and checks the
deployment's declared features against it (``validate_chunk_input_features``, documented as the policy's to
override). LeRobot's defaults refuse VGDP twice: they require ``n_obs_steps=1``, and they require every visual
feature to be an RGB image of the checkpoint's shape, which a depth map cannot be on 0.7.1's wire. VGDP answers:

- each chunk comes from the current frame, repeated over the ``n_obs_steps`` window (``predict_action_chunk``'s
  single-frame path, as on a rollout's first step and in ``vgdp-policy-server`` on LeRobot 0.6): the chunk is the
  ``n_action_steps`` actions ``select_action`` would queue;
- LeRobot's server warms the model up on all-zero observations before it accepts a robot (``load_deployment``,
  task ``"warmup"``), where neither the black image nor the empty cloud is valid and VGDP would refuse to act:
  :func:`is_serving_warmup` lets those calls run the networks with both branches on; their actions are discarded;
- the checkpoint's depth map is declared in its packed form ``<depth key>_packed``, an ``rgb`` (H, W, 3) uint8
  feature that the checkpoint's own ``vgdp_unpack_depth`` step turns back into millimetres
  (``geometry/packed_depth.py``).

:func:`deployment_config` writes the ``lerobot-policy-server --config_path`` file for a checkpoint driving the Franka
(``--robot.type=franka --robot.depth_format=packed``): features, action, semantics and timing in the exact form the
robot's ``lerobot-rollout --inference.type=remote`` will present them at admission.
"""

import json
from pathlib import Path
from typing import Any

from lerobot.configs.types import FeatureType

from lerobot_vgdp.franka_conventions import MOTOR_NAMES
from lerobot_vgdp.geometry.packed_depth import PACKED_CHANNELS, packed_depth_key
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig

UNPACK_STEP = "vgdp_unpack_depth"
# The task of the zero observations LeRobot 0.7.1's load_deployment warms a served policy up with.
LEROBOT_WARMUP_TASK = "warmup"
# What the robot and the server agree the state and action vectors mean (lerobot-rollout --inference.semantics).
FRANKA_SEMANTICS = "franka_joint_positions_rad_gripper_width_m"
STATE_SEMANTICS = "Franka joint positions (rad) and gripper opening width (m)"
ACTION_SEMANTICS = "Franka joint position targets (rad) and gripper target width (m)"
RGB_SEMANTICS = "RGB camera image"
PACKED_DEPTH_SEMANTICS = "depth in mm packed as high byte, low byte, validity (lerobot_vgdp packed depth)"


def serving_spec(config: VGDPConfig):
    """The chunk contract: ``n_action_steps`` actions from the current frame (see the module docstring)."""
    from lerobot.policies import ChunkPolicySpec

    return ChunkPolicySpec(prediction_steps=config.n_action_steps, execution_steps=config.n_action_steps)


def is_serving_warmup(batch: dict[str, Any]) -> bool:
    """Whether ``batch`` is LeRobot's serving warm-up (its task; the module docstring says why it matters)."""
    return batch.get("task") == [LEROBOT_WARMUP_TASK]


def check_serving_features(config: VGDPConfig, features: tuple) -> None:
    """Raises ValueError naming the feature unless ``features`` are the checkpoint's inputs as the wire carries
    them: images as ``rgb`` (H, W, 3) uint8, the depth map as its packed form, the state as its tensor."""
    expected = dict(config.input_features or {})
    supplied = {feature.name: feature for feature in features}
    if config.uses_depth:
        depth_key = config.resolved_depth_key
        _, height, width = expected.pop(depth_key).shape
        _check_packed_depth(config, supplied.pop(packed_depth_key(depth_key), None), depth_key, height, width)
    if supplied.keys() != expected.keys():
        raise ValueError(
            f"VGDP serves from the features {sorted(expected)} (plus the packed depth); the deployment declares "
            f"{sorted(supplied)}: missing {sorted(expected.keys() - supplied.keys())}, unknown "
            f"{sorted(supplied.keys() - expected.keys())}."
        )
    for name, policy_feature in expected.items():
        feature = supplied[name]
        if policy_feature.type == FeatureType.VISUAL:
            channels, height, width = policy_feature.shape
            wanted = ("rgb", (height, width, channels), "uint8")
        else:
            wanted = ("tensor", tuple(policy_feature.shape), "float32")
        if (feature.kind, feature.shape, feature.dtype) != wanted:
            raise ValueError(f"`{name}`: the checkpoint needs kind/shape/dtype {wanted}, the deployment declares "
                             f"{(feature.kind, feature.shape, feature.dtype)}.")


def _check_packed_depth(config: VGDPConfig, feature, depth_key: str, height: int, width: int) -> None:
    packed_key = packed_depth_key(depth_key)
    wanted = ("rgb", (height, width, PACKED_CHANNELS), "uint8")
    if feature is None or (feature.kind, feature.shape, feature.dtype) != wanted:
        declared = None if feature is None else (feature.kind, feature.shape, feature.dtype)
        raise ValueError(
            f"VGDP reads the depth map `{depth_key}`, which LeRobot's remote inference cannot carry as it is: "
            f"declare its packed form `{packed_key}` with kind/shape/dtype {wanted} (declared: {declared}) and run "
            "the robot with --robot.depth_format=packed."
        )
    if not _saved_steps_include_unpacking(config):
        raise ValueError(
            f"`{packed_key}`: this checkpoint's policy_preprocessor.json has no `{UNPACK_STEP}` step (it was saved "
            f"by an older lerobot_policy_vgdp), so the packed depth would never become `{depth_key}`. Add "
            f'{{"registry_name": "{UNPACK_STEP}", "config": {{"depth_key": "{depth_key}"}}}} to its "steps", right '
            'after "to_batch_processor".'
        )


def _saved_steps_include_unpacking(config: VGDPConfig) -> bool:
    saved = None if config.pretrained_path is None else Path(config.pretrained_path) / "policy_preprocessor.json"
    if saved is None or not saved.is_file():
        return True  # a policy built in memory: its processors come from make_vgdp_pre_post_processors
    return any(step.get("registry_name") == UNPACK_STEP for step in json.loads(saved.read_text())["steps"])


def deployment_config(config: VGDPConfig, checkpoint: str, *, deployment: str, fps: float,
                      listen: str) -> dict[str, Any]:
    """The ``lerobot-policy-server --config_path`` content serving ``checkpoint`` to the Franka (module docstring)."""
    state = {"name": "observation.state", "shape": list(config.robot_state_feature.shape), "dtype": "float32",
             "names": list(MOTOR_NAMES), "semantics": STATE_SEMANTICS}
    features = [state]
    for key, feature in (config.input_features or {}).items():
        if feature.type != FeatureType.VISUAL:
            continue
        _, height, width = feature.shape
        is_depth = config.uses_depth and key == config.resolved_depth_key
        features.append({"name": packed_depth_key(key) if is_depth else key, "shape": [height, width, 3],
                         "dtype": "uint8", "kind": "rgb",
                         "semantics": PACKED_DEPTH_SEMANTICS if is_depth else RGB_SEMANTICS})
    action = {"name": "action", "shape": list(config.action_feature.shape), "dtype": "float32",
              "names": list(MOTOR_NAMES), "semantics": ACTION_SEMANTICS}
    return {
        "deployment": deployment,
        "model": {"repo_or_path": checkpoint},
        "semantics": FRANKA_SEMANTICS,
        "robot_type": "franka",
        "features": features,
        "action_feature": action,
        "execution": {"action_fps": fps},
        "zenoh": {"listen_endpoints": [listen]},
    }
