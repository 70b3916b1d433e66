"""Faster reading of LeRobotDatasets in training, with the samples LeRobot's own reader returns.

:func:`install` puts these behind LeRobot's dataset reader, when this package is imported: by
``lerobot_vgdp.register()`` (so in every LeRobot command that discovers the plugin) and in DataLoader worker processes,
which import it to unpickle the in-memory columns:

- ``decoded_video``: a video file is decoded once, whole, and cached on disk; PyAV requests are served from it;
- ``columns``: the tabular columns are held as tensors in front of the Hugging Face dataset (LeRobot 0.6.1 spends
  most of a sample's time building ``datasets`` objects for them);
- the reader's cameras are read one after the other in the calling thread instead of in two fresh threads per
  sample: with the frames cached there is nothing left to overlap, and torch's first operation in a new thread
  starts an OpenMP team of its own (measured: 0.41 s instead of 0.13 s per batch of 32 with 2 torch threads). A
  dataset whose videos are too large to cache decodes its cameras in turn.

Both return exactly what LeRobot's reader returns (``tests/test_fast_reader.py`` compares every frame and column);
set ``VGDP_FAST_READER=0`` to read through LeRobot alone.
"""

import functools
import logging
import os
from concurrent.futures import Executor, Future

logger = logging.getLogger(__name__)

FAST_READER_ENV = "VGDP_FAST_READER"
# LeRobot's own functions while the fast reader is installed (module, attribute, original).
_replaced: list[tuple[object, str, object]] = []


def fast_reader_enabled() -> bool:
    return os.environ.get(FAST_READER_ENV, "1").strip().lower() not in ("0", "false", "off", "no")


class CallerThreadExecutor(Executor):
    """Runs each submitted call at once in the submitting thread (``concurrent.futures`` interface)."""

    def __init__(self, max_workers: int | None = None):
        del max_workers

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as error:  # delivered by future.result(), as a thread pool does
            future.set_exception(error)
        return future


def install() -> bool:
    """Puts the decoded-frame cache, the in-memory columns and the in-thread camera reads behind LeRobot's reader
    (once); False when ``VGDP_FAST_READER`` turns it off."""
    if _replaced or not fast_reader_enabled():
        return bool(_replaced)
    from lerobot.datasets import dataset_reader, video_utils

    from lerobot_vgdp.datasets.columns import InMemoryColumns
    from lerobot_vgdp.datasets.decoded_video import DecodedVideoCache, cached_decode

    cache = DecodedVideoCache()
    lerobot_decode = video_utils.decode_video_frames_pyav

    @functools.wraps(lerobot_decode)
    def decode_video_frames_pyav(video_path, timestamps, tolerance_s, log_loaded_timestamps=False,
                                 return_uint8=False, is_depth=False):
        if not log_loaded_timestamps:
            frames = cached_decode(cache, video_path, timestamps, tolerance_s, return_uint8, is_depth)
            if frames is not None:
                return frames
        return lerobot_decode(video_path, timestamps, tolerance_s, log_loaded_timestamps, return_uint8, is_depth)

    lerobot_load = dataset_reader.DatasetReader._load_hf_dataset

    @functools.wraps(lerobot_load)
    def load_hf_dataset(self):
        hf_dataset = lerobot_load(self)
        return InMemoryColumns(hf_dataset) if InMemoryColumns.suits(hf_dataset) else hf_dataset

    for owner, name, replacement in ((video_utils, "decode_video_frames_pyav", decode_video_frames_pyav),
                                     (dataset_reader.DatasetReader, "_load_hf_dataset", load_hf_dataset),
                                     (dataset_reader, "ThreadPoolExecutor", CallerThreadExecutor)):
        _replaced.append((owner, name, getattr(owner, name)))
        setattr(owner, name, replacement)
    return True


def uninstall() -> None:
    """Gives LeRobot its own reader back (datasets opened before keep their in-memory columns)."""
    while _replaced:
        owner, name, original = _replaced.pop()
        setattr(owner, name, original)


install()
