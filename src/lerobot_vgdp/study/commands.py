"""The ``lerobot-eval`` command line of one study cell: one builder for both study modes (a preset's own
checkpoints, given checkpoints), so a cell of either is evaluated the same way."""

from pathlib import Path

from lerobot_vgdp.study.processes import cli_command


def flag_unless_none(option: str, value: str) -> list[str]:
    """``option=value``, or nothing for "none", so commands from before the setting existed still read the same."""
    return [] if value == "none" else [f"{option}={value}"]


def lerobot_eval_command(checkpoint: Path, task: str, level: int, split: str, *, image_size: int, episodes: int,
                         device: str, output_dir: Path, seed: int | None = None, episode_length: int | None = None,
                         depth_noise: str = "none", camera_fault: str = "none",
                         program: list[str] | None = None, env: str = "vgdp_franka") -> list[str]:
    """Optional settings at their defaults (None, "none") are left out, so commands of cells from before they
    existed still read the same. Meta-World (``env="vgdp_metaworld"``) has no level or split to pass."""
    scene = [f"--env.level={level}", f"--env.split={split}"] if env == "vgdp_franka" else []
    return [
        *(program or cli_command("lerobot-eval")), f"--policy.path={checkpoint}", f"--env.type={env}",
        f"--env.task={task}", *scene, f"--env.image_size={image_size}",
        *flag_unless_none("--env.depth_noise", depth_noise), *flag_unless_none("--env.camera_fault", camera_fault),
        *([] if episode_length is None else [f"--env.episode_length={episode_length}"]),
        f"--eval.n_episodes={episodes}", "--eval.batch_size=1", f"--policy.device={device}",
        *([] if seed is None else [f"--seed={seed}"]), f"--output_dir={output_dir}",
    ]
