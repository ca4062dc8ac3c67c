"""``polstd star``: one star's identifiers, photometry, measurements and current fit."""

from __future__ import annotations

from typing import Any

from polstd.formatting import kind_label
from polstd.polarimetry.band_designs import DesignFactory
from polstd.polarimetry.serkowski import band_average_serkowski, k_of_lambda
from polstd.polarimetry.spectra import estimate_teff
from polstd.polarimetry.star_fits import FitMeasurement, make_design_factory
from polstd.services.refits import fit_record_dict
from polstd.times import iso_utc


def _model_at(fit, design) -> tuple[float, float]:
    k = fit.k if fit.k is not None else k_of_lambda(fit.k_mode or "1.15", fit.lambda_max_nm)[0]
    s = band_average_serkowski(design, fit.lambda_max_nm, k)
    return fit.q_max * s, fit.u_max * s


def _measurement_entry(m) -> dict[str, Any]:
    q, u, sigma = FitMeasurement(
        m.filter_name, m.wavelength_nm, m.q, m.u, m.q_err, m.u_err, m.p, m.p_err, m.pa
    ).stokes()
    return {
        "source": m.source_name,
        "night": m.night_date.isoformat() if m.night_date is not None else None,
        "filter": m.filter_name,
        "wavelength_nm": m.wavelength_nm,
        "q": q,
        "q_err": m.q_err if m.q_err is not None else sigma,
        "u": u,
        "u_err": m.u_err if m.u_err is not None else sigma,
        "p": m.p,
        "p_err": m.p_err,
        "pa": m.pa,
        "pa_err": m.pa_err,
        "epoch": iso_utc(m.epoch),
        "kind": m.kind,
        "set": m.set_number,
        "kind_label": kind_label(m.kind, m.set_number),
        "reference": m.original_reference,
        "flags": m.flags,
    }


def star_details(
    uow, name: str, spectra_dir: str | None = None, *, factory: DesignFactory | None = None
) -> dict[str, Any]:
    """Everything about a star, JSON-ready (percent, degrees, nm).

    Measurements carry, when the star has a current Serkowski fit, the
    band-averaged model q and u at that measurement (``model_q``, ``model_u``), computed with ``factory``
    (a server keeps one, with its filters and spectra loaded) or a new one.
    """
    with uow:
        star = uow.stars.get(name)
        measurements = uow.measurements.of_stars([star.id])[star.id]
        history = uow.fits.history(star.id)
    fit = next((f for f in history if f.is_current), None)
    has_model = fit is not None and fit.method == "serkowski" and fit.q_max is not None
    if has_model and factory is None:
        factory = make_design_factory(spectra_dir)
    teff = estimate_teff(star.bp_rp, star.spectral_type).teff_k
    rows = []
    for m in measurements:
        entry = _measurement_entry(m)
        if has_model and fit is not None and factory is not None:
            entry["model_q"], entry["model_u"] = _model_at(
                fit, factory.design(teff, m.filter_name, m.wavelength_nm)
            )
        rows.append(entry)
    return {
        "star": star.name,
        "identifiers": list(star.identifiers),
        "ra": star.ra_deg,
        "dec": star.dec_deg,
        "ecl_lat": star.ecl_lat_deg,
        "position_epoch": star.position_epoch,
        "position_precision_arcsec": star.position_precision_arcsec,
        "position_source": star.position_source,
        "pmra_mas_yr": star.pmra_mas_yr,
        "pmdec_mas_yr": star.pmdec_mas_yr,
        "gaia_source_id": star.gaia_source_id,
        "G": star.gaia_g,
        "bp_rp": star.bp_rp,
        "ruwe": star.ruwe,
        "parallax_mas": star.parallax_mas,
        "distance_pc": star.distance_pc,
        "V": star.v_mag,
        "object_type": star.object_type,
        "spectral_type": star.spectral_type,
        "flags": [f for f in star.flags.split(",") if f],
        "measurements": rows,
        "fit": fit_record_dict(fit, star.name),
        "fit_history": [_history_entry(f) for f in history],
    }


def _history_entry(fit) -> dict[str, Any]:
    """One of a star's fits, newest first (``polstd star --json``'s ``fit_history``)."""
    return {
        "fit_id": fit.id,
        "created_at": iso_utc(fit.created_at),
        "method": fit.method,
        "status": fit.status,
        "is_current": fit.is_current,
        "p_max": fit.p_max,
        "lambda_max_nm": fit.lambda_max_nm,
        "n_meas": fit.n_meas,
    }
