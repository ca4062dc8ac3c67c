"""``polstd plan SET``: the budget-optimal dates and rolls of a calibrator set's observations.

The set's values and configuration come from the catalog as for ``polstd budget``
(:func:`polstd.services.budget_runs.prepare_budget`), the members' calendars from their positions
(:func:`polstd.observing.rolls.member_calendars`); the search and the confirmation are the core's
(:mod:`polstd.budget.planning`).  Percent and degrees; budgets in percentage points.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from polstd.budget.configuration import DEFAULT_SEED, BudgetRequest
from polstd.budget.observing_time import DEFAULT_ROLL_CHANGE_S, DEFAULT_VISIT_OVERHEAD_S, Overheads, TimeGoal
from polstd.budget.plan_time import plan_in_time
from polstd.budget.planning import PlanObjective, SetPlan, make_plan
from polstd.errors import InputError
from polstd.exposure.calculator import ExposureRequest
from polstd.observing.rolls import member_calendars
from polstd.services.budget_runs import prepare_budget
from polstd.services.exposure_runs import catalog_brightness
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
    #: robust | minus | plus (None: the catalog's instrument convention)
    sign: str | None = None
    realizations: int = DEFAULT_PLAN_REALIZATIONS
    screen_realizations: int = DEFAULT_SCREEN_REALIZATIONS
    seed: int = DEFAULT_SEED
    target_p_pct: float | str | tuple[float, ...] = 20.0
    target_pa_deg: float | str | tuple[float, ...] = "all"
    #: None: the catalog's instrument convention
    axis_offset_deg: float | None = None
    values: str | None = None
    mueller: str = "model"
    reconstruction: str = "full"
    #: shared | per-visit (BudgetInputs.detector_response): the plan optimizes under it.
    detector_response: str = "shared"
    #: The plan in time (polstd.budget.observing_time): the least time to this budget (pp) ...
    goal_pp: float | None = None
    #: ... or the lowest budget within these hours; neither: the set's own noise, priced.
    time_budget_h: float | None = None
    visit_overhead_s: float = DEFAULT_VISIT_OVERHEAD_S
    roll_change_s: float = DEFAULT_ROLL_CHANGE_S
    #: Multiplies cgi-eetc's throughput in the exposure model (0.1-2).
    throughput_scale: float = 1.0


#: The most realizations of a plan's screening (each candidate date is screened with them).
MAX_SCREEN_REALIZATIONS = 1_000_000


def plan_set(uow, request: PlanRequest, progress=None, executor=None) -> SetPlan:
    """Screen every member's dates, search, and confirm the best plan with the full Monte Carlo (the sign
    and axis offset default to the catalog's instrument convention)."""
    objective = PlanObjective.parse(request.objective)
    goal = TimeGoal(request.goal_pp, request.time_budget_h)  # refused before any work
    overheads = Overheads(request.visit_overhead_s, request.roll_change_s)
    if not 1 <= request.screen_realizations <= MAX_SCREEN_REALIZATIONS:
        raise InputError(
            f"must be from 1 to {MAX_SCREEN_REALIZATIONS:,} realizations, got {request.screen_realizations:,}",
            field="screen_realizations",
        )
    with uow:
        convention = uow.plans.current_convention()
    axis_offset = convention.axis_offset_deg if request.axis_offset_deg is None else request.axis_offset_deg
    prepared = prepare_budget(
        uow,
        BudgetRequest(
            set_name=request.set_name,
            band=request.band,
            realizations=request.realizations,
            seed=request.seed,
            target_p_pct=request.target_p_pct,
            target_pa_deg=request.target_pa_deg,
            axis_offset_deg=axis_offset,
            values=request.values,
            mueller=request.mueller,
            reconstruction=request.reconstruction,
            detector_response=request.detector_response,
        ),
    )
    targets = stars_for(uow, set_name=request.set_name)
    calendars = member_calendars(targets, request.start, request.end, axis_offset)
    exposure_request = ExposureRequest(
        band=prepared.set_values.band,
        scenario=prepared.set_values.scenario,
        noise_pct=1.0,
        throughput_scale=request.throughput_scale,
    )
    try:
        stars = [catalog_brightness(uow, m.calibrator.name) for m in prepared.set_values.members]
    except InputError:
        if goal.given:
            raise
        stars = None  # a member without V or Gaia photometry: the plan has no observing time
    plan = make_plan(
        prepared,
        calendars,
        objective=objective,
        sign=request.sign or convention.sign,
        screen_n=request.screen_realizations,
        progress=progress,
        executor=executor,
    )
    if stars is None:
        return replace(plan, time={"unavailable": "a member has no V and no Gaia G and BP-RP"})
    try:
        return plan_in_time(
            plan,
            stars,
            exposure_request,
            goal=goal,
            overheads=overheads,
            progress=progress,
            executor=executor,
        )
    except InputError as error:
        if goal.given:
            raise
        return replace(plan, time={"unavailable": str(error)})


def check_plan_name(uow, name: str) -> None:
    """Refuse a name already taken before the search runs (the save checks again in its write transaction)."""
    with uow:
        uow.plans.check_name_free(name)


def save_plan(uow, plan: dict[str, Any], name: str) -> int:
    """Store a plan (the object of ``polstd plan --json``) under ``name``; returns its id."""
    with uow.writes():
        plan_id = uow.plans.add(
            name=name,
            set_name=plan["set"],
            band=str(plan["band"]),
            objective=plan["objective"],
            convention_version=plan["convention"]["version"] or "",
            code_version=plan["code_version"],
            member_rolls=[list(map(float, r)) for r in plan["member_rolls_deg"]],
            plan=plan,
        )
        uow.commit()
    return plan_id
