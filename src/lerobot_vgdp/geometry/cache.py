"""On-disk + in-memory cache of point clouds computed from dataset frames.

Layout: ``<root>/<parameter digest>/<frame digest[:2]>/<frame digest>.<cloud digest>.npy``, with a
``params.json`` beside the entries saying which step parameters made them. The parameter digest covers everything
that changes a cloud (intrinsics, crop, N, depth range, unit, colour, the FPS library's version); the frame digest
covers the frame's content (depth bytes with dtype and shape, the frame's 4x4 extrinsics, the rgb bytes when colour
is used), so an edited dataset never returns stale clouds; the cloud digest is that of the stored points, so a file
whose content was damaged after it was written is found out, as is a cloud outside the crop box. Such a file is
deleted and the cloud recomputed. The root is ``$VGDP_CACHE_DIR`` or ``~/.cache/lerobot_vgdp/pointclouds``; entries
are reused across runs. A root that cannot be written (a read-only disk, a path below a file) is reported once and
the clouds are then kept in memory only.
"""

import io
import json
import logging
import os
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import xxhash

from lerobot_vgdp.geometry.atomic_io import write_bytes_atomically, write_json_atomically

CACHE_DIR_ENV = "VGDP_CACHE_DIR"
DEFAULT_CACHE_DIR = Path("~/.cache/lerobot_vgdp/pointclouds")
# Bump when the cloud computation or the entry format changes in a way the parameters do not capture.
CACHE_FORMAT_VERSION = 2
# Points may lie this far outside the crop box (float32 rounding of the base-frame transform).
BOUNDS_TOLERANCE_M = 1e-4

logger = logging.getLogger(__name__)


def default_cache_root() -> Path:
    return Path(os.environ.get(CACHE_DIR_ENV) or DEFAULT_CACHE_DIR).expanduser()


def parameters_digest(parameters: dict[str, Any]) -> str:
    """Stable digest of JSON-serializable parameters (key order does not matter)."""
    text = json.dumps({"format": CACHE_FORMAT_VERSION, **parameters}, sort_keys=True)
    return xxhash.xxh3_64_hexdigest(text.encode())


def frame_digest(*arrays: np.ndarray | None) -> str:
    """128-bit content digest of the arrays (their dtype, shape and bytes); None entries count as absent."""
    hasher = xxhash.xxh3_128()
    for array in arrays:
        if array is None:
            hasher.update(b"|none|")
            continue
        array = np.ascontiguousarray(array)
        hasher.update(f"|{array.dtype.str}{array.shape}|".encode())
        hasher.update(array.data)
    return hasher.hexdigest()


def cloud_digest(cloud: np.ndarray) -> str:
    return xxhash.xxh3_64_hexdigest(np.ascontiguousarray(cloud).data)


class PointCloudCache:
    """Clouds of one parameter set, kept in an LRU in memory and as ``.npy`` files on disk.

    Args:
        parameters: The parameters the clouds depend on; their digest names the subfolder.
        cloud_shape: Shape of every cloud, (N, 3) or (N, 6); a file holding anything else counts as corrupt.
        root: Cache root; defaults to ``$VGDP_CACHE_DIR`` or ``~/.cache/lerobot_vgdp/pointclouds``.
        max_memory_bytes: In-memory LRU budget (4096x3 float32 clouds are 48 KiB each).
        bounds: (2, 3) crop box every cached point must lie in (None: only finiteness is checked).
    """

    def __init__(
        self,
        parameters: dict[str, Any],
        cloud_shape: tuple[int, ...],
        root: str | Path | None = None,
        max_memory_bytes: int = 512 << 20,
        bounds: np.ndarray | None = None,
    ):
        self.folder = Path(root or default_cache_root()) / parameters_digest(parameters)
        self.max_memory_bytes = max_memory_bytes
        self._memory: OrderedDict[str, np.ndarray] = OrderedDict()
        self._memory_bytes = 0
        self._parameters = parameters
        self.cloud_shape = tuple(cloud_shape)
        self.bounds = None if bounds is None else np.asarray(bounds, dtype=np.float64)
        self.disk_usable = True
        self.hits = 0
        self.misses = 0

    def path(self, key: str, cloud: np.ndarray) -> Path:
        return self.folder / key[:2] / f"{key}.{cloud_digest(cloud)}.npy"

    def _entries(self, key: str) -> list[Path]:
        return sorted((self.folder / key[:2]).glob(f"{key}.*.npy"))

    def get(self, key: str) -> np.ndarray | None:
        """The cached cloud, or None when absent or not trustworthy (then it is recomputed and written again)."""
        cloud = self._memory.get(key)
        if cloud is not None:
            self._memory.move_to_end(key)
            self.hits += 1
            return cloud
        for path in self._entries(key):
            cloud = self._read(path)
            if cloud is not None:
                self.hits += 1
                self._remember(key, cloud)
                return cloud
        self.misses += 1
        return None

    def _read(self, path: Path) -> np.ndarray | None:
        """An entry's cloud when its content is what was written (digest, shape, dtype, inside the box), else it
        is deleted."""
        try:
            cloud = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            return None
        except (OSError, ValueError, EOFError) as error:
            return self._discard(path, f"is unreadable ({error})")
        if cloud.shape != self.cloud_shape or cloud.dtype != np.float32:
            return self._discard(path, f"holds a {cloud.dtype} {cloud.shape} array, expected float32 "
                                       f"{self.cloud_shape}")
        if cloud_digest(cloud) != path.name.split(".")[1]:
            return self._discard(path, "holds other points than were written (digest mismatch)")
        xyz = cloud[:, :3].astype(np.float64)
        outside = self.bounds is not None and (
            (xyz < self.bounds[0] - BOUNDS_TOLERANCE_M) | (xyz > self.bounds[1] + BOUNDS_TOLERANCE_M)).any()
        if outside or not np.isfinite(cloud).all():
            return self._discard(path, "holds points outside the crop box or non-finite values")
        return cloud

    def _discard(self, path: Path, reason: str) -> None:
        logger.warning("Point-cloud cache file %s %s; recomputing it.", path, reason)
        path.unlink(missing_ok=True)
        return None

    def put(self, key: str, cloud: np.ndarray) -> None:
        """Stores a cloud in memory and on disk (temp file + os.replace, so readers never see half a file)."""
        self._remember(key, cloud)
        if not self.disk_usable:
            return
        path = self.path(key, cloud)
        buffer = io.BytesIO()
        np.save(buffer, cloud, allow_pickle=False)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            if not (self.folder / "params.json").exists():
                write_json_atomically(self.folder / "params.json", self._parameters)
            write_bytes_atomically(path, buffer.getbuffer(), durable=False)
        except OSError as error:
            self.disk_usable = False
            logger.warning("The point-cloud cache folder %s cannot be written (%s): training goes on with the "
                           "clouds kept in memory only. Set $%s to a writable folder to keep them across runs.",
                           self.folder, error, CACHE_DIR_ENV)

    def _remember(self, key: str, cloud: np.ndarray) -> None:
        cloud.flags.writeable = False  # handed out again on every hit
        if key in self._memory:
            self._memory.move_to_end(key)
            return
        self._memory[key] = cloud
        self._memory_bytes += cloud.nbytes
        while self._memory_bytes > self.max_memory_bytes and self._memory:
            _, evicted = self._memory.popitem(last=False)
            self._memory_bytes -= evicted.nbytes
