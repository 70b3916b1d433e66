"""Where a result came from: the machine and the project commit, recorded next to every measured number."""

import importlib.metadata
import os
import platform
import shutil
import subprocess
from pathlib import Path

from lerobot_vgdp.study.layout import RESULTS_DIR

REPOSITORY = Path(__file__).resolve().parents[3]


def _package_version() -> str:
    return f"lerobot_policy_vgdp {importlib.metadata.version('lerobot_policy_vgdp')} (no git checkout)"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _gpu_names() -> list[str]:
    if shutil.which("nvidia-smi") is None:
        return []
    result = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"],
                            capture_output=True, text=True, check=False)
    return [name.strip() for name in result.stdout.splitlines() if name.strip()] if result.returncode == 0 else []


# Versions that change what a policy learns or how the simulator behaves.
VERSIONED_PACKAGES = ("lerobot", "torch", "mujoco", "diffusers", "fpsample")


def package_versions() -> dict[str, str | None]:
    versions = {}
    for name in VERSIONED_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def hardware(threads: int | None) -> dict[str, object]:
    """CPU model, cores, the threads the study gave its subprocesses, GPUs (none on a CPU box), package versions."""
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "threads": threads,
        "gpus": _gpu_names(),
        "platform": platform.platform(),
        "packages": package_versions(),
    }


def hardware_summary(record: dict[str, object]) -> str:
    """One line, e.g. ``2 cores (Intel Xeon ...), 1 thread, no GPU``."""
    gpus = ", ".join(record.get("gpus") or []) or "no GPU"
    threads = record.get("threads")
    thread_text = f", {threads} thread{'s' if threads != 1 else ''} per process" if threads else ""
    return f"{record.get('cores')} cores ({record.get('cpu')}){thread_text}, {gpus}"


def project_commit() -> str:
    """``git describe``-style commit of the checkout this package runs from (``+dirty`` with local changes to tracked
    files outside ``results/``: one preset's regenerated report must not refuse the next preset's run)."""
    if not (REPOSITORY / ".git").exists() or shutil.which("git") is None:
        return _package_version()
    head = _git("rev-parse", "HEAD")
    if head.returncode != 0:
        return _package_version()
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", ".", f":(exclude){RESULTS_DIR}").stdout.strip()
    return head.stdout.strip() + ("+dirty" if dirty else "")


def measurement_record(command: list[str], wall_s: float, threads: int | None) -> dict[str, object]:
    """What every measured result of a study records beside its numbers: the command, its wall time, the machine
    with its package versions, and the project commit."""
    return {"command": command, "wall_s": round(wall_s, 1), "hardware": hardware(threads), "commit": project_commit()}


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(REPOSITORY), *args], capture_output=True, text=True, check=False)


def code_marks(runs: list[dict]) -> dict[str, list[str]]:
    """Per run summary of the report (``key``, ``commits``, ``eval_commits``), what makes its code uncertain: a
    training or evaluation commit this repository does not hold (nobody can check out the code that made it), one
    run from uncommitted changes, or training and evaluation commits whose ``src/`` differ. Empty where this is not
    a git checkout (nothing can be checked)."""
    if not (REPOSITORY / ".git").exists() or shutil.which("git") is None:
        return {}
    marks: dict[str, list[str]] = {}
    for run in runs:
        reasons = []
        train = [c for c in run.get("commits", []) if c != "not recorded"]
        evals = [c for c in run.get("eval_commits", []) if c != "not recorded"]
        if "not recorded" in (*run.get("commits", []), *run.get("eval_commits", [])):
            reasons.append("a commit was not recorded")
        known = set()  # the commits this repository holds
        for commit in sorted(set(train + evals)):
            sha = commit.removesuffix("+dirty")
            if commit.endswith("+dirty"):
                reasons.append(f"{sha[:12]} with uncommitted changes")
            if _git("cat-file", "-e", f"{sha}^{{commit}}").returncode == 0:
                known.add(sha)
            else:
                reasons.append(f"{sha[:12]} is not in the repository")
        train_known, eval_known = ([c for c in sorted(known) if c in {t.removesuffix("+dirty") for t in commits}]
                                   for commits in (train, evals))
        if any(_git("diff", "--quiet", a, b, "--", "src").returncode != 0 for a in train_known for b in eval_known):
            reasons.append("its training and evaluation ran on different src/")
        if reasons:
            marks[run["key"]] = reasons
    return marks


def code_states(runs: list[dict]) -> list[dict]:
    """The versions of ``src/`` the runs of a report (``key``, ``commits``, ``eval_commits``) were trained and
    evaluated on, each with its commits and runs: commits whose ``src/`` trees are equal are one state. One entry
    means one code state behind every cell; a commit this repository does not hold is left out (``code_marks``
    names it)."""
    if not (REPOSITORY / ".git").exists() or shutil.which("git") is None:
        return []
    states: dict[str, dict] = {}
    for run in runs:
        for commit in sorted({c.removesuffix("+dirty") for c in (*run.get("commits", []), *run.get("eval_commits", []))
                              if c != "not recorded"}):
            tree = _git("rev-parse", f"{commit}:src")
            if tree.returncode == 0:
                state = states.setdefault(tree.stdout.strip(), {"src_tree": tree.stdout.strip()[:12], "commits": [],
                                                                "runs": []})
                state["commits"] = sorted({*state["commits"], commit[:12]})
                state["runs"] = sorted({*state["runs"], run["key"]})
    return list(states.values())
