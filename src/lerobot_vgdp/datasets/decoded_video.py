"""Decoded-frame cache behind LeRobot's PyAV video decoder.

LeRobot's ``decode_video_frames_pyav`` opens the file, seeks to a keyframe and decodes forward for every sample: at
64² that costs ~4 ms per camera and sample, almost all of it the open and the seek (the decoding itself is 0.2 ms a
frame). This module decodes each video file once, whole and in order, with the same PyAV calls and pixel formats
(``rgb24`` for colour, ``gray12le`` for LeRobot's depth videos), and serves every later request from that array.

Entries are folders ``<root>/<digest>.<pyav version>.<format>/`` holding ``frames.npy`` (read memory-mapped, so
DataLoader workers share one copy in the page cache), ``timestamps.npy`` and ``frames.xxh3`` (the frames' digest,
checked once per process), named by the xxh3-128 digest of the
video file's bytes, so an edited file or another decoder never returns stale frames. A folder is filled under a
temporary name and renamed whole (any number of processes or ranks may fill the same entry; the first rename wins)
and is checked when read (a truncated or foreign entry is decoded again). The root is ``$VGDP_FRAME_CACHE_DIR`` or
``~/.cache/lerobot_vgdp/frames``; delete it to free the disk.

A request is answered from the cache when every timestamp has a frame closer than the tolerance, which is exactly
when LeRobot's decoder returns; anything else (a timestamp out of tolerance, a file-like source, a file whose frames
would exceed ``$VGDP_FRAME_CACHE_MAX_MB`` decoded, an unusable cache folder) goes to LeRobot's own decoder.
"""

import logging
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import av
import numpy as np
import torch
import xxhash

FRAME_CACHE_DIR_ENV = "VGDP_FRAME_CACHE_DIR"
DEFAULT_FRAME_CACHE_DIR = Path("~/.cache/lerobot_vgdp/frames")
MAX_DECODED_MB_ENV = "VGDP_FRAME_CACHE_MAX_MB"
# The study's 40 episodes of 64² RGB decode to ~17 MB; a 640×480 recording takes 0.9 MB per frame.
DEFAULT_MAX_DECODED_MB = 2048
RGB_FORMAT, DEPTH_FORMAT = "rgb24", "gray12le"
DIGEST_FILE = "frames.xxh3"
_HASH_CHUNK = 8 << 20

logger = logging.getLogger(__name__)


def frame_cache_root() -> Path:
    return Path(os.environ.get(FRAME_CACHE_DIR_ENV) or DEFAULT_FRAME_CACHE_DIR).expanduser()


def max_decoded_bytes() -> int:
    raw = os.environ.get(MAX_DECODED_MB_ENV, "")
    try:
        return int(float(raw) * 2**20) if raw else DEFAULT_MAX_DECODED_MB * 2**20
    except ValueError as error:
        raise ValueError(f"${MAX_DECODED_MB_ENV} must be a number of megabytes, got {raw!r}.") from error


@dataclass(frozen=True)
class DecodedVideo:
    """Every frame of one video file: ``frames`` (N, C, H, W) as PyAV decodes them, ``timestamps`` (N,) seconds."""

    frames: np.ndarray
    timestamps: np.ndarray

    def nearest(self, timestamps: list[float]) -> tuple[np.ndarray, np.ndarray]:
        """Index and distance (s) of the frame nearest to each timestamp (the earlier one on a tie)."""
        query = np.asarray(timestamps, dtype=np.float64)
        right = np.clip(np.searchsorted(self.timestamps, query), 1, max(len(self.timestamps) - 1, 1))
        left = right - 1
        take_left = np.abs(query - self.timestamps[left]) <= np.abs(self.timestamps[right] - query)
        index = np.where(take_left, left, right) if len(self.timestamps) > 1 else np.zeros_like(right)
        return index, np.abs(query - self.timestamps[index])


def decode_whole_video(path: Path, pixel_format: str) -> DecodedVideo:
    """All frames of ``path`` in decoding order, converted exactly as ``decode_video_frames_pyav`` converts them."""
    frames, timestamps = [], []
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        for frame in container.decode(stream):
            if frame.pts is None:
                continue
            timestamps.append(float(frame.pts * stream.time_base))
            array = frame.to_ndarray(format=pixel_format)
            frames.append(array[None] if pixel_format == DEPTH_FORMAT else array.transpose(2, 0, 1))
    if not frames:
        raise ValueError(f"{path} holds no decodable video frame.")
    return DecodedVideo(np.ascontiguousarray(np.stack(frames)), np.asarray(timestamps, dtype=np.float64))


def decoded_size(path: Path, pixel_format: str) -> int:
    """Bytes the decoded frames of ``path`` would take (from the stream header, without decoding)."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = stream.frames or int(float(stream.duration * stream.time_base) * float(stream.average_rate) + 1)
        per_pixel = 2 if pixel_format == DEPTH_FORMAT else 3
        return frames * stream.codec_context.width * stream.codec_context.height * per_pixel


def array_digest(array: np.ndarray) -> str:
    return xxhash.xxh3_128_hexdigest(np.ascontiguousarray(array).data)


def file_digest(path: Path) -> str:
    hasher = xxhash.xxh3_128()
    with path.open("rb") as file:
        while chunk := file.read(_HASH_CHUNK):
            hasher.update(chunk)
    return hasher.hexdigest()


class DecodedVideoCache:
    """Whole decoded videos on disk and memory-mapped, one entry per file content and pixel format.

    Args:
        root: Cache folder; default ``$VGDP_FRAME_CACHE_DIR`` or ``~/.cache/lerobot_vgdp/frames``.
        max_decoded: Files whose decoded frames would exceed this many bytes are not cached (None: the
            ``$VGDP_FRAME_CACHE_MAX_MB`` budget).
    """

    def __init__(self, root: str | Path | None = None, max_decoded: int | None = None):
        self.root = Path(root) if root is not None else None
        self.max_decoded = max_decoded
        self._videos: dict[tuple[str, int, int, str], DecodedVideo | None] = {}
        self._lock = threading.Lock()
        self._warned_unwritable = False

    def get(self, path: Path, pixel_format: str) -> DecodedVideo | None:
        """The decoded video, or None when this file is not to be cached (too large, unreadable)."""
        stat = path.stat()
        key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns, pixel_format)
        with self._lock:  # LeRobot decodes its cameras in parallel threads
            if key not in self._videos:
                self._videos[key] = self._load_or_decode(path, pixel_format)
            return self._videos[key]

    def _load_or_decode(self, path: Path, pixel_format: str) -> DecodedVideo | None:
        budget = self.max_decoded if self.max_decoded is not None else max_decoded_bytes()
        size = decoded_size(path, pixel_format)
        if size > budget:
            logger.info("Frame cache: %s would take %d MB decoded (budget %d MB, $%s); LeRobot decodes it.",
                        path, size >> 20, budget >> 20, MAX_DECODED_MB_ENV)
            return None
        entry = (self.root or frame_cache_root()) / f"{file_digest(path)}.{av.__version__}.{pixel_format}"
        cached = _read_entry(entry, pixel_format)
        if cached is not None:
            return cached
        video = decode_whole_video(path, pixel_format)
        if self._write_entry(entry, video):
            return _read_entry(entry, pixel_format) or video
        return video

    def _write_entry(self, entry: Path, video: DecodedVideo) -> bool:
        """Fills a temporary folder beside ``entry`` and renames it; False when the cache folder is unusable."""
        try:
            entry.parent.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=f".{entry.name}.", dir=entry.parent))
        except OSError as error:
            if not self._warned_unwritable:
                self._warned_unwritable = True
                logger.warning("Frame cache folder %s is unusable (%s): decoded videos are kept in memory only. "
                               "Set $%s to a writable folder.", entry.parent, error, FRAME_CACHE_DIR_ENV)
            return False
        try:
            np.save(staging / "timestamps.npy", video.timestamps, allow_pickle=False)
            np.save(staging / "frames.npy", video.frames, allow_pickle=False)
            (staging / DIGEST_FILE).write_text(array_digest(video.frames))
            os.rename(staging, entry)
        except OSError:  # another process renamed its copy first (the target exists): keep that one
            pass
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return True


def _read_entry(entry: Path, pixel_format: str) -> DecodedVideo | None:
    """The entry's content, or None when it is absent or not a complete entry of this format (then redone)."""
    try:
        frames = np.load(entry / "frames.npy", mmap_mode="r", allow_pickle=False)
        timestamps = np.load(entry / "timestamps.npy", allow_pickle=False)
        recorded_digest = (entry / DIGEST_FILE).read_text()
    except FileNotFoundError:
        return None
    except (OSError, ValueError, EOFError) as error:
        logger.warning("Frame cache entry %s is unreadable (%s); decoding the video again.", entry, error)
        shutil.rmtree(entry, ignore_errors=True)
        return None
    expected_dtype, channels = (np.uint16, 1) if pixel_format == DEPTH_FORMAT else (np.uint8, 3)
    consistent = (frames.ndim == 4 and frames.dtype == expected_dtype and frames.shape[1] == channels
                  and timestamps.dtype == np.float64 and timestamps.shape == frames.shape[:1]
                  and bool(np.all(np.diff(timestamps) > 0)) and array_digest(frames) == recorded_digest)
    if not consistent:
        logger.warning("Frame cache entry %s is inconsistent (%s %s frames, %s timestamps, or content unlike its "
                       "digest); decoding the video again.", entry, frames.dtype, frames.shape, timestamps.shape)
        shutil.rmtree(entry, ignore_errors=True)
        return None
    return DecodedVideo(frames, timestamps)


def cached_decode(cache: DecodedVideoCache, video_path, timestamps: list[float], tolerance_s: float,
                  return_uint8: bool, is_depth: bool) -> torch.Tensor | None:
    """What ``decode_video_frames_pyav`` returns, from the cache; None where LeRobot's decoder must answer."""
    if not isinstance(video_path, str | Path):
        return None
    video = cache.get(Path(video_path), DEPTH_FORMAT if is_depth else RGB_FORMAT)
    if video is None:
        return None
    index, distance = video.nearest(timestamps)
    if not np.all(distance < tolerance_s):
        return None
    frames = torch.from_numpy(video.frames[index].copy())
    return frames if return_uint8 or is_depth else frames.to(torch.float32) / 255
