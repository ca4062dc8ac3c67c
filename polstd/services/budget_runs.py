"""The ``polstd budget`` use case: from a calibrator set in the catalog to the LPF error budget.

The set's values come from the catalog (:mod:`polstd.services.set_values`);
everything else is the core's (:mod:`polstd.budget.configuration`,
:mod:`polstd.budget.engine`, :mod:`polstd.budget.report`).  Percent and
degrees at this interface; results in percentage points.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from polstd.budget.configuration import BudgetRequest, PreparedBudget, configure_budget
from polstd.budget.engine import ProgressCallback, total_realizations
from polstd.budget.inputs import BudgetLimits, validate_realizations
from polstd.budget.report import run_prepared_budget
from polstd.budget.targets import TargetGrid, parse_target_p, parse_target_pa
from polstd.errors import InputError
from polstd.polarimetry.passbands import cgi_band
from polstd.services.set_values import values_in_band
from polstd.times import iso_utc


def prepare_budget(uow, request: BudgetRequest, limits: BudgetLimits | None = None) -> PreparedBudget:
    """Resolve the set in the catalog (and the members' rolls on their dates, or a saved plan's); validate
    everything; state the catalog's instrument convention. ``limits``: the largest budget allowed, checked
    first (default :class:`~polstd.budget.inputs.BudgetLimits`)."""
    check_budget_size(request, limits)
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
    prepared = configure_budget(
        request, set_values, member_rolls=member_rolls, member_rolls_criterion=criterion, limits=limits
    )
    return replace(
        prepared,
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


def check_budget_size(request: BudgetRequest, limits: BudgetLimits | None = None) -> None:
    """InputError, before any work, when the request's realizations or targets are beyond ``limits``.

    Parameters
    ----------
    request
        The budget asked for.
    limits
        The bounds (default :class:`~polstd.budget.inputs.BudgetLimits`).
    """
    n = validate_realizations(request.realizations)
    grid = TargetGrid(parse_target_p(request.target_p_pct), parse_target_pa(request.target_pa_deg))
    (limits or BudgetLimits()).check(n, len(grid.points))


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
