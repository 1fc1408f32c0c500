"""Region of attraction of a balance controller over a grid of initial postures."""

from acrobot_hil.roa.report import plot_map, summary, write_csv
from acrobot_hil.roa.sweep import RoaGrid, RoaResult, roa_settings, run_roa

__all__ = ["RoaGrid", "RoaResult", "plot_map", "roa_settings", "run_roa", "summary", "write_csv"]
