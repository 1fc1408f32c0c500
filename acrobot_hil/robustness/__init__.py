"""Robustness study: success fractions under model mismatch and loop imperfections."""

from acrobot_hil.robustness.report import markdown_table, plot_study
from acrobot_hil.robustness.study import GroupedController, Level, StudyResult, default_levels, run_study, seeded_starts

__all__ = [
    "GroupedController",
    "Level",
    "StudyResult",
    "default_levels",
    "markdown_table",
    "plot_study",
    "run_study",
    "seeded_starts",
]
