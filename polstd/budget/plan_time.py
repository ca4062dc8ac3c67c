"""A set's plan in observing time: the plan's geometry, each visit's exposure, and the budget a goal buys.

:func:`plan_in_time` takes a confirmed :class:`~polstd.budget.planning.SetPlan` (its dates and rolls), the
members' brightness and the exposure configuration, builds the pp-versus-time curve of
:mod:`polstd.budget.observing_time` at the plan's geometry, picks the point of the goal (``--goal-pp``,
``--time-budget-h``; without either, the plan's own calibrator noise), confirms it with the full Monte Carlo
and returns the plan with that budget as its ``after`` and a ``time`` object.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from polstd.budget.engine import JOINT_STREAM, ErrorSwitches, simulate
from polstd.budget.geometry import with_sign
from polstd.budget.observing_time import (
    NOISE_LADDER_PCT,
    CurvePoint,
    Overheads,
    TimeAllocation,
    TimeGoal,
    choose_point,
    curve_marks,
    greedy_path,
    steps_noise,
    steps_total_s,
    visit_options,
    visits_dict,
)
from polstd.budget.planning import SetPlan, confirm, geometry
from polstd.exposure.calculator import ExposureRequest, StarBrightness
from polstd.exposure.instrument import cgi_instrument

ROLLS_PER_VISIT = 2


def _budget(plan: SetPlan, noise: tuple[float, float, float], n: int, executor=None) -> float:
    """The joint run's objective at the plan's geometry with these calibrator noises, the worse sign (pp)."""
    inputs = replace(plan.after.inputs, noise_cal_pct=noise)
    targets = plan.objective.grid(plan.prepared.target_grid).as_array()
    values = []
    for sign in plan.signs:
        dp = simulate(
            with_sign(inputs, sign),
            ErrorSwitches.all_on(),
            n,
            plan.prepared.request.seed,
            JOINT_STREAM,
            targets=targets,
            executor=executor,
        )
        values.append(plan.objective.value(100.0 * np.sqrt(np.mean(dp * dp, axis=1))))
    return float(max(values))


def _own_noise_steps(options, stars, request, overheads, plan: SetPlan) -> tuple[int, int, int]:
    """Each member's visit at exactly the plan's own noise, appended to its options (the ladder's nearest
    step where no setting reaches it); the indices of those visits."""
    steps = []
    for k, noise in enumerate(plan.after.inputs.noise_cal_pct):
        own = visit_options(stars[k], request, overheads, ROLLS_PER_VISIT, ladder=(noise,))[0]
        if own is not None:
            options[k].append(own)
            steps.append(len(options[k]) - 1)
            continue
        reachable = [i for i, o in enumerate(options[k][: len(NOISE_LADDER_PCT)]) if o is not None]
        steps.append(min(reachable, key=lambda i: abs(np.log(NOISE_LADDER_PCT[i] / max(noise, 1e-9)))))
    return tuple(steps)  # type: ignore[return-value]


def plan_in_time(
    plan: SetPlan,
    stars: Sequence[StarBrightness],
    request: ExposureRequest,
    *,
    goal: TimeGoal,
    overheads: Overheads,
    progress=None,
    executor=None,
) -> SetPlan:
    """The plan with each visit's exposure and the budget its goal buys.

    Parameters
    ----------
    plan
        A confirmed plan (its dates and rolls).
    stars
        The three members' brightness, in the set's order.
    request
        The exposure configuration (band, scenario, enclosed fraction, throughput scale).
    goal
        ``goal_pp`` or ``time_budget_h``, or neither (the plan's own noise).
    overheads
        Per visit and per roll change.
    progress, executor
        As for the confirmation.

    Returns
    -------
    SetPlan
        ``after`` at the chosen noises, and ``time`` (total, visits, the curve and its marks).
    """
    names = [c.name for c in plan.calendars]
    options = [visit_options(star, request, overheads, ROLLS_PER_VISIT) for star in stars]
    screen = max(plan.screen_n, 1)
    full = plan.prepared.request.realizations
    curve = greedy_path(options, lambda noise: _budget(plan, noise, screen, executor), names)
    floor = max(plan.after.floor_pp[s] for s in plan.signs)
    marks = curve_marks(curve, floor)
    if not goal.given:  # the plan as confirmed, its own noise priced
        steps = _own_noise_steps(options, stars, request, overheads, plan)
        own = plan.after.value(max(plan.signs, key=plan.after.value))
        chosen = CurvePoint(steps, steps_total_s(options, steps), own)
        allocation = TimeAllocation(options, curve, chosen, own, goal, True, marks)
        return replace(plan, time=time_dict(plan, allocation, overheads, request))
    chosen, confirmed, met = choose_point(
        curve, goal, lambda p: _budget(plan, steps_noise(options, p.steps), full, executor)
    )
    allocation = TimeAllocation(options, curve, chosen, confirmed, goal, met, marks)
    inputs = replace(plan.after.inputs, noise_cal_pct=allocation.noise_pct())
    after = confirm(
        inputs,
        plan.prepared.target_grid,
        plan.objective,
        n=full,
        seed=plan.prepared.request.seed,
        progress=progress,
        executor=executor,
    )
    timed = replace(plan, after=after)
    return replace(timed, time=time_dict(timed, allocation, overheads, request))


def time_dict(
    plan: SetPlan, allocation: TimeAllocation, overheads: Overheads, request: ExposureRequest
) -> dict[str, Any]:
    """The plan's ``time`` object (seconds; budgets in pp)."""
    names = [c.name for c in plan.calendars]
    dates = [plan.calendars[k].dates[plan.choice[k][0]].isoformat() for k in range(3)]
    rolls = geometry(plan.calendars, plan.choice)
    chosen = allocation.chosen
    chosen_options = [allocation.option(k, s) for k, s in enumerate(chosen.steps)]
    goal = allocation.goal
    return {
        "noise_source": "exposure model (polstd etc): each member's per-channel noise at its chosen exposure",
        "goal": {"goal_pp": goal.goal_pp, "time_budget_h": goal.time_budget_h}
        if goal.given
        else {"default": "the plan's own calibrator noise (the set's default), priced by the exposure model"},
        "goal_met": allocation.goal_met,
        "total_s": chosen.total_s,
        "total_h": chosen.total_s / 3600.0,
        "budget_pp": allocation.confirmed_pp,
        "floor_pp": max(plan.after.floor_pp[s] for s in plan.signs),
        "limit_pp": allocation.curve[-1].budget_pp,
        "members": [
            {"star": name, "noise_pct": o.noise_pct, "nd": o.result.nd, "visit_s": o.cost_s}
            for name, o in zip(names, chosen_options, strict=True)
        ],
        "visits": visits_dict(allocation, names, dates, rolls),
        "overheads": {
            "visit_s": overheads.visit_s,
            "roll_change_s": overheads.roll_change_s,
            "per_frame_s": cgi_instrument().excam.overhead_per_frame_s,
            "sources": "per frame: cgi-eetc excam_config.yaml (overhead); per visit and per roll change: "
            "placeholders (no public source gives the CGI's), set with --visit-overhead-s and --roll-change-s",
        },
        "exposure": {
            "band": request.band,
            "scenario": request.scenario,
            "enclosed_fraction": request.enclosed_fraction,
            "throughput_scale": request.throughput_scale,
            "rolls_per_visit": ROLLS_PER_VISIT,
        },
        "curve": [
            {"total_s": p.total_s, "budget_pp": p.budget_pp, "noise_pct": list(allocation.noise_pct(p))}
            for p in allocation.curve
        ],
        "curve_realizations": plan.screen_n,
        "marks_s": allocation.marks,
    }
