"""The same fixed-seed training on both supported LeRobot releases: its per-step loss and gradient norm, side by side.

Runs the cpu study preset's VGDP training (its config, batch and arguments) for ``--steps`` steps on one dataset
with each venv's ``lerobot-train`` (same seed, same samples) and writes both curves and their largest difference to
``--output`` (JSON), printing a summary.

    .venv/bin/python benchmarks/lerobot_versions.py --venvs .venv-lerobot06 .venv \\
        --output results/lerobot_versions/loss_curves.json
"""

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from lerobot_vgdp.geometry.atomic_io import write_json_atomically
from lerobot_vgdp.study.preset import load_preset
from lerobot_vgdp.study.provenance import project_commit
from lerobot_vgdp.study.training_log import step_timings

REPO = Path(__file__).resolve().parents[1]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--venvs", nargs="+", type=Path, required=True, help="virtual environments to compare")
    parser.add_argument("--dataset", type=Path, default=None, help="dataset root (default: close_box L0 demos)")
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--policy", default="vgdp", help="a policy of the cpu preset")
    parser.add_argument("--output", type=Path, required=True)
    return parser.parse_args(argv)


def venv_version(venv: Path) -> str:
    script = "import importlib.metadata as m; print(m.version('lerobot'), m.version('torch'))"
    lerobot, torch = subprocess.run([str(venv / "bin" / "python"), "-c", script], check=True, capture_output=True,
                                    text=True).stdout.split()
    return f"lerobot {lerobot}, torch {torch}"


def curve(venv: Path, dataset: Path, args: argparse.Namespace, work: Path) -> list[dict]:
    preset = load_preset("cpu")
    spec, train = preset.policies[args.policy], preset.train
    version = subprocess.run([str(venv / "bin" / "python"), "-c", "import lerobot_vgdp.lerobot_compat as c; "
                              "print(' '.join(c.no_experiment_tracker()))"], check=True, capture_output=True,
                             text=True).stdout.split()
    command = [str(venv / "bin" / "lerobot-train"), f"--config_path={spec.config}", "--dataset.repo_id=local/versions",
               f"--dataset.root={dataset}", f"--output_dir={work / venv.name}", f"--steps={args.steps}",
               f"--batch_size={train.batch_size}", f"--seed={train.seed}", f"--save_freq={args.steps}", "--log_freq=1",
               "--num_workers=0", "--env_eval_freq=0", *version, "--policy.device=cpu", "--policy.push_to_hub=false",
               *train.args, *spec.args]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "VGDP_CACHE_DIR": str(work / "clouds"),
           "VGDP_FRAME_CACHE_DIR": str(work / "frames")}
    result = subprocess.run(command, capture_output=True, text=True, env=env)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{result.stderr[-3000:]}")
    return [{key: row[key] for key in ("step", "loss", "grad_norm")}
            for row in step_timings(result.stdout + result.stderr)]


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    with tempfile.TemporaryDirectory() as temporary:
        work = Path(temporary)
        dataset = args.dataset or work / "demos"
        if args.dataset is None:
            subprocess.run([str(Path(sys.executable).parent / "vgdp-generate-demos"), "--task=close_box", "--level=0",
                            "--episodes=10", "--image-size=64", f"--root={dataset}"], check=True, capture_output=True)
        curves = {venv_version(venv): curve(venv, dataset, args, work) for venv in args.venvs}
    (first, a), (second, b) = list(curves.items())[:2]
    gap = {key: max(abs(x[key] - y[key]) for x, y in zip(a, b, strict=True)) for key in ("loss", "grad_norm")}
    result = {"policy": args.policy, "steps": args.steps, "commit": project_commit(), "curves": curves,
              "largest_difference": gap, "note": "losses and gradient norms as LeRobot logs them (3 decimals)"}
    args.output.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomically(args.output, result)
    print(f"{first} vs {second}: {args.steps} steps of {args.policy}, largest |loss| difference {gap['loss']:.3f}, "
          f"|grad norm| {gap['grad_norm']:.3f}; written to {args.output}")


if __name__ == "__main__":
    main()
