"""A HONIR night: the exposure model, the ranking of candidates by need, and astroplan's PriorityScheduler.

Exposure model: per frame 30 s × 10^(0.4 (V − 10)) within 5-300 s (V = 12
when unknown); per band 3 sets × 4 frames, each with 15 s of readout and
half-wave-plate rotation, plus 60 s per filter change; 120 s acquisition per
star.  Priority 1 is the neediest star: fewest of V, R, I measured, then the
largest Band 1 uncertainty.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from polstd.errors import InputError
from polstd.honir.reduction import HONIR_BANDS
from polstd.observing.ground import Site, observability_grid, utc_offset_hours
from polstd.offline import offline_astropy
from polstd.times import iso_utc

FRAME_REFERENCE_S, REFERENCE_V, FRAME_LIMITS_S = 30.0, 10.0, (5.0, 300.0)
FRAME_OVERHEAD_S, FILTER_CHANGE_S, ACQUISITION_S, FRAMES_PER_BAND = 15.0, 60.0, 120.0, 12
DEFAULT_V = 12.0
#: Scheduler constraints (as for the visibility grid) and its resolution.
MIN_ALTITUDE_DEG, MIN_MOON_SEPARATION_DEG, SLEW_DEG_PER_S, RESOLUTION_MIN = 30.0, 30.0, 1.0, 5.0
#: A candidate needs this many of the night's 49 grid points (≈ 1 h of a 12 h night) to be scheduled.
MIN_OBSERVABLE_SAMPLES = 4


def frame_exposure_s(v_mag: float | None) -> float:
    """Exposure time per frame (s) for a star of magnitude V (12 when unknown)."""
    v = DEFAULT_V if v_mag is None else v_mag
    return float(np.clip(FRAME_REFERENCE_S * 10 ** (0.4 * (v - REFERENCE_V)), *FRAME_LIMITS_S))


def band_block_s(v_mag: float | None) -> float:
    """Time for one band of one star: 3 sets × 4 frames plus overheads and a filter change."""
    return FRAMES_PER_BAND * (frame_exposure_s(v_mag) + FRAME_OVERHEAD_S) + FILTER_CHANGE_S


def exposure_model() -> dict[str, Any]:
    """The model's constants, for the plan's record."""
    return {
        "frame_reference_s": FRAME_REFERENCE_S,
        "reference_v": REFERENCE_V,
        "frame_limits_s": list(FRAME_LIMITS_S),
        "frame_overhead_s": FRAME_OVERHEAD_S,
        "filter_change_s": FILTER_CHANGE_S,
        "acquisition_s": ACQUISITION_S,
        "frames_per_band": FRAMES_PER_BAND,
    }


@dataclass(frozen=True)
class PlanCandidate:
    """A star to schedule and why (percent, magnitudes)."""

    name: str
    ra: float
    dec: float
    v_mag: float | None
    bands_measured: int
    b1_error: float
    missing_bands: tuple[str, ...]

    @property
    def needs_observation(self) -> bool:
        return bool(self.missing_bands) or self.b1_error > 0


def candidate(
    name: str, ra: float, dec: float, *, v_mag: float | None, measured_filters, b1_error: float | None
) -> PlanCandidate:
    """A :class:`PlanCandidate` from a star's measured filters (``V``, ``HONIR_R``, ...) and its B1 σ."""
    bands = {f.replace("HONIR_", "") for f in measured_filters} & set(HONIR_BANDS)
    return PlanCandidate(
        name,
        ra,
        dec,
        v_mag,
        len(bands),
        float("inf") if b1_error is None else float(b1_error),
        tuple(b for b in HONIR_BANDS if b not in bands),
    )


def rank_by_need(candidates: list[PlanCandidate]) -> list[PlanCandidate]:
    """Fewest HONIR bands measured first, then the largest Band 1 uncertainty, then the name."""
    return sorted(candidates, key=lambda c: (c.bands_measured, -c.b1_error, c.name))


def night_limits(where: Site, date: dt.date):
    """Astronomical dusk and dawn (astropy Time, UTC) of the night that starts on the local ``date``."""
    from astroplan import Observer
    from astropy.time import Time

    observer = Observer(location=where.location, name=where.name, timezone=where.timezone)
    offset = utc_offset_hours(where.timezone, date)
    noon = Time(dt.datetime.combine(date, dt.time(12)) - dt.timedelta(hours=offset), scale="utc")
    dusk = observer.twilight_evening_astronomical(noon, which="next")
    dawn = observer.twilight_morning_astronomical(dusk, which="next")
    if dusk.masked or dawn.masked:
        raise InputError(f"no astronomical night at {where.name} on {date}", field="night")
    return observer, dusk, dawn


def _blocks(tonight: list[PlanCandidate]):
    from astroplan import FixedTarget, ObservingBlock
    from astropy import units as u
    from astropy.coordinates import SkyCoord

    blocks = []
    for rank, c in enumerate(tonight, start=1):
        target = FixedTarget(SkyCoord(c.ra * u.deg, c.dec * u.deg), name=c.name)
        bands = c.missing_bands or HONIR_BANDS
        duration = ACQUISITION_S + len(bands) * band_block_s(c.v_mag)
        blocks.append(ObservingBlock(target, duration * u.s, rank, configuration={"bands": "".join(bands)}))
    return blocks


def _slot_rows(schedule, tonight: list[PlanCandidate]) -> list[dict[str, Any]]:
    from astropy import units as u

    by_name = {c.name: c for c in tonight}
    rows = []
    for slot in schedule.slots:
        block = slot.block
        if block is None or not hasattr(block, "target"):
            continue
        c = by_name[block.target.name]
        rows.append(
            {
                "star": c.name,
                "start": iso_utc(slot.start.to_datetime(timezone=dt.UTC), "minutes"),
                "end": iso_utc(slot.end.to_datetime(timezone=dt.UTC), "minutes"),
                "minutes": float((slot.end - slot.start).to_value(u.min)),
                "bands": block.configuration["bands"],
                "priority": int(block.priority),
                "frame_exposure_s": frame_exposure_s(c.v_mag),
                "V": c.v_mag,
                "bands_measured": c.bands_measured,
                "b1_error": None if np.isinf(c.b1_error) else c.b1_error,
            }
        )
    return rows


def schedule_night(
    candidates: list[PlanCandidate],
    where: Site,
    date: dt.date,
    max_targets: int = 30,
    order: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The neediest candidates observable ≥ 1 h that night (at most ``max_targets``), scheduled between
    astronomical twilights by astroplan's PriorityScheduler (times ISO 8601 UTC); with ``order`` (star names,
    e.g. a follow-up's recommendations), the candidates in that order instead of by need."""
    from astroplan import (
        AltitudeConstraint,
        AtNightConstraint,
        MoonSeparationConstraint,
        PriorityScheduler,
        Schedule,
        Transitioner,
    )
    from astropy import units as u

    if order is not None:
        ranked = [c for name in order for c in candidates if c.name == name]
    else:
        ranked = [c for c in rank_by_need(candidates) if c.needs_observation]
    if not ranked:
        raise InputError("no candidate stars to plan (ingest or select some first)", field="selection")
    with offline_astropy():
        observer, dusk, dawn = night_limits(where, date)
        times = dusk + (dawn - dusk) * np.linspace(0, 1, 49)
        grid = observability_grid([c.ra for c in ranked], [c.dec for c in ranked], times, where)
        tonight = [
            c for c, row in zip(ranked, grid.observable, strict=True) if row.sum() >= MIN_OBSERVABLE_SAMPLES
        ][:max_targets]
        if not tonight:
            raise InputError(
                f"none of the candidates is observable for an hour on the night of {date}", field="night"
            )
        constraints = [
            AltitudeConstraint(min=MIN_ALTITUDE_DEG * u.deg),
            AtNightConstraint.twilight_astronomical(),
            MoonSeparationConstraint(min=MIN_MOON_SEPARATION_DEG * u.deg),
        ]
        scheduler = PriorityScheduler(
            constraints=constraints,
            observer=observer,
            transitioner=Transitioner(slew_rate=SLEW_DEG_PER_S * u.deg / u.s),
            time_resolution=RESOLUTION_MIN * u.min,
        )
        schedule = Schedule(dusk, dawn)
        scheduler(_blocks(tonight), schedule)
        rows = _slot_rows(schedule, tonight)
        limits = [iso_utc(t.to_datetime(timezone=dt.UTC), "minutes") for t in (dusk, dawn)]
    return {
        "observatory": where.name,
        "night": date.isoformat(),
        "dusk": limits[0],
        "dawn": limits[1],
        "candidates": len(ranked),
        "considered": len(tonight),
        "scheduled": rows,
        "exposure_model": exposure_model(),
    }
