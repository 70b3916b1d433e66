"""Logging :class:`~lerobot_vgdp.viz.sources.VizFrame` objects to rerun, with LeRobot's viewer conventions.

Entity paths (the 3-D world is the robot base frame, z up, metres):

- ``world/base``: the base frame's axes; ``world/crop_box``: the cloud step's workspace bounds;
- ``world/camera``: the camera pose (its extrinsics), ``world/camera/image``: its pinhole (the frustum), with the
  RGB image (``.../rgb``) and the metric depth the policy reads (``.../depth``) on the image plane;
- ``world/cloud``: the preprocessor's ``observation.pointcloud`` of the frame, coloured by height (or its RGB);
- ``action``, ``state``: demonstrated action and robot state, as ``lerobot-dataset-viz`` logs them;
- ``policy/action``, ``policy/action_chunk``: the checkpoint's next action and executed chunk;
  ``policy/reliance/{rgb,geometry,noise}``: the per-frame modality reliance.

Timelines: ``frame_index`` (sequence) and ``timestamp`` (seconds), as in ``lerobot-dataset-viz``.
"""

import logging
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from lerobot.utils.import_utils import require_package

from lerobot_vgdp.viz.sources import Scene, VizFrame

CLOUD = "world/cloud"
CROP_BOX = "world/crop_box"
BASE = "world/base"
CAMERA = "world/camera"
IMAGE_PLANE = f"{CAMERA}/image"
RGB = f"{IMAGE_PLANE}/rgb"
DEPTH = f"{IMAGE_PLANE}/depth"
RELIANCE = "policy/reliance"
POINT_RADIUS = 0.004  # metres: about the spacing of a 4096-point cloud over a table top
FRUSTUM_DEPTH = 0.15  # metres from the camera centre to the drawn image plane


def import_rerun():
    """rerun, or an ImportError naming this project's extra."""
    try:
        require_package("rerun-sdk", extra="viz", import_name="rerun")
    except ImportError as error:
        raise ImportError("vgdp-viz needs rerun-sdk: pip install 'lerobot_policy_vgdp[viz]'.") from error
    import rerun as rr

    return rr


def blueprint():
    """3-D base-frame view beside the camera's RGB and depth, and the reliance over time."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="world", name="base frame"),
        rrb.Vertical(
            rrb.Spatial2DView(origin=IMAGE_PLANE, contents="$origin/rgb", name="rgb"),
            rrb.Spatial2DView(origin=IMAGE_PLANE, contents="$origin/depth", name="depth (m)"),
            rrb.TimeSeriesView(origin="policy", name="policy"),
            rrb.TimeSeriesView(origin="action", name="action"),
        ),
        column_shares=[2, 1],
    ))


def open_recording(name: str, save: Path | None, mode: str = "local", grpc_port: int = 9876,
                   web_port: int = 9090):
    """A recording stream: written to ``save`` (headless), else a spawned viewer, or served (``distant``)."""
    rr = import_rerun()
    recording = rr.RecordingStream(application_id=name)
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        recording.save(save, default_blueprint=blueprint())
    elif mode == "distant":
        uri = recording.serve_grpc(grpc_port=grpc_port, default_blueprint=blueprint())
        rr.serve_web_viewer(open_browser=False, web_port=web_port, connect_to=uri)
        logging.info("Connect a viewer with: rerun rerun+http://IP:%d/proxy (or the web viewer, port %d)",
                     grpc_port, web_port)
    else:
        recording.spawn(default_blueprint=blueprint())
    return recording


def _height_colours(points: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 viridis colours by z, so that the table and what stands on it read apart."""
    from matplotlib import colormaps

    z = points[:, 2]
    span = float(np.ptp(z)) if len(z) else 0.0
    unit = (z - z.min()) / span if span > 0 else np.zeros_like(z)
    return (colormaps["viridis"](unit)[:, :3] * 255).astype(np.uint8)


def log_scene(recording, scene: Scene) -> None:
    """The static parts: base axes, crop box, and the pinhole of the cloud step's intrinsics."""
    rr = import_rerun()
    recording.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    axes = rr.TransformAxes3D(0.2) if hasattr(rr, "TransformAxes3D") else rr.Transform3D(axis_length=0.2)
    recording.log(BASE, axes, static=True)
    if scene.workspace_bounds is not None:
        low, high = scene.workspace_bounds
        recording.log(CROP_BOX, rr.Boxes3D(centers=[(low + high) / 2], half_sizes=[(high - low) / 2],
                                           labels=["crop box"], colors=[(255, 160, 0)]), static=True)
    k = scene.intrinsics
    recording.log(IMAGE_PLANE, rr.Pinhole(image_from_camera=k.matrix(), resolution=[k.width, k.height],
                                          camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=FRUSTUM_DEPTH),
                  static=True)


def log_frame(recording, frame: VizFrame) -> None:
    """One frame on the ``frame_index`` / ``timestamp`` timelines."""
    rr = import_rerun()
    recording.set_time("frame_index", sequence=frame.index)
    recording.set_time("timestamp", timestamp=frame.timestamp)
    rotation, translation = frame.extrinsics[:3, :3], frame.extrinsics[:3, 3]
    recording.log(CAMERA, rr.Transform3D(translation=translation, mat3x3=rotation))
    if frame.rgb is not None:
        recording.log(RGB, rr.Image(frame.rgb))
    recording.log(DEPTH, rr.DepthImage(frame.depth_m, meter=1.0, colormap=rr.components.Colormap.Viridis))
    points = frame.cloud[:, :3] if frame.cloud_valid else np.zeros((0, 3), dtype=np.float32)
    colours = (frame.cloud[:, 3:6] * 255).astype(np.uint8) if frame.cloud.shape[1] == 6 else _height_colours(points)
    recording.log(CLOUD, rr.Points3D(points, colors=colours[: len(points)], radii=POINT_RADIUS))
    for path, vector in (("state", frame.state), ("action", frame.action)):
        if vector is not None:
            recording.log(path, rr.Scalars(np.asarray(vector, dtype=np.float64)))
    if frame.predicted_chunk is not None:
        recording.log("policy/action", rr.Scalars(frame.predicted_chunk[0].astype(np.float64)))
        recording.log("policy/action_chunk", rr.Tensor(frame.predicted_chunk, dim_names=["step", "action"]))
    for branch, value in frame.reliance.items():
        recording.log(f"{RELIANCE}/{branch}", rr.Scalars(value))


def record(recording, scene: Scene, frames: Iterable[VizFrame]) -> int:
    """Logs the scene and every frame; returns how many frames were logged."""
    log_scene(recording, scene)
    count = 0
    for frame in frames:
        log_frame(recording, frame)
        count += 1
    recording.flush()
    return count
