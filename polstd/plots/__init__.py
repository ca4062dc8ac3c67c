"""Figures (matplotlib's object API, no pyplot state).

Every function takes ``ax=None`` (or the axes it draws on) and returns the
matplotlib Figure; :func:`save_figure` writes one to a file.
"""

from polstd.plots.budget import budget_figure, budget_grid_figure
from polstd.plots.common import save_figure
from polstd.plots.sky import candidates_sky_figure
from polstd.plots.star import serkowski_figure
from polstd.plots.time_curve import time_curve_figure
from polstd.plots.visibility import ground_hours_figure, roman_visibility_figure

__all__ = [
    "budget_figure",
    "budget_grid_figure",
    "candidates_sky_figure",
    "ground_hours_figure",
    "roman_visibility_figure",
    "save_figure",
    "serkowski_figure",
    "time_curve_figure",
]
