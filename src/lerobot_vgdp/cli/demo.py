"""`make demo`: the main job on an embedded default, through LeRobot's own commands.

1. `vgdp-generate-demos`: scripted-expert demonstrations of one simulated Franka task (MuJoCo RGB-D, L0) written
   as a LeRobotDataset with native depth and camera parameters.
2. `lerobot-train --policy.type=vgdp`: a short CPU-sized training run of the VGDP encoder (ResNet-18 + DP3 through
   the Complementarity-Aware Fusion).
3. `lerobot-eval --env.type=vgdp_franka` of the trained checkpoint and of the same network untrained (same
   episodes): closed-loop success rates, with videos.
4. An offline action-error check on demonstration frames: the executed action chunk of the trained policy against
   the demonstrated one, next to the same network untrained and to always predicting the mean action.

Each command is printed before it runs, so it can be copied. Everything goes to `outputs/demo/` (replaced), with
`summary.json` (settings, both success rates, the offline errors, wall time per stage) for tools to read. The exit
status is 1 when the trained policy succeeds in no more episodes than the untrained one.
"""

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from lerobot_vgdp.cli import register_plugin
from lerobot_vgdp.geometry.atomic_io import write_json_atomically
from lerobot_vgdp.lerobot_compat import no_experiment_tracker

OUTPUT_ROOT = Path("outputs/demo")
SUMMARY = OUTPUT_ROOT / "summary.json"
OFFLINE_FRAMES = 64
EVAL_SEED = 1_000_000


@dataclass
class DemoSettings:
    """The embedded default: about 11 minutes on 2 idle CPU cores, after setup.

    How it differs from the paper's configuration (``configs/vgdp_gpu.json``): 24 demonstrations instead of 100,
    64×64 images instead of 256×256, 256 points instead of 4096, a UNet of widths 64/128/256 instead of
    256/512/1024, batch 32, 400 steps, and the UNet regresses the clean action chunk
    (``--policy.prediction_type=sample``) instead of the noise (epsilon), which learns far faster in a short run
    (docs/training.md). The paper's fusion, modality dropout and diffusion head are unchanged.

    Args:
        task, level: Simulated task and randomization level of the demonstrations and the evaluation.
        episodes: Successful expert episodes to record.
        image_size: RGB-D image side (pixels); small for CPU.
        num_points: Farthest-point-sampled points of the cloud.
        steps, batch_size, learning_rate, warmup_steps: Training length and optimizer.
        eval_episodes: Closed-loop evaluation episodes, for the trained and the untrained network each.
        seed: Training seed.
    """

    task: str = "close_box"
    level: int = 0
    episodes: int = 24
    image_size: int = 64
    num_points: int = 256
    steps: int = 400
    batch_size: int = 32
    learning_rate: float = 5e-4
    warmup_steps: int = 50
    eval_episodes: int = 20
    seed: int = 1000


def run(*command: str) -> None:
    executable = Path(sys.executable).parent / command[0]
    print(f"\n$ {shlex.join(command)}", flush=True)
    subprocess.run([str(executable), *command[1:]], check=True, env={**os.environ, "HF_HUB_OFFLINE": "1"})


def train_command(settings: DemoSettings, dataset: Path, output: Path) -> list[str]:
    return [
        "lerobot-train", "--policy.type=vgdp", "--policy.device=cpu", "--policy.push_to_hub=false",
        *no_experiment_tracker(),
        "--policy.down_dims=[64,128,256]", f"--policy.num_points={settings.num_points}",
        f"--policy.optimizer_lr={settings.learning_rate}", f"--policy.scheduler_warmup_steps={settings.warmup_steps}",
        "--policy.prediction_type=sample",
        f"--dataset.repo_id=local/vgdp_demo_{settings.task}", f"--dataset.root={dataset}",
        f"--steps={settings.steps}", f"--batch_size={settings.batch_size}", "--num_workers=0",
        f"--seed={settings.seed}", f"--save_freq={settings.steps}", "--log_freq=50", f"--output_dir={output}",
    ]


def evaluate(settings: DemoSettings, checkpoint: Path, output: Path) -> dict:
    run("lerobot-eval", f"--policy.path={checkpoint}", "--env.type=vgdp_franka", f"--env.task={settings.task}",
        f"--env.level={settings.level}", f"--env.image_size={settings.image_size}",
        f"--eval.n_episodes={settings.eval_episodes}", "--eval.batch_size=1", "--policy.device=cpu",
        f"--seed={EVAL_SEED}", f"--output_dir={output}")
    return json.loads((output / "eval_info.json").read_text())["overall"]


def save_untrained(trained: Path, untrained: Path, seed: int) -> None:
    """The trained checkpoint's network freshly initialized (seeded), with the trained checkpoint's processors."""
    import torch

    register_plugin()
    from lerobot_vgdp.policy.modeling_vgdp import VGDPPolicy

    shutil.copytree(trained, untrained)
    torch.manual_seed(seed)
    config = VGDPPolicy.config_class.from_pretrained(trained)
    VGDPPolicy(config).save_pretrained(untrained)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=DemoSettings.steps)
    parser.add_argument("--episodes", type=int, default=DemoSettings.episodes)
    parser.add_argument("--eval-episodes", type=int, default=DemoSettings.eval_episodes)
    parser.add_argument("--seed", type=int, default=DemoSettings.seed, help="training seed")
    args = parser.parse_args(argv)
    settings = DemoSettings(steps=args.steps, episodes=args.episodes, eval_episodes=args.eval_episodes,
                            seed=args.seed)
    os.environ.setdefault("MUJOCO_GL", "egl")
    shutil.rmtree(OUTPUT_ROOT, ignore_errors=True)
    dataset, train_dir = OUTPUT_ROOT / "dataset", OUTPUT_ROOT / "train"

    wall_s, start = {}, time.monotonic()

    def stage_done(name: str) -> None:
        nonlocal start
        wall_s[name], start = round(time.monotonic() - start, 1), time.monotonic()

    run("vgdp-generate-demos", f"--task={settings.task}", f"--level={settings.level}",
        f"--episodes={settings.episodes}", f"--root={dataset}", f"--image-size={settings.image_size}")
    stage_done("demonstrations")
    run(*train_command(settings, dataset, train_dir))
    stage_done("training")
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"
    untrained = OUTPUT_ROOT / "untrained" / "pretrained_model"
    save_untrained(checkpoint, untrained, settings.seed)
    trained_eval = evaluate(settings, checkpoint, OUTPUT_ROOT / "eval")
    untrained_eval = evaluate(settings, untrained, OUTPUT_ROOT / "eval_untrained")
    stage_done("evaluation")
    errors = offline_errors(settings, checkpoint, dataset)
    stage_done("offline check")
    learned = trained_eval["pc_success"] > untrained_eval["pc_success"]
    SUMMARY.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomically(SUMMARY, {
        "settings": asdict(settings), "success": {"trained": trained_eval["pc_success"],
                                                  "untrained": untrained_eval["pc_success"]},
        "n_episodes": trained_eval["n_episodes"], "offline_mse": errors, "wall_s": wall_s, "learned": learned})
    print(f"""
VGDP demo finished ({settings.task}, level {settings.level}, {settings.steps} CPU training steps)
  checkpoint:           {checkpoint}
  closed-loop success:  {trained_eval['pc_success']:.1f} % trained, {untrained_eval['pc_success']:.1f} % untrained,
                        over {trained_eval['n_episodes']} episodes each (videos: {OUTPUT_ROOT / 'eval' / 'videos'})
  offline action MSE:   {errors['trained']:.4f} trained, {errors['untrained']:.4f} untrained,
                        {errors['mean action']:.4f} mean action
                        (executed chunks on {OFFLINE_FRAMES} demonstration windows)
The README's "Results" section has VGDP against DP and DP3 after longer training (vgdp-study).""")
    if not learned:
        raise SystemExit("The trained policy succeeded in no more episodes than the untrained one: training failed.")


def offline_errors(settings: DemoSettings, checkpoint: Path, dataset: Path) -> dict[str, float]:
    register_plugin()
    from lerobot_vgdp.policy.offline import action_errors, dataset_windows, evenly_spaced, load_checkpoint, open_dataset

    trained = load_checkpoint(checkpoint)
    frames = open_dataset(trained, dataset, f"local/vgdp_demo_{settings.task}")
    return action_errors(dataset_windows(trained, frames, evenly_spaced(frames, OFFLINE_FRAMES)))


if __name__ == "__main__":
    main()
