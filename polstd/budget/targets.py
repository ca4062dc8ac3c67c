"""Budgets for any target: a grid of simulated targets (LPF and PA) and how a grid's results are summarized.

A calibration plan cannot know the PA of the targets it will serve, so a plan is judged over a grid of
target PAs (by default 12 values, 0-165° in steps of 15°) and, optionally, several target LPFs.  Every grid
point uses the same random numbers (common random numbers: the draws do not depend on the target), so the
differences between points are the geometry's, not the Monte Carlo's.  Percent and degrees.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from polstd.errors import InputError

__all__ = ["DEFAULT_PA_GRID_DEG", "GridSummary", "TargetGrid", "parse_target_p", "parse_target_pa"]

#: The target PAs of ``--target-pa all`` (degrees east of north).
DEFAULT_PA_GRID_DEG = tuple(float(pa) for pa in np.arange(0.0, 180.0, 15.0))


@dataclass(frozen=True)
class TargetGrid:
    """The simulated targets: every combination of ``p_pct`` × ``pa_deg`` (p outer, PA inner)."""

    p_pct: tuple[float, ...]
    pa_deg: tuple[float, ...]

    def __post_init__(self):
        # The values themselves are checked where every target is: BudgetInputs (one home for the rule).
        if not self.p_pct or not self.pa_deg:
            raise InputError("give at least one target LPF and one target PA", field="target_pa_deg")

    @property
    def points(self) -> list[tuple[float, float]]:
        """(p %, PA °) of every grid point, in report order."""
        return [(p, pa) for p in self.p_pct for pa in self.pa_deg]

    @property
    def is_single(self) -> bool:
        return len(self.p_pct) == 1 and len(self.pa_deg) == 1

    def as_array(self) -> np.ndarray:
        """(T, 2): p (percent) and PA (degrees) of each point."""
        return np.array(self.points, dtype=float).reshape(-1, 2)


def _numbers(text: str, field: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise InputError(
            f"not a number or a comma-separated list of numbers: {text!r}", field=field
        ) from None
    if not values:
        raise InputError(f"no value in {text!r}", field=field)
    return values


def parse_target_pa(text: str | float | Sequence[float]) -> tuple[float, ...]:
    """``all`` (the default grid), one PA, or a comma-separated list (degrees)."""
    if isinstance(text, int | float):
        return (float(text),)
    if not isinstance(text, str):
        return tuple(float(v) for v in text)
    if text.strip().lower() == "all":
        return DEFAULT_PA_GRID_DEG
    return _numbers(text, "target_pa_deg")


def parse_target_p(text: str | float | Sequence[float]) -> tuple[float, ...]:
    """One target LPF or a comma-separated list (percent)."""
    if isinstance(text, int | float):
        return (float(text),)
    if not isinstance(text, str):
        return tuple(float(v) for v in text)
    return _numbers(text, "target_p_pct")


@dataclass(frozen=True)
class GridSummary:
    """One quantity (a term's or the total's RMSE, pp) over the grid: its mean and its worst point."""

    mean_rmse_pp: float
    worst_rmse_pp: float
    worst_target_pa_deg: float
    worst_target_p_pct: float

    @classmethod
    def of(cls, rmse_pp: Sequence[float], points: Sequence[tuple[float, float]]) -> GridSummary:
        values = np.asarray(rmse_pp, dtype=float)
        finite = np.where(np.isfinite(values), values, np.inf)
        worst = int(np.argmax(finite))
        return cls(
            float(np.mean(values)), float(values[worst]), float(points[worst][1]), float(points[worst][0])
        )

    def to_dict(self) -> dict[str, float]:
        return dict(self.__dict__)
