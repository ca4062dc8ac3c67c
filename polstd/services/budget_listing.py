"""Saved budget runs as they are read back (``polstd budget list|show``, the sets' pages, the API), each
marked stale when a member's value has moved since.

Apart from :mod:`polstd.services.budget_runs` so that listing runs loads nothing of the budget (its
configuration, the engine): 'polstd budget list' took 1.1 s, most of it importing them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from polstd.services.set_values import run_staleness
from polstd.times import iso_utc


@dataclass(frozen=True)
class SavedRunSummary:
    """One line of ``polstd budget list``."""

    id: int
    created_at: str
    set_name: str
    band: str
    realizations: int
    seed: int
    total_rmse_pp: float | None
    total_bias_pp: float | None
    values: str | None = None
    stale: bool = False

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def list_saved_runs(uow, set_name: str | None = None) -> list[SavedRunSummary]:
    """Saved runs (of ``set_name`` when given), newest first, each marked stale when a member's value has
    moved by more than 1σ."""
    with uow:
        runs = uow.budget_runs.list(set_name)
        stale = {r.id: any(c.stale for c in run_staleness(uow, r)) for r in runs}
    return [
        SavedRunSummary(
            r.id,
            iso_utc(r.created_at) or "",
            r.set_name,
            r.band,
            r.realizations,
            r.seed,
            _total(r.results, "rmse_pp"),
            _total(r.results, "bias_pp"),
            r.config.get("values"),
            stale[r.id],
        )
        for r in runs
    ]


def _total(results: dict[str, Any], key: str) -> float | None:
    """A saved run's total: the joint run's, or for a grid of targets the mean over the grid (RMSE only)."""
    if "total" in results:
        return results["total"].get(key)
    return results.get("summary", {}).get("mean_rmse_pp") if key == "rmse_pp" else None


def saved_run_report(uow, run_id: int) -> dict[str, Any]:
    """The stored report of run ``run_id``, with its id and time, and ``stale``: whether a member's value (in
    the run's value mode) has moved by more than 1σ since (``stale_members`` names them and their fits)."""
    with uow:
        run = uow.budget_runs.get(run_id)
        changes = run_staleness(uow, run)
    moved = [c for c in changes if c.stale]
    return {
        **run.results,
        "id": run.id,
        "created_at": iso_utc(run.created_at),
        "stale": bool(moved),
        "stale_members": [c.to_dict() | {"summary": c.describe()} for c in moved],
    }
