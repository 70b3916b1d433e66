"""VGDP's pre/post-processing pipelines (found by LeRobot's factory as `make_vgdp_pre_post_processors`).

Input: rename → add batch dim → unpack depth → shape check → depth → metres → point cloud (CPU, cached for dataset
frames) → device → normalize. Each variant gets only the steps it reads: the unpacking of a packed depth image
(``geometry/packed_depth.py``, what a robot sends through LeRobot 0.7's remote inference) and depth → metres for
every variant that reads depth (the RGB-D baseline, the point-cloud ones), the cloud only for the variants that use
it. The shape check
(``policy/input_check.py``) names a key whose per-frame shape is not the checkpoint's. The depth steps run before
the device step so that FPS works on CPU memory whatever the policy device, and the normalizer skips depth and
camera poses (they are geometry in metres, not image statistics).
Output: unnormalize → CPU. Every step is a registered LeRobot step, so the pipelines saved with a checkpoint
(`policy_preprocessor.json`) rebuild the exact same cloud in `lerobot-eval` and on the robot.
"""

from typing import Any

import torch
from lerobot.processor import (
    NormalizerProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    make_default_policy_processor_steps,
    make_policy_processor_pipelines,
)

from lerobot_vgdp.constants import POINTCLOUD_KEY, POINTCLOUD_VALID_KEY
from lerobot_vgdp.geometry.depth import DepthToMetresStep
from lerobot_vgdp.geometry.packed_depth import UnpackDepthStep
from lerobot_vgdp.geometry.processor_step import DepthToPointCloudStep
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.input_check import CheckInputShapesStep, expected_shapes


def make_depth_to_metres_step(config: VGDPConfig) -> DepthToMetresStep:
    return DepthToMetresStep(depth_key=config.resolved_depth_key, depth_unit=config.depth_unit,
                             min_depth_m=config.min_depth_m, max_depth_m=config.max_depth_m)


def make_depth_to_pointcloud_step(config: VGDPConfig) -> DepthToPointCloudStep:
    """The cloud step reads the metres the step before it wrote."""
    return DepthToPointCloudStep(
        depth_key=config.resolved_depth_key,
        camera_intrinsics=config.camera_intrinsics,
        camera_extrinsics=config.camera_extrinsics,
        workspace_bounds=config.workspace_bounds,
        num_points=config.num_points,
        depth_unit="m",
        allow_resize=config.allow_depth_resize,
        min_depth_m=config.min_depth_m,
        max_depth_m=config.max_depth_m,
        use_color=config.use_pointcloud_color,
        rgb_key=config.rgb_key if config.use_pointcloud_color else None,
        output_key=POINTCLOUD_KEY,
        valid_key=POINTCLOUD_VALID_KEY,
    )


def make_vgdp_pre_post_processors(
    config: VGDPConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    steps = make_default_policy_processor_steps(config, dataset_stats)
    features = {**config.input_features, **config.output_features}
    normalize = NormalizerProcessorStep(
        features={k: ft for k, ft in features.items() if k not in config.non_normalized_keys},
        norm_map=config.normalization_mapping,
        stats=dataset_stats,
    )
    check_shapes = CheckInputShapesStep(expected_shapes(config.input_features))
    unpack = [UnpackDepthStep(depth_key=config.resolved_depth_key)] if config.uses_depth else []
    input_steps = [steps.rename_observations, steps.add_batch_dim, *unpack, check_shapes]
    if config.uses_depth:
        input_steps.append(make_depth_to_metres_step(config))
    if config.uses_pointcloud:
        input_steps.append(make_depth_to_pointcloud_step(config))
    input_steps += [steps.to_device, normalize]
    return make_policy_processor_pipelines(input_steps=input_steps, output_steps=[steps.unnormalize, steps.to_cpu])
