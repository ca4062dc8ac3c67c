"""The JSON form of a budget run: the object of ``polstd budget --json`` (one serializer for every client).

Keys: ``set``, ``band``, ``realizations``, ``seed``, ``code_version``, ``config``
(every input, with the calibrator values and their origin), ``terms``, ``total``,
``quadrature_sum_pp``, ``diagnostics`` and ``warnings``; values in percentage
points (pp), percent and degrees.
"""

from __future__ import annotations

import math
from dataclasses import asdict, replace
from typing import Any

import numpy as np

from polstd.budget.configuration import PreparedBudget
from polstd.budget.engine import (
    DEFAULT_CHUNK,
    BudgetGridResult,
    BudgetResult,
    ProgressCallback,
    reconstruction_error,
    run_budget_grid,
)
from polstd.budget.psf import DitherPattern
from polstd.formatting import format_pp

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


def geometry_line(config: dict[str, Any]) -> str:
    """Which geometry the run used, in a planner's words (the first line of a budget's output).

    Parameters
    ----------
    config
        A budget JSON's ``config``.

    Returns
    -------
    str
        The line.
    """
    geometry = config.get("geometry") or {"kind": "common"}
    if geometry["kind"] == "member":
        dates = ", ".join(
            f"{c['star']} {d}" for c, d in zip(config["calibrators"], geometry["member_dates"], strict=False)
        )
        return (
            f"geometry: each member on its own date, at the roll that puts it on its axis under the "
            f"{geometry.get('sign', 'minus')} roll sign ({dates})"
        )
    if geometry["kind"] == "given":
        return "geometry: the member rolls given (dates, rolls or a saved plan)"
    return "geometry: one common nominal roll for every member (--geometry member: each on its own date)"


def budget_headline(report: dict[str, Any]) -> list[str]:
    """The first lines of a budget (the CLI's and the job page's): its geometry and, when the RMSE cannot be
    trusted as a summary, what to quote instead and what to do next.

    Parameters
    ----------
    report
        A single-target budget JSON.

    Returns
    -------
    list of str
        The lines.
    """
    lines = [geometry_line(report["config"])]
    total = report["total"]
    if total.get("heavy_tailed") or not total.get("converged", True):
        lines.append(
            f"headline: the RMSE ({format_pp(total['rmse_pp'])} ± {format_pp(total['rmse_se_pp'])} pp) is dominated by rare, "
            f"nearly singular calibrations and is {'not converged' if not total.get('converged', True) else 'heavy-tailed'}: "
            f"quote the median {total['median_pp']:+.2f} pp and the 16-84 % interval "
            f"[{total['p16_pp']:+.2f}, {total['p84_pp']:+.2f}] pp; 'polstd plan {report['set']} --band "
            f"{report['band']}' chooses dates and rolls that avoid them"
        )
    return lines


def code_version() -> str:
    """polstd's version (with the commit for a development build)."""
    from polstd import __version__

    return __version__


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def budget_config(prepared: PreparedBudget) -> dict[str, Any]:
    """Every input of a run, JSON-ready."""
    inputs, request = prepared.inputs, prepared.request
    return {
        "calibrators": [m.to_dict() for m in prepared.set_values.members],
        "values": str(prepared.set_values.mode),
        "scenario": prepared.set_values.scenario,
        "target_p_pct": inputs.target_p_pct,
        "target_pa_deg": inputs.target_pa_deg,
        "flat_pct": inputs.flat_pct,
        "cti_pct": inputs.cti_pct,
        "noise_target_pct": inputs.noise_target_pct,
        "noise_cal_pct": list(inputs.noise_cal_pct),
        "noise_origin": prepared.noise_origin,
        "snr_cal": request.snr_cal,
        "snr_target": request.snr_target,
        "dither": prepared.dither,
        "dither_pattern": asdict(DitherPattern()) if prepared.dither else None,
        "f_enc": prepared.f_enc,
        "f_enc_source": prepared.f_enc_source,
        "lambda_over_d_arcsec": prepared.lambda_over_d_arcsec,
        "nominal_roll_deg": _finite(prepared.rolls.nominal_deg),
        "member_rolls_deg": None
        if inputs.member_rolls_deg is None
        else [list(r) for r in inputs.member_rolls_deg],
        "member_dates": list(request.member_dates)
        if request.member_dates
        else (prepared.geometry or {}).get("member_dates"),
        "geometry": prepared.geometry,
        "axis_offset_deg": request.axis_offset_deg,
        "roll_offsets_deg": list(request.roll_offsets_deg),
        "rolls_deg": list(prepared.rolls.rolls_deg),
        "roll_criterion": prepared.rolls.criterion,
        "mueller": request.mueller,
        "mueller_description": prepared.mueller_description,
        "mueller_matrix": np.asarray(inputs.mueller).tolist(),
        "weak_as_measured": inputs.weak_as_measured,
        "weak_draw": inputs.weak_draw,
        "detector_response": inputs.detector_response,
        "detector_groups": None if inputs.detector_groups is None else list(inputs.detector_groups),
        "detector_window_days": inputs.detector_window_days,
        "target_detector_per_roll": inputs.target_detector_per_roll,
        "chunk_size": DEFAULT_CHUNK,
        "sign": prepared.request.sign,
        "reconstruction": inputs.reconstruction,
        "convention": prepared.convention,
        "plan": prepared.plan,
        # What was asked (None: the default), in one spelling whichever client asked: a saved run can be
        # run again exactly.
        "request": request_record(request),
    }


def request_record(request) -> dict[str, Any]:
    """A BudgetRequest as JSON, its targets as lists of numbers (``"all"`` kept) and its band a number,
    so that ``--target-p 20`` and ``{"target_p_pct": 20.0}`` record the same request."""
    from polstd.budget.targets import parse_target_p, parse_target_pa

    record = _json_ready(asdict(request))
    pa = request.target_pa_deg
    record["target_pa_deg"] = (
        "all" if isinstance(pa, str) and pa.strip().lower() == "all" else list(parse_target_pa(pa))
    )
    record["target_p_pct"] = list(parse_target_p(request.target_p_pct))
    if isinstance(request.band, str) and request.band.strip().isdigit():
        record["band"] = int(request.band)
    return record


def _json_ready(value):
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    return value


def _stats_dict(stats) -> dict[str, Any]:
    return {k: (v if isinstance(v, int) else _finite(v)) for k, v in asdict(stats).items() if k != "n"}


def _results(result: BudgetResult) -> dict[str, Any]:
    d = result.diagnostics
    return {
        "terms": [
            {"term": t.key, "star": t.star, "input": t.input_value, **_stats_dict(t.stats)}
            for t in result.terms
        ],
        "total": {
            **_stats_dict(result.total),
            "heavy_tailed": bool(result.total.heavy_tailed),
            "converged": bool(result.total.converged),
        },
        "quadrature_sum_pp": _finite(result.quadrature_sum_pp),
        "diagnostics": {
            "condition_number_x": [_finite(c) for c in d.condition_x],
            "condition_number_mx": [_finite(c) for c in d.condition_mx],
            "polarized_snr_catalog": [_finite(c) for c in d.polarized_snr_catalog],
            "polarized_snr_photometric": [_finite(c) for c in d.polarized_snr_photometric],
        },
        "warnings": result.warnings,
    }


def budget_report(prepared: PreparedBudget, result: BudgetResult) -> dict[str, Any]:
    """The JSON object of ``polstd budget --json``."""
    return {
        "set": prepared.set_values.name,
        "band": int(prepared.set_values.band),
        "realizations": result.realizations,
        "seed": result.seed,
        "code_version": code_version(),
        "config": budget_config(prepared),
        **_results(result),
        "reconstruction_error": reconstruction_error(prepared.engine_inputs),
    }


def inputs_config(inputs) -> dict[str, Any]:
    """Every input of a run made from :class:`~polstd.budget.inputs.BudgetInputs` alone, JSON-ready."""
    return {
        "calibrators": [
            {
                "star": c.name,
                "role": c.role,
                "p_pct": c.p_pct,
                "p_err_pct": c.p_err_pct,
                "pa_deg": c.pa_deg,
                "pa_err_deg": c.pa_err_deg,
                "origin": "given",
            }
            for c in inputs.calibrators
        ],
        "values": "given",
        "target_p_pct": inputs.target_p_pct,
        "target_pa_deg": inputs.target_pa_deg,
        "flat_pct": inputs.flat_pct,
        "cti_pct": inputs.cti_pct,
        "noise_target_pct": inputs.noise_target_pct,
        "noise_cal_pct": list(inputs.noise_cal_pct),
        "rolls_deg": list(inputs.rolls_deg),
        "member_rolls_deg": None
        if inputs.member_rolls_deg is None
        else [list(r) for r in inputs.member_rolls_deg],
        "mueller_matrix": np.asarray(inputs.mueller).tolist(),
        "weak_as_measured": inputs.weak_as_measured,
        "weak_draw": inputs.weak_draw,
        "detector_response": inputs.detector_response,
        "detector_groups": None if inputs.detector_groups is None else list(inputs.detector_groups),
        "detector_window_days": inputs.detector_window_days,
        "target_detector_per_roll": inputs.target_detector_per_roll,
        "reconstruction": inputs.reconstruction,
        "chunk_size": DEFAULT_CHUNK,
    }


def inputs_report(result: BudgetResult, band: int | None = None) -> dict[str, Any]:
    """The budget JSON of a run made from BudgetInputs alone (no set: ``set`` is None)."""
    return {
        "set": None,
        "band": band,
        "realizations": result.realizations,
        "seed": result.seed,
        "code_version": code_version(),
        "config": inputs_config(result.inputs),
        **_results(result),
        "reconstruction_error": reconstruction_error(result.inputs),
    }


def grid_summary_dict(result: BudgetGridResult) -> dict[str, Any]:
    """The ``summary`` of a grid budget: the joint run's RMSE averaged over the targets, and its worst."""
    return {k: _finite(v) for k, v in result.summary.to_dict().items()}


def grid_terms_summary(result: BudgetGridResult) -> list[dict[str, Any]]:
    """Each budget line's RMSE over a grid of targets: mean, worst, and where."""
    return [
        {
            "term": line.key,
            "star": line.star,
            "input": line.input_value,
            **{k: _finite(v) for k, v in summary.to_dict().items()},
        }
        for line, summary in result.term_summaries()
    ]


def _at_target(prepared: PreparedBudget, point: BudgetResult) -> PreparedBudget:
    """The prepared budget of one grid point (its inputs as configured, before any roll sign is applied)."""
    inputs = replace(
        prepared.inputs, target_p_pct=point.inputs.target_p_pct, target_pa_deg=point.inputs.target_pa_deg
    )
    return replace(prepared, inputs=inputs)


def _grid_point_report(prepared: PreparedBudget, point: BudgetResult) -> dict[str, Any]:
    """One grid point's object: the single-target object without the request (the grid's ``config`` has it
    once: with it every point carried the whole target list, and the report grew as the square of the
    targets)."""
    report = budget_report(_at_target(prepared, point), point)
    report["config"] = {k: v for k, v in report["config"].items() if k != "request"}
    return report


def budget_grid_report(prepared: PreparedBudget, result: BudgetGridResult) -> dict[str, Any]:
    """The JSON object of ``polstd budget --target-pa all --json``: the single-target object of every grid
    point under ``targets``, the lines and the total summarized over the grid (``terms_summary``,
    ``summary``), and the common ``config`` with the lists of target LPFs and PAs."""
    config = budget_config(prepared)
    config["target_p_pct"] = list(result.grid.p_pct)
    config["target_pa_deg"] = list(result.grid.pa_deg)
    return {
        "set": prepared.set_values.name,
        "band": int(prepared.set_values.band),
        "realizations": result.points[0].realizations,
        "seed": result.points[0].seed,
        "code_version": code_version(),
        "config": config,
        "targets": [_grid_point_report(prepared, point) for point in result.points],
        "terms_summary": grid_terms_summary(result),
        "summary": grid_summary_dict(result),
        "warnings": sorted({w for point in result.points for w in point.warnings}),
    }


def run_prepared_budget(
    prepared: PreparedBudget, progress: ProgressCallback | None = None, executor=None
) -> dict[str, Any]:
    """Run a prepared budget and return its report: the single-target object, or for a grid of targets
    the grid object (:func:`budget_grid_report`).  ``executor``: where the chunks run (the same numbers)."""
    grid = prepared.target_grid
    request = prepared.request
    grid_result = run_budget_grid(
        prepared.engine_inputs,
        grid,
        request.realizations,
        request.seed,
        chunk_size=DEFAULT_CHUNK,
        progress=progress,
        executor=executor,
    )
    if grid.is_single:  # the one-target budget (run_budget is the grid of one point)
        return budget_report(prepared, grid_result.points[0])
    return budget_grid_report(prepared, grid_result)
