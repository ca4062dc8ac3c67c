"""``polstd plan followup SET --band B``: the HONIR sets that would lower the set's budget most.

The budget is the set's as ``polstd budget SET --band B --target-pa all`` gives it (a saved plan's geometry
with ``plan``): the joint Monte Carlo run's RMSE averaged over the 12 target PAs, the same random numbers for
every variant.  Per member: the budget without its p error and without its PA error (what perfect
knowledge of each is worth), the Serkowski parameters' shares of its band error when it has a fit, the
budget after 1, 3, 6 and 12 more HONIR sets (:mod:`polstd.budget.followup`), and when HONIR can observe it.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from polstd.budget.configuration import DEFAULT_SEED, BudgetRequest
from polstd.budget.engine import JOINT_STREAM, ErrorSwitches, simulate
from polstd.budget.followup import (
    SET_LADDER,
    SerkowskiFit,
    errors_after,
    fit_honir_precision,
    informing_bands,
    serkowski_shares,
)
from polstd.budget.geometry import with_sign
from polstd.budget.inputs import validate_realizations
from polstd.errors import InputError
from polstd.observing.ground import ground_visibility, site
from polstd.observing.honir_plan import ACQUISITION_S, FILTER_CHANGE_S, FRAME_OVERHEAD_S, frame_exposure_s
from polstd.polarimetry.passbands import cgi_band
from polstd.services.budget_runs import prepare_budget
from polstd.services.visibility_queries import stars_for

FRAMES_PER_SET = 4
MAX_FOLLOWUP_REALIZATIONS = 200_000
MAX_DAYS = 730


@dataclass(frozen=True, kw_only=True)
class FollowupRequest:
    """What ``polstd plan followup`` was asked."""

    set_name: str
    band: int | str
    goal_pp: float | None = None
    realizations: int = 20_000
    seed: int = DEFAULT_SEED
    start: str | None = None
    days: int = 365
    values: str | None = None
    plan: str | None = None


def _check(request: FollowupRequest) -> dt.date:
    n = validate_realizations(request.realizations)
    if n > MAX_FOLLOWUP_REALIZATIONS:
        raise InputError(
            f"at most {MAX_FOLLOWUP_REALIZATIONS:,} realizations, got {n:,}", field="realizations"
        )
    if not 1 <= request.days <= MAX_DAYS:
        raise InputError(f"days must be within 1..{MAX_DAYS}, got {request.days}", field="days")
    if request.goal_pp is not None and not (0 < request.goal_pp <= 100):
        raise InputError(f"must be a budget in (0, 100] pp, got {request.goal_pp}", field="goal_pp")
    try:
        return dt.date.fromisoformat(request.start) if request.start else dt.datetime.now(dt.UTC).date()
    except ValueError:
        raise InputError(f"expected a date YYYY-MM-DD, got {request.start!r}", field="start") from None


class _Budget:
    """The joint run's objective (mean RMSE over the targets, pp) for variants of the calibrators."""

    def __init__(self, prepared, n: int):
        self.prepared, self.n = prepared, n
        self.targets = prepared.target_grid.as_array()

    def __call__(self, calibrators) -> float:
        inputs = with_sign(
            replace(self.prepared.inputs, calibrators=tuple(calibrators)), self.prepared.request.sign
        )
        dp = simulate(
            inputs,
            ErrorSwitches.all_on(),
            self.n,
            self.prepared.request.seed,
            JOINT_STREAM,
            targets=self.targets,
        )
        return float(np.mean(100.0 * np.sqrt(np.mean(dp * dp, axis=1))))


def _honir_time_s(v_mag: float | None, sets: int, bands: int) -> float:
    """HONIR time for ``sets`` sets in ``bands`` bands (polstd plan honir's exposure model)."""
    per_set = FRAMES_PER_SET * (frame_exposure_s(v_mag) + FRAME_OVERHEAD_S)
    return sets * bands * per_set + bands * FILTER_CHANGE_S + ACQUISITION_S


def _shares(uow, star_id: int | None, centre_nm: float) -> dict[str, Any]:
    if star_id is None:
        return {"note": "reference values: no star in the catalog"}
    with uow:
        fits = uow.fits.current([star_id])
    fit = fits.get(star_id)
    if fit is None or fit.method != "serkowski" or fit.p_max is None:
        return {"note": "no current Serkowski fit"}
    parameters = SerkowskiFit(
        fit.p_max,
        fit.p_max_err or 0.0,
        fit.lambda_max_nm,
        fit.lambda_max_err_nm or 0.0,
        fit.k or 1.15,
        fit.k_err or 0.0,
    )
    return {"fit_id": fit.id, "shares_pct": serkowski_shares(parameters, centre_nm)}


def _observable(targets, start: dt.date, days: int) -> dict[str, dict[str, Any]]:
    visibility = ground_visibility(targets, site("honir"), start, start + dt.timedelta(days=days))
    return {
        s["star"]: {
            "windows": s["windows"],
            "months": s["months_observable"],
            "fraction_of_nights": s["fraction_visible"],
        }
        for s in visibility["stars"]
    }


def followup(uow, request: FollowupRequest) -> dict[str, Any]:
    """The followup's JSON: the budget, each member's sensitivity and options, and the ranked recommendations.

    Parameters
    ----------
    uow
        The unit of work.
    request
        The set, band, goal and Monte Carlo size.

    Returns
    -------
    dict
        ``budget_pp``, ``precision``, ``members`` and ``recommendations``.
    """
    start = _check(request)
    band = cgi_band(request.band)
    prepared = prepare_budget(
        uow,
        BudgetRequest(
            set_name=request.set_name,
            band=band.name,
            realizations=request.realizations,
            seed=request.seed,
            target_pa_deg="all",
            values=request.values,
            plan=request.plan,
        ),
    )
    with uow:
        precision = _precision(uow.measurements.set_errors())
        calibrator_set = uow.sets.get(request.set_name)
        stars = {
            m.star_name: uow.stars.get(m.star_name) for m in calibrator_set.members if m.star_id is not None
        }
    budget = _Budget(prepared, request.realizations)
    calibrators = list(prepared.inputs.calibrators)
    before = budget(calibrators)
    bands = informing_bands(band.center_nm)
    observable = _observable(stars_for(uow, set_name=request.set_name), start, request.days) if stars else {}
    members = []
    for k, calibrator in enumerate(calibrators):
        star = stars.get(calibrator.name)
        v_mag = star.v_mag if star is not None else None
        per_set = precision.per_set_pct(v_mag)
        options = []
        for sets in SET_LADDER:
            p_err, pa_err = errors_after(
                calibrator.p_pct,
                calibrator.p_err_pct,
                calibrator.pa_err_deg,
                sets=sets,
                bands=len(bands),
                per_set_pct=per_set,
            )
            variant = calibrators.copy()
            variant[k] = replace(calibrator, p_err_pct=p_err, pa_err_deg=pa_err)
            options.append(
                {
                    "sets": sets,
                    "p_err_pct": p_err,
                    "pa_err_deg": pa_err,
                    "budget_after_pp": budget(variant),
                    "honir_time_s": _honir_time_s(v_mag, sets, len(bands)),
                }
            )
        no_p = calibrators.copy()
        no_p[k] = replace(calibrator, p_err_pct=0.0)
        no_pa = calibrators.copy()
        no_pa[k] = replace(calibrator, pa_err_deg=0.0)
        members.append(
            {
                "star": calibrator.name,
                "role": calibrator.role,
                "p_pct": calibrator.p_pct,
                "p_err_pct": calibrator.p_err_pct,
                "pa_err_deg": calibrator.pa_err_deg,
                "v_mag": v_mag,
                "per_set_error_pct": per_set,
                "budget_without_p_error_pp": budget(no_p),
                "budget_without_pa_error_pp": budget(no_pa),
                "serkowski": _shares(uow, star.id if star is not None else None, band.center_nm),
                "options": options,
                "observable": observable.get(calibrator.name),
            }
        )
    return {
        "set": prepared.set_values.name,
        "band": int(band.name),
        "budget_pp": before,
        "objective": "mean RMSE over 12 target PAs (joint run)",
        "sign": prepared.request.sign,
        "realizations": request.realizations,
        "seed": request.seed,
        "goal_pp": request.goal_pp,
        "goal_met_now": None if request.goal_pp is None else before <= request.goal_pp,
        "bands": list(bands),
        "precision": {
            "systematic_pct": precision.systematic_pct,
            "photon_pct_at_v10": precision.photon_pct_at_v10,
            "source": precision.source,
            "sets": precision.n_sets,
        },
        "start": start.isoformat(),
        "members": members,
        "recommendations": recommendations(members, before, bands, request.goal_pp),
    }


def _precision(rows):
    v, errors = [], []
    for v_mag, q_err, u_err in rows:
        for e in (q_err, u_err):
            if v_mag is not None and e is not None:
                v.append(v_mag)
                errors.append(e)
    return fit_honir_precision(v, errors)


def recommendations(
    members: list[dict[str, Any]], before: float, bands, goal_pp: float | None
) -> list[dict[str, Any]]:
    """Every (member, sets) option, ranked: the stars HONIR can observe in the period first; among them, with a
    goal, those that reach it (fewest sets, then the least HONIR time); then by the budget after, then the sets.

    Parameters
    ----------
    members
        The members' entries (with their ``options``).
    before
        The budget now, pp.
    bands
        The HONIR bands the sets are taken in.
    goal_pp
        The goal, or None.

    Returns
    -------
    list of dict
        ``star``, ``sets``, ``bands``, ``budget_before_pp``, ``budget_after_pp``, ``reaches_goal``,
        ``honir_time_s``, ``observable``.
    """
    rows = [
        {
            "star": m["star"],
            "sets": o["sets"],
            "bands": list(bands),
            "budget_before_pp": before,
            "budget_after_pp": o["budget_after_pp"],
            "reaches_goal": None if goal_pp is None else o["budget_after_pp"] <= goal_pp,
            "honir_time_s": o["honir_time_s"],
            "observable": m["observable"],
        }
        for m in members
        for o in m["options"]
    ]

    def key(row):
        unobservable = not (row["observable"] and row["observable"]["windows"])
        reach = 0 if goal_pp is not None and row["reaches_goal"] else 1
        # budgets equal to the Monte Carlo's 0.01 pp rank by fewer sets
        first = (
            (row["sets"], row["honir_time_s"])
            if reach == 0
            else (round(row["budget_after_pp"], 2), row["sets"])
        )
        return (unobservable, reach, *first)

    return sorted(rows, key=key)
