"""The ``polstd budget`` use case: from a calibrator set in the catalog to the LPF error budget.

The set's values come from the catalog (:mod:`polstd.services.set_values`);
everything else is the core's (:mod:`polstd.budget.configuration`,
:mod:`polstd.budget.engine`, :mod:`polstd.budget.report`).  Percent and
degrees at this interface; results in percentage points.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import replace
from typing import Any

import numpy as np

from polstd.budget.configuration import BudgetRequest, PreparedBudget, check_budget_size, configure_budget
from polstd.budget.engine import ProgressCallback, total_realizations
from polstd.budget.geometry import (
    COMMON_ROLL_MAX_MISALIGNMENT_DEG,
    GEOMETRIES,
    common_roll_misalignments,
    member_dates_on_axes,
)
from polstd.budget.inputs import BudgetLimits
from polstd.budget.report import run_prepared_budget
from polstd.errors import InputError
from polstd.observing.rolls import member_calendars, member_rolls_on_dates
from polstd.polarimetry.passbands import cgi_band
from polstd.services.exposure_runs import exposure_noise
from polstd.services.set_values import values_in_band
from polstd.services.visibility_queries import stars_for
from polstd.times import iso_utc, parse_date


def prepare_budget(uow, request: BudgetRequest, limits: BudgetLimits | None = None) -> PreparedBudget:
    """Resolve the set in the catalog (and the members' rolls on their dates, or a saved plan's); validate
    everything; state the catalog's instrument convention. ``limits``: the largest budget allowed, checked
    first (default :class:`~polstd.budget.inputs.BudgetLimits`)."""
    # before the catalog is read (configure_budget checks again for its other callers: a parse of the targets)
    check_budget_size(request.realizations, request.target_p_pct, request.target_pa_deg, limits)
    band = cgi_band(request.band)
    given = [
        k
        for k, v in (
            ("--dates", request.member_dates),
            ("--member-rolls", request.member_rolls_deg),
            ("--plan", request.plan),
        )
        if v is not None
    ]
    if len(given) > 1:
        raise InputError(
            f"give one of member dates, member rolls or a plan, not {' and '.join(given)}",
            field="member_rolls_deg",
        )
    if request.plan is not None and request.axis_offset_deg != 0.0:  # it was ignored: refused instead
        raise InputError(
            "a saved plan's rolls were chosen with its own axis offset (its convention); an axis offset applies "
            "when polstd chooses the rolls: give the plan or the offset, not both",
            field="axis_offset_deg",
        )
    with uow:
        calibrator_set = uow.sets.get(request.set_name)
        set_values = values_in_band(uow, calibrator_set, band.name, request.values)
        convention = uow.plans.current_convention()
        plan = (
            None
            if request.plan is None
            else uow.plans.get(request.plan, set_name=set_values.name, band=band.name)
        )
    member_rolls, criterion = None, None
    if plan is not None:
        if plan.set_name != set_values.name or plan.band != band.name:
            raise InputError(
                f"plan {plan.name!r} was made for set {plan.set_name} in Band {plan.band}", field="plan"
            )
        member_rolls = tuple(tuple(float(r) for r in pair) for pair in plan.member_rolls)
        criterion = f"saved plan {plan.name!r} (#{plan.id}, objective {plan.objective})"
    if request.member_dates is not None:
        from polstd.services.visibility_queries import member_rolls_for_dates

        member_rolls = member_rolls_for_dates(
            uow,
            set_values.name,
            list(request.member_dates),
            request.roll_offsets_deg,
            request.axis_offset_deg,
        )
        criterion = (
            f"each member at its nominal roll (Sun position angle + {request.axis_offset_deg:g}°) on "
            f"{', '.join(request.member_dates)}, plus the offsets"
        )
    rolls_given = member_rolls is not None or request.member_rolls_deg is not None  # dates, a plan, rolls
    geometry: dict[str, Any] = {"kind": "given" if rolls_given else "common"}
    if not rolls_given and request.nominal_roll_deg is None:
        chosen = member_geometry(uow, request, set_values)
        if chosen is not None:
            member_rolls, criterion, geometry = chosen
    prepared = configure_budget(
        request,
        set_values,
        member_rolls=member_rolls,
        member_rolls_criterion=criterion,
        limits=limits,
        calibrator_noise=exposure_noise(uow, request, set_values, plan),
        visit_dates=visit_dates(request, plan, geometry),
    )
    return replace(
        prepared,
        geometry=geometry,
        convention=convention.summary(),
        plan=None
        if plan is None
        else {
            "name": plan.name,
            "id": plan.id,
            "created_at": iso_utc(plan.created_at),
            "convention_version": plan.convention_version,
        },
    )


def visit_dates(request: BudgetRequest, plan, geometry: dict[str, Any]) -> tuple[dt.date, ...] | None:
    """The calibrators' visit dates, when they have dates of their own: given (``--dates``), a saved plan's,
    or those the paper's rule per member chose; None for one common roll."""
    if request.member_dates is not None:
        texts = list(request.member_dates)
    elif plan is not None and plan.plan.get("members"):
        texts = [m["date"] for m in plan.plan["members"]]
    elif geometry.get("member_dates"):
        texts = list(geometry["member_dates"])
    else:
        return None
    return tuple(parse_date(str(t), field="member_dates") for t in texts[:3])


def member_geometry(uow, request: BudgetRequest, set_values) -> tuple[tuple, str, dict[str, Any]] | None:
    """The paper's rule per member, when the request leaves the rolls to polstd: one common nominal roll
    (None returned) when it puts each polarized calibrator within
    :data:`~polstd.budget.geometry.COMMON_ROLL_MAX_MISALIGNMENT_DEG` of its axis in 2θ' (``auto``) or when
    ``geometry`` is ``common``; else each member observed on the date of the CGI period whose nominal roll
    best meets the rule (the members are separate visits anyway), at that roll plus the offsets.

    Parameters
    ----------
    uow
        The unit of work (the members' positions).
    request
        The budget asked for.
    set_values
        The set's values in the band.

    Returns
    -------
    tuple or None
        The member rolls, how they were chosen, and the geometry record; None for the common roll.
    """
    if request.geometry not in GEOMETRIES:
        raise InputError(f"choose one of {', '.join(GEOMETRIES)}, got {request.geometry!r}", field="geometry")
    calibrators = set_values.calibrators
    pa = np.array([c.pa_deg for c in calibrators])
    polarized = np.array([c.role == "polarized" for c in calibrators])
    common_misses = common_roll_misalignments(pa[polarized])
    if request.geometry == "common" or (
        request.geometry == "auto" and max(common_misses) <= COMMON_ROLL_MAX_MISALIGNMENT_DEG
    ):
        return None
    with uow:
        positioned = all(m.star_id is not None for m in uow.sets.get(set_values.name).members)
    if not positioned:  # reference values (zellem22): no star to put on a date
        if request.geometry == "member":
            raise InputError(
                f"set {set_values.name} has reference values, not stars with positions: its members have no "
                f"dates to be observed on (--geometry common)",
                field="geometry",
            )
        return None
    targets = stars_for(uow, set_name=set_values.name)
    calendars = member_calendars(targets[:3], axis_offset_deg=request.axis_offset_deg)
    # The rule is met for the run's roll sign: θ' = θ − φ (minus) or θ + φ (plus, whose rolls are negated). The
    # dates that put the members on their axes under one sign put them off under the other.
    sign = -1.0 if request.sign == "plus" else 1.0
    picks, misses = member_dates_on_axes(pa, polarized, [sign * c.nominal_deg for c in calendars])
    first = int(np.flatnonzero(polarized)[0])
    first_polarized = calendars[first].dates[picks[first]]
    dates: list[str | dt.date] = [
        c.dates[i] if i >= 0 else min(c.dates, key=lambda d: abs((d - first_polarized).days))
        for c, i in zip(calendars, picks, strict=True)
    ]
    rolls = member_rolls_on_dates(targets, dates, request.roll_offsets_deg, request.axis_offset_deg)
    named = [c.name for c, p in zip(calibrators, polarized, strict=True) if p]
    reason = (
        "asked for (--geometry member)"
        if request.geometry == "member"
        else f"one common roll leaves {named[int(np.argmax(common_misses))]} {max(common_misses):.0f}° from its axis "
        f"in 2θ', beyond {COMMON_ROLL_MAX_MISALIGNMENT_DEG:g}°"
    )
    on_dates = ", ".join(f"{c.name} {d}" for c, d in zip(calibrators, dates, strict=True))
    criterion = (
        f"each member on its own date at its nominal roll there plus the offsets — the paper's rule per member "
        f"({reason}): {on_dates}; the polarized ones {misses[0]:.1f}° and {misses[1]:.1f}° from their axes under "
        f"the {request.sign} roll sign"
    )
    record = {
        "kind": "member",
        "sign": request.sign,
        "member_dates": [str(d) for d in dates],
        "misalignment_2theta_deg": {name: round(m, 2) for name, m in zip(named, misses, strict=True)},
        "common_misalignment_2theta_deg": {
            name: round(m, 2) for name, m in zip(named, common_misses, strict=True)
        },
    }
    return rolls, criterion, record


def runs_in(prepared: PreparedBudget) -> int:
    """Total realizations a prepared budget simulates, over all its targets (for a progress bar)."""
    return total_realizations(prepared.request.realizations, len(prepared.target_grid.points))


def execute_budget(
    prepared: PreparedBudget, progress: ProgressCallback | None = None, executor=None
) -> dict[str, Any]:
    """Run the Monte Carlo and return the report as a JSON-ready dict (see README for its keys); the chunks
    run on ``executor`` (:mod:`polstd.execution`) when given."""
    return run_prepared_budget(prepared, progress, executor)


def save_budget_report(uow, report: dict[str, Any]) -> int:
    """Store a report as a budget run; returns the run id."""
    with uow.writes():
        run_id = uow.budget_runs.add(
            set_name=report["set"],
            band=str(report["band"]),
            seed=report["seed"],
            realizations=report["realizations"],
            code_version=report["code_version"],
            config=report["config"],
            results=report,
        )
        uow.commit()
    return run_id
