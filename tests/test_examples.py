"""The ``examples/`` lines of docs/using.md, run as written from a folder laid out as ``make demo`` leaves it.

The demonstrations are the demo's (``vgdp-generate-demos``, close_box L0, 64×64) but two episodes; the training
example gets ``--steps 2 --output-dir outputs/demo/train``, so that it makes the checkpoint the other two lines read.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_docs_commands import documented_commands

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
# What each documented example needs beyond its line: the training is cut short and writes where the others read.
EXTRA_ARGS = {"examples/train_from_python.py": ["--steps", "2", "--output-dir", "outputs/demo/train"]}


def example_lines() -> dict[str, list[str]]:
    lines = {argv[1]: argv for page, argv in documented_commands()
             if page == "using.md" and argv[0] == "python" and argv[1].startswith("examples/")}
    assert set(lines) == {str(p.relative_to(REPO)) for p in (REPO / "examples").glob("*.py")}, lines
    return lines


def run(argv: list[str], cwd: Path) -> str:
    script = REPO / argv[1]
    result = subprocess.run([sys.executable, str(script), *argv[2:], *EXTRA_ARGS.get(argv[1], [])], cwd=cwd,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{' '.join(argv)}:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result.stdout


@pytest.mark.slow  # demonstrations, a 2-step training and a closed-loop episode of VGDP: about two minutes
def test_every_documented_example_runs_on_the_demos_layout(tmp_path):
    lines = example_lines()
    subprocess.run([str(BIN / "vgdp-generate-demos"), "--task=close_box", "--level=0", "--episodes=2",
                    "--root=outputs/demo/dataset", "--image-size=64"], cwd=tmp_path, check=True,
                   capture_output=True)
    trained = run(lines["examples/train_from_python.py"], tmp_path)
    checkpoint = tmp_path / "outputs/demo/train/checkpoints/last/pretrained_model"
    assert f"checkpoint: {checkpoint.relative_to(tmp_path)}" in trained and (checkpoint / "model.safetensors").is_file()

    acted = run(lines["examples/act_with_checkpoint.py"], tmp_path)
    assert "close_box: " in acted and " steps" in acted, acted

    run(lines["examples/show_pointcloud.py"], tmp_path)
    image = np.asarray(Image.open(tmp_path / "cloud.png").convert("RGB"))
    assert image.shape[0] >= 256 and image.shape[1] >= 3 * 256, image.shape  # RGB frame, top view, side view
    side_view = image[:, -256:]
    assert (side_view < 250).any(axis=-1).mean() > 0.005, "the side view shows no points"
