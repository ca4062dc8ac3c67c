"""What to observe next with HONIR: each member's share of the budget, and the budget after more sets (pure).

* **Precision per HONIR set** against V: ``σ_set(V)² = σ_sys² + σ_10² · 10^(0.4 (V − 10))`` (a floor and a
  photon-noise term), fitted by linear least squares in (σ_sys², σ_10²) to the catalog's HONIR set rows
  (their q and u errors), or :data:`DEFAULT_HONIR_PRECISION` when the catalog has fewer than
  :data:`MIN_SETS_FOR_FIT` of them.
* **The CGI band's error after n sets**: each new set in each HONIR band within :data:`BAND_REACH_NM` of the
  CGI band's centre (V and R for Band 1, I for Band 4) is combined with the member's current error as an
  independent measurement of the band's polarization: ``σ_after⁻² = σ_now⁻² + n_bands · n / σ_set²``, the
  PA's likewise with ``σ_PA,set = 28.65° σ_set / p``.  This treats the Serkowski extrapolation to the CGI
  band as exact, so it is the best the sets can do.
* **The Serkowski terms**: with a fit, the band polarization ``p_B = p_max exp(−K ln²(λ_max/λ_B))`` and its
  derivatives give each parameter's share of σ(p_B) at the band's centre.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from polstd.errors import InputError

#: Nominal centres of HONIR's bands (nm), and how far from a CGI band's centre a band still informs it.
HONIR_BAND_CENTRES_NM = {"V": 550.0, "R": 640.0, "I": 800.0}
BAND_REACH_NM = 100.0
#: The numbers of additional sets the recommendations consider.
SET_LADDER = (1, 3, 6, 12)
MAX_SETS = 100
MIN_SETS_FOR_FIT = 6
RADIAN_DEG = 28.6479  # 90/π: the PA error (deg) of a (q, u) error σ at polarization p is 28.65 σ / p


@dataclass(frozen=True)
class HonirPrecision:
    """Per-set precision of a HONIR set (percent) against V, and where the model comes from."""

    systematic_pct: float
    photon_pct_at_v10: float
    source: str
    n_sets: int = 0

    def per_set_pct(self, v_mag: float | None) -> float:
        """σ_set at V (V = 12 when unknown, as the HONIR night planner assumes)."""
        v = 12.0 if v_mag is None or not math.isfinite(v_mag) else v_mag
        return math.sqrt(self.systematic_pct**2 + self.photon_pct_at_v10**2 * 10 ** (0.4 * (v - 10.0)))


#: Used while the catalog has too few HONIR sets to fit: 0.05 % floor, 0.05 % of photon noise at V = 10
#: (0.07 % at V = 10, 0.13 % at V = 12 per set). polstd's assumption, to be replaced by the fit to the nights.
DEFAULT_HONIR_PRECISION = HonirPrecision(0.05, 0.05, "default (polstd's assumption: no HONIR sets to fit)")


def fit_honir_precision(v_mags: Sequence[float], errors_pct: Sequence[float]) -> HonirPrecision:
    """The precision model fitted to set rows (V, σ in percent); the default with fewer than 6 rows.

    Parameters
    ----------
    v_mags
        Each row's V.
    errors_pct
        Each row's error (q or u), percent.

    Returns
    -------
    HonirPrecision
        The fitted model (non-negative terms) and its source.
    """
    v = np.asarray(v_mags, dtype=float)
    sigma = np.asarray(errors_pct, dtype=float)
    ok = np.isfinite(v) & np.isfinite(sigma) & (sigma > 0)
    if ok.sum() < MIN_SETS_FOR_FIT:
        return DEFAULT_HONIR_PRECISION
    design = np.column_stack([np.ones(ok.sum()), 10 ** (0.4 * (v[ok] - 10.0))])
    coefficients, *_ = np.linalg.lstsq(design, sigma[ok] ** 2, rcond=None)
    floor2, photon2 = (max(float(c), 0.0) for c in coefficients)
    return HonirPrecision(
        math.sqrt(floor2),
        math.sqrt(photon2),
        f"fitted to the catalog's {int(ok.sum())} HONIR set errors",
        int(ok.sum()),
    )


def informing_bands(cgi_centre_nm: float) -> tuple[str, ...]:
    """The HONIR bands within :data:`BAND_REACH_NM` of a CGI band's centre."""
    return tuple(b for b, c in HONIR_BAND_CENTRES_NM.items() if abs(c - cgi_centre_nm) <= BAND_REACH_NM)


def errors_after(
    p_pct: float, p_err_pct: float, pa_err_deg: float, *, sets: int, bands: int, per_set_pct: float
) -> tuple[float, float]:
    """A member's (p, PA) errors after ``sets`` more sets in each of ``bands`` bands.

    Parameters
    ----------
    p_pct, p_err_pct, pa_err_deg
        Its polarization and current errors.
    sets, bands
        The new sets per band, and the bands.
    per_set_pct
        One set's error (percent).

    Returns
    -------
    tuple
        (p error %, PA error °).
    """
    if not 0 <= sets <= MAX_SETS:
        raise InputError(f"sets must be within 0..{MAX_SETS}, got {sets}", field="sets")
    weight = sets * bands / per_set_pct**2
    p_after = 1.0 / math.sqrt(1.0 / max(p_err_pct, 1e-12) ** 2 + weight)
    pa_set = RADIAN_DEG * per_set_pct / max(p_pct, 1e-12)
    pa_after = 1.0 / math.sqrt(1.0 / max(pa_err_deg, 1e-12) ** 2 + sets * bands / pa_set**2)
    return p_after, pa_after


@dataclass(frozen=True)
class SerkowskiFit:
    """A Serkowski fit's parameters and errors (percent, nm; the error of a fixed parameter is 0)."""

    p_max: float
    p_max_err: float
    lambda_max_nm: float
    lambda_max_err_nm: float
    k: float
    k_err: float


def serkowski_shares(fit: SerkowskiFit, centre_nm: float) -> dict[str, float]:
    """Each Serkowski parameter's share of σ(p_B) at the band's centre (percent, first order).

    Parameters
    ----------
    fit
        The fit.
    centre_nm
        The CGI band's centre.

    Returns
    -------
    dict
        ``p_max``, ``lambda_max``, ``k``: abs(∂p_B/∂x) · σ_x, percent.
    """
    x = math.log(fit.lambda_max_nm / centre_nm)
    shape = math.exp(-fit.k * x * x)
    p_band = fit.p_max * shape
    return {
        "p_max": shape * fit.p_max_err,
        "lambda_max": abs(p_band * 2.0 * fit.k * x / fit.lambda_max_nm) * fit.lambda_max_err_nm,
        "k": p_band * x * x * fit.k_err,
    }
