"""The Serkowski fits of stars measured in one band only, all at once (pure numpy).

A star whose measurements all have one band shape (one filter, or one wavelength) does not constrain λmax
or K: it gets the interstellar prior, and its maximum a posteriori is closed form
(:func:`polstd.polarimetry.serkowski.fit_serkowski`: λmax and K at the prior's centre, q_max and u_max the
weighted means over the band average).  This module computes that fit, its covariance (the posterior's,
inflated by sqrt(χ²_ν) when χ²_ν > 1) and the stars' band predictions with arrays over the stars instead
of one star at a time: a catalog of one-band stars (Heiles 2000: 9,283) is fitted in a fraction of a
second.  It is the same model as :func:`fit_serkowski` and :func:`predict_band_polarization` (a test
compares them on every Heiles star), written out for arrays.  Percent, nm, degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polstd.polarimetry.serkowski import (
    ADOPTED_PRIOR,
    FIXED_LAMBDA_MAX_NM,
    MAX_PA_ERROR_DEG,
    RAD_TO_DEG_HALF,
    WEAK_P_MAX_PCT,
    BandDesign,
    BandPredictionValue,
    InterstellarPrior,
    SerkowskiResult,
    k_of_lambda,
)
from polstd.polarimetry.stokes import normalize_pa


@dataclass(frozen=True)
class OneBandStars:
    """S stars, each measured in one band shape: its design and its measurements (flattened)."""

    designs: list[BandDesign]
    star_of: np.ndarray  # (M,) index of each measurement's star
    q: np.ndarray  # (M,)
    u: np.ndarray
    sigma: np.ndarray

    @property
    def size(self) -> int:
        return len(self.designs)

    def counts(self) -> np.ndarray:
        return np.bincount(self.star_of, minlength=self.size)

    def sums(self, values: np.ndarray) -> np.ndarray:
        return np.bincount(self.star_of, weights=values, minlength=self.size)


def padded(designs: list[BandDesign]) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the designs as (S, width) arrays (zero weights pad)."""
    width = max(d.nodes_nm.size for d in designs)
    nodes = np.full((len(designs), width), FIXED_LAMBDA_MAX_NM)
    weights = np.zeros((len(designs), width))
    for i, d in enumerate(designs):
        nodes[i, : d.nodes_nm.size] = d.nodes_nm
        weights[i, : d.weights.size] = d.weights
    return nodes, weights


def _band_average(log_nodes: np.ndarray, weights: np.ndarray, lam, k) -> np.ndarray:
    """⟨S⟩ of every star's band at its (λmax, K) (arrays broadcast against the stars' first axis)."""
    ln = np.log(lam)[..., None] - log_nodes
    return np.sum(weights * np.exp(-np.asarray(k)[..., None] * ln**2), axis=-1)


def _polarization_error(q, u, c00, c11, c01) -> np.ndarray:
    """:func:`polstd.polarimetry.serkowski.polarization_error` for arrays."""
    floor = 0.5 * (c00 + c11)
    p2 = q * q + u * u
    with np.errstate(invalid="ignore", divide="ignore"):
        radial = np.where(p2 > 0, (q * q * c00 + u * u * c11 + 2 * q * u * c01) / p2, 0.0)
    return np.sqrt(np.maximum(np.maximum(radial, floor), 0.0))


def _position_angle_error(q, u, c00, c11, c01) -> np.ndarray:
    """:func:`polstd.polarimetry.serkowski.position_angle_error` for arrays."""
    p2 = q * q + u * u
    with np.errstate(invalid="ignore", divide="ignore"):
        tangential = (u * u * c00 + q * q * c11 - 2 * q * u * c01) / p2
        error = RAD_TO_DEG_HALF * np.sqrt(np.maximum(tangential, 0.0) / p2)
    return np.where(p2 == 0, MAX_PA_ERROR_DEG, np.minimum(error, MAX_PA_ERROR_DEG))


def _covariances(stars: OneBandStars, x: dict[str, np.ndarray], prior: InterstellarPrior, prescription: str):
    """The posterior covariance (S, 4, 4) over (q_max, u_max, λmax, K) at the prior's centre, and χ²."""
    lam, s, ds_l, ds_k = x["lam"], x["s"], x["ds_l"], x["ds_k"]
    q, u = x["q_max"], x["u_max"]
    weight_sum = stars.sums(1.0 / stars.sigma**2)
    p2 = q * q + u * u
    dk_centre = k_of_lambda(prescription, lam)[1] * lam
    jtj = np.zeros((stars.size, 4, 4))
    jtj[:, 0, 0] = jtj[:, 1, 1] = s * s * weight_sum
    jtj[:, 0, 2] = jtj[:, 2, 0] = s * q * ds_l * weight_sum
    jtj[:, 0, 3] = jtj[:, 3, 0] = s * q * ds_k * weight_sum
    jtj[:, 1, 2] = jtj[:, 2, 1] = s * u * ds_l * weight_sum
    jtj[:, 1, 3] = jtj[:, 3, 1] = s * u * ds_k * weight_sum
    jtj[:, 2, 2] = (
        p2 * ds_l**2 * weight_sum + (lam / prior.lambda_max_sigma_nm) ** 2 + (dk_centre / prior.k_sigma) ** 2
    )
    jtj[:, 2, 3] = jtj[:, 3, 2] = p2 * ds_l * ds_k * weight_sum - dk_centre / prior.k_sigma**2
    jtj[:, 3, 3] = p2 * ds_k**2 * weight_sum + 1.0 / prior.k_sigma**2
    try:
        cov = np.linalg.inv(jtj)
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(jtj)
    cov[:, 2, :] *= lam[:, None]  # from ln λmax back to λmax
    cov[:, :, 2] *= lam[:, None]
    residual_q = (q[stars.star_of] * s[stars.star_of] - stars.q) / stars.sigma
    residual_u = (u[stars.star_of] * s[stars.star_of] - stars.u) / stars.sigma
    chi2 = stars.sums(residual_q**2 + residual_u**2)
    return cov, chi2


def _weak_reasons(stars: OneBandStars, log_nodes, weights, k_mode: str) -> list[str]:
    """Why each star takes the prior: weakly polarized at λmax fixed, else λmax not constrained."""
    mode = "1.15" if k_mode == "free" else k_mode
    k_fixed = k_of_lambda(mode, FIXED_LAMBDA_MAX_NM)[0]
    s = _band_average(
        log_nodes, weights, np.full(stars.size, FIXED_LAMBDA_MAX_NM), np.full(stars.size, k_fixed)
    )
    w = 1.0 / stars.sigma**2
    norm = stars.sums(w) * s * s
    q_fixed = s * stars.sums(w * stars.q) / norm
    u_fixed = s * stars.sums(w * stars.u) / norm
    p_fixed = np.hypot(q_fixed, u_fixed)
    counts = stars.counts()
    return [
        f"weakly polarized (p_max {p:.3f} % ≤ {WEAK_P_MAX_PCT} % with λmax at {FIXED_LAMBDA_MAX_NM:.0f} nm)"
        if p <= WEAK_P_MAX_PCT
        else f"λmax not constrained: 1 distinct wavelength(s), {n} measurement(s)"
        for p, n in zip(p_fixed, counts, strict=True)
    ]


def fit_one_band_stars(
    stars: OneBandStars, k_mode: str, prior: InterstellarPrior = ADOPTED_PRIOR
) -> list[SerkowskiResult]:
    """The prior fits of one-band stars (status ``lambda_max_prior``), as :func:`fit_serkowski` makes them."""
    if stars.size == 0:
        return []
    nodes, weights = padded(stars.designs)
    log_nodes = np.log(nodes)
    prescription = "1.15" if k_mode == "free" else k_mode
    lam = np.full(stars.size, float(np.exp(np.log(prior.lambda_max_nm))))
    k = np.full(stars.size, k_of_lambda(prescription, prior.lambda_max_nm)[0])
    ln = np.log(lam)[:, None] - log_nodes
    shape = weights * np.exp(-k[:, None] * ln**2)
    s = shape.sum(axis=1)
    w = 1.0 / stars.sigma**2
    norm = stars.sums(w) * s * s
    x = {
        "lam": lam,
        "k": k,
        "s": s,
        "ds_l": np.sum(shape * (-2.0 * k[:, None] * ln), axis=1),
        "ds_k": np.sum(shape * (-(ln**2)), axis=1),
        "q_max": s * stars.sums(w * stars.q) / norm,
        "u_max": s * stars.sums(w * stars.u) / norm,
    }
    cov, chi2 = _covariances(stars, x, prior, prescription)
    counts = stars.counts()
    dof = 2 * counts - 2
    priors = (
        ("lambda_max_nm", prior.lambda_max_nm, prior.lambda_max_sigma_nm),
        ("K", k_of_lambda(prescription, prior.lambda_max_nm)[0], prior.k_sigma),
    )
    suffix = (
        f"; λmax and K from the interstellar prior ({prior.lambda_max_nm:.0f} ± "
        f"{prior.lambda_max_sigma_nm:.0f} nm, K ± {prior.k_sigma:g}) updated by the data"
    )
    results = []
    for i, reason in enumerate(_weak_reasons(stars, log_nodes, weights, k_mode)):
        chi2_red = float(chi2[i] / dof[i]) if dof[i] > 0 else None
        inflation = float(np.sqrt(chi2_red)) if chi2_red is not None and chi2_red > 1 else 1.0
        n = int(counts[i])
        results.append(
            SerkowskiResult(
                "lambda_max_prior",
                reason + suffix,
                k_mode,
                n,
                float(x["q_max"][i]),
                float(x["u_max"][i]),
                float(lam[i]),
                float(k[i]),
                True,
                True,
                cov[i] * inflation**2,
                float(chi2[i]),
                int(dof[i]),
                chi2_red,
                inflation,
                priors,
            )
        )
    return results


def predict_one_band_stars(
    results: list[SerkowskiResult], designs: list[BandDesign], band: str
) -> list[BandPredictionValue]:
    """:func:`predict_band_polarization` of prior fits (λmax and K both free), for every star at once:
    ``designs[i]`` is star i's design of the band."""
    if not results:
        return []
    nodes, weights = padded(designs)
    log_nodes = np.log(nodes)
    lam = np.array([r.lambda_max_nm for r in results])
    k = np.array([r.k for r in results])
    cov = np.array([r.covariance for r in results])
    e_lam, e_k = np.sqrt(np.maximum(cov[:, 2, 2], 0.0)), np.sqrt(np.maximum(cov[:, 3, 3], 0.0))
    h_lam, h_k = np.maximum(1e-3 * lam, 1e-6), 1e-4
    lams = np.stack(
        [lam, lam + e_lam, np.maximum(lam - e_lam, 1.0), lam + h_lam, lam - h_lam, lam, lam, lam, lam], axis=1
    )
    ks = np.stack([k, k, k, k, k, k + e_k, np.maximum(k - e_k, 1e-6), k + h_k, k - h_k], axis=1)
    v = _band_average(log_nodes[:, None, :], weights[:, None, :], lams, ks)  # (S, 9)
    q_max = np.array([r.q_max for r in results])
    u_max = np.array([r.u_max for r in results])
    p_max = np.hypot(q_max, u_max)
    p_max_err = _polarization_error(q_max, u_max, cov[:, 0, 0], cov[:, 1, 1], cov[:, 0, 1])
    s = v[:, 0]
    paper = np.sqrt(
        (s * p_max_err) ** 2 + (p_max * (v[:, 1] - v[:, 2]) / 2) ** 2 + (p_max * (v[:, 5] - v[:, 6]) / 2) ** 2
    )
    ds_l = (v[:, 3] - v[:, 4]) / (2 * h_lam)
    ds_k = (v[:, 7] - v[:, 8]) / (2 * h_k)
    jac = np.zeros((len(results), 2, 4))
    jac[:, 0, 0] = jac[:, 1, 1] = s
    jac[:, 0, 2], jac[:, 1, 2] = q_max * ds_l, u_max * ds_l
    jac[:, 0, 3], jac[:, 1, 3] = q_max * ds_k, u_max * ds_k
    cov_qu = np.einsum("sij,sjk,slk->sil", jac, cov, jac)
    q, u = q_max * s, u_max * s
    p_err_cov = _polarization_error(q, u, cov_qu[:, 0, 0], cov_qu[:, 1, 1], cov_qu[:, 0, 1])
    pa_err = _position_angle_error(q, u, cov_qu[:, 0, 0], cov_qu[:, 1, 1], cov_qu[:, 0, 1])
    pa = normalize_pa(0.5 * np.rad2deg(np.arctan2(u_max, q_max)))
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
