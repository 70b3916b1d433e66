"""The ``vgdp_depth_to_pointcloud`` processor step inside real LeRobot pipelines."""

import json
import logging

import numpy as np
import pytest
import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.processor import DataProcessorPipeline

from lerobot_vgdp.geometry import processor_step
from lerobot_vgdp.geometry.camera import CameraIntrinsics, look_at_extrinsics
from lerobot_vgdp.geometry.depth import MissingObservationError
from lerobot_vgdp.geometry.pointcloud import EmptyPointCloudError
from lerobot_vgdp.geometry.processor_step import DepthToPointCloudStep
from lerobot_vgdp.geometry.synthetic import render_tabletop

DEPTH_KEY = "observation.images.front_depth"
RGB_KEY = "observation.images.front"
INTRINSICS = CameraIntrinsics.from_fovy(60.0, 64, 48)
POSE_A = look_at_extrinsics(eye=[0.9, 0.1, 0.7], target=[0.3, 0.0, 0.0])
POSE_B = look_at_extrinsics(eye=[0.2, -0.8, 0.6], target=[0.35, 0.0, 0.0])
BOX = ([0.30, -0.05, 0.0], [0.40, 0.05, 0.10])
BOUNDS = [[-0.5, -0.6, -0.01], [1.0, 0.6, 0.5]]


def render_mm(pose: np.ndarray) -> np.ndarray:
    depth_m, _ = render_tabletop(INTRINSICS, pose, [BOX])
    return (depth_m * 1000.0).astype(np.float32)


def make_step(**overrides) -> DepthToPointCloudStep:
    params = {
        "depth_key": DEPTH_KEY,
        "camera_intrinsics": INTRINSICS.to_dict(),
        "camera_extrinsics": POSE_A.tolist(),
        "workspace_bounds": BOUNDS,
        "num_points": 128,
    }
    return DepthToPointCloudStep(**{**params, **overrides})


def make_pipeline(**overrides) -> DataProcessorPipeline:
    return DataProcessorPipeline(steps=[make_step(**overrides)], name="policy_preprocessor")


def depth_batch(batch_size: int = 2, steps: int | None = 2, pose: np.ndarray = POSE_A) -> torch.Tensor:
    frame = torch.from_numpy(render_mm(pose))[None]  # (1, H, W)
    shape = (batch_size, steps) if steps else (batch_size,)
    return frame.expand(*shape, *frame.shape).clone()


def on_scene_surfaces(points: torch.Tensor) -> bool:
    """Every point on the table plane z=0 or on the box surface, within 1 mm."""
    points = points.reshape(-1, 3).numpy()
    box_min, box_max = np.array(BOX[0]), np.array(BOX[1])
    on_table = np.abs(points[:, 2]) < 1e-3
    in_box = ((points >= box_min - 1e-3) & (points <= box_max + 1e-3)).all(axis=1)
    margin = np.minimum(points - box_min, box_max - points).min(axis=1)
    return bool((on_table | (in_box & (np.abs(margin) < 1e-3))).all())


def test_float_mm_with_time_dimension():
    depth = depth_batch()
    depth[0, 0, 0, :4, :4] = float("nan")
    out = make_pipeline()({DEPTH_KEY: depth})
    cloud = out["observation.pointcloud"]
    assert cloud.shape == (2, 2, 128, 3) and cloud.dtype == torch.float32
    assert (
        out["observation.pointcloud_is_valid"].shape == (2, 2)
        and out["observation.pointcloud_is_valid"].all()
    )
    assert on_scene_surfaces(cloud)
    metres = out[DEPTH_KEY]
    assert metres.shape == depth.shape and metres.dtype == torch.float32
    assert (metres[0, 0, 0, :4, :4] == 0).all()
    torch.testing.assert_close(metres[1, 1], depth[1, 1] / 1000.0)


def test_uint16_mm_matches_float_mm():
    depth_mm = depth_batch(batch_size=1, steps=None).round()
    from_uint16 = make_pipeline()({DEPTH_KEY: depth_mm.to(torch.uint16)})["observation.pointcloud"]
    from_float = make_pipeline()({DEPTH_KEY: depth_mm})["observation.pointcloud"]
    assert from_uint16.shape == (1, 128, 3)
    torch.testing.assert_close(from_uint16, from_float, rtol=0, atol=0)


def test_depth_in_metres():
    depth_m = depth_batch(batch_size=1, steps=None) / 1000.0
    cloud = make_pipeline(depth_unit="m")({DEPTH_KEY: depth_m})["observation.pointcloud"]
    assert on_scene_surfaces(cloud)


def test_per_frame_extrinsics_override_the_static_pose():
    depth = torch.stack([depth_batch(1, None, POSE_A)[0], depth_batch(1, None, POSE_B)[0]])
    poses = torch.from_numpy(np.stack([POSE_A, POSE_B]).reshape(2, 16)).float()
    out = make_pipeline()({DEPTH_KEY: depth, "observation.front_extrinsics": poses})
    assert on_scene_surfaces(out["observation.pointcloud"])
    static_only = make_pipeline()({DEPTH_KEY: depth})["observation.pointcloud"]
    assert not on_scene_surfaces(static_only[1])  # frame B seen with pose A lands off the scene
    with_time = depth[:, None].expand(2, 3, *depth.shape[1:])
    for time_poses in (poses[:, None].expand(2, 3, 16), poses.reshape(2, 4, 4)):  # (B, T, 16) and (B, 4, 4)
        out = make_pipeline()({DEPTH_KEY: with_time, "observation.front_extrinsics": time_poses})
        assert out["observation.pointcloud"].shape == (2, 3, 128, 3)
        assert on_scene_surfaces(out["observation.pointcloud"])
    with pytest.raises(ValueError, match=r"must have shape \(2, 3, 16\)"):
        make_pipeline()({DEPTH_KEY: with_time, "observation.front_extrinsics": torch.zeros(2, 5, 16)})


def test_color_cloud():
    depth = depth_batch(batch_size=1, steps=None)
    rgb = torch.full((1, 3, INTRINSICS.height, INTRINSICS.width), 0.25)
    out = make_pipeline(use_color=True, rgb_key=RGB_KEY)({DEPTH_KEY: depth, RGB_KEY: rgb})
    assert out["observation.pointcloud"].shape == (1, 128, 6)
    assert (out["observation.pointcloud"][..., 3:] == 0.25).all()
    with pytest.raises(ValueError, match="use_color=True needs rgb_key"):
        make_step(use_color=True)


def test_save_load_round_trip_rebuilds_the_exact_step(tmp_path):
    pipeline = make_pipeline(use_color=True, rgb_key=RGB_KEY, num_points=64, max_depth_m=2.5, use_cache=False)
    pipeline.save_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    saved = json.loads((tmp_path / "policy_preprocessor.json").read_text())
    (entry,) = saved["steps"]
    assert entry["registry_name"] == "vgdp_depth_to_pointcloud"
    assert entry["config"] == pipeline.steps[0].get_config()
    assert set(entry["config"]) == {
        "depth_key", "camera_intrinsics", "camera_extrinsics", "workspace_bounds", "num_points", "depth_unit",
        "min_depth_m", "max_depth_m", "use_color", "rgb_key", "output_key", "valid_key", "use_cache", "allow_resize",
    }  # fmt: skip
    assert entry["config"]["max_depth_m"] == 2.5 and entry["config"]["num_points"] == 64
    loaded = DataProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json")
    assert loaded.steps[0] == pipeline.steps[0]
    batch = {DEPTH_KEY: depth_batch(), RGB_KEY: torch.rand(2, 2, 3, INTRINSICS.height, INTRINSICS.width)}
    expected = pipeline(dict(batch))["observation.pointcloud"]
    torch.testing.assert_close(loaded(dict(batch))["observation.pointcloud"], expected, rtol=0, atol=0)


def count_computations(monkeypatch) -> list[int]:
    calls = []
    original = processor_step.depth_to_pointcloud

    def counting(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(processor_step, "depth_to_pointcloud", counting)
    return calls


def dataset_batch(depth: torch.Tensor) -> dict:
    return {DEPTH_KEY: depth, "index": torch.arange(len(depth)) + 100}


def test_dataset_frames_are_cached_across_runs(monkeypatch, tmp_path):
    monkeypatch.setenv("VGDP_CACHE_DIR", str(tmp_path / "cache"))
    calls = count_computations(monkeypatch)
    depth = torch.stack([depth_batch(1, None, POSE_A)[0], depth_batch(1, None, POSE_B)[0]])
    poses = torch.from_numpy(np.stack([POSE_A, POSE_B]).reshape(2, 16))
    batch = {**dataset_batch(depth), "observation.front_extrinsics": poses}
    first = make_pipeline()(dict(batch))["observation.pointcloud"]
    assert len(calls) == 2
    assert len(list((tmp_path / "cache").rglob("*.npy"))) == 2
    assert len(list((tmp_path / "cache").glob("*/params.json"))) == 1
    second = make_pipeline()(dict(batch))["observation.pointcloud"]  # a new run: disk hits
    assert len(calls) == 2
    torch.testing.assert_close(second, first, rtol=0, atol=0)
    make_pipeline(num_points=64)(dict(batch))  # other parameters → own subfolder, recomputed
    assert len(calls) == 4 and len(list((tmp_path / "cache").glob("*/params.json"))) == 2


def test_online_frames_are_not_cached(monkeypatch, tmp_path):
    monkeypatch.setenv("VGDP_CACHE_DIR", str(tmp_path / "cache"))
    calls = count_computations(monkeypatch)
    pipeline = make_pipeline()
    for _ in range(2):
        pipeline({DEPTH_KEY: depth_batch(1, None)})
    assert len(calls) == 2 and not (tmp_path / "cache").exists()


def write_wrong_shape(path):
    np.save(path, np.zeros((7, 3), dtype=np.float32))


def write_other_points(path):
    """A valid .npy header and a payload of the right shape, but not the points that were written."""
    cloud = np.load(path)
    np.save(path, np.full_like(cloud, 123.0))


def write_points_outside_the_box_with_their_digest(path):
    """A file whose name matches its content (as a buggy writer would leave), with points far outside the box."""
    from lerobot_vgdp.geometry.cache import cloud_digest

    cloud = np.full_like(np.load(path), 123.0)
    np.save(path.with_name(f"{path.name.split('.')[0]}.{cloud_digest(cloud)}.npy"), cloud)
    path.unlink()


@pytest.mark.parametrize(
    "corrupt, warning",
    [
        (lambda path: path.write_bytes(b"not a numpy file"), "unreadable"),
        (write_wrong_shape, "expected float32"),
        (write_other_points, "digest mismatch"),
        (write_points_outside_the_box_with_their_digest, "outside the crop box"),
    ],
    ids=["garbage", "wrong-shape", "other-points", "outside-the-box"],
)
def test_corrupt_cache_file_is_recomputed(monkeypatch, tmp_path, caplog, corrupt, warning):
    monkeypatch.setenv("VGDP_CACHE_DIR", str(tmp_path / "cache"))
    batch = dataset_batch(depth_batch(1, None))
    first = make_pipeline()(dict(batch))["observation.pointcloud"]
    (cache_file,) = (tmp_path / "cache").rglob("*.npy")
    corrupt(cache_file)
    calls = count_computations(monkeypatch)
    with caplog.at_level(logging.WARNING):
        again = make_pipeline()(dict(batch))["observation.pointcloud"]
    assert len(calls) == 1 and warning in caplog.text
    torch.testing.assert_close(again, first, rtol=0, atol=0)
    (rewritten,) = (tmp_path / "cache").rglob("*.npy")
    np.testing.assert_array_equal(np.load(rewritten), first[0].numpy())


def test_an_unusable_cache_folder_warns_once_naming_the_variable_and_training_goes_on(monkeypatch, tmp_path,
                                                                                      caplog):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("VGDP_CACHE_DIR", str(blocker / "cache"))  # below a regular file: cannot be created
    pipeline = make_pipeline()
    calls = count_computations(monkeypatch)
    with caplog.at_level(logging.WARNING):
        for frame in range(3):
            depth = depth_batch(1, None)
            batch = {DEPTH_KEY: depth, "index": torch.tensor([frame])}
            assert torch.isfinite(pipeline(batch)["observation.pointcloud"]).all()
        pipeline({DEPTH_KEY: depth, "index": torch.tensor([2])})  # the same frame again: from memory
    assert len(calls) == 1 and caplog.text.count("VGDP_CACHE_DIR") == 1


def test_online_empty_frame_is_flagged_not_raised():
    depth = depth_batch(batch_size=2, steps=None)
    depth[1] = 0.0
    out = make_pipeline()({DEPTH_KEY: depth})
    assert out["observation.pointcloud_is_valid"].tolist() == [True, False]
    assert (out["observation.pointcloud"][1] == 0).all() and (out["observation.pointcloud"][0] != 0).any()


def test_dataset_empty_frame_raises_with_index_and_box():
    depth = depth_batch(batch_size=2, steps=2)
    depth[1, 1] = 0.0
    with pytest.raises(
        EmptyPointCloudError, match=r"front_depth.*crop box \[\[-0.5.*frame index 101, observation step 1"
    ):
        make_pipeline(use_cache=False)(dataset_batch(depth))


def test_missing_depth_key_names_the_keys_present():
    with pytest.raises(
        MissingObservationError, match=r"no depth key 'observation.images.front_depth'.*observation.state"
    ):
        make_pipeline()({"observation.state": torch.zeros(1, 7)})


def test_wrong_shape_names_the_expected_shape():
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\) or \(B, T, 1, H, W\)"):
        make_pipeline()({DEPTH_KEY: torch.ones(1, INTRINSICS.height, INTRINSICS.width)})


def test_depth_unit_mismatch_is_reported():
    metres = depth_batch(batch_size=1, steps=None) / 1000.0
    with pytest.raises(ValueError, match="looks like metres.*--policy.depth_unit"):
        make_pipeline(depth_unit="mm")({DEPTH_KEY: metres})
    with pytest.raises(ValueError, match="looks like mm.*--dataset.depth_output_unit"):
        make_pipeline(depth_unit="m")({DEPTH_KEY: metres * 1000.0})


def test_missing_camera_params_are_reported():
    with pytest.raises(ValueError, match="no camera_intrinsics.*vgdp-set-camera"):
        make_pipeline(camera_intrinsics=None)({DEPTH_KEY: depth_batch(1, None)})
    with pytest.raises(ValueError, match="no camera_extrinsics.*observation.front_extrinsics"):
        make_pipeline(camera_extrinsics=None)({DEPTH_KEY: depth_batch(1, None)})


def test_resized_depth_is_an_error_unless_allowed_then_uses_scaled_intrinsics(caplog):
    full = CameraIntrinsics.from_fovy(60.0, 128, 96)
    with pytest.raises(ValueError, match=r"`observation.images.front_depth` is 64x48 \(W x H\) but its camera "
                                         r"intrinsics are for 128x96: pass --policy.allow_depth_resize=true"):
        make_pipeline(camera_intrinsics=full.to_dict())({DEPTH_KEY: depth_batch(1, None)})
    step = make_pipeline(camera_intrinsics=full.to_dict(), allow_resize=True)
    for _ in range(2):
        assert on_scene_surfaces(step({DEPTH_KEY: depth_batch(1, None)})["observation.pointcloud"])
    assert caplog.text.count("rescaling them (allow_resize=True; reported once)") == 1


def test_depth_of_another_aspect_ratio_is_an_error_even_when_resizing_is_allowed():
    other_aspect = CameraIntrinsics.from_fovy(60.0, 640, 480 * 2)
    with pytest.raises(ValueError, match="(?s)their aspect ratios differ.*vgdp-set-camera"):
        make_pipeline(camera_intrinsics=other_aspect.to_dict(), allow_resize=True)({DEPTH_KEY: depth_batch(1, None)})


def test_transform_features_adds_the_cloud():
    features = {PipelineFeatureType.OBSERVATION: {DEPTH_KEY: PolicyFeature(type="VISUAL", shape=(1, 48, 64))}}
    out = make_step(num_points=256, use_color=True, rgb_key=RGB_KEY).transform_features(features)
    assert out[PipelineFeatureType.OBSERVATION]["observation.pointcloud"].shape == (256, 6)
    assert DEPTH_KEY in out[PipelineFeatureType.OBSERVATION]


def test_real_dataset_batch_with_per_episode_camera_pose(tmp_path, monkeypatch):
    """A LeRobotDataset written per the data contract → DataLoader batch (T=2) → the step → clouds on the scene."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_vgdp.geometry.camera import camera_feature_info, read_camera_params

    monkeypatch.setenv("VGDP_CACHE_DIR", str(tmp_path / "cache"))
    features = {
        DEPTH_KEY: {
            "dtype": "image",
            "shape": (INTRINSICS.height, INTRINSICS.width, 1),
            "names": ["height", "width", "channels"],
            "info": {"is_depth_map": True, **camera_feature_info(INTRINSICS, POSE_A)},
        },
        "observation.front_extrinsics": {"dtype": "float32", "shape": (16,), "names": None},
        "observation.state": {"dtype": "float32", "shape": (2,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
    }
    root = tmp_path / "dataset"
    dataset = LeRobotDataset.create("local/vgdp_step", fps=10, features=features, root=root, use_videos=False)
    for pose in (POSE_A, POSE_B):  # the camera moves between episodes (level L2)
        for _ in range(2):
            dataset.add_frame(
                {
                    DEPTH_KEY: np.round(render_mm(pose)).astype(np.uint16)[..., None],
                    "observation.front_extrinsics": pose.reshape(16).astype(np.float32),
                    "observation.state": np.zeros(2, dtype=np.float32),
                    "action": np.zeros(2, dtype=np.float32),
                    "task": "look",
                }
            )
        dataset.save_episode()
    dataset.finalize()

    dataset = LeRobotDataset(
        "local/vgdp_step", root=root, delta_timestamps={DEPTH_KEY: [-0.1, 0.0]}, video_backend="pyav"
    )
    intrinsics, extrinsics = read_camera_params(dataset.meta.features, DEPTH_KEY)
    batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=4, shuffle=False)))
    assert batch[DEPTH_KEY].shape == (4, 2, 1, INTRINSICS.height, INTRINSICS.width)
    pipeline = DataProcessorPipeline(
        steps=[make_step(camera_intrinsics=intrinsics.to_dict(), camera_extrinsics=extrinsics.tolist())]
    )
    out = pipeline(batch)
    assert out["observation.pointcloud"].shape == (4, 2, 128, 3)
    assert out["observation.pointcloud_is_valid"].all()
    assert on_scene_surfaces(out["observation.pointcloud"])
    assert len(list((tmp_path / "cache").rglob("*.npy"))) == 2  # 8 frames, but only two distinct images+poses


def test_env_depth_reaches_every_checkpoint_as_integer_millimetres():
    from lerobot_vgdp.envs.configs import EnvDepthToImageStep
    from lerobot_vgdp.geometry.depth import DepthToMetresStep

    depth_m = np.full((1, 4, 4, 1), 0.8, np.float32)
    depth_m[0, 0, 0, 0] = np.inf  # a pixel that hit nothing
    env_depth = EnvDepthToImageStep().observation({"observation.front_depth": depth_m})[DEPTH_KEY]
    assert env_depth.dtype == torch.int32 and env_depth.shape == (1, 1, 4, 4)
    assert env_depth[0, 0, 1, 1] == 800 and env_depth[0, 0, 0, 0] == 0
    for float_unit in ("mm", "m"):  # whatever float unit a checkpoint was trained with, integers are mm
        metres = DepthToMetresStep(depth_key=DEPTH_KEY, depth_unit=float_unit).observation({DEPTH_KEY: env_depth})
        assert metres[DEPTH_KEY].dtype == torch.float32
        assert metres[DEPTH_KEY][0, 0, 1, 1].item() == pytest.approx(0.8) and metres[DEPTH_KEY][0, 0, 0, 0] == 0.0
    metres_env = EnvDepthToImageStep(output_unit="m").observation({"observation.front_depth": depth_m})[DEPTH_KEY]
    assert metres_env.dtype == torch.float32 and metres_env[0, 0, 1, 1].item() == pytest.approx(0.8)
