"""The pp-versus-time figure of a plan in observing time."""

from __future__ import annotations

from typing import Any

import numpy as np

from polstd.plots.common import figure_and_axes


def time_curve_figure(plan: dict[str, Any], ax=None):
    """The budget (pp) against the calibration's total time (h) along the plan's curve, the marked levels,
    the floor and the chosen point.

    Parameters
    ----------
    plan
        A plan's JSON (``polstd plan run --json``) with its ``time`` object.
    ax
        Axes to draw on (a new figure when None).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    time = plan["time"]
    figure, (axes,) = figure_and_axes(ax, figsize=(7.5, 4.5))
    hours = np.array([p["total_s"] for p in time["curve"]]) / 3600.0
    budget = np.array([p["budget_pp"] for p in time["curve"]])
    axes.plot(hours, budget, "o-", ms=3, label=f"curve (N = {time['curve_realizations']:,} per point)")
    axes.axhline(time["floor_pp"], color="0.4", linestyle=":", label=f"floor {time['floor_pp']:.2f} pp")
    for label, seconds in time["marks_s"].items():
        if seconds is not None:
            axes.axvline(seconds / 3600.0, color="0.75", linewidth=0.8)
            axes.text(
                seconds / 3600.0, axes.get_ylim()[1], f" {label}", rotation=90, va="top", fontsize="x-small"
            )
    axes.plot(
        [time["total_h"]], [time["budget_pp"]], "r*", ms=12, label=f"chosen: {time['budget_pp']:.2f} pp"
    )
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xlabel("total calibration time [h] (exposures and overheads)")
    axes.set_ylabel("LPF error budget [pp]")
    axes.set_title(f"Set {plan['set']}, Band {plan['band']}: budget against time", fontsize="medium")
    axes.legend(fontsize="small")
    return figure
