"""What a plan minimizes over the target grid, and the target's rolls (shared by the search and its screenings)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polstd.budget.targets import TargetGrid
from polstd.errors import InputError
from polstd.observing.roman import ROLL_HALF_RANGE_DEG

__all__ = ["TARGET_ROLLS_DEG", "PlanObjective"]

#: The target is observed at the ends of the allowed range about 0° (its PA is averaged over the grid, so
#: only the rolls' difference matters).
TARGET_ROLLS_DEG = (-ROLL_HALF_RANGE_DEG, ROLL_HALF_RANGE_DEG)


@dataclass(frozen=True)
class PlanObjective:
    """What a plan minimizes over the target grid: ``mean``, ``worst`` or one target PA (``pa``)."""

    kind: str = "mean"
    pa_deg: float | None = None

    @classmethod
    def parse(cls, text: str) -> PlanObjective:
        value = str(text).strip().lower()
        if value in ("mean", "worst"):
            return cls(value)
        if value.startswith("pa="):
            try:
                return cls("pa", float(value[3:]))
            except ValueError:
                pass
        raise InputError(f"choose mean, worst or pa=DEG, got {text!r}", field="objective")

    def grid(self, default: TargetGrid) -> TargetGrid:
        """The targets the objective looks at."""
        if self.kind != "pa" or self.pa_deg is None:
            return default
        return TargetGrid(default.p_pct, (float(self.pa_deg),))

    def value(self, rmse_pp: np.ndarray) -> float:
        """The objective of per-target RMSEs (pp)."""
        return float(self.values(np.asarray(rmse_pp)))

    def values(self, rmse_pp: np.ndarray) -> np.ndarray:
        """The objective of each column of per-target RMSEs (pp; the targets along the first axis)."""
        return np.max(rmse_pp, axis=0) if self.kind == "worst" else np.mean(rmse_pp, axis=0)

    def label(self) -> str:
        return f"pa={self.pa_deg:g}" if self.kind == "pa" else self.kind
