"""A pip user gets what a source user gets: the wheel ships the training configs and the study presets, and they
resolve from a folder outside the checkout."""

import subprocess
import sys
import sysconfig
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_a_wheel_install_lists_and_resolves_the_shipped_configs_and_presets(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path / "dist"), str(REPO)], check=True, capture_output=True, timeout=300)
    wheel = next((tmp_path / "dist").glob("lerobot_policy_vgdp-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys._base_executable, "-m", "venv", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True,
                   capture_output=True, timeout=300)
    # The dependencies come from this environment (a path, not a site dir: its editable checkout stays out).
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    outside = tmp_path / "elsewhere"
    outside.mkdir()

    def run(*command: str) -> str:
        result = subprocess.run(command, cwd=outside, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr[-2000:]
        return result.stdout

    listing = run(str(venv / "bin" / "vgdp-configs"), "list")
    for name in ("vgdp_cpu", "dp3_pointcloud_gpu", "cpu", "cpu_robustness", "smoke", "paper"):
        assert f"  {name} " in listing, listing
    cpu = Path(run(str(venv / "bin" / "vgdp-configs"), "path", "--preset", "cpu").strip())
    assert cpu.is_file() and site in cpu.parents and REPO not in cpu.parents
    resolved = run(str(python), "-c", "from lerobot_vgdp.study.preset import load_preset; import lerobot_vgdp; "
                   "p = load_preset('cpu'); print(lerobot_vgdp.__file__); print(p.policies['vgdp'].config)")
    package_file, vgdp_config = (Path(line) for line in resolved.split())
    assert site in package_file.parents and vgdp_config.is_file() and site in vgdp_config.parents
