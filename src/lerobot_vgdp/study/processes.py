"""Subprocesses of the study: LeRobot's and this plugin's CLIs, with thread counts that fit the machine.

Two torch processes that each use every core slow each other down about tenfold (OpenMP threads spin while
they wait for a descheduled peer), so the study runs one subprocess at a time and gives it ``threads`` OpenMP /
MKL / OpenBLAS / llvmpipe threads; a user who works beside a running study passes ``--threads`` below the core count.
"""

import ctypes
import fcntl
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from lerobot_vgdp.study.layout import LOCK_FILE

# LP_NUM_THREADS: Mesa llvmpipe, the CPU renderer behind headless MuJoCo (EGL).
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "LP_NUM_THREADS")
# Lines of a failed run's log quoted in the error.
LOG_TAIL_LINES = 25


class StudyStepError(RuntimeError):
    """A subprocess of the study failed; the message quotes the end of its log."""


class StudyInUseError(RuntimeError):
    """Another process runs a study on the same folder."""


# File descriptors of the study locks this process holds; every subprocess of `run_logged` inherits them.
_held_locks: list[int] = []


@contextmanager
def exclusive_use(folder: Path) -> Iterator[None]:
    """Holds ``folder``'s study lock for the block, or raises :class:`StudyInUseError` naming its holder.

    Two studies on one folder would train into the same checkpoint folders, write into each other's logs or delete
    each other's partial results. The lock is an ``flock`` on ``folder/.vgdp-study.lock``. It belongs to the open
    file, which the subprocesses started meanwhile inherit, so it lasts until the study and every training or
    evaluation it started have ended; a study killed outright takes its subprocess with it (:func:`run_logged`), so
    the folder is free again once that has ended too.
    """
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / LOCK_FILE).open("a+") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.seek(0)
            holder = lock.read().strip() or "a process that did not say which"
            raise StudyInUseError(
                f"{folder} is in use by another vgdp-study ({holder}), or by a subprocess it started that is still "
                "running. Wait for it to finish or stop it and its subprocesses (finished stages are kept), or give "
                "this study another folder."
            ) from None
        lock.seek(0)
        lock.truncate()
        lock.write(f"pid {os.getpid()}, since {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        lock.flush()
        _held_locks.append(lock.fileno())
        try:
            yield
        finally:
            _held_locks.remove(lock.fileno())
            fcntl.flock(lock, fcntl.LOCK_UN)


def cli_command(name: str) -> list[str]:
    """The console script ``name`` of this Python's environment (works without an activated venv)."""
    sibling = Path(sys.executable).parent / name
    return [str(sibling)] if sibling.is_file() else [name]


def subprocess_environment(threads: int | None) -> dict[str, str]:
    """This process's environment with ``threads`` threads per library (None: leave the user's settings)."""
    env = {**os.environ, "HF_HUB_OFFLINE": os.environ.get("HF_HUB_OFFLINE", "1")}
    if threads is not None:
        env.update({name: str(threads) for name in THREAD_VARIABLES})
    return env


def log_tail(log_path: Path) -> str:
    lines = log_path.read_text(errors="replace").splitlines() if log_path.is_file() else []
    return "\n".join(lines[-LOG_TAIL_LINES:])


PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _ends_with(parent: int) -> Callable[[], None] | None:
    """A ``preexec_fn`` after which the kernel sends the child SIGTERM when ``parent`` dies, even by SIGKILL, which
    no handler of the parent's can pass on (Linux; elsewhere None: the child runs to its end)."""
    if not sys.platform.startswith("linux"):
        return None

    def in_child() -> None:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:  # the parent died before the request was in place
            os._exit(1)

    return in_child


def run_logged(command: list[str], log_path: Path, what: str, threads: int | None, append: bool = False) -> None:
    """Runs ``command`` with its output in ``log_path``; raises :class:`StudyStepError` quoting the log if it fails.
    The subprocess ends with this process, however this process ends."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with log_path.open("a" if append else "w") as log:
        log.write(f"$ {' '.join(command)}\n")
        log.flush()
        returncode = subprocess.run(
            command, stdout=log, stderr=subprocess.STDOUT, env=subprocess_environment(threads),
            pass_fds=tuple(_held_locks), preexec_fn=_ends_with(os.getpid()),
        ).returncode
    if returncode != 0:
        raise StudyStepError(f"{what} failed (exit status {returncode}); full log: {log_path}\n{log_tail(log_path)}")
