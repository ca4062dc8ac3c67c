"""Saved plans and instrument conventions as they are read back (``polstd plan list|show|conventions``).

Apart from :mod:`polstd.services.plans` so that listing plans loads nothing of the planner (the budget
configuration, the engine): 'polstd plan list' took 1.4 s, most of it importing them.
"""

from __future__ import annotations

from typing import Any

from polstd.times import iso_utc


def list_plans(uow) -> list[dict[str, Any]]:
    """Saved plans, newest first (without their full objects)."""
    with uow:
        plans = uow.plans.all()
    return [
        {
            "id": p.id,
            "name": p.name,
            "created_at": iso_utc(p.created_at),
            "set": p.set_name,
            "band": p.band,
            "objective": p.objective,
            "convention_version": p.convention_version,
            "code_version": p.code_version,
            "objective_pp": p.plan.get("summary", {}).get("mean_rmse_pp"),
        }
        for p in plans
    ]


def saved_plan(uow, name: str, *, set_name: str | None = None, band: str | None = None) -> dict[str, Any]:
    """A saved plan's object, with its id, name and time."""
    with uow:
        plan = uow.plans.get(name, set_name=set_name, band=band)
    return {**plan.plan, "id": plan.id, "name": plan.name, "created_at": iso_utc(plan.created_at)}


def conventions(uow) -> list[dict[str, Any]]:
    """The instrument convention versions, newest (current) first."""
    with uow:
        return [c.to_dict() for c in uow.plans.conventions()]
