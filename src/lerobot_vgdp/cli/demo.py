"""`make demo`: the main job on an embedded default, through LeRobot's own commands.

1. `vgdp-generate-demos`: scripted-expert demonstrations of one simulated Franka task (MuJoCo RGB-D, L0) written
   as a LeRobotDataset with native depth and camera parameters.
2. `lerobot-train --policy.type=vgdp`: a short CPU-sized training run.
3. `lerobot-eval --env.type=vgdp_franka`: closed-loop success rate in the simulator, with videos.
4. An offline action-error check on demonstration frames: the executed action chunk of the trained policy against
   the demonstrated one, next to the same network untrained and to always predicting the mean action. A CPU run
   this short rarely solves the task in closed loop, but it must beat both; the README's results section shows
   what longer training reaches.

Each command is printed before it runs, so it can be copied. Everything goes to `outputs/demo/` (replaced).
"""

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

OUTPUT_ROOT = Path("outputs/demo")
OFFLINE_FRAMES = 64


@dataclass
class DemoSettings:
    """The embedded default: under 10 minutes on 2 idle CPU cores, after setup.

    The policy regresses the clean action chunk (``--policy.prediction_type=sample``) instead of the paper's noise
    (epsilon): measured on this demo's data (``close_box`` L0, 12 episodes, batch 16), the executed chunk's error
    after 200 steps was 0.015 with sample prediction and 0.067 with epsilon, against 0.026 for always predicting
    the mean action; epsilon needs far longer training (the study's presets keep it, as the paper does).

    Args:
        task, level: Simulated task and randomization level of the demonstrations and the evaluation.
        episodes: Successful expert episodes to record.
        image_size: RGB-D image side (pixels); small for CPU.
        steps, batch_size, learning_rate: Training length and optimizer.
        eval_episodes: Closed-loop evaluation episodes.
    """

    task: str = "close_box"
    level: int = 0
    episodes: int = 12
    image_size: int = 64
    steps: int = 200
    batch_size: int = 16
    learning_rate: float = 5e-4
    eval_episodes: int = 4


def run(*command: str) -> None:
    executable = Path(sys.executable).parent / command[0]
    print(f"\n$ {shlex.join(command)}", flush=True)
    subprocess.run([str(executable), *command[1:]], check=True, env={**os.environ, "HF_HUB_OFFLINE": "1"})


def train_command(settings: DemoSettings, dataset: Path, output: Path) -> list[str]:
    return [
        "lerobot-train", "--policy.type=vgdp", "--policy.device=cpu", "--policy.push_to_hub=false",
        "--policy.down_dims=[64,128,256]", "--policy.num_points=256", f"--policy.optimizer_lr={settings.learning_rate}",
        "--policy.scheduler_warmup_steps=20", "--policy.prediction_type=sample",
        f"--dataset.repo_id=local/vgdp_demo_{settings.task}", f"--dataset.root={dataset}",
        f"--steps={settings.steps}", f"--batch_size={settings.batch_size}", "--num_workers=0",
        f"--save_freq={settings.steps}", "--log_freq=50", f"--output_dir={output}",
    ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=DemoSettings.steps)
    parser.add_argument("--episodes", type=int, default=DemoSettings.episodes)
    args = parser.parse_args(argv)
    settings = DemoSettings(steps=args.steps, episodes=args.episodes)
    os.environ.setdefault("MUJOCO_GL", "egl")
    shutil.rmtree(OUTPUT_ROOT, ignore_errors=True)
    dataset, train_dir, eval_dir = OUTPUT_ROOT / "dataset", OUTPUT_ROOT / "train", OUTPUT_ROOT / "eval"

    run("vgdp-generate-demos", f"--task={settings.task}", f"--level={settings.level}",
        f"--episodes={settings.episodes}", f"--root={dataset}", f"--image-size={settings.image_size}")
    run(*train_command(settings, dataset, train_dir))
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"
    run("lerobot-eval", f"--policy.path={checkpoint}", "--env.type=vgdp_franka", f"--env.task={settings.task}",
        f"--env.level={settings.level}", f"--env.image_size={settings.image_size}",
        f"--eval.n_episodes={settings.eval_episodes}", "--eval.batch_size=1", "--policy.device=cpu",
        f"--output_dir={eval_dir}")

    overall = json.loads((eval_dir / "eval_info.json").read_text())["overall"]
    import lerobot_vgdp  # noqa: F401  (registers the policy and its processor steps in this process)
    from lerobot_vgdp.policy.offline import action_errors, dataset_windows, evenly_spaced, load_checkpoint, open_dataset

    trained = load_checkpoint(checkpoint)
    frames = open_dataset(trained, dataset, f"local/vgdp_demo_{settings.task}")
    errors = action_errors(dataset_windows(trained, frames, evenly_spaced(frames, OFFLINE_FRAMES)))
    verdict = "beats" if errors["trained"] < min(errors["untrained"], errors["mean action"]) else "does NOT beat"
    print(f"""
VGDP demo finished ({settings.task}, level {settings.level}, {settings.steps} CPU training steps)
  checkpoint:           {checkpoint}
  closed-loop success:  {overall['pc_success']:.1f} % over {overall['n_episodes']} episodes
                        (videos: {eval_dir / 'videos'})
  offline action MSE:   {errors['trained']:.4f} trained, {errors['untrained']:.4f} untrained,
                        {errors['mean action']:.4f} mean action
                        (executed chunks on {OFFLINE_FRAMES} demonstration windows): the trained policy {verdict} both
A run this short learns the motion but rarely solves the task in closed loop; the README's "Results" section has
VGDP against DP and DP3 after longer training (vgdp-study --preset cpu).""")


if __name__ == "__main__":
    main()
