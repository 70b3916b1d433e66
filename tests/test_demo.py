"""make demo's path (slow): demonstrations → lerobot-train → lerobot-eval of the trained and the untrained network;
the trained VGDP must close the box, and the demo must exit non-zero when it does not beat the untrained one."""

import json
import re
import subprocess
import sys

import pytest


@pytest.mark.slow
@pytest.mark.timeout(2700)
def test_the_demo_trains_a_vgdp_policy_that_closes_the_box(tmp_path):
    result = subprocess.run([sys.executable, "-m", "lerobot_vgdp.cli.demo", "--steps=300", "--eval-episodes=10"],
                            cwd=tmp_path, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert re.search(r"closed-loop success:\s+[\d.]+ % trained, [\d.]+ % untrained", result.stdout)
    summary = json.loads((tmp_path / "outputs/demo/summary.json").read_text())
    trained, untrained = summary["success"]["trained"], summary["success"]["untrained"]
    # results/demo_learning/steps300_episodes10.json (benchmarks/demo_learning.py, 5 training seeds): trained
    # 70-100 % (mean 86; this seed, 1000: 90 %), untrained 0 % each time; 50 % leaves 20 points below the worst
    assert trained >= 50 and trained > untrained, (trained, untrained)
    assert (tmp_path / "outputs/demo/eval/videos").is_dir()


def test_the_demo_exits_non_zero_when_training_did_not_help(tmp_path, monkeypatch):
    from lerobot_vgdp.cli import demo

    calls = []
    monkeypatch.setattr(demo, "run", lambda *command: calls.append(command[0]))
    monkeypatch.setattr(demo, "save_untrained", lambda *args: None)
    monkeypatch.setattr(demo, "evaluate", lambda settings, checkpoint, output: {"pc_success": 10.0, "n_episodes": 10})
    monkeypatch.setattr(demo, "offline_errors", lambda *args: {"trained": 0.1, "untrained": 0.2, "mean action": 0.3})
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match="no more episodes than the untrained one"):
        demo.main([])
    assert calls == ["vgdp-generate-demos", "lerobot-train"]
    summary = json.loads((tmp_path / "outputs/demo/summary.json").read_text())
    assert summary["learned"] is False and summary["success"] == {"trained": 10.0, "untrained": 10.0}
