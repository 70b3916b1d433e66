"""The fast dataset reader returns exactly what LeRobot's reader returns, on real LeRobot videos (AV1 RGB, 12-bit
HEVC depth), and its decoded-frame cache survives corrupt entries, oversized files and unusable folders."""

import logging
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets import video_utils
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tabletop_dataset import DEPTH_KEY, RGB_KEY, write_tabletop_dataset

import lerobot_vgdp.datasets as fast_reader
from lerobot_vgdp.datasets import decoded_video
from lerobot_vgdp.datasets.columns import InMemoryColumns
from lerobot_vgdp.datasets.decoded_video import DecodedVideoCache, cached_decode

DELTA = {RGB_KEY: [-0.1, 0.0], DEPTH_KEY: [-0.1, 0.0], "observation.state": [-0.1, 0.0],
         "action": [i / 10 for i in range(-1, 7)]}


@pytest.fixture(scope="module")
def video_dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fast_reader") / "dataset"
    write_tabletop_dataset(root, episodes=3, frames=12, size=32, video=True)
    return root


@contextmanager
def lerobot_reader():
    fast_reader.uninstall()
    try:
        yield
    finally:
        assert fast_reader.install()


@pytest.fixture
def lerobot_decodes():
    """The calls that reach LeRobot's own PyAV decoder while the fast reader is installed."""
    calls = []
    original = video_utils.decode_video_frames_pyav
    fast_reader.uninstall()

    def counted(*args, **kwargs):
        calls.append(args[:2])
        return original(*args, **kwargs)

    video_utils.decode_video_frames_pyav = counted
    assert fast_reader.install()
    yield calls
    fast_reader.uninstall()
    video_utils.decode_video_frames_pyav = original
    assert fast_reader.install()


def open_dataset(root: Path, **kwargs) -> LeRobotDataset:
    return LeRobotDataset("local/vgdp_tabletop", root=root, delta_timestamps=DELTA, video_backend="pyav", **kwargs)


def assert_same_items(expected: dict, actual: dict) -> None:
    assert expected.keys() == actual.keys()
    for key, value in expected.items():
        if isinstance(value, torch.Tensor):
            assert actual[key].dtype == value.dtype and actual[key].shape == value.shape, key
            assert torch.equal(actual[key], value), key
        else:
            assert actual[key] == value, key


@pytest.mark.parametrize("episodes", [None, [2, 0]])
def test_every_sample_equals_lerobots_own(video_dataset, tmp_path, monkeypatch, episodes, lerobot_decodes):
    monkeypatch.setenv(decoded_video.FRAME_CACHE_DIR_ENV, str(tmp_path / "frames"))
    with lerobot_reader():
        stock = open_dataset(video_dataset, episodes=episodes)
        expected = [stock[i] for i in range(len(stock))]
        assert not isinstance(stock.hf_dataset, InMemoryColumns)
    lerobot_decodes.clear()
    fast = open_dataset(video_dataset, episodes=episodes)
    assert isinstance(fast.hf_dataset, InMemoryColumns)
    assert len(fast) == len(stock)
    for index in np.random.default_rng(0).permutation(len(fast)):  # out of order, as a shuffled epoch reads
        assert_same_items(expected[index], fast[int(index)])
    assert not lerobot_decodes, "samples were decoded by LeRobot instead of served from the frame cache"
    assert any((tmp_path / "frames").iterdir()), "the decoded videos were not cached on disk"


def test_the_columns_survive_a_spawned_dataloader_worker(video_dataset):
    dataset = open_dataset(video_dataset)
    expected = torch.utils.data.default_collate([dataset[i] for i in range(4)])
    loader = torch.utils.data.DataLoader(dataset, batch_size=4, num_workers=1, multiprocessing_context="spawn")
    batch = next(iter(loader))
    for key in (RGB_KEY, DEPTH_KEY, "observation.state", "action", "action_is_pad"):
        assert torch.equal(batch[key], expected[key]), key


def video_file(root: Path, key: str) -> Path:
    return next((root / "videos" / key).rglob("*.mp4"))


def test_a_second_process_reads_the_entry_instead_of_decoding(video_dataset, tmp_path, monkeypatch):
    path = video_file(video_dataset, RGB_KEY)
    first = DecodedVideoCache(tmp_path).get(path, decoded_video.RGB_FORMAT)
    monkeypatch.setattr(decoded_video, "decode_whole_video", lambda *a: pytest.fail("decoded again"))
    again = DecodedVideoCache(tmp_path).get(path, decoded_video.RGB_FORMAT)
    assert np.array_equal(first.frames, again.frames) and np.array_equal(first.timestamps, again.timestamps)


@pytest.mark.parametrize("damage", ["payload", "truncated", "timestamps"])
def test_a_damaged_entry_is_decoded_again(video_dataset, tmp_path, caplog, damage):
    path = video_file(video_dataset, DEPTH_KEY)
    good = DecodedVideoCache(tmp_path).get(path, decoded_video.DEPTH_FORMAT)
    good_frames = np.array(good.frames)  # the entry is memory-mapped, and rewritten in place below
    entry = next(p for p in tmp_path.iterdir() if p.is_dir())
    frames_file = entry / "frames.npy"
    if damage == "payload":  # a valid header with other pixels
        np.save(frames_file, np.full_like(good_frames, 123))
    elif damage == "truncated":
        frames_file.write_bytes(frames_file.read_bytes()[:-100])
    else:
        np.save(entry / "timestamps.npy", good.timestamps[::-1].copy())
    with caplog.at_level(logging.WARNING):
        again = DecodedVideoCache(tmp_path).get(path, decoded_video.DEPTH_FORMAT)
    assert np.array_equal(np.asarray(again.frames), good_frames)
    assert "decoding the video again" in caplog.text
    assert DecodedVideoCache(tmp_path).get(path, decoded_video.DEPTH_FORMAT) is not None  # rewritten whole


def test_a_file_over_the_budget_is_left_to_lerobot(video_dataset, tmp_path):
    cache = DecodedVideoCache(tmp_path, max_decoded=1000)
    path = video_file(video_dataset, RGB_KEY)
    assert cache.get(path, decoded_video.RGB_FORMAT) is None
    assert cached_decode(cache, path, [0.0], 1e-4, return_uint8=False, is_depth=False) is None
    assert not any(tmp_path.iterdir())


def test_a_timestamp_out_of_tolerance_is_left_to_lerobot(video_dataset, tmp_path):
    cache = DecodedVideoCache(tmp_path)
    path = video_file(video_dataset, RGB_KEY)
    assert cached_decode(cache, path, [0.0, 0.1], 1e-4, return_uint8=True, is_depth=False).shape == (2, 3, 32, 32)
    assert cached_decode(cache, path, [0.05], 1e-4, return_uint8=True, is_depth=False) is None


def test_an_unusable_cache_folder_warns_once_and_keeps_the_frames_in_memory(video_dataset, tmp_path, caplog):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    cache = DecodedVideoCache(blocker / "frames")
    with caplog.at_level(logging.WARNING):
        for key, pixel_format in ((RGB_KEY, decoded_video.RGB_FORMAT), (DEPTH_KEY, decoded_video.DEPTH_FORMAT)):
            assert cache.get(video_file(video_dataset, key), pixel_format) is not None
    assert caplog.text.count(decoded_video.FRAME_CACHE_DIR_ENV) == 1
