"""Figures (matplotlib's object API, no pyplot state)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from polstd.errors import InputError

TERM_LABELS = {
    "calibrator_lpf": "Calibrator LPF",
    "calibrator_pa": "Calibrator PA",
    "flat_field": "Flat field",
    "cti": "CTI",
    "target_noise": "Target phot. noise",
    "calibrator_noise": "Calibrator phot. noise",
}


def term_label(term: dict[str, Any]) -> str:
    """Human label of a budget term dict (``term`` and ``star`` keys)."""
    label = TERM_LABELS.get(term["term"], term["term"])
    return f"{label}: {term['star']}" if term.get("star") else label


def budget_bar_chart(report: dict[str, Any], path: str | Path) -> Path:
    """Bar chart of the per-term LPF RMSE (pp) with the joint total and the quadrature sum; PNG."""
    path = Path(path)
    terms = report["terms"]
    labels = [term_label(t) for t in terms] + ["Total (joint)"]
    values = [t["rmse_pp"] for t in terms] + [report["total"]["rmse_pp"]]
    errors = [t.get("rmse_se_pp") or 0.0 for t in terms] + [report["total"].get("rmse_se_pp") or 0.0]
    figure = Figure(figsize=(8.0, 0.35 * len(labels) + 1.6), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    positions = list(range(len(labels)))[::-1]
    colors = ["tab:blue"] * len(terms) + ["tab:red"]
    axes.barh(positions, values, xerr=errors, color=colors)
    if report.get("quadrature_sum_pp") is not None:
        axes.axvline(report["quadrature_sum_pp"], color="0.3", linestyle="--",
                     label=f"quadrature sum of terms {report['quadrature_sum_pp']:.2f} pp")
        axes.legend(loc="lower right")
    axes.set_yticks(positions, labels)
    axes.set_xlabel("LPF RMSE [percentage points]")
    axes.set_title(f"polstd budget: set {report['set']}, Band {report['band']}, N = {report['realizations']:,}, "
                   f"seed {report['seed']}")
    try:
        figure.savefig(path, dpi=120)
    except OSError as exc:
        raise InputError(f"cannot write the plot: {exc.strerror or exc}", file=str(path)) from None
    return path
