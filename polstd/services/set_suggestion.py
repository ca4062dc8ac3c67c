"""The ``polstd set suggest`` use case: the best calibrator triplets of a candidate pool.

The pool: a saved selection (or every star) whose members meet the scenario's
brightness criteria and have a prediction in the band, weak or polarized by
that prediction (:mod:`polstd.criteria`).  The ranking is the core's
(:mod:`polstd.budget.triplets`).
"""

from __future__ import annotations

import datetime as dt
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from polstd import criteria
from polstd.budget.configuration import check_budget_size
from polstd.budget.inputs import BudgetLimits
from polstd.budget.triplets import (
    DEFAULT_MAX_TRIPLETS,
    PoolMember,
    check_triplet_count,
    confirm_triplet,
    default_template,
    rank_triplets,
    suggestion_line,
)
from polstd.errors import InputError
from polstd.observing.periods import daily_times, date_range, day_of
from polstd.observing.rolls import MemberCalendar
from polstd.observing.roman import roman_windows, sun_vectors
from polstd.polarimetry.passbands import cgi_band
from polstd.polarimetry.variability import object_type_varies
from polstd.progress import StageProgress
from polstd.services.candidate_selection import selection_star_ids

if TYPE_CHECKING:
    from polstd.db.records import StarRecord


class Candidate(NamedTuple):
    """A member of the pool, its star and the fit (or published prediction) its values come from."""

    member: PoolMember
    star: StarRecord
    fit_id: int


def candidate_pool(uow, scenario: str, band: str, selection: str | None) -> tuple[list[Candidate], str]:
    """Every candidate in the scenario's sample with a class in the band, and where the pool comes from (a
    saved selection, a built-in one, or every star)."""
    ids, origin = selection_star_ids(uow, selection or None)
    with uow:
        stars = uow.stars.by_ids(ids)
        values = uow.fits.band_values(ids, (band,))
        flags = uow.fits.current_flags()
        filters = uow.measurements.filters_of(ids)
    pool = []
    for star in stars:
        value = values[star.id].get(band)
        if value is None or criteria.brightness_problem(star.name, star.gaia_g, star.v_mag, scenario):
            continue
        role = criteria.polarization_class(value.p)
        if role in ("weak", "polarized"):
            star_flags = [f for f in (flags.get(star.id) or "").split(",") if f]
            if object_type_varies(star.object_type) and "variable" not in star_flags:
                star_flags.append("variable")
            member = PoolMember(
                star.name,
                role,
                value.p,
                value.p_err,
                value.pa,
                value.pa_err,
                tuple(star_flags),
                len(filters.get(star.id, ())),
            )
            pool.append(Candidate(member, star, value.fit_id))
    return pool, origin


def with_member_values(uow, lines: list[dict[str, Any]], candidates: list[Candidate]) -> list[dict[str, Any]]:
    """The lines with their members' values and provenance (``members``: weak first, as in ``polstd set show
    --json``), from the fits the pool took them from."""
    from polstd.budget.calibrator_values import MemberValue
    from polstd.budget.inputs import ROLES
    from polstd.services.set_values import origin_of

    by_name = {c.member.name: c for c in candidates}
    names = [[line["weak"], *line["polarized"]] for line in lines]
    with uow:
        fits = uow.fits.by_ids({by_name[n].fit_id for members in names for n in members})
    out = []
    for line, members in zip(lines, names, strict=True):
        values = []
        for name, role in zip(members, ROLES, strict=True):
            origin = origin_of(fits[by_name[name].fit_id])
            values.append(MemberValue(by_name[name].member.as_calibrator(role), origin.describe(), origin))
        out.append({**line, "members": [v.to_dict() for v in values]})
    return out


def _builtin_line(uow, scenario: str, band: str, template, *, realizations: int, seed: int) -> dict | None:
    """The scenario's built-in set through the same Monte Carlo, for comparison (None if it cannot run)."""
    from polstd.services.set_values import resolve_set

    try:
        values = resolve_set(uow, scenario, band)
    except InputError:
        return None
    weak, first, second = (PoolMember.of(m.calibrator) for m in values.members)
    chosen = (weak, first, second)
    result, cond = confirm_triplet(template, chosen, realizations, seed)
    line = suggestion_line(chosen, result, cond, None, [])
    return {**line, "set": values.name, "members": [m.to_dict() for m in values.members]}


#: The default of :attr:`SuggestionRequest.per_pair`.
DEFAULT_PER_PAIR = 5


@dataclass(frozen=True)
class SuggestionRequest:
    """The command of ``polstd set suggest``: the scenario and band, the pool (a saved selection, or every
    star), the date range, how many triplets to confirm by Monte Carlo and to show, and the run's N and seed."""

    scenario: str
    band: int | str
    selection: str | None = None
    start: str | None = None
    end: str | None = None
    top: int = 10
    confirm: int = 50
    realizations: int = 20_000
    seed: int = 2026
    #: Pools with more triplets are refused before any work.  None: no limit for the plan objective (its memory
    #: does not grow with the pool, and pruning skips most of the work), and
    #: :data:`polstd.budget.triplets.DEFAULT_MAX_TRIPLETS` for the common-date model (whose time does).
    max_triplets: int | None = None
    #: Rank by a budget at one common date and shared rolls (the model before plans) instead of the plan
    #: objective (each member on its own date, :mod:`polstd.budget.plan_suggestion`).
    common_date: bool = False
    #: The plan objective: mean | worst | pa=DEG over the target grid, under robust | minus | plus (None:
    #: the catalog's instrument convention).
    objective: str = "mean"
    sign: str | None = None
    target_p_pct: float | str | tuple[float, ...] = 20.0
    target_pa_deg: float | str | tuple[float, ...] = "all"
    #: At most this many confirmed triplets share a pair of polarized stars (0: no limit; the plan
    #: objective only): the weak stars of the best pair are often all tied, and the alternatives worth
    #: showing are other pairs.
    per_pair: int = DEFAULT_PER_PAIR
    #: shared | per-visit: the calibrators' detector response the ranking is made under.
    detector_response: str = "shared"
    #: A check of the ranking (0: none; the plan objective only): the confirmed triplets' Monte Carlo again on
    #: independent draws with this many realizations, and the rank correlations of the screening and of the
    #: confirmation with it (``rank_correlation``).
    reference_realizations: int = 0


def suggest_sets(
    uow,
    scenario: str,
    band: int | str,
    *,
    progress: StageProgress | None = None,
    executor=None,
    **options: Any,
) -> dict[str, Any]:
    """Rank the triplets of the pool (see :mod:`polstd.budget.plan_suggestion`, or
    :mod:`polstd.budget.triplets` with ``common_date``); ``options`` are the fields of
    :class:`SuggestionRequest`; ``progress`` is told (stage, done, total) of the screening and the
    confirmation; ``executor`` runs the screening's tasks and the confirmations (:mod:`polstd.execution`)."""
    return run_suggestion(uow, SuggestionRequest(scenario, band, **options), progress, executor)


#: The most triplets a suggestion runs through the full Monte Carlo (each one a budget).
MAX_CONFIRMED = 1_000


def check_suggestion(request: SuggestionRequest, limits: BudgetLimits | None = None) -> str:
    """The request's band name, after checking its scenario, counts, dates and the size of its runs
    (``limits``: default :class:`~polstd.budget.inputs.BudgetLimits`), before any work.

    Parameters
    ----------
    request
        The suggestion asked for.
    limits
        The bounds of its Monte Carlo runs.

    Returns
    -------
    str
        The band's name.
    """
    if request.scenario not in criteria.SCENARIO_SAMPLES:
        raise InputError(f"unknown scenario {request.scenario!r}: fpm or nd", field="scenario")
    if request.top < 1 or request.confirm < request.top:
        raise InputError("must be at least 1 and no more than the number confirmed", field="top")
    if request.confirm > MAX_CONFIRMED:
        raise InputError(
            f"at most {MAX_CONFIRMED:,} triplets confirmed, got {request.confirm:,}", field="confirm"
        )
    if request.per_pair < 0:
        raise InputError(f"must be 0 (no limit) or more, got {request.per_pair}", field="per_pair")
    if request.detector_response not in ("shared", "per-visit"):
        raise InputError(
            f"a suggestion ranks under shared or per-visit, got {request.detector_response!r}: a window groups "
            "the members by their dates — plan the chosen set with --detector-response window:DAYS",
            field="detector_response",
        )
    for n in (request.realizations, request.reference_realizations or 1):
        check_budget_size(n, request.target_p_pct, request.target_pa_deg, limits)
    date_range(request.start, request.end)
    return cgi_band(request.band).name


def run_suggestion(
    uow, request: SuggestionRequest, progress: StageProgress | None = None, executor=None
) -> dict[str, Any]:
    """Run a :class:`SuggestionRequest`."""
    band = check_suggestion(request)
    if not request.common_date:
        return _plan_suggestion(uow, request, band, progress, executor)
    scenario, selection, top, confirm = request.scenario, request.selection, request.top, request.confirm
    realizations, seed = request.realizations, request.seed
    start, end = request.start, request.end
    clock = time.perf_counter()
    candidates, origin = candidate_pool(uow, scenario, band, selection)
    weak, polarized = _roles(candidates, scenario, band)
    stars = {c.member.name: c.star for c in candidates}
    first, last = date_range(start, end)
    times = daily_times(first, last)
    members = weak + polarized
    windows = roman_windows(
        [stars[m.name].ra_deg for m in members],
        [stars[m.name].dec_deg for m in members],
        times.jd,
        sun_vectors(times),
    )
    template = default_template(band, request.detector_response)
    ranked = rank_triplets(
        weak,
        polarized,
        windows.visible,
        first,
        template=template,
        confirm=confirm,
        progress=progress,
        realizations=realizations,
        seed=seed,
        max_triplets=DEFAULT_MAX_TRIPLETS if request.max_triplets is None else request.max_triplets,
    )
    if ranked["triplets"] == 0:
        raise InputError(
            "no triplet of the pool is observable by Roman on a common date in the range", field="start"
        )
    confirmed = with_member_values(uow, ranked["confirmed"], candidates)
    return {
        "model": "common date",
        "scenario": scenario,
        "selection": origin,
        "band": int(band),
        "start": first.isoformat(),
        "end": last.isoformat(),
        "pool": {"weak": len(weak), "polarized": len(polarized)},
        "triplets": ranked["triplets"],
        "triplets_before_visibility": ranked["triplets_before_visibility"],
        "screening_seconds": ranked["screening_seconds"],
        "confirmed": len(confirmed),
        "realizations": realizations,
        "seed": seed,
        "suggestions": confirmed[:top],
        "all_confirmed": confirmed,
        "builtin": _builtin_line(uow, scenario, band, template, realizations=realizations, seed=seed),
        "total_seconds": time.perf_counter() - clock,
    }


def _roles(pool, scenario: str, band: str) -> tuple[list[PoolMember], list[PoolMember]]:
    """The pool's weak and polarized members; InputError when it cannot make a triplet."""
    weak = [c.member for c in pool if c.member.role == "weak"]
    polarized = [c.member for c in pool if c.member.role == "polarized"]
    if not weak or len(polarized) < 2:
        raise InputError(
            f"the pool has {len(weak)} weak and {len(polarized)} polarized candidates for {scenario} in "
            f"Band {band}: at least one and two are needed",
            field="selection",
        )
    return weak, polarized


@dataclass(frozen=True)
class DailySky:
    """The members' visibility and nominal rolls (members × days) on the daily grid from ``first``."""

    first: dt.date
    last: dt.date
    visible: np.ndarray
    nominal_deg: np.ndarray

    @classmethod
    def of(cls, members, stars, request: SuggestionRequest, convention) -> DailySky:
        from polstd.observing.roman import nominal_roll_deg

        first, last = date_range(request.start, request.end)
        times = daily_times(first, last)
        suns = sun_vectors(times)
        ra = [stars[m.name].ra_deg for m in members]
        dec = [stars[m.name].dec_deg for m in members]
        visible = roman_windows(ra, dec, times.jd, suns).visible
        return cls(first, last, visible, nominal_roll_deg(ra, dec, suns, convention.axis_offset_deg))

    def calendar(self, row: int, name: str) -> MemberCalendar:
        """The calendar (visible dates and nominal rolls) of the member of row ``row``."""
        days = np.flatnonzero(self.visible[row])
        return MemberCalendar(
            name, tuple(day_of(self.first, int(d)) for d in days), self.nominal_deg[row][self.visible[row]]
        )


def _plan_pool(weak, polarized, sky: DailySky, *, request: SuggestionRequest, band: str, convention):
    """The core's pool of ``weak`` and ``polarized`` (``sky``'s rows, in that order)."""
    from polstd.budget.plan_screening import plan_pool
    from polstd.budget.planning import PlanObjective, signs_for
    from polstd.budget.targets import TargetGrid, parse_target_p, parse_target_pa

    return plan_pool(
        weak,
        polarized,
        sky.visible,
        sky.nominal_deg,
        template=default_template(band, request.detector_response),
        grid=TargetGrid(parse_target_p(request.target_p_pct), parse_target_pa(request.target_pa_deg)),
        objective=PlanObjective.parse(request.objective),
        signs=signs_for(request.sign or convention.sign),
    )


def _visible_members(weak, polarized, stars, *, request: SuggestionRequest, band: str, convention):
    """The members Roman can observe at least once in the period (weak first), the core's pool of them, and
    their daily sky (computed once for all the candidates)."""
    members = weak + polarized
    sky = DailySky.of(members, stars, request, convention)
    seen = np.asarray(sky.visible.any(axis=1), dtype=bool)
    weak = [m for m, k in zip(weak, seen[: len(weak)], strict=True) if k]
    polarized = [m for m, k in zip(polarized, seen[len(members) - len(polarized) :], strict=True) if k]
    if not weak or len(polarized) < 2:
        raise InputError(
            f"Roman can observe {len(weak)} weak and {len(polarized)} polarized candidates of the pool in the "
            f"period: at least one and two are needed",
            field="start",
        )
    sky = DailySky(sky.first, sky.last, sky.visible[seen], sky.nominal_deg[seen])
    pool = _plan_pool(weak, polarized, sky, request=request, band=band, convention=convention)
    return weak, polarized, pool, sky


def _plan_builtin(uow, request: SuggestionRequest, band: str, convention) -> dict | None:
    """The scenario's built-in set through the same stages (a pool of its three members)."""
    from polstd.budget.plan_suggestion import rank_plan_triplets
    from polstd.services.set_values import resolve_set

    try:
        values = resolve_set(uow, request.scenario, band)
    except InputError:
        return None
    members = [PoolMember.of(m.calibrator) for m in values.members]
    with uow:
        stars = {m.name: uow.stars.get(m.name) for m in members}
    sky = DailySky.of(members, stars, request, convention)
    if not sky.visible.any(axis=1).all():
        return None
    pool = _plan_pool(members[:1], members[1:], sky, request=request, band=band, convention=convention)
    ranked = rank_plan_triplets(
        members[:1], members[1:], pool, confirm=1, realizations=request.realizations, seed=request.seed
    )
    line = ranked["confirmed"][0]
    return {
        **_with_dates(line, sky, members),
        "set": values.name,
        "members": [m.to_dict() for m in values.members],
    }


def _with_dates(line: dict[str, Any], sky: DailySky, members) -> dict[str, Any]:
    """A plan line with its members' dates (ISO) and, per member, the date ranges on which its two rolls are
    achievable (:meth:`polstd.observing.rolls.MemberCalendar.windows`); ``members`` are ``sky``'s rows."""
    row_of = {m.name: k for k, m in enumerate(members)}
    dates, windows = [], []
    for name, day in zip([line["weak"], *line["polarized"]], line["days"], strict=True):
        calendar = sky.calendar(row_of[name], name)
        date = day_of(sky.first, day)
        dates.append(date.isoformat())
        windows.append(
            [[a.isoformat(), b.isoformat()] for a, b in calendar.windows(calendar.dates.index(date))]
        )
    return {**line, "dates": dates, "windows": windows}


def _plan_suggestion(uow, request: SuggestionRequest, band: str, progress, executor) -> dict[str, Any]:
    """The plan objective's ranking (:mod:`polstd.budget.plan_suggestion`)."""
    from polstd.budget.plan_suggestion import rank_plan_triplets
    from polstd.budget.report import code_version

    clock = time.perf_counter()
    with uow:
        convention = uow.plans.current_convention()
    candidates, origin = candidate_pool(uow, request.scenario, band, request.selection)
    weak, polarized = _roles(candidates, request.scenario, band)
    check_triplet_count(len(weak), len(polarized), request.max_triplets)
    stars = {c.member.name: c.star for c in candidates}
    weak, polarized, pool, sky = _visible_members(
        weak, polarized, stars, request=request, band=band, convention=convention
    )
    ranked = rank_plan_triplets(
        weak,
        polarized,
        pool,
        confirm=request.confirm,
        realizations=request.realizations,
        seed=request.seed,
        per_pair=request.per_pair,
        reference_realizations=request.reference_realizations,
        executor=executor,
        progress=progress,
    )
    ranked["confirmed"] = with_member_values(
        uow, [_with_dates(line, sky, weak + polarized) for line in ranked["confirmed"]], candidates
    )
    return {
        "model": "plan",
        "scenario": request.scenario,
        "selection": origin,
        "band": int(band),
        "start": sky.first.isoformat(),
        "end": sky.last.isoformat(),
        "objective": pool.objective.label(),
        "sign": "robust" if len(pool.signs) == 2 else pool.signs[0],
        "convention": convention.summary(),
        "code_version": code_version(),
        "targets": {"p_pct": list(pool.grid.p_pct), "pa_deg": list(pool.grid.pa_deg)},
        "pool": {"weak": len(weak), "polarized": len(polarized)},
        **{k: v for k, v in ranked.items() if k != "confirmed"},
        "triplets_before_visibility": ranked["triplets"],
        "confirmed": len(ranked["confirmed"]),
        "realizations": request.realizations,
        "seed": request.seed,
        "suggestions": ranked["confirmed"][: request.top],
        "all_confirmed": ranked["confirmed"],
        "builtin": _plan_builtin(uow, request, band, convention),
        "total_seconds": time.perf_counter() - clock,
    }
