"""Visibility figures: Roman's Sun angle and allowed rolls, and hours per night from a ground site."""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from typing import Any

import numpy as np

from polstd.plots.common import figure_and_axes, place_legend


def _wrapped(values: np.ndarray, period: float = 360.0) -> np.ndarray:
    """Values in [0, period) with NaN inserted where they wrap, so that lines do not cross the plot."""
    wrapped = np.mod(values, period)
    jumps = np.abs(np.diff(wrapped)) > period / 2
    out = wrapped.astype(float).copy()
    out[1:][jumps] = np.nan
    return out


def roman_visibility_figure(visibility, ax=None):
    """Sun angle against date with the 54°-126° band and each star's windows shaded; below, each star's allowed
    roll band (nominal roll ± 15°, wrapped to [0°, 360°)) on the days it is visible.  ``ax``: two Axes."""
    from astropy.time import Time

    from polstd.observing.roman import ROLL_HALF_RANGE_DEG, SUN_ANGLE_RANGE_DEG

    figure, (sun_axes, roll_axes) = figure_and_axes(ax, figsize=(10.0, 6.4), nrows=2, sharex=True)
    dates = Time(visibility.jd, format="jd", scale="utc").datetime
    lo, hi = SUN_ANGLE_RANGE_DEG
    sun_axes.axhspan(lo, hi, color="0.85", label=f"allowed Sun angle {lo:g}°-{hi:g}°")
    for i, target in enumerate(visibility.targets):
        (line,) = sun_axes.plot(
            dates,
            visibility.sun_angle_deg[i],
            lw=1,
            label=f"{target.star} ({100 * target.fraction_visible:.0f} % of days)",
        )
        for start, end in target.windows_jd:
            sun_axes.axvspan(
                *Time([start, end], format="jd", scale="utc").datetime, color=line.get_color(), alpha=0.06
            )
        visible = (visibility.sun_angle_deg[i] >= lo) & (visibility.sun_angle_deg[i] <= hi)
        for offset in (-ROLL_HALF_RANGE_DEG, ROLL_HALF_RANGE_DEG):
            roll_axes.plot(
                dates,
                np.where(visible, _wrapped(visibility.nominal_roll_deg[i] + offset), np.nan),
                color=line.get_color(),
                lw=0.8,
            )
    sun_axes.set_ylabel("Sun angle [deg]")
    sun_axes.set_ylim(0, 180)
    place_legend(sun_axes, len(visibility.targets) + 1)
    roll_axes.set_ylabel(f"allowed roll φ [deg]\n(Sun PA ± {ROLL_HALF_RANGE_DEG:g}°)")
    roll_axes.set_ylim(0, 360)
    roll_axes.set_xlabel("date (UTC)")
    sun_axes.set_title(f"Roman visibility {visibility.start} to {visibility.end} (windows shaded)")
    return figure


def ground_hours_figure(data: dict[str, Any], ax=None, *, observed_nights: Sequence[str] = ()):
    """Hours observable per night against date, runs of nights with ≥ 1 h shaded; ``observed_nights`` (ISO
    local dates, e.g. the star's ingested HONIR nights) drawn as a strip of ticks along the bottom."""
    figure, (axes,) = figure_and_axes(ax, figsize=(10.0, 3.6))
    if observed_nights:
        dates = sorted(dt.date.fromisoformat(n) for n in observed_nights)
        axes.plot(
            dates, [0.0] * len(dates), "|", color="black", ms=14, mew=2, label="observed (HONIR nights)"
        )
    for star in data["stars"]:
        nights = [dt.date.fromisoformat(d) for d in star["hours_per_night"]]
        axes.plot(nights, list(star["hours_per_night"].values()), lw=1, label=star["star"])
        for start, end in star["windows"]:
            axes.axvspan(
                dt.date.fromisoformat(start), dt.date.fromisoformat(end), color="tab:green", alpha=0.05
            )
    # Hours are ≥ 0: the axis starts at 0 (room below it only for the strip of observed nights), and reaches
    # 1 h when a star is never up at night (all zeros).
    axes.set_ylim(-0.6 if observed_nights else 0.0, max(axes.get_ylim()[1], 1.0))
    axes.set_ylabel("hours observable per night")
    axes.set_xlabel("night (local date at its start)")
    axes.set_title(
        f"{data['observatory']}: altitude ≥ {data['constraints']['min_altitude_deg']:.0f}°, "
        f"astronomical night, Moon ≥ {data['constraints']['min_moon_separation_deg']:.0f}°"
    )
    place_legend(axes, len(data["stars"]) + bool(observed_nights))
    return figure
