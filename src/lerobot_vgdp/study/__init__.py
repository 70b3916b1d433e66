"""The robustness study of the paper's §IV: policies × tasks × randomization levels × IID/OOD splits.

:mod:`~lerobot_vgdp.study.checkpoint_study` runs ``lerobot-eval`` once per cell (resumable), and
:mod:`~lerobot_vgdp.study.report` turns the cells' ``eval_info.json`` files into the success tables, the IID-OOD gap
and the relative dispersions of paper Table I. Neither imports the policy or the simulator: they run CLIs and read
JSON. Command line: ``vgdp-study`` (:mod:`lerobot_vgdp.cli.study`).
"""

from lerobot_vgdp.study.checkpoint_study import Cell, StudyCellError, StudyConfig, run_study
from lerobot_vgdp.study.report import (
    CellResult,
    RunRecord,
    build_report,
    load_results,
    load_runs,
    relative_dispersion,
    write_report,
)
from lerobot_vgdp.study.report_markdown import report_markdown

__all__ = [
    "Cell",
    "CellResult",
    "StudyCellError",
    "StudyConfig",
    "build_report",
    "RunRecord",
    "load_results",
    "load_runs",
    "relative_dispersion",
    "report_markdown",
    "run_study",
    "write_report",
]
