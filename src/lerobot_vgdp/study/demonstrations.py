"""The demonstrations of a preset study: each task × level × depth noise's IID training episodes and held-out
episodes, recorded once by ``vgdp-generate-demos`` into the work dir and shared by every policy and seed."""

import logging
from pathlib import Path

from lerobot_vgdp.study.commands import flag_unless_none
from lerobot_vgdp.study.layout import DEPTH_NOISE_DIR
from lerobot_vgdp.study.preset import FRANKA_ENV, StudyPreset
from lerobot_vgdp.study.processes import cli_command, run_logged

logger = logging.getLogger(__name__)


def repo_id(task: str, level: int, kind: str, depth_noise: str = "none") -> str:
    noise = "" if depth_noise == "none" else f"_{depth_noise}"
    return f"local/vgdp_study_{task}_l{level}_{kind}{noise}"


class Demonstrations:
    """``<work_dir>/demos/<task>/level<L>/[depth_noise-<n>/]{train,heldout}``, generated on first use.

    Args:
        preset: The study (its demos and reliance sections say how many episodes, from which seeds).
        work_dir: The study's work dir.
        threads: Threads of the generating subprocess.
    """

    def __init__(self, preset: StudyPreset, work_dir: Path, threads: int | None):
        self.preset, self.work_dir, self.threads = preset, Path(work_dir), threads

    def path(self, task: str, level: int, kind: str, depth_noise: str = "none") -> Path:
        level_dir = self.work_dir / "demos" / task / f"level{level}"
        return (level_dir if depth_noise == "none" else level_dir / f"{DEPTH_NOISE_DIR}{depth_noise}") / kind

    def ensure(self, task: str, level: int, kind: str, depth_noise: str = "none") -> Path:
        """The IID dataset of one task × level (``kind`` "train" or "heldout"), generated if absent."""
        root = self.path(task, level, kind, depth_noise)
        if (root / "meta" / "info.json").is_file():
            return root
        episodes = self.preset.demos.episodes if kind == "train" else self.preset.reliance.episodes
        seed = self.preset.demos.seed if kind == "train" else self.preset.reliance.seed
        scene = ([f"--level={level}", "--split=iid"] if self.preset.env == FRANKA_ENV else ["--env=metaworld"])
        command = [
            *cli_command("vgdp-generate-demos"), f"--task={task}", *scene,
            f"--episodes={episodes}", f"--root={root}", f"--image-size={self.preset.demos.image_size}",
            f"--seed={seed}", f"--repo-id={repo_id(task, level, kind, depth_noise)}",
            *flag_unless_none("--depth-noise", depth_noise),
        ]
        what = f"{task} L{level} {kind}" + ("" if depth_noise == "none" else f" depth_noise={depth_noise}")
        logger.info(f"vgdp-generate-demos {what} ({episodes} episodes)")
        run_logged(command, root.parent / f"{kind}.log", f"vgdp-generate-demos of {what}", self.threads)
        return root
