"""The paper's experiment grid (local processes or Ray) and its report (tables, significance tests, figures)."""

from sb3_multicritic.experiments.grid import PROFILES, RunSpec, grid, run_grid, run_one
from sb3_multicritic.experiments.report import (
    collect,
    markdown_tables,
    summarize,
    write_report,
)

__all__ = ["PROFILES", "RunSpec", "collect", "grid", "markdown_tables", "run_grid", "run_one", "summarize", "write_report"]
