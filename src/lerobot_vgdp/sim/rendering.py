"""MuJoCo RGB-D rendering: CPU-friendly offscreen rendering, metric depth, segmentation, and the camera's pinhole
intrinsics and OpenCV-convention pose in the robot base frame (world = base frame, see franka_model).
"""

import mujoco
import numpy as np

from lerobot_vgdp.geometry.camera import CameraIntrinsics
from lerobot_vgdp.sim.camera_pose import camera_extrinsics
from lerobot_vgdp.sim.scene import CAMERA_NAME, RENDER_GEOM_GROUP

# Depth at (or beyond) this fraction of the far clipping plane is "nothing hit".
FAR_PLANE_FRACTION = 0.99


class MujocoRgbdRenderer:
    """Renders RGB (uint8), depth (float32 metres, z-depth) and segmentation of one named camera of a model.

    The one renderer of the package: the benchmark env's ``front`` camera and the robot's simulated
    ``mujoco_rgbd`` cameras both use it. Shadows, reflections and multisampling are off and the offscreen buffer
    is the image size: on a CPU rasteriser these make RGB rendering 10-30x faster. Only geoms of
    ``RENDER_GEOM_GROUP`` are drawn (the scenes put the robot's collision meshes there: a third of the visual
    meshes' triangles). The GL context is created at the first render, so a model that is never rendered (e.g.
    measuring expert success) never opens one.

    Args:
        model: Compiled model; its offscreen buffer is grown to the image if needed.
        width, height: Image size in pixels.
        camera_name: Name of the camera in the model.
        geom_groups: The geom groups drawn: this package's scenes put everything in ``RENDER_GEOM_GROUP``; models
            of other origin (Meta-World) show MuJoCo's default visible groups 0-2.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera_name: str = CAMERA_NAME,
                 geom_groups: tuple[int, ...] = (RENDER_GEOM_GROUP,)):
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self.model, self.camera_name, self.width, self.height = model, camera_name, width, height
        self.camera_id = model.camera(camera_name).id
        self._renderer: mujoco.Renderer | None = None
        self.options = mujoco.MjvOption()
        self.options.geomgroup[:] = 0
        self.options.geomgroup[list(geom_groups)] = 1

    @property
    def renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        return self._renderer

    @property
    def intrinsics(self) -> CameraIntrinsics:
        fovy = float(self.model.cam_fovy[self.camera_id])
        return CameraIntrinsics.from_fovy(fovy, self.width, self.height)

    def extrinsics(self, data: mujoco.MjData) -> np.ndarray:
        """4x4 transform from the OpenCV camera frame to the robot base frame (valid after mj_forward/mj_step)."""
        return camera_extrinsics(data, self.camera_id)

    def _update_scene(self, data: mujoco.MjData) -> None:
        self.renderer.update_scene(data, self.camera_name, scene_option=self.options)
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0

    def render_rgb(self, data: mujoco.MjData) -> np.ndarray:
        """RGB (H, W, 3) uint8 only (e.g. video frames)."""
        self._update_scene(data)
        return self.renderer.render().copy()

    def render_rgbd(self, data: mujoco.MjData, mask_far_plane: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3) uint8 and depth (H, W) float32 metres, both from one scene update.

        ``mask_far_plane`` sets pixels that hit nothing (depth at the far clipping plane) to 0, a depth sensor's
        "no return", as a recorded dataset stores it; the env keeps the far depth, which the point-cloud step
        drops by its range.
        """
        self._update_scene(data)
        rgb = self.renderer.render().copy()
        self.renderer.enable_depth_rendering()
        depth = self.renderer.render().astype(np.float32)
        self.renderer.disable_depth_rendering()
        if mask_far_plane:
            far = self.model.vis.map.zfar * self.model.stat.extent
            depth = np.where(depth < FAR_PLANE_FRACTION * far, depth, np.float32(0.0))
        return rgb, depth

    def render_segmentation(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W) geom id per pixel, -1 where no geom is seen."""
        self._update_scene(data)
        self.renderer.enable_segmentation_rendering()
        ids = self.renderer.render()
        self.renderer.disable_segmentation_rendering()
        return np.where(ids[..., 1] == mujoco.mjtObj.mjOBJ_GEOM, ids[..., 0], -1)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
