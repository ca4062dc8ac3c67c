"""The CGI-band predictions of many Serkowski fits at once, and the array helpers the batched fits share.

:func:`predict_many` is :func:`polstd.polarimetry.serkowski.predict_band_polarization` written out for
arrays over the stars (one fit and one band design per star): a catalog's predictions, a hundred thousand
calls one star at a time, take a fraction of a second.  Tests compare the two on real stars.  Percent, nm,
degrees.
"""

from __future__ import annotations

import numpy as np

from polstd.polarimetry.serkowski import (
    MAX_PA_ERROR_DEG,
    RAD_TO_DEG_HALF,
    BandDesign,
    BandPredictionValue,
    SerkowskiResult,
    k_of_lambda,
    padded_designs,
)
from polstd.polarimetry.stokes import p_pa_from_qu


def band_average(log_nodes: np.ndarray, weights: np.ndarray, lam, k) -> np.ndarray:
    """⟨S⟩ of every band at its (λmax, K) (``lam`` and ``k`` broadcast against the designs' leading axes;
    the nodes are on the last axis)."""
    ln = np.log(lam)[..., None] - log_nodes
    return np.sum(weights * np.exp(-np.asarray(k)[..., None] * ln**2), axis=-1)


def polarization_errors(q, u, c00, c11, c01) -> np.ndarray:
    """:func:`polstd.polarimetry.serkowski.polarization_error` for arrays."""
    floor = 0.5 * (c00 + c11)
    p2 = q * q + u * u
    with np.errstate(invalid="ignore", divide="ignore"):
        radial = np.where(p2 > 0, (q * q * c00 + u * u * c11 + 2 * q * u * c01) / p2, 0.0)
    return np.sqrt(np.maximum(np.maximum(radial, floor), 0.0))


def position_angle_errors(q, u, c00, c11, c01) -> np.ndarray:
    """:func:`polstd.polarimetry.serkowski.position_angle_error` for arrays."""
    p2 = q * q + u * u
    with np.errstate(invalid="ignore", divide="ignore"):
        tangential = (u * u * c00 + q * q * c11 - 2 * q * u * c01) / p2
        error = RAD_TO_DEG_HALF * np.sqrt(np.maximum(tangential, 0.0) / p2)
    return np.where(p2 == 0, MAX_PA_ERROR_DEG, np.minimum(error, MAX_PA_ERROR_DEG))


def _evaluation_points(results: list[SerkowskiResult], cov: np.ndarray):
    """The (λmax, K) of each fit, its ±1σ excursions and its finite-difference steps: (S, 9) each, in the
    order fit, λ+σ, λ−σ, λ+h, λ−h, K+σ, K−σ, K+h, K−h."""
    lam = np.array([r.lambda_max_nm for r in results])
    k = np.array([r.k for r in results])
    e_lam, e_k = np.sqrt(np.maximum(cov[:, 2, 2], 0.0)), np.sqrt(np.maximum(cov[:, 3, 3], 0.0))
    h_lam, h_k = np.maximum(1e-3 * lam, 1e-6), 1e-4
    lams = np.stack(
        [lam, lam + e_lam, np.maximum(lam - e_lam, 1.0), lam + h_lam, lam - h_lam, lam, lam, lam, lam], axis=1
    )
    ks = np.stack([k, k, k, k, k, k + e_k, np.maximum(k - e_k, 1e-6), k + h_k, k - h_k], axis=1)
    return lams, ks, h_lam, h_k


def predict_many(
    results: list[SerkowskiResult], designs: list[BandDesign], band: str
) -> list[BandPredictionValue]:
    """:func:`~polstd.polarimetry.serkowski.predict_band_polarization` of every fit at once (fits with a
    model): ``designs[i]`` is star i's design of the band.  A parameter that was not fitted contributes no
    excursion and no derivative; a K that was not fitted follows the fit's prescription."""
    if not results:
        return []
    nodes, weights = padded_designs(designs)
    cov = np.array([r.covariance for r in results])
    lams, ks, h_lam, h_k = _evaluation_points(results, cov)
    lam_free = np.array([r.lambda_max_free for r in results])
    k_free = np.array([r.k_free for r in results])
    for mode in {r.k_mode for r in results if not r.k_free}:
        prescribed = np.broadcast_to(k_of_lambda(mode, lams)[0], lams.shape)
        ks = np.where((~k_free & np.array([r.k_mode == mode for r in results]))[:, None], prescribed, ks)
    v = band_average(np.log(nodes)[:, None, :], weights[:, None, :], lams, ks)  # (S, 9)
    q_max = np.array([r.q_max for r in results])
    u_max = np.array([r.u_max for r in results])
    p_max, pa = p_pa_from_qu(q_max, u_max)
    p_max_err = polarization_errors(q_max, u_max, cov[:, 0, 0], cov[:, 1, 1], cov[:, 0, 1])
    s = v[:, 0]
    lam_term = np.where(lam_free, p_max * (v[:, 1] - v[:, 2]) / 2, 0.0)
    k_term = np.where(k_free, p_max * (v[:, 5] - v[:, 6]) / 2, 0.0)
    paper = np.sqrt((s * p_max_err) ** 2 + lam_term**2 + k_term**2)
    ds_l = np.where(lam_free, (v[:, 3] - v[:, 4]) / (2 * h_lam), 0.0)
    ds_k = np.where(k_free, (v[:, 7] - v[:, 8]) / (2 * h_k), 0.0)
    jac = np.zeros((len(results), 2, 4))
    jac[:, 0, 0] = jac[:, 1, 1] = s
    jac[:, 0, 2], jac[:, 1, 2] = q_max * ds_l, u_max * ds_l
    jac[:, 0, 3], jac[:, 1, 3] = q_max * ds_k, u_max * ds_k
    cov_qu = np.einsum("sij,sjk,slk->sil", jac, cov, jac)
    q, u = q_max * s, u_max * s
    p_err_cov = polarization_errors(q, u, cov_qu[:, 0, 0], cov_qu[:, 1, 1], cov_qu[:, 0, 1])
    pa_err = position_angle_errors(q, u, cov_qu[:, 0, 0], cov_qu[:, 1, 1], cov_qu[:, 0, 1])
    larger = np.where(p_err_cov > paper, p_err_cov, paper)  # max(paper, p_err_cov), NaN as max() has it
    columns = zip(
        *(x.tolist() for x in (p_max * s, larger, p_err_cov, pa, pa_err, q, u)),
        strict=True,
    )  # Python floats, column by column (indexing numpy arrays per star cost more than the arithmetic)
    return [
        BandPredictionValue(
            band=band, p=p, p_err=p_err, p_err_cov=cov_err, pa=angle, pa_err=angle_err, q=qi, u=ui
        )
        for p, p_err, cov_err, angle, angle_err, qi, ui in columns
    ]
