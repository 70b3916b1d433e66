"""vgdp-viz: the .rrd it writes, read back with rerun's own reader, holds the preprocessor's base-frame cloud.

The expected clouds are computed apart from the viewer: from the depth with the pinhole back-projection
(no checkpoint), and by a freshly loaded copy of a checkpoint's saved preprocessor (with ``--policy.path``), whose
crop box and point count differ from the dataset's so that the viewer cannot pass with the wrong pipeline.
"""

from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.feature_utils import dataset_to_policy_features
from tabletop_dataset import DEPTH_KEY, RGB_KEY, WORKSPACE, tabletop_camera, tabletop_features, write_tabletop_dataset
from torch.utils.data import default_collate

from lerobot_vgdp.cli.viz import main, run
from lerobot_vgdp.constants import POINTCLOUD_KEY
from lerobot_vgdp.geometry.camera import MissingCameraParamsError
from lerobot_vgdp.geometry.depth import to_metres
from lerobot_vgdp.geometry.pointcloud import depth_to_pointcloud
from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig
from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

rerun_experimental = pytest.importorskip("rerun.experimental", reason="vgdp-viz needs the viz extra (rerun-sdk)")
if not hasattr(rerun_experimental, "RrdReader"):  # rerun's .rrd reader of 0.32 on; the test extra installs 0.33
    pytest.skip("the installed rerun-sdk has no rerun.experimental.RrdReader (< 0.32)", allow_module_level=True)

REPO_ID = "local/vgdp_tabletop"
SIZE, FRAMES, POINTS = 32, 5, 128
CHECKPOINT_BOUNDS = [[-0.3, -0.3, 0.02], [0.3, 0.3, 0.3]]  # tighter than the dataset's: no table plane
CHECKPOINT_POINTS = 48


def read_entity(path: Path, entity: str) -> dict[int | None, dict]:
    """{frame_index (None if static): {component column: value}} of one entity of a .rrd file."""
    rows: dict[int | None, dict] = {}
    for chunk in rerun_experimental.RrdReader(path).stream():
        if chunk.entity_path != "/" + entity:
            continue
        table = chunk.to_record_batch().to_pydict()
        for row in range(chunk.num_rows):
            frame = table["frame_index"][row] if "frame_index" in table else None
            rows.setdefault(frame, {}).update({k: v[row] for k, v in table.items() if ":" in k})
    return rows


def cloud_of(path: Path) -> dict[int, np.ndarray]:
    return {frame: np.asarray(row["Points3D:positions"], dtype=np.float32)
            for frame, row in read_entity(path, "world/cloud").items()}


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("viz") / "data"
    write_tabletop_dataset(root, episodes=2, frames=FRAMES, size=SIZE)
    return root


def test_saved_recording_holds_the_base_frame_cloud_of_each_frame(dataset_root, tmp_path):
    rrd = tmp_path / "episode.rrd"
    # The console script's own entry point: it must return None (its return value is the exit status).
    assert main(["--repo-id", REPO_ID, "--root", str(dataset_root), "--episode-index", "1",
                 "--num-points", str(POINTS), "--save", str(rrd)]) is None
    clouds = cloud_of(rrd)
    assert sorted(clouds) == list(range(FRAMES))
    intrinsics, extrinsics = tabletop_camera(SIZE)
    episode = LeRobotDataset(REPO_ID, root=dataset_root, episodes=[1])
    bounds = np.asarray(WORKSPACE)
    for position in range(len(episode)):
        item = episode[position]
        depth_m = to_metres(item[DEPTH_KEY].numpy(), "mm", 0.05, 3.0)[0]  # LeRobot returns depth in mm
        expected = depth_to_pointcloud(depth_m, intrinsics, extrinsics, POINTS, workspace_bounds=bounds)
        logged = clouds[int(item["frame_index"])]
        np.testing.assert_allclose(logged, expected, atol=1e-6)
        assert ((logged >= bounds[0] - 1e-6) & (logged <= bounds[1] + 1e-6)).all()
        camera_frame = depth_to_pointcloud(depth_m, intrinsics, np.eye(4), POINTS)
        assert not np.allclose(logged, camera_frame, atol=1e-3)  # the check tells the two frames apart

    box = read_entity(rrd, "world/crop_box")[None]
    np.testing.assert_allclose(np.asarray(box["Boxes3D:centers"][0]) - box["Boxes3D:half_sizes"][0], bounds[0],
                               atol=1e-6)
    np.testing.assert_allclose(np.asarray(box["Boxes3D:centers"][0]) + box["Boxes3D:half_sizes"][0], bounds[1],
                               atol=1e-6)
    camera = read_entity(rrd, "world/camera")
    np.testing.assert_allclose(camera[0]["Transform3D:translation"][0], extrinsics[:3, 3], atol=1e-6)
    for entity in ("world/camera/image/rgb", "world/camera/image/depth"):
        assert sorted(read_entity(rrd, entity)) == list(range(FRAMES)), entity
    assert None in read_entity(rrd, "world/camera/image") and None in read_entity(rrd, "world/base")


def save_checkpoint(dataset_root: Path, output: Path) -> Path:
    """A tiny untrained VGDP checkpoint with the processors a training on the dataset saves."""
    meta = LeRobotDatasetMetadata(REPO_ID, root=dataset_root)
    features = dataset_to_policy_features(meta.features)
    config = VGDPConfig(device="cpu", down_dims=(16, 32), fusion_dim=32, pointnet_dims=(16, 32), horizon=8,
                        n_action_steps=4, num_inference_steps=2, use_ema=False, num_points=CHECKPOINT_POINTS,
                        workspace_bounds=CHECKPOINT_BOUNDS, push_to_hub=False)
    config.input_features = {k: ft for k, ft in features.items() if k != "action"}
    config.output_features = {"action": features["action"]}
    config.set_dataset_feature_metadata(meta.features)
    torch.manual_seed(0)
    policy = VGDPPolicy(config)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=meta.stats)
    for saved in (policy, preprocessor, postprocessor):
        saved.save_pretrained(output)
    return output


def test_with_a_checkpoint_the_cloud_is_its_preprocessors_and_actions_and_reliance_are_logged(dataset_root, tmp_path):
    checkpoint = save_checkpoint(dataset_root, tmp_path / "pretrained_model")
    rrd = run(["--repo-id", REPO_ID, "--root", str(dataset_root), "--episode-index", "0",
                "--policy.path", str(checkpoint), "--save", str(tmp_path / "policy.rrd")])
    clouds = cloud_of(rrd)

    policy = VGDPPolicy.from_pretrained(checkpoint)
    preprocessor, _ = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    delta = {key: [-0.1, 0.0] for key in policy.config.input_features}  # n_obs_steps=2 at 10 fps
    episode = LeRobotDataset(REPO_ID, root=dataset_root, episodes=[0], delta_timestamps=delta)
    for position in (0, FRAMES - 1):
        item = episode[position]
        window = default_collate([{k: v for k, v in item.items() if k.startswith("observation.")}])
        expected = preprocessor(window)[POINTCLOUD_KEY][0, -1].numpy()
        assert expected.shape == (CHECKPOINT_POINTS, 3)
        np.testing.assert_allclose(clouds[int(item["frame_index"])], expected, atol=1e-6)
        assert (expected[:, 2] >= CHECKPOINT_BOUNDS[0][2] - 1e-6).all()  # the checkpoint's crop, not the dataset's

    for branch in ("rgb", "geometry", "noise"):
        values = read_entity(rrd, f"policy/reliance/{branch}")
        assert sorted(values) == list(range(FRAMES)), branch
        assert all(np.isfinite(row["Scalars:scalars"]).all() for row in values.values())
    chunk = read_entity(rrd, "policy/action_chunk")[0]
    assert chunk["Tensor:data"] is not None
    assert sorted(read_entity(rrd, "policy/action")) == list(range(FRAMES))


def test_bad_input_is_named(dataset_root, tmp_path):
    with pytest.raises(ValueError, match=r"--episode-index 5 is out of range: .* 2 episode\(s\), indices 0\.\.1"):
        run(["--repo-id", REPO_ID, "--root", str(dataset_root), "--episode-index", "5",
              "--save", str(tmp_path / "x.rrd")])
    bare = tmp_path / "bare"
    write_tabletop_dataset(bare, episodes=1, frames=2, size=16, with_camera_params=False)
    with pytest.raises(MissingCameraParamsError, match="vgdp-set-camera"):
        run(["--repo-id", REPO_ID, "--root", str(bare), "--episode-index", "0", "--save", str(tmp_path / "y.rrd")])
    rgb_only = LeRobotDataset.create(repo_id=REPO_ID, fps=10, root=tmp_path / "rgb_only", use_videos=False,
                                     features={k: v for k, v in tabletop_features(16).items() if k != DEPTH_KEY})
    rgb_only.add_frame({RGB_KEY: np.zeros((16, 16, 3), np.uint8), "observation.state": np.zeros(8, np.float32),
                        "action": np.zeros(8, np.float32), "task": "look"})
    rgb_only.save_episode()
    rgb_only.finalize()
    with pytest.raises(ValueError, match=r"has no depth map .*'observation.images.front'"):
        run(["--repo-id", REPO_ID, "--root", str(tmp_path / "rgb_only"), "--episode-index", "0",
             "--save", str(tmp_path / "w.rrd")])
    with pytest.raises(SystemExit):
        run(["--repo-id", REPO_ID, "--root", str(dataset_root), "--save", str(tmp_path / "z.rrd")])


def test_live_simulator_frames_are_logged(tmp_path):
    from lerobot_vgdp.sim.scene import WORKSPACE_BOUNDS

    rrd = run(["--env.type=vgdp_franka", "--env.image_size=32", "--steps", "2", "--num-points", "64",
                "--save", str(tmp_path / "live.rrd")])
    clouds = cloud_of(rrd)
    assert sorted(clouds) == [0, 1]
    low, high = np.asarray(WORKSPACE_BOUNDS)
    for cloud in clouds.values():
        assert cloud.shape == (64, 3) and ((cloud >= low - 1e-6) & (cloud <= high + 1e-6)).all()
    assert sorted(read_entity(rrd, "world/camera/image/rgb")) == [0, 1]


def test_a_missing_viz_extra_is_named(monkeypatch):
    from lerobot_vgdp.viz import recording

    def missing(*args, **kwargs):
        raise ImportError("'rerun-sdk' is required but not installed.")

    monkeypatch.setattr(recording, "require_package", missing)
    with pytest.raises(ImportError, match=r"pip install 'lerobot_policy_vgdp\[viz\]'"):
        run(["--env.type=vgdp_franka", "--save", "never.rrd"])
