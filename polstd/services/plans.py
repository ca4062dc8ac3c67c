"""``polstd plan SET``: the budget-optimal dates and rolls of a calibrator set's observations.

The set's values and configuration come from the catalog as for ``polstd budget``
(:func:`polstd.services.budget_runs.prepare_budget`), the members' calendars from their positions
(:func:`polstd.observing.rolls.member_calendars`); the search and the confirmation are the core's
(:mod:`polstd.budget.planning`).  Percent and degrees; budgets in percentage points.
"""

from __future__ import annotations

from dataclasses import dataclass

from polstd.budget.configuration import DEFAULT_SEED, BudgetRequest
from polstd.budget.planning import PlanObjective, SetPlan, make_plan
from polstd.observing.rolls import member_calendars
from polstd.services.budget_runs import prepare_budget
from polstd.services.visibility_queries import stars_for

#: The confirmation's realizations per run (each of the 13 runs, at every target, under both signs).
DEFAULT_PLAN_REALIZATIONS = 20_000
#: The screening's realizations (the joint run only).
DEFAULT_SCREEN_REALIZATIONS = 2_000


@dataclass(frozen=True, kw_only=True)
class PlanRequest:
    """What ``polstd plan SET`` was asked (the budget options by the names of the budget JSON's config)."""

    set_name: str
    band: int | str
    start: str | None = None
    end: str | None = None
    objective: str = "mean"
    sign: str = "robust"
    realizations: int = DEFAULT_PLAN_REALIZATIONS
    screen_realizations: int = DEFAULT_SCREEN_REALIZATIONS
    seed: int = DEFAULT_SEED
    target_p_pct: float | str | tuple[float, ...] = 20.0
    target_pa_deg: float | str | tuple[float, ...] = "all"
    axis_offset_deg: float = 0.0
    values: str | None = None
    mueller: str = "model"


def plan_set(uow, request: PlanRequest, progress=None) -> SetPlan:
    """Screen every member's dates, search, and confirm the best plan with the full Monte Carlo."""
    objective = PlanObjective.parse(request.objective)
    prepared = prepare_budget(
        uow,
        BudgetRequest(
            set_name=request.set_name,
            band=request.band,
            realizations=request.realizations,
            seed=request.seed,
            target_p_pct=request.target_p_pct,
            target_pa_deg=request.target_pa_deg,
            axis_offset_deg=request.axis_offset_deg,
            values=request.values,
            mueller=request.mueller,
        ),
    )
    targets = stars_for(uow, set_name=request.set_name)
    calendars = member_calendars(targets, request.start, request.end, request.axis_offset_deg)
    return make_plan(
        prepared,
        calendars,
        objective=objective,
        sign=request.sign,
        screen_n=request.screen_realizations,
        progress=progress,
    )
