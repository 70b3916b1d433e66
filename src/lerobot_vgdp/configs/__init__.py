"""The training configs (``<name>.json``, for ``lerobot-train --config_path``) and study presets
(``study/<name>.json``, for ``vgdp-study --preset``) that ship inside the package; ``vgdp-configs`` lists them and
prints their paths, so they work from any working directory and from a wheel."""

from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent
PRESET_DIR = CONFIG_DIR / "study"


def training_configs() -> dict[str, Path]:
    return {path.stem: path for path in sorted(CONFIG_DIR.glob("*.json"))}


def study_presets() -> dict[str, Path]:
    return {path.stem: path for path in sorted(PRESET_DIR.glob("*.json"))}
