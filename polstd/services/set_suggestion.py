"""The ``polstd set suggest`` use case: the best calibrator triplets of a candidate pool.

The pool: a saved selection (or every star) whose members meet the scenario's
brightness criteria and have a prediction in the band, weak or polarized by
that prediction (:mod:`polstd.criteria`).  The ranking is the core's
(:mod:`polstd.budget.triplets`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from polstd import criteria
from polstd.budget.triplets import (
    DEFAULT_MAX_TRIPLETS,
    PoolMember,
    confirm_triplet,
    default_template,
    rank_triplets,
    suggestion_line,
)
from polstd.errors import InputError
from polstd.observing.periods import daily_times, date_range
from polstd.observing.roman import roman_windows, sun_vectors
from polstd.polarimetry.passbands import cgi_band
from polstd.polarimetry.variability import object_type_varies
from polstd.progress import StageProgress

if TYPE_CHECKING:
    from polstd.db.records import StarRecord


def candidate_pool(
    uow, scenario: str, band: str, selection: str | None
) -> list[tuple[PoolMember, StarRecord]]:
    """(member, star record) of every candidate in the scenario's sample with a class in the band."""
    with uow:
        ids = uow.selections.star_ids(selection) if selection else uow.stars.all_ids()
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
            pool.append(
                (
                    PoolMember(
                        star.name,
                        role,
                        value.p,
                        value.p_err,
                        value.pa,
                        value.pa_err,
                        tuple(star_flags),
                        len(filters.get(star.id, ())),
                    ),
                    star,
                )
            )
    return pool


def _builtin_line(uow, scenario: str, band: str, template, *, realizations: int, seed: int) -> dict | None:
    """The scenario's built-in set through the same Monte Carlo, for comparison (None if it cannot run)."""
    from polstd.services.set_values import resolve_set

    try:
        values = resolve_set(uow, scenario, band)
    except InputError:
        return None
    weak, first, second = (
        PoolMember(
            m.calibrator.name,
            m.calibrator.role,
            m.calibrator.p_pct,
            m.calibrator.p_err_pct,
            m.calibrator.pa_deg,
            m.calibrator.pa_err_deg,
        )
        for m in values.members
    )
    chosen = (weak, first, second)
    result, cond = confirm_triplet(template, chosen, realizations, seed)
    return {**suggestion_line(chosen, result, cond, None, []), "set": values.name}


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
    #: Pools with more triplets are refused before any work (see :data:`polstd.budget.triplets.DEFAULT_MAX_TRIPLETS`).
    max_triplets: int = DEFAULT_MAX_TRIPLETS


def suggest_sets(
    uow, scenario: str, band: int | str, *, progress: StageProgress | None = None, **options: Any
) -> dict[str, Any]:
    """Rank the triplets of the pool (see :mod:`polstd.budget.triplets`); ``options`` are the fields of
    :class:`SuggestionRequest`; ``progress`` is told ("confirming", triplets done, triplets to confirm)."""
    return run_suggestion(uow, SuggestionRequest(scenario, band, **options), progress)


def run_suggestion(uow, request: SuggestionRequest, progress: StageProgress | None = None) -> dict[str, Any]:
    """Run a :class:`SuggestionRequest`."""
    scenario, selection, top, confirm = request.scenario, request.selection, request.top, request.confirm
    realizations, seed = request.realizations, request.seed
    start, end = request.start, request.end
    band = request.band
    if scenario not in criteria.SCENARIO_SAMPLES:
        raise InputError(f"unknown scenario {scenario!r}: fpm or nd", field="scenario")
    if top < 1 or confirm < top:
        raise InputError("must be at least 1 and no more than the number confirmed", field="top")
    band = cgi_band(band).name
    clock = time.perf_counter()
    pool = candidate_pool(uow, scenario, band, selection)
    weak = [m for m, _ in pool if m.role == "weak"]
    polarized = [m for m, _ in pool if m.role == "polarized"]
    if not weak or len(polarized) < 2:
        raise InputError(
            f"the pool has {len(weak)} weak and {len(polarized)} polarized candidates for {scenario} in "
            f"Band {band}: at least one and two are needed",
            field="selection",
        )
    stars = {m.name: star for m, star in pool}
    first, last = date_range(start, end)
    times = daily_times(first, last)
    members = weak + polarized
    windows = roman_windows(
        [stars[m.name].ra_deg for m in members],
        [stars[m.name].dec_deg for m in members],
        times.jd,
        sun_vectors(times),
    )
    template = default_template(band)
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
        max_triplets=request.max_triplets,
    )
    if ranked["triplets"] == 0:
        raise InputError(
            "no triplet of the pool is observable by Roman on a common date in the range", field="start"
        )
    confirmed = ranked["confirmed"]
    return {
        "scenario": scenario,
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
