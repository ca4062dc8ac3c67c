"""Rolls of a calibrator set on real dates: each member's allowed roll range per date, and cond(X).

A member observed on date d has the nominal roll φ_nom(d) (:func:`polstd.observing.roman.nominal_roll_deg`)
and is observed at φ_nom ∓ 15°.  When the members are observed on dates of their
own, their instrument-frame PAs rotate differently and the date choice changes
cond(X), which a single shared roll cannot (a roll is a rotation of X's Q, U rows).
cond(X) is a *diagnostic* of the geometry, not the budget's objective.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any

import numpy as np

from polstd.errors import InputError
from polstd.observing.periods import daily_times, date_range, day_of
from polstd.observing.roman import (
    ROLL_HALF_RANGE_DEG,
    SUN_ANGLE_RANGE_DEG,
    nominal_roll_deg,
    roman_windows,
    sun_angle_deg,
    sun_vectors,
)
from polstd.observing.targets import SkyTarget
from polstd.polarimetry.stokes import calibration_matrix
from polstd.sky import unit_vectors
from polstd.times import parse_date

#: Candidate dates whose nominal rolls agree modulo 180° to this are one candidate of a plan.
ROLL_BIN_DEG = 2.0
#: A date of a plan's window has nominal rolls within this of the planned ones (modulo 180°).
WINDOW_TOLERANCE_DEG = 2.0


@dataclass(frozen=True)
class MemberCalendar:
    """One member over the period: its visible dates and its nominal roll on each (degrees)."""

    name: str
    dates: tuple[dt.date, ...]
    nominal_deg: np.ndarray

    def __post_init__(self):
        if len(self.dates) != len(self.nominal_deg):
            raise ValueError("one nominal roll per date")
        if not self.dates:
            raise InputError(f"Roman cannot observe {self.name} in the period", field="start")

    def candidates(self) -> np.ndarray:
        """Indices of the candidate dates: the earliest of each bin of nominal roll modulo 180°."""
        bins = np.floor(np.mod(self.nominal_deg, 180.0) / ROLL_BIN_DEG).astype(int)
        _, first = np.unique(bins, return_index=True)
        return np.sort(first)

    def rolls(self, index: int, half_separation_deg: float = ROLL_HALF_RANGE_DEG) -> tuple[float, float]:
        """The two rolls of an observation on date ``index``, symmetric about its nominal roll (by default
        the ends of the allowed range)."""
        phi = float(self.nominal_deg[index])
        return (phi - half_separation_deg, phi + half_separation_deg)

    def windows(
        self, index: int, half_separation_deg: float = ROLL_HALF_RANGE_DEG
    ) -> list[tuple[dt.date, dt.date]]:
        """The date ranges on which both rolls of that observation are inside the allowed range (modulo
        180°: the same instrument-frame angles), to :data:`WINDOW_TOLERANCE_DEG` at least; consecutive days
        joined."""
        planned = float(self.nominal_deg[index])
        tolerance = max(ROLL_HALF_RANGE_DEG - half_separation_deg, WINDOW_TOLERANCE_DEG)
        close = np.abs((self.nominal_deg - planned + 90.0) % 180.0 - 90.0) <= tolerance
        out: list[tuple[dt.date, dt.date]] = []
        for k in np.flatnonzero(close):
            day = self.dates[int(k)]
            if out and (day - out[-1][1]).days == 1:
                out[-1] = (out[-1][0], day)
            else:
                out.append((day, day))
        return out


def member_calendars(
    targets: list[SkyTarget],
    start: str | dt.date | None = None,
    end: str | dt.date | None = None,
    axis_offset_deg: float = 0.0,
) -> list[MemberCalendar]:
    """Each target's visible dates in the period (daily, 0 h UTC) and its nominal roll on each."""
    first, last = date_range(start, end)
    times = daily_times(first, last)
    suns = sun_vectors(times)
    ra, dec = [t.ra for t in targets], [t.dec for t in targets]
    visible = roman_windows(ra, dec, times.jd, suns).visible
    nominal = nominal_roll_deg(ra, dec, suns, axis_offset_deg)
    return [
        MemberCalendar(
            target.name,
            tuple(day_of(first, int(d)) for d in np.flatnonzero(visible[k])),
            np.asarray(nominal[k][visible[k]], dtype=float),
        )
        for k, target in enumerate(targets)
    ]


def worst_condition(p_frac: np.ndarray, pa_deg: np.ndarray, roll_weak, roll_2, roll_3) -> np.ndarray:
    """Worst cond(X_r) over the rolls r (first axis of each roll array), vectorized over the other axes."""
    worst = None
    for r in range(len(roll_weak)):
        phi = np.stack([roll_weak[r], roll_2[r], roll_3[r]], axis=-1)  # (..., 3)
        two = np.deg2rad(2 * (pa_deg - phi))
        x = np.zeros(phi.shape[:-1] + (3, 3))
        x[..., 0, :] = 1.0
        x[..., 1, :] = p_frac * np.cos(two)
        x[..., 2, :] = p_frac * np.sin(two)
        c = np.linalg.cond(x)
        worst = c if worst is None else np.maximum(worst, c)
    return np.asarray(worst)


@dataclass(frozen=True)
class RollTable:
    """Per date, each member's visibility and allowed rolls and cond(X) for all three that day; the searches."""

    set_name: str
    band: str
    first: dt.date
    axis_offset_deg: float
    names: tuple[str, ...]
    visible: np.ndarray  # (3, days)
    nominal: np.ndarray  # (3, days)
    same_day_condition: np.ndarray  # (days,)
    best_same_day: dict[str, Any] | None
    best_separate_days: dict[str, Any] | None
    shared_roll_condition: float
    #: The catalog's instrument convention the table was made under (the cond(X) values use θ' = θ − φ).
    convention: dict[str, Any] | None = None

    @property
    def last(self) -> dt.date:
        return day_of(self.first, self.visible.shape[1] - 1)

    def date_rows(self) -> list[dict[str, Any]]:
        half = ROLL_HALF_RANGE_DEG
        visible_all = np.asarray(self.visible.all(axis=0))
        return [
            {
                "date": day_of(self.first, d).isoformat(),
                "members": [
                    {
                        "star": name,
                        "visible": bool(self.visible[k, d]),
                        "nominal_roll_deg": float(self.nominal[k, d]),
                        "allowed_roll_deg": [
                            float(self.nominal[k, d] - half),
                            float(self.nominal[k, d] + half),
                        ],
                    }
                    for k, name in enumerate(self.names)
                ],
                "all_visible": bool(visible_all[d]),
                "condition_number_same_day": float(self.same_day_condition[d]),
            }
            for d in range(self.visible.shape[1])
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "set": self.set_name,
            "band": int(self.band),
            "start": self.first.isoformat(),
            "end": self.last.isoformat(),
            "axis_offset_deg": self.axis_offset_deg,
            "objective": "cond (a diagnostic of the geometry; the budget is the objective of 'polstd plan')",
            "sign": "minus",
            "convention": self.convention,
            "dates": self.date_rows(),
            "best_same_day": self.best_same_day,
            "best_separate_days": self.best_separate_days,
            "condition_number_shared_roll": self.shared_roll_condition,
        }


def _best_separate_days(
    first: dt.date, visible: np.ndarray, rolls: np.ndarray, p: np.ndarray, pa: np.ndarray
) -> dict[str, Any] | None:
    """One date per member: the weak star (reconstructed as unpolarized, its roll does not matter) takes its
    first visible day; the two polarized stars are searched over all pairs of visible days."""
    days2, days3 = np.flatnonzero(visible[1]), np.flatnonzero(visible[2])
    weak_days = np.flatnonzero(visible[0])
    if not (days2.size and days3.size and weak_days.size):
        return None
    w = weak_days[0]
    r2 = rolls[:, 1, days2][:, :, None] * np.ones((1, 1, days3.size))
    r3 = rolls[:, 2, days3][:, None, :] * np.ones((1, days2.size, 1))
    rw = np.broadcast_to(rolls[:, 0, w][:, None, None], r2.shape)
    grid = worst_condition(p, pa, rw, r2, r3)
    i, j = np.unravel_index(np.argmin(grid), grid.shape)
    best_days = [int(w), int(days2[i]), int(days3[j])]
    return {
        "dates": [day_of(first, d).isoformat() for d in best_days],
        "condition_number": float(grid[i, j]),
        "member_rolls_deg": [
            [float(rolls[r, k, best_days[k]]) for r in range(rolls.shape[0])] for k in range(3)
        ],
    }


def roll_table(
    targets: list[SkyTarget],
    p_frac: np.ndarray,
    pa_deg: np.ndarray,
    *,
    set_name: str,
    band: str,
    start: str | dt.date | None = None,
    end: str | dt.date | None = None,
    axis_offset_deg: float = 0.0,
) -> RollTable:
    """The roll table of a set's three members (``p_frac`` as adopted in X, ``pa_deg`` their PAs)."""
    first, last = date_range(start, end)
    times = daily_times(first, last)
    suns = sun_vectors(times)
    ra, dec = [t.ra for t in targets], [t.dec for t in targets]
    windows = roman_windows(ra, dec, times.jd, suns)
    nominal = nominal_roll_deg(ra, dec, suns, axis_offset_deg)  # (3, days)
    rolls = np.stack([nominal - ROLL_HALF_RANGE_DEG, nominal + ROLL_HALF_RANGE_DEG])  # (2, 3, days)
    same_day = worst_condition(p_frac, pa_deg, rolls[:, 0], rolls[:, 1], rolls[:, 2])
    visible_all = windows.visible.all(axis=0)
    best_same = None
    if visible_all.any():
        d = int(np.flatnonzero(visible_all)[np.argmin(same_day[visible_all])])
        best_same = {"date": day_of(first, d).isoformat(), "condition_number": float(same_day[d])}
    shared = calibration_matrix(p_frac, pa_deg, 0.0)
    return RollTable(
        set_name,
        str(band),
        first,
        axis_offset_deg,
        tuple(t.name for t in targets),
        windows.visible,
        nominal,
        same_day,
        best_same,
        _best_separate_days(first, windows.visible, rolls, p_frac, pa_deg),
        float(np.linalg.cond(shared)),
    )


def member_rolls_on_dates(
    targets: list[SkyTarget],
    dates: list[str | dt.date],
    offsets_deg: tuple[float, ...],
    axis_offset_deg: float = 0.0,
) -> tuple[tuple[float, ...], ...]:
    """φ_k,r = nominal roll of member k on its date + offset r, then the target at the offsets about 0°.

    One date for all, or one per member; a member that Roman cannot observe on its date is refused.
    """
    from astropy.time import Time

    if len(dates) == 1:
        dates = list(dates) * 3
    if len(dates) != 3:
        raise InputError(f"give one date, or one per member (3), got {len(dates)}", field="member_dates")
    parsed = [parse_date(d, field="member_dates") for d in dates]
    suns = sun_vectors(Time([d.isoformat() for d in parsed], scale="utc"))
    rolls = []
    lo, hi = SUN_ANGLE_RANGE_DEG
    for k, (target, when) in enumerate(zip(targets, parsed, strict=True)):
        angle = float(sun_angle_deg(unit_vectors(target.ra, target.dec)[None], suns[k : k + 1])[0, 0])
        if not lo <= angle <= hi:
            raise InputError(
                f"Roman cannot observe {target.name} on {when}: Sun angle {angle:.1f}° is outside "
                f"{lo:g}°-{hi:g}°",
                field="member_dates",
            )
        nominal = float(nominal_roll_deg(target.ra, target.dec, suns[k : k + 1], axis_offset_deg)[0])
        rolls.append(tuple(nominal + o for o in offsets_deg))
    rolls.append(tuple(float(o) for o in offsets_deg))  # the target: its rolls about its own nominal (0°)
    return tuple(rolls)
