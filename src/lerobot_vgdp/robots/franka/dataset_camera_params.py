"""Puts the robot's camera parameters into the dataset ``lerobot-record`` / ``lerobot-rollout`` is writing.

LeRobot builds the dataset's features itself and never hands the dataset to the robot, so on ``connect()`` and
``disconnect()`` the robot finds the open ``LeRobotDatasetMetadata`` of its ``robot_type`` in memory, merges the
data contract's camera parameters into its matching depth features' ``info`` and writes ``info.json`` once,
atomically. Features that already hold parameters are left alone. Why a hook, and what it never touches:
docs/real_robot.md, section "Camera parameters".
"""

import gc
import logging
import sys
from pathlib import Path

import numpy as np

from lerobot_vgdp.cameras.rgbd_camera import RGBDCamera
from lerobot_vgdp.geometry.atomic_io import write_json_atomically
from lerobot_vgdp.geometry.camera import EXTRINSICS_INFO_KEY, INTRINSICS_INFO_KEY, camera_feature_info

logger = logging.getLogger(__name__)


def _open_dataset_metadata(robot_type: str) -> list:
    # No dataset can be open unless LeRobot's dataset module is loaded; importing it here would cost seconds.
    module = sys.modules.get("lerobot.datasets.dataset_metadata")
    if module is None:
        return []
    metadata_class = module.LeRobotDatasetMetadata
    # issubclass(type(...)) rather than isinstance: it never touches a proxy object's __class__ attribute.
    candidates = [obj for obj in gc.get_objects() if issubclass(type(obj), metadata_class)]
    # getattr: an object whose __init__ failed half-way has no ``info``.
    return [obj for obj in candidates if getattr(getattr(obj, "info", None), "robot_type", None) == robot_type]


def _same_params(info: dict, entries: dict) -> bool:
    stored_intrinsics, new_intrinsics = info[INTRINSICS_INFO_KEY], entries[INTRINSICS_INFO_KEY]
    return stored_intrinsics.keys() == new_intrinsics.keys() and np.allclose(
        [stored_intrinsics[key] for key in new_intrinsics], list(new_intrinsics.values()), atol=1e-9
    ) and np.allclose(info[EXTRINSICS_INFO_KEY], entries[EXTRINSICS_INFO_KEY], atol=1e-9)


def _merge_camera(metadata, name: str, camera: RGBDCamera) -> bool:
    """Merges one camera's parameters into its depth feature; True when ``info`` changed."""
    feature = metadata.info.features.get(f"observation.images.{name}_depth")
    if feature is None or tuple(feature["shape"][:2]) != (camera.height, camera.width):
        return False
    info = feature.get("info") or {}
    if not info.get("is_depth_map"):
        return False
    entries = camera_feature_info(camera.intrinsics, camera.extrinsics)
    if INTRINSICS_INFO_KEY in info or EXTRINSICS_INFO_KEY in info:
        if not _same_params(info, entries):
            logger.warning(
                f"{metadata.root}: camera '{name}' differs from the parameters stored in meta/info.json; they "
                "are kept (the recorded episodes were taken with them). If the camera really moved, fix the "
                "dataset with vgdp-set-camera."
            )
        return False
    feature["info"] = {**info, **entries}
    return True


def write_camera_params_into_open_datasets(robot_type: str, cameras: dict[str, RGBDCamera]) -> list[Path]:
    """Merges each camera's intrinsics/extrinsics into the open datasets of ``robot_type``; returns their roots."""
    updated = []
    for metadata in _open_dataset_metadata(robot_type):
        # A list, not any(): every camera of the dataset must be merged.
        changed = [_merge_camera(metadata, name, camera) for name, camera in cameras.items()]
        info_path = Path(metadata.root) / "meta" / "info.json"
        if any(changed) and info_path.is_file():
            write_json_atomically(info_path, metadata.info.to_dict())
            updated.append(Path(metadata.root))
            logger.info(f"Camera parameters of {sorted(cameras)} written into {info_path}")
    return updated
