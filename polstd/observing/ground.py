"""Ground-based observability on a time grid, vectorized over stars and times (pure numpy + astropy time).

For many stars astroplan's per-constraint evaluation (a full AltAz transform
per star and time) is slow; here the altitude comes from spherical trigonometry
with the apparent local sidereal time, and the Sun and the Moon are computed
with astropy on a coarse grid (every ``body_step_hours``, 6 h) and interpolated.
Constraints: altitude ≥ 30° (or airmass ≤ 2), astronomical twilight (Sun
altitude < −18°), Moon separation ≥ 30°.  Refraction is ignored (astroplan's
default too); the Moon is topocentric (its parallax reaches 1°).

Sites are named (``honir``: Higashi-Hiroshima Observatory, 34.3775° N,
132.7767° E, 511 m) or given as ``LAT,LON,ELEV_M``; astropy's online site
registry (``EarthLocation.of_site``) is never used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from astropy import units as u
from astropy.coordinates import EarthLocation

from polstd.errors import InputError
from polstd.execution import LocalExecutor
from polstd.offline import offline_astropy

SITES = {
    "honir": ("Higashi-Hiroshima Observatory (HONIR, Kanata 1.5-m)", 34.3775, 132.7767, 511.0, "Asia/Tokyo")
}


@dataclass(frozen=True)
class Site:
    """A ground site (degrees, metres)."""

    name: str
    latitude_deg: float
    longitude_deg: float
    elevation_m: float
    timezone: str = "UTC"

    @property
    def location(self) -> EarthLocation:
        return EarthLocation.from_geodetic(
            self.longitude_deg * u.deg, self.latitude_deg * u.deg, self.elevation_m * u.m
        )


def site(spec: str) -> Site:
    """A named site or ``LAT,LON,ELEV_M``."""
    key = spec.strip().lower()
    if key in SITES:
        name, lat, lon, elevation, timezone = SITES[key]
        return Site(name, lat, lon, elevation, timezone)
    parts = spec.split(",")
    try:
        lat, lon, elevation = (float(p) for p in parts)
    except ValueError:
        raise InputError(
            f"unknown observatory {spec!r}: roman, honir, or LAT,LON,ELEV_M", field="observatory"
        ) from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 360):
        raise InputError(f"latitude/longitude out of range: {spec!r}", field="observatory")
    return Site(f"site {lat:g},{lon:g},{elevation:g} m", lat, lon, elevation)


@dataclass(frozen=True)
class GroundConstraints:
    """Altitude (or airmass), twilight and Moon-separation limits (degrees)."""

    min_altitude_deg: float = 30.0
    max_airmass: float | None = None
    sun_max_altitude_deg: float = -18.0
    min_moon_separation_deg: float = 30.0

    @property
    def altitude_limit_deg(self) -> float:
        if self.max_airmass is not None:
            return float(np.rad2deg(np.arcsin(1.0 / self.max_airmass)))  # plane-parallel: sec z = X
        return self.min_altitude_deg


@dataclass
class ObservabilityGrid:
    """Per-star and per-time observability (n_stars, n_times) and its ingredients.

    The per-cell quantities are kept as sin(altitude) and cos(Moon separation): comparing those with the
    limits avoids an arcsin and an arccos per cell; the angles are derived on request.
    """

    jd: np.ndarray
    sin_altitude: np.ndarray
    sun_altitude_deg: np.ndarray
    cos_moon_separation: np.ndarray
    observable: np.ndarray


def _altitude(lat, dec, hour_angle):
    return np.rad2deg(
        np.arcsin(np.clip(np.sin(lat) * np.sin(dec) + np.cos(lat) * np.cos(dec) * np.cos(hour_angle), -1, 1))
    )


def observability_grid(
    ra_deg,
    dec_deg,
    times,
    where: Site,
    *,
    constraints: GroundConstraints = GroundConstraints(),
    body_step_hours: float = 6.0,
) -> ObservabilityGrid:
    """Observability of stars on the time grid ``times`` (astropy Time)."""
    import erfa
    from astropy.coordinates import get_body
    from astropy.time import Time

    lat = np.deg2rad(where.latitude_deg)
    jd = times.jd
    with offline_astropy():
        lst = times.sidereal_time("apparent", longitude=where.longitude_deg * u.deg).rad
        # Apparent places (true equator and equinox of date, to match the apparent sidereal time): one
        # bias-precession-nutation matrix at mid-grid for stars, Sun and Moon alike; over a year it changes by
        # < 1.5′ (precession 50″/yr, nutation ≤ 17″).
        middle = Time(0.5 * (jd[0] + jd[-1]), format="jd", scale="utc").tt
        to_date = erfa.pnm06a(middle.jd1, middle.jd2)
        coarse = Time(
            np.arange(jd[0] - body_step_hours / 24, jd[-1] + 2 * body_step_hours / 24, body_step_hours / 24),
            format="jd",
            scale="utc",
        )
        sun_xyz = np.asarray(get_body("sun", coarse).cartesian.xyz.value).T @ to_date.T
        moon_xyz = (
            np.asarray(get_body("moon", coarse, location=where.location).cartesian.xyz.value).T @ to_date.T
        )
    icrs = (
        np.stack(
            [
                np.cos(np.deg2rad(dec_deg)) * np.cos(np.deg2rad(ra_deg)),
                np.cos(np.deg2rad(dec_deg)) * np.sin(np.deg2rad(ra_deg)),
                np.sin(np.deg2rad(dec_deg)),
            ],
            axis=-1,
        ).reshape(-1, 3)
        @ to_date.T
    )
    ra = np.arctan2(icrs[:, 1], icrs[:, 0])[:, None]
    dec = np.arcsin(np.clip(icrs[:, 2], -1, 1))[:, None]

    def interpolate(xyz):
        v = np.stack([np.interp(jd, coarse.jd, xyz[:, i]) for i in range(3)], axis=1)
        return v / np.linalg.norm(v, axis=1, keepdims=True)

    sun_v, moon_v = interpolate(sun_xyz), interpolate(moon_xyz)
    # sin(alt) = sin φ sin δ + cos φ cos δ cos(LST − α), with cos(LST − α) expanded into outer products.
    sin_altitude = np.sin(lat) * np.sin(dec) + (np.cos(lat) * np.cos(dec)) * (
        np.cos(ra) * np.cos(lst)[None, :] + np.sin(ra) * np.sin(lst)[None, :]
    )
    sun_ra, sun_dec = np.arctan2(sun_v[:, 1], sun_v[:, 0]), np.arcsin(sun_v[:, 2])
    sun_altitude = _altitude(lat, sun_dec, lst - sun_ra)
    star_v = np.concatenate([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], axis=1)
    cos_moon = star_v @ moon_v.T
    observable = (
        (sin_altitude >= np.sin(np.deg2rad(constraints.altitude_limit_deg)))
        & (sun_altitude < constraints.sun_max_altitude_deg)[None, :]
        & (cos_moon <= np.cos(np.deg2rad(constraints.min_moon_separation_deg)))
    )
    return ObservabilityGrid(jd, sin_altitude, sun_altitude, cos_moon, observable)


def nightly_hours(
    grid: ObservabilityGrid, step_hours: float, utc_offset_hours: float
) -> tuple[np.ndarray, np.ndarray]:
    """Hours observable per star and night; a night is labelled by the JD number of the local noon it starts at.

    (JD days begin at 12:00 UT, so JD + offset/24 begins its days at local noon.)
    """
    local_day = np.floor(grid.jd + utc_offset_hours / 24.0).astype(int)
    nights, index = np.unique(local_day, return_inverse=True)
    hours = np.zeros((grid.observable.shape[0], nights.size))
    np.add.at(hours.T, index, grid.observable.T * step_hours)
    return nights, hours


# ---- hours per night over a date range ------------------------------------------------------------------

#: The ground grid's step and the hours a night needs to count as observable.
STEP_HOURS = 0.5
MIN_HOURS = 1.0
#: Stars evaluated at once (bounded memory: stars × 30-min steps of the range).
STAR_CHUNK = 200


def utc_offset_hours(timezone: str, when) -> float:
    """The site's UTC offset (hours) at local noon of ``when``."""
    import datetime as dt
    from zoneinfo import ZoneInfo

    offset = dt.datetime.combine(when, dt.time(12), ZoneInfo(timezone)).utcoffset()
    return offset.total_seconds() / 3600.0 if offset else 0.0


def _runs(dates, ok) -> list[list[str]]:
    """Runs of consecutive nights with ``ok`` (first and last night, ISO dates)."""
    import datetime as dt

    windows, run_start = [], None
    for d, flag in zip(dates, ok, strict=True):
        if flag and run_start is None:
            run_start = d
        if not flag and run_start is not None:
            windows.append([run_start.isoformat(), (d - dt.timedelta(days=1)).isoformat()])
            run_start = None
    if run_start is not None:
        windows.append([run_start.isoformat(), dates[-1].isoformat()])
    return windows


def _star_summary(name: str, dates, hours: np.ndarray) -> dict:
    ok = hours >= MIN_HOURS
    months: dict[str, list[float]] = {}
    for d, h in zip(dates, hours, strict=True):
        months.setdefault(f"{d.year}-{d.month:02d}", []).append(float(h))
    return {
        "star": name,
        "cvz": False,
        "windows": _runs(dates, ok),
        "fraction_visible": float(ok.mean()) if ok.size else 0.0,
        "mean_hours": float(hours.mean()) if ok.size else 0.0,
        "hours_per_night": {d.isoformat(): float(h) for d, h in zip(dates, hours, strict=True)},
        "months_observable": [m for m, h in months.items() if np.mean(h) >= MIN_HOURS],
    }


@dataclass(frozen=True)
class HoursTask:
    """Nightly hours of some targets (picklable: runs on a Dask worker)."""

    ra_deg: list
    dec_deg: list
    times: object
    where: Site
    constraints: GroundConstraints
    utc_offset_h: float


def hours_task(task: HoursTask):
    """(nights, hours per target and night) of a task's targets."""
    grid = observability_grid(task.ra_deg, task.dec_deg, task.times, task.where, constraints=task.constraints)
    return nightly_hours(grid, STEP_HOURS, task.utc_offset_h)


def ground_visibility(
    targets, where: Site, first, last, constraints: GroundConstraints = GroundConstraints(), *, executor=None
) -> dict:
    """Hours observable per night (local date at the night's start), the observable months and the runs of
    nights with ≥ 1 h, for each target between two dates (a JSON-ready dict); ``executor`` runs the targets'
    chunks (:mod:`polstd.execution`: here, or on a Dask cluster), with the same result."""
    import datetime as dt

    from astropy.time import Time

    offset = utc_offset_hours(where.timezone, first)
    begin = Time(dt.datetime.combine(first, dt.time(12)) - dt.timedelta(hours=offset), scale="utc")
    times = begin + np.arange(0, (last - first).days * 24 / STEP_HOURS) * STEP_HOURS * u.hour
    tasks = [
        HoursTask(
            [s.ra for s in targets[k : k + STAR_CHUNK]],
            [s.dec for s in targets[k : k + STAR_CHUNK]],
            times,
            where,
            constraints,
            offset,
        )
        for k in range(0, len(targets), STAR_CHUNK)
    ]
    runner = executor if executor is not None else LocalExecutor()
    parts = list(runner.map_ordered(hours_task, tasks))
    nights = parts[-1][0] if parts else np.zeros(0)  # every chunk has the same nights
    hours = [chunk_hours for _, chunk_hours in parts]
    hours_array = np.vstack(hours) if hours else np.zeros((0, 0))
    dates = [Time(n, format="jd").datetime.date() for n in nights] if targets else []
    return {
        "observatory": where.name,
        "start": first.isoformat(),
        "end": last.isoformat(),
        "constraints": {
            "min_altitude_deg": constraints.altitude_limit_deg,
            "sun_max_altitude_deg": constraints.sun_max_altitude_deg,
            "min_moon_separation_deg": constraints.min_moon_separation_deg,
        },
        "stars": [_star_summary(t.name, dates, hours_array[i]) for i, t in enumerate(targets)],
    }
