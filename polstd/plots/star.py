"""A star's p, q, u against wavelength: measurements, the Serkowski fit with its uncertainty, CGI predictions."""

from __future__ import annotations

from typing import Any

import numpy as np

from polstd.plots.common import figure_and_axes

PANELS = (("p", "p [%]"), ("q", "q [%]"), ("u", "u [%]"))


def _curve_envelope(fit: dict[str, Any], grid: np.ndarray):
    """The Serkowski curve and the envelope of the curves at the ±1σ excursions of p_max and λmax."""
    from polstd.polarimetry.serkowski import serkowski_shape

    k = fit["K"]
    centre = fit["p_max"] * serkowski_shape(grid, fit["lambda_max_nm"], k)
    curves = [centre]
    for dp in (-1, 1):
        for dl in (-1, 0, 1):
            lam = max(fit["lambda_max_nm"] + dl * (fit.get("lambda_max_err_nm") or 0.0), 1.0)
            p_max = max(fit["p_max"] + dp * (fit.get("p_max_err") or 0.0), 0.0)
            curves.append(p_max * serkowski_shape(grid, lam, k))
    stacked = np.vstack(curves)
    return centre, stacked.min(axis=0), stacked.max(axis=0)


def _draw_bands(axis, predictions: dict[str, Any], key: str, first_panel: bool) -> None:
    from polstd.polarimetry.passbands import CGI_BANDS

    for band in CGI_BANDS.values():
        axis.axvspan(band.lower_nm, band.upper_nm, color="tab:orange", alpha=0.12, lw=0)
        prediction = predictions.get(band.name)
        if prediction is None:
            continue
        two = np.deg2rad(2 * prediction["pa"])
        value = {
            "p": prediction["p"],
            "q": prediction["p"] * np.cos(two),
            "u": prediction["p"] * np.sin(two),
        }[key]
        error = prediction["p_err"]
        axis.errorbar(
            [band.center_nm],
            [value],
            yerr=[error],
            fmt="D",
            color="tab:orange",
            ms=6,
            capsize=3,
            label="CGI band prediction ±1σ" if band.name == "1" else None,
        )
        if first_panel:
            axis.annotate(
                f"B{band.name}",
                (band.center_nm, value),
                textcoords="offset points",
                xytext=(7, 0),  # beside the diamond, clear of its error bar
                ha="left",
                va="center",
                fontsize="small",
                color="tab:orange",
            )


def _measurement_series(rows: list[dict[str, Any]], key: str):
    if key == "p":
        values = np.array([np.hypot(r["q"], r["u"]) for r in rows], dtype=float)
        errors = np.array([r["p_err"] if r["p_err"] is not None else r["q_err"] for r in rows], dtype=float)
    else:
        values = np.array([r[key] for r in rows], dtype=float)
        errors = np.array([r[f"{key}_err"] for r in rows], dtype=float)
    return values, errors


def serkowski_figure(details: dict[str, Any], ax=None):
    """p(λ), q(λ), u(λ) of a star (the dict of ``polstd star --json``) on three axes (``ax``: three Axes).

    Measurements with their errors; the band-averaged model at each measurement; the Serkowski curve with
    the envelope of its ±1σ parameter excursions; the CGI Band 1-4 predictions (labelled B1-B4) with their
    uncertainty.  A star with only published values shows its predictions.
    """
    rows = details["measurements"]
    fit = details.get("fit") or {}
    predictions = fit.get("predictions") or {}
    figure, axes = figure_and_axes(ax, figsize=(7.0, 7.5), nrows=3, sharex=True)
    lam = np.array([r["wavelength_nm"] or np.nan for r in rows], dtype=float)
    grid = np.linspace(300.0, 2300.0 if np.nanmax(lam, initial=0) > 1000 else 1000.0, 400)
    has_curve = fit.get("p_max") is not None and fit.get("lambda_max_nm") is not None
    if has_curve:
        centre, low, high = _curve_envelope(fit, grid)
        two = np.deg2rad(2 * fit["pa"])
    for index, (axis, (key, label)) in enumerate(zip(axes, PANELS, strict=True)):
        _draw_bands(axis, predictions, key, first_panel=index == 0)
        if rows:
            values, errors = _measurement_series(rows, key)
            axis.errorbar(lam, values, yerr=errors, fmt="o", color="k", ms=4, label="measurements")
            if "model_q" in rows[0]:
                model = [
                    np.hypot(r["model_q"], r["model_u"]) if key == "p" else r[f"model_{key}"] for r in rows
                ]
                axis.plot(lam, model, "s", mfc="none", color="tab:blue", label="band-averaged model")
        if has_curve:
            factor = {"p": 1.0, "q": np.cos(two), "u": np.sin(two)}[key]
            axis.plot(grid, centre * factor, color="tab:blue", lw=1, label="Serkowski law")
            axis.fill_between(
                grid,
                low * factor,
                high * factor,
                color="tab:blue",
                alpha=0.15,
                lw=0,
                label="±1σ in p_max, λmax",
            )
        axis.set_ylabel(label)
    axes[0].legend(loc="best", fontsize="x-small")
    axes[-1].set_xlabel("wavelength [nm] (CGI Bands 1-4 shaded)")
    title = details["star"]
    if has_curve:
        title += (
            f": p_max {fit['p_max']:.3f} %, λmax {fit['lambda_max_nm']:.0f} nm, K {fit['K']:.2f}, "
            f"PA {fit['pa']:.1f}° ({fit['status']})"
        )
    elif predictions:
        title += f": {fit.get('method', 'published')} predictions only"
    axes[0].set_title(title, fontsize="medium")
    return figure
