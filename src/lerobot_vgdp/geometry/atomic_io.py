"""Atomic file writes: a temp file in the target's folder, fsync'd, then ``os.replace``.

Readers see either the old file or the new one, never half of one, and a crash mid-write loses nothing. A writer
killed mid-write (SIGKILL runs no cleanup) leaves its temp file, ``.<name>.<pid>.<random>.tmp``;
:func:`remove_stale_temp_files` removes those whose writer process is gone, as ``vgdp-generate-demos`` removes its
dead runs' staging folders.
"""

import json
import os
import tempfile
from pathlib import Path
from typing import Any

# mkstemp creates files as 0600; a replaced file keeps its own mode, a new one gets the usual 0644.
NEW_FILE_MODE = 0o644


def write_bytes_atomically(path: str | Path, data: bytes | memoryview, durable: bool = True) -> None:
    """Writes ``data`` to ``path`` atomically; ``durable`` also fsyncs, so the content survives a power cut.

    Caches pass ``durable=False``: a file lost or torn by a crash is detected and recomputed, and an fsync
    per entry would cost more than computing it.
    """
    path = Path(path)
    mode = path.stat().st_mode & 0o777 if path.exists() else NEW_FILE_MODE
    fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f"{_temp_prefix(path)}{os.getpid()}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as file:
            file.write(data)
            if durable:
                file.flush()
                os.fsync(file.fileno())
        os.chmod(tmp_name, mode)
        os.replace(tmp_name, path)
    except BaseException:
        os.unlink(tmp_name)
        raise
    if durable:  # the rename itself lives in the folder's entry list, which must reach the disk too
        folder = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)


def _temp_prefix(path: Path) -> str:
    return f".{path.name}."


def _writer_alive(temp_file: Path, prefix: str) -> bool:
    pid = temp_file.name.removeprefix(prefix).partition(".")[0]
    try:
        os.kill(int(pid), 0)
    except (OSError, ValueError):  # gone, or a name without a pid (written before the pid was in it)
        return False
    return True


def remove_stale_temp_files(path: str | Path) -> list[Path]:
    """Removes the temp files of earlier atomic writes of ``path`` whose writer is gone; returns them."""
    path = Path(path)
    prefix = _temp_prefix(path)
    stale = [temp for temp in path.parent.glob(f"{prefix}*.tmp") if not _writer_alive(temp, prefix)]
    for temp in stale:
        temp.unlink(missing_ok=True)
    return stale


def write_json_atomically(path: str | Path, content: Any) -> None:
    write_bytes_atomically(path, (json.dumps(content, indent=4) + "\n").encode())
