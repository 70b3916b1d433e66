"""``vgdp-set-camera`` on a real LeRobotDataset: write, reload, read back; bad input leaves the file untouched."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

from lerobot_vgdp.cli.set_camera import main
from lerobot_vgdp.geometry.camera import (
    CameraIntrinsics,
    MissingCameraParamsError,
    look_at_extrinsics,
    read_camera_params,
    write_camera_params,
)

REPO_ID = "local/vgdp_set_camera"
DEPTH_KEY = "observation.images.front_depth"
HEIGHT, WIDTH = 24, 32
INTRINSICS = {"fx": 30.0, "fy": 31.0, "cx": 15.5, "cy": 11.5, "width": WIDTH, "height": HEIGHT}
EXTRINSICS = look_at_extrinsics(eye=[0.9, 0.1, 0.7], target=[0.3, 0.0, 0.0])


@pytest.fixture(scope="module")
def pristine_dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("datasets") / "set_camera"
    features = {
        DEPTH_KEY: {
            "dtype": "image",
            "shape": (HEIGHT, WIDTH, 1),
            "names": ["height", "width", "channels"],
            "info": {"is_depth_map": True},
        },
        "observation.state": {"dtype": "float32", "shape": (2,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
    }
    dataset = LeRobotDataset.create(REPO_ID, fps=10, features=features, root=root, use_videos=False)
    for step in range(3):
        dataset.add_frame(
            {
                DEPTH_KEY: np.full((HEIGHT, WIDTH, 1), 500 + step, dtype=np.uint16),
                "observation.state": np.zeros(2, dtype=np.float32),
                "action": np.zeros(2, dtype=np.float32),
                "task": "look",
            }
        )
    dataset.save_episode()
    dataset.finalize()
    return root


@pytest.fixture
def dataset_root(pristine_dataset, tmp_path) -> Path:
    root = tmp_path / "dataset"
    shutil.copytree(pristine_dataset, root)
    return root


def info_path(root: Path) -> Path:
    return root / "meta" / "info.json"


def test_written_params_survive_a_dataset_reload(dataset_root, capsys):
    before = json.loads(info_path(dataset_root).read_text())
    info_path(dataset_root).chmod(0o640)
    with pytest.raises(MissingCameraParamsError, match="vgdp-set-camera"):
        read_camera_params(LeRobotDatasetMetadata(REPO_ID, root=dataset_root).features, DEPTH_KEY)
    args = ["--root", str(dataset_root), "--depth-key", DEPTH_KEY, "--intrinsics", json.dumps(INTRINSICS)]
    assert main([*args, "--extrinsics", json.dumps(EXTRINSICS.tolist())]) == 0
    assert '"fx": 30.0' in capsys.readouterr().out
    intrinsics, extrinsics = read_camera_params(
        LeRobotDatasetMetadata(REPO_ID, root=dataset_root).features, DEPTH_KEY
    )
    assert intrinsics == CameraIntrinsics.from_dict(INTRINSICS)
    np.testing.assert_allclose(extrinsics, EXTRINSICS, atol=1e-12)
    after = json.loads(info_path(dataset_root).read_text())
    assert info_path(dataset_root).stat().st_mode & 0o777 == 0o640  # the replaced file keeps its mode
    depth_info = after["features"][DEPTH_KEY].pop("info")
    before_depth_info = before["features"][DEPTH_KEY].pop("info")
    assert after == before  # nothing else changed
    assert {k: v for k, v in depth_info.items() if not k.startswith("camera_")} == before_depth_info
    dataset = LeRobotDataset(REPO_ID, root=dataset_root, video_backend="pyav")
    assert dataset[2][DEPTH_KEY].shape == (1, HEIGHT, WIDTH) and dataset[2][DEPTH_KEY].max() == 502


def test_fovy_shortcut_and_json_files(dataset_root, tmp_path):
    extrinsics_file = tmp_path / "T_base_cam.json"
    extrinsics_file.write_text(json.dumps(EXTRINSICS.tolist()))
    args = ["--root", str(dataset_root), "--fovy", "45", "--width", str(WIDTH), "--height", str(HEIGHT)]
    assert main([*args, "--extrinsics-file", str(extrinsics_file)]) == 0
    intrinsics, _ = read_camera_params(json.loads(info_path(dataset_root).read_text())["features"], DEPTH_KEY)
    assert intrinsics == CameraIntrinsics.from_fovy(45.0, WIDTH, HEIGHT)
    intrinsics_file = tmp_path / "K.json"
    intrinsics_file.write_text(json.dumps(INTRINSICS))
    assert (
        main(
            [
                "--root",
                str(dataset_root),
                "--intrinsics-file",
                str(intrinsics_file),
                "--extrinsics-file",
                str(extrinsics_file),
            ]
        )
        == 0
    )
    intrinsics, _ = read_camera_params(json.loads(info_path(dataset_root).read_text())["features"], DEPTH_KEY)
    assert intrinsics.fy == 31.0


NON_RIGID = [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
BAD_INPUTS = {
    "bad JSON": (
        ["--intrinsics", "{fx: 1"],
        json.dumps(EXTRINSICS.tolist()),
        "--intrinsics: could not read JSON",
    ),
    "missing fx": (
        ["--intrinsics", json.dumps({k: v for k, v in INTRINSICS.items() if k != "fx"})],
        json.dumps(EXTRINSICS.tolist()),
        "missing the key 'fx'",
    ),
    "non-rigid": (["--intrinsics", json.dumps(INTRINSICS)], json.dumps(NON_RIGID), "not orthonormal"),
    "wrong size": (
        ["--fovy", "45", "--width", "64", "--height", "48"],
        json.dumps(EXTRINSICS.tolist()),
        "intrinsics are for 64x48 but 'observation.images.front_depth' stores 32x24",
    ),
    "fovy without size": (
        ["--fovy", "45"],
        json.dumps(EXTRINSICS.tolist()),
        "--fovy needs --width and --height",
    ),
    "principal point outside": (
        ["--intrinsics", json.dumps({**INTRINSICS, "cx": 3150.0, "cy": 3150.0})],
        json.dumps(EXTRINSICS.tolist()),
        "the principal point cx=3150 is outside the image (expected 0 to 32, the image's width); the principal "
        "point cy=3150 is outside the image (expected 0 to 24, the image's height)",
    ),
    "camera 1.5 km away": (
        ["--intrinsics", json.dumps(INTRINSICS)],
        json.dumps([[*row[:3], value * 1000] for row, value in zip(EXTRINSICS[:3].tolist(), [1.5, 0, 0], strict=True)]
                   + [[0, 0, 0, 1]]),
        "the camera is 1500 m from the robot base (expected at most 10 m",
    ),
}


@pytest.mark.parametrize("case", BAD_INPUTS)
def test_bad_input_is_reported_and_leaves_the_file_untouched(dataset_root, capsys, case):
    intrinsics_args, extrinsics, message = BAD_INPUTS[case]
    original = info_path(dataset_root).read_bytes()
    with pytest.raises(SystemExit) as exit_info:
        main(["--root", str(dataset_root), *intrinsics_args, "--extrinsics", extrinsics])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert info_path(dataset_root).read_bytes() == original
    assert [p.name for p in info_path(dataset_root).parent.iterdir() if p.name.endswith(".tmp")] == []


def test_force_stores_an_implausible_camera(dataset_root):
    far = EXTRINSICS.copy()
    far[:3, 3] = [1500.0, 0.0, 0.0]
    args = ["--root", str(dataset_root), "--intrinsics", json.dumps({**INTRINSICS, "cx": 3150.0}),
            "--extrinsics", json.dumps(far.tolist())]
    assert main([*args, "--force"]) == 0
    intrinsics, extrinsics = read_camera_params(json.loads(info_path(dataset_root).read_text())["features"], DEPTH_KEY)
    assert intrinsics.cx == 3150.0 and extrinsics[0, 3] == 1500.0


def test_a_run_removes_the_temp_files_of_killed_earlier_runs(dataset_root):
    # A SIGKILLed write leaves .info.json.<pid>.<random>.tmp (or, written before the pid was in the name,
    # .info.json.<random>.tmp); a live writer's temp file stays. 999999999 is above Linux's largest pid.
    meta = info_path(dataset_root).parent
    killed = [meta / ".info.json.999999999.k1ll3d.tmp", meta / ".info.json.x7_q2mza.tmp"]
    live = meta / f".info.json.{os.getpid()}.wr1t1ng.tmp"
    for path in [*killed, live]:
        path.write_text("{")
    args = ["--root", str(dataset_root), "--intrinsics", json.dumps(INTRINSICS)]
    assert main([*args, "--extrinsics", json.dumps(EXTRINSICS.tolist())]) == 0
    assert sorted(p.name for p in meta.glob(".info.json.*.tmp")) == [live.name]


def test_non_rigid_extrinsics_in_the_dataset_name_the_feature_and_the_file(dataset_root):
    info = json.loads(info_path(dataset_root).read_text())
    info["features"][DEPTH_KEY]["info"].update({"camera_intrinsics": INTRINSICS, "camera_extrinsics": NON_RIGID})
    with pytest.raises(ValueError, match=r"(?s)'observation.images.front_depth' \(its 'info' in meta/info.json\) are "
                                         r"unusable: .*not orthonormal.*vgdp-set-camera --root"):
        read_camera_params(info["features"], DEPTH_KEY)


def test_more_points_than_depth_pixels_are_refused_naming_both(dataset_root):
    from lerobot_vgdp.policy.configuration_vgdp import VGDPConfig

    assert main(["--root", str(dataset_root), "--intrinsics", json.dumps(INTRINSICS), "--extrinsics",
                 json.dumps(EXTRINSICS.tolist())]) == 0
    features = json.loads(info_path(dataset_root).read_text())["features"]
    VGDPConfig(num_points=WIDTH * HEIGHT).set_dataset_feature_metadata(features)
    with pytest.raises(ValueError, match=rf"`num_points` \(100000\) is more than the {WIDTH * HEIGHT} pixels "
                                         rf"\({WIDTH}x{HEIGHT}\) of the depth map '{DEPTH_KEY}'"):
        VGDPConfig(num_points=100_000).set_dataset_feature_metadata(features)


def test_unknown_depth_key_and_missing_dataset(dataset_root, tmp_path):
    intrinsics = CameraIntrinsics.from_dict(INTRINSICS)
    with pytest.raises(KeyError, match="observation.images.wrist_depth"):
        write_camera_params(dataset_root, "observation.images.wrist_depth", intrinsics, EXTRINSICS)
    with pytest.raises(ValueError, match="not a depth map"):
        write_camera_params(dataset_root, "observation.state", intrinsics, EXTRINSICS)
    with pytest.raises(FileNotFoundError, match="No LeRobotDataset"):
        write_camera_params(tmp_path / "nowhere", DEPTH_KEY, intrinsics, EXTRINSICS)


@pytest.mark.slow
def test_console_script(dataset_root):
    script = shutil.which("vgdp-set-camera") or str(
        Path(__file__).parents[1] / ".venv" / "bin" / "vgdp-set-camera"
    )
    args = ["--root", str(dataset_root), "--fovy", "45", "--width", str(WIDTH), "--height", str(HEIGHT)]
    result = subprocess.run(
        [script, *args, "--extrinsics", json.dumps(EXTRINSICS.tolist())],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "camera_intrinsics" in result.stdout
    assert (
        "camera_extrinsics" in json.loads(info_path(dataset_root).read_text())["features"][DEPTH_KEY]["info"]
    )
