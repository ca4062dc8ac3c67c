"""Roman visibility of a list of targets over a date range, as a typed result (pure)."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from polstd.observing.periods import daily_times, date_range
from polstd.observing.roman import (
    SUN_ANGLE_RANGE_DEG,
    RomanWindows,
    nominal_roll_deg,
    roman_windows,
    sun_vectors,
)
from polstd.observing.targets import SkyTarget
from polstd.times import iso_jd


@dataclass(frozen=True)
class TargetWindows:
    """When Roman can observe one target: its windows (Julian dates, UTC) and the fraction of days."""

    star: str
    cvz: bool
    windows_jd: tuple[tuple[float, float], ...]
    fraction_visible: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "star": self.star,
            "cvz": self.cvz,
            "windows": [[iso_jd(a), iso_jd(b)] for a, b in self.windows_jd],
            "fraction_visible": self.fraction_visible,
        }


@dataclass(frozen=True)
class RomanVisibility:
    """Roman windows of targets, with the daily grid they come from (for figures)."""

    start: dt.date
    end: dt.date
    targets: tuple[TargetWindows, ...]
    jd: np.ndarray = field(repr=False)
    sun_angle_deg: np.ndarray = field(repr=False)
    nominal_roll_deg: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``polstd visibility --observatory roman``; times ISO 8601 UTC with ``Z``."""
        return {
            "observatory": "roman",
            "start": self.start.isoformat(),
            "end": self.end.isoformat(),
            "sun_angle_range_deg": list(SUN_ANGLE_RANGE_DEG),
            "stars": [t.to_dict() for t in self.targets],
        }


#: Targets per task when the windows are computed on a cluster (``executor``).
TARGETS_PER_TASK = 2000


@dataclass(frozen=True)
class WindowsTask:
    """The windows of some targets on a date grid (picklable: runs on a Dask worker)."""

    ra_deg: np.ndarray
    dec_deg: np.ndarray
    jd: np.ndarray
    suns: np.ndarray


def windows_task(task: WindowsTask) -> RomanWindows:
    return roman_windows(task.ra_deg, task.dec_deg, task.jd, task.suns)


def distributed_windows(ra_deg, dec_deg, jd: np.ndarray, suns: np.ndarray, executor) -> RomanWindows:
    """:func:`polstd.observing.roman.roman_windows` in tasks of :data:`TARGETS_PER_TASK` targets on the
    executor (each target's windows are its own: the same result as in one piece)."""
    ra, dec = np.asarray(ra_deg, dtype=float).ravel(), np.asarray(dec_deg, dtype=float).ravel()
    tasks = [
        WindowsTask(ra[k : k + TARGETS_PER_TASK], dec[k : k + TARGETS_PER_TASK], jd, suns)
        for k in range(0, ra.size, TARGETS_PER_TASK)
    ]
    parts = list(executor.map_ordered(windows_task, tasks))
    if not parts:
        return roman_windows(ra, dec, jd, suns)
    return RomanWindows(
        jd,
        np.vstack([p.sun_angle for p in parts]),
        np.vstack([p.visible for p in parts]),
        [w for p in parts for w in p.windows],
    )


def roman_visibility(
    targets: list[SkyTarget],
    start: str | dt.date | None = None,
    end: str | dt.date | None = None,
    *,
    executor=None,
) -> RomanVisibility:
    """Sun-angle windows of every target over the range (default: the CGI period), daily grid, refined edges;
    on a cluster with ``executor`` (:mod:`polstd.execution`), in tasks of targets, with the same result."""
    first, last = date_range(start, end)
    times = daily_times(first, last)
    suns = sun_vectors(times)
    ra, dec = [t.ra for t in targets], [t.dec for t in targets]
    if executor is None:
        result = roman_windows(ra, dec, times.jd, suns)
    else:
        result = distributed_windows(ra, dec, times.jd, suns, executor)
    rows = tuple(
        TargetWindows(
            t.name, bool(result.cvz[i]), tuple(result.windows[i]), float(result.fraction_visible[i])
        )
        for i, t in enumerate(targets)
    )
    return RomanVisibility(first, last, rows, times.jd, result.sun_angle, nominal_roll_deg(ra, dec, suns))
