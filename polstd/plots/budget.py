"""The budget figure: each term's LPF RMSE, the joint total and the quadrature sum."""

from __future__ import annotations

from typing import Any

import numpy as np

from polstd.budget.report import term_label
from polstd.plots.common import figure_and_axes

#: A linear axis cannot show terms that differ by more than this ratio (or heavy-tailed ones): log axis.
LOG_AXIS_RATIO = 30.0


def _needs_log_axis(rows: list[dict[str, Any]]) -> bool:
    values = np.array([r["rmse_pp"] for r in rows if r.get("rmse_pp")], dtype=float)
    heavy = any((r.get("fraction_beyond_5pp") or 0) > 0.01 for r in rows)
    return heavy or (values.size > 0 and values.max() / max(values.min(), 1e-12) > LOG_AXIS_RATIO)


def _unconverged(row: dict[str, Any]) -> bool:
    se, rmse = row.get("rmse_se_pp") or 0.0, row.get("rmse_pp") or 0.0
    return rmse > 0 and se > 0.1 * rmse


def budget_figure(report: dict[str, Any], ax=None):
    """Horizontal bars of the per-term RMSE (pp) and the joint total, bias marked; a log axis when a line is
    heavy-tailed or the lines span more than a factor 30; "not converged" written on unstable RMSEs."""
    rows = [*report["terms"], {**report["total"], "term": "total"}]
    labels = [term_label(t) for t in report["terms"]] + ["Total (joint)"]
    figure, (axes,) = figure_and_axes(
        ax, figsize=(10.5, 0.36 * len(rows) + 1.8)
    )  # room for the legend beside
    positions = np.arange(len(rows))[::-1]
    values = np.array([r["rmse_pp"] or 0.0 for r in rows])
    errors = np.array([r.get("rmse_se_pp") or 0.0 for r in rows])
    colors = ["tab:blue"] * len(report["terms"]) + ["tab:red"]
    axes.barh(positions, values, xerr=errors, color=colors, label="RMSE ± Monte Carlo s.e.")
    bias = np.abs([r.get("bias_pp") or 0.0 for r in rows])
    axes.plot(np.where(bias > 0, bias, np.nan), positions, "k|", ms=12, mew=2, label="|bias|")
    log = _needs_log_axis(rows)
    if log:
        axes.set_xscale("log")
    for y, row, value in zip(positions, rows, values, strict=True):
        if _unconverged(row):
            axes.text(value, y, "  not converged", va="center", fontsize="small", color="tab:red")
    # room on the right for the error bars and the "not converged" labels, inside the frame
    reach = float(np.max(values + errors)) if len(values) else 1.0
    axes.set_xlim(right=reach * (12.0 if log else 1.6))
    if report.get("quadrature_sum_pp") is not None:
        axes.axvline(
            report["quadrature_sum_pp"],
            color="0.3",
            linestyle="--",
            label=f"quadrature sum of terms {report['quadrature_sum_pp']:.2f} pp",
        )
    # beside the axes, not over the bars (the total's is the lowest, where a legend inside would sit)
    axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    axes.set_yticks(positions, labels)
    axes.set_xlabel(
        "LPF RMSE [percentage points]" + (" (log scale: heavy-tailed or wide-ranging lines)" if log else "")
    )
    axes.set_title(
        f"polstd budget: set {report['set']}, Band {report['band']}, N = {report['realizations']:,}, "
        f"seed {report['seed']}"
    )
    return figure


def budget_grid_figure(report: dict[str, Any], ax=None):
    """The joint RMSE (pp, with its Monte Carlo s.e.) against the target PA, one line per target LPF, with
    the mean over the grid and the worst point marked: the budget of a grid report (``targets``)."""
    figure, (axes,) = figure_and_axes(ax, figsize=(8.0, 4.2))
    by_p: dict[float, list[dict[str, Any]]] = {}
    for point in report["targets"]:
        by_p.setdefault(point["config"]["target_p_pct"], []).append(point)
    for p, points in by_p.items():
        pa = [pt["config"]["target_pa_deg"] for pt in points]
        rmse = [pt["total"]["rmse_pp"] or np.nan for pt in points]
        se = [pt["total"].get("rmse_se_pp") or 0.0 for pt in points]
        axes.errorbar(pa, rmse, yerr=se, marker="o", capsize=2, label=f"target p = {p:g} %")
    summary = report["summary"]
    if summary.get("mean_rmse_pp") is not None:
        axes.axhline(summary["mean_rmse_pp"], color="0.3", linestyle="--", label="mean over the grid")
    if summary.get("worst_rmse_pp") is not None:
        axes.plot(summary["worst_target_pa_deg"], summary["worst_rmse_pp"], "rx", ms=12, mew=2, label="worst")
    axes.set_xlabel("target PA [deg east of north]")
    axes.set_ylabel("total LPF RMSE [percentage points]")
    axes.set_xlim(-5, 180)
    axes.legend(fontsize="small")
    axes.set_title(
        f"polstd budget over target PAs: set {report['set']}, Band {report['band']}, "
        f"N = {report['realizations']:,}, seed {report['seed']}"
    )
    return figure
