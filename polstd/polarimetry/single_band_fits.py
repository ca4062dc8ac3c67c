"""The Serkowski fits of stars measured in one band only, all at once (pure numpy).

A star whose measurements all have one band shape (one filter, or one wavelength) does not constrain λmax
or K: it gets the interstellar prior, and its maximum a posteriori is closed form
(:func:`polstd.polarimetry.serkowski.fit_serkowski`: λmax and K at the prior's centre, q_max and u_max the
weighted means over the band average).  This module computes that fit and its covariance (the posterior's,
inflated by sqrt(χ²_ν) when χ²_ν > 1) with arrays over the stars instead of one star at a time (their
predictions: :func:`polstd.polarimetry.batched_predictions.predict_many`): a catalog of one-band stars
(Heiles 2000: 9,283) is fitted in a fraction of a second.  It is the same model as :func:`fit_serkowski`
(a test compares them on real Heiles stars), written out for arrays.  Percent, nm, degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polstd.polarimetry.batched_predictions import band_average
from polstd.polarimetry.serkowski import (
    ADOPTED_PRIOR,
    FIXED_LAMBDA_MAX_NM,
    WEAK_P_MAX_PCT,
    BandDesign,
    InterstellarPrior,
    SerkowskiResult,
    covariance_inflation,
    k_of_lambda,
    k_prescription,
    padded_designs,
    prior_fit_reason,
    prior_terms,
    underdetermined_reason,
    weak_reason,
)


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
    k_fixed = k_of_lambda(k_prescription(k_mode), FIXED_LAMBDA_MAX_NM)[0]
    s = band_average(
        log_nodes, weights, np.full(stars.size, FIXED_LAMBDA_MAX_NM), np.full(stars.size, k_fixed)
    )
    w = 1.0 / stars.sigma**2
    norm = stars.sums(w) * s * s
    q_fixed = s * stars.sums(w * stars.q) / norm
    u_fixed = s * stars.sums(w * stars.u) / norm
    p_fixed = np.hypot(q_fixed, u_fixed)
    counts = stars.counts()
    return [
        weak_reason(p) if p <= WEAK_P_MAX_PCT else underdetermined_reason(1, n)
        for p, n in zip(p_fixed.tolist(), counts.tolist(), strict=True)
    ]


def fit_one_band_stars(
    stars: OneBandStars, k_mode: str, prior: InterstellarPrior = ADOPTED_PRIOR
) -> list[SerkowskiResult]:
    """The prior fits of one-band stars (status ``lambda_max_prior``), as :func:`fit_serkowski` makes them."""
    if stars.size == 0:
        return []
    nodes, weights = padded_designs(stars.designs)
    log_nodes = np.log(nodes)
    prescription = k_prescription(k_mode)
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
    priors = prior_terms(k_mode, prior)
    results = []
    for i, reason in enumerate(_weak_reasons(stars, log_nodes, weights, k_mode)):
        chi2_red = float(chi2[i] / dof[i]) if dof[i] > 0 else None
        inflation = covariance_inflation(chi2_red)
        n = int(counts[i])
        results.append(
            SerkowskiResult(
                "lambda_max_prior",
                prior_fit_reason(reason, prior),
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
