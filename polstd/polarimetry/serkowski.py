"""Serkowski-law fits of multi-band polarimetry in Stokes space, with band-averaged models.

Model (Mizuki et al. 2026, Sect. 4; Serkowski et al. 1975):

    S(λ) = exp[-K ln²(λmax/λ)],   q(λ) = q_max S(λ),   u(λ) = u_max S(λ)

q_max and u_max are independent, λmax and K shared; ``p_max = hypot(q_max, u_max)``,
``θ = ½ atan2(u_max, q_max)`` in [0°, 180°).  Each measurement is compared with
the model averaged over its passband weighted by the stellar spectrum
(:class:`BandDesign`).  Units: q, u, p in percent; λ in nm; angles in degrees.

K prescriptions: ``1.15`` (Serkowski 1975), ``wilking`` (K = -0.10 + 1.86 λmax,
λmax in µm; Wilking et al. 1982), ``whittet`` (K = 0.01 + 1.66 λmax; Whittet et
al. 1992), ``free``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from polstd.cached_attribute import cached_attribute
from polstd.criteria import WEAK_MAX_PCT
from polstd.errors import InputError
from polstd.polarimetry.fit_inputs import MODEL_STATUSES
from polstd.polarimetry.passbands import Passband
from polstd.polarimetry.spectra import Spectrum
from polstd.polarimetry.stokes import MAX_PA_ERROR_DEG, pa_of

__all__ = [
    "ADOPTED_PRIOR",
    "DIFFUSE_ISM_PRIOR",
    "K_MODES",
    "BandDesign",
    "BandPredictionValue",
    "InterstellarPrior",
    "SerkowskiResult",
    "StarData",
    "band_average_serkowski",
    "band_design",
    "fit_serkowski",
    "full_covariance",
    "k_of_lambda",
    "k_prescription",
    "monochromatic_design",
    "padded_designs",
    "polarization_error",
    "position_angle_error",
    "predict_band_polarization",
    "serkowski_curve",
    "serkowski_shape",
    "validate_k_mode",
]

K_MODES = ("1.15", "wilking", "whittet", "free")
RAD_TO_DEG_HALF = float(np.rad2deg(0.5))  # 28.65°: σθ = 28.65° σp / p


@dataclass(frozen=True)
class InterstellarPrior:
    """The prior on λmax (nm) and on K (about its prescription) of a fit whose data do not constrain them."""

    lambda_max_nm: float
    lambda_max_sigma_nm: float
    k_sigma: float
    reference: str


#: Serkowski, Mathewson & Ford (1975): λmax = 545 ± 65 nm for diffuse sight lines (Whittet et al. 1992 find the
#: same mean).  The scatter of fitted K about Wilking's relation (Whittet et al. 1992) is ~0.2.
DIFFUSE_ISM_PRIOR = InterstellarPrior(545.0, 65.0, 0.2, "Serkowski, Mathewson & Ford 1975 (diffuse ISM)")
#: The adopted prior.  Dense clouds extend the λmax distribution to ~1 µm (Whittet et al. 1992's sample spans
#: 350-1150 nm) and a candidate's sight line is not known in advance, so it keeps the diffuse mean and widens
#: the dispersion to 100 nm: bench/report_coverage.py measures on Whittet (1992) how often the V-only Band 4
#: predictions cover the all-band ones with each prior (README, "Prediction errors").
ADOPTED_PRIOR = InterstellarPrior(545.0, 100.0, 0.2, "545 ± 100 nm (SMF75 mean, widened for dense clouds)")
PRIOR_LAMBDA_MAX_NM = ADOPTED_PRIOR.lambda_max_nm
#: λmax of the linear (λmax- and K-fixed) fit that classifies a star as weak, nm: the prior's mean.
FIXED_LAMBDA_MAX_NM = PRIOR_LAMBDA_MAX_NM
#: A fit with χ²_ν above this is flagged ``poor_fit`` (its status is unchanged).
POOR_FIT_CHI2_RED = 3.0
#: Stars with p_max at or below the weak class's limit (percent) are fitted with λmax fixed.
WEAK_P_MAX_PCT = WEAK_MAX_PCT
LAMBDA_MAX_BOUNDS_NM = (150.0, 3000.0)
#: Starting grid of the λmax fits (variable projection), nm.
LAMBDA_START_GRID = np.geomspace(250.0, 2000.0, 40)
K_BOUNDS = (0.01, 10.0)
#: Wavelengths closer than this count as one when judging whether λmax is constrained.
DISTINCT_WAVELENGTH_NM = 20.0
#: λmax counts as constrained when its (inflated) error is below this fraction of it.
MAX_RELATIVE_LAMBDA_ERROR = 0.5
#: A fit's covariance is inflated by sqrt(χ²_ν) when χ²_ν exceeds this (the data scatter more than their
#: errors say); at or below it the errors are kept (a fit never claims more precision than its errors give).
INFLATE_ABOVE_CHI2_RED = 1.0


def covariance_inflation(chi2_red: float | None) -> float:
    """The factor a fit's errors are multiplied by: sqrt(χ²_ν) above :data:`INFLATE_ABOVE_CHI2_RED`, else 1
    (also when χ²_ν is undefined: no degree of freedom).

    Parameters
    ----------
    chi2_red
        The fit's reduced χ², or None.

    Returns
    -------
    float
        The factor (≥ 1).
    """
    return float(np.sqrt(chi2_red)) if chi2_red is not None and chi2_red > INFLATE_ABOVE_CHI2_RED else 1.0


def validate_k_mode(k_mode: str) -> str:
    """The K prescription name, or InputError."""
    mode = str(k_mode).strip().lower()
    if mode in ("1.15", "serkowski"):
        return "1.15"
    if mode not in K_MODES:
        raise InputError(
            f"unknown K prescription {k_mode!r}: choose 1.15, wilking, whittet or free", field="k_mode"
        )
    return mode


def k_prescription(k_mode: str) -> str:
    """The prescription K follows where it is not fitted: the mode's own, 1.15 for K free (the λmax-fixed
    fit, the prior's centre, the start)."""
    return "1.15" if k_mode == "free" else k_mode


def k_of_lambda(k_mode: str, lambda_max_nm: Any) -> tuple[Any, float]:
    """K and dK/dλmax (per nm) of a fixed prescription (``lambda_max_nm`` a number or an array)."""
    lam_um = lambda_max_nm / 1000.0
    if k_mode == "wilking":
        return -0.10 + 1.86 * lam_um, 1.86e-3
    if k_mode == "whittet":
        return 0.01 + 1.66 * lam_um, 1.66e-3
    return 1.15, 0.0


def serkowski_shape(wavelength_nm, lambda_max_nm, k) -> np.ndarray:
    """S(λ) = exp[-K ln²(λmax/λ)]."""
    return np.exp(-k * np.log(lambda_max_nm / np.asarray(wavelength_nm, dtype=float)) ** 2)


@dataclass(frozen=True)
class BandDesign:
    """A passband averaged against a stellar spectrum, collapsed onto a few wavelength nodes.

    ``Σ weights · f(nodes)`` approximates ``∫ f F★ R [λ] dλ / ∫ F★ R [λ] dλ`` for
    any smooth f (the weights come from hat functions on the nodes, so the
    approximation is exact for piecewise-linear f).
    """

    label: str
    nodes_nm: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)

    @property
    def effective_wavelength_nm(self) -> float:
        return float(np.dot(self.weights, self.nodes_nm))

    def average(self, f_values: np.ndarray) -> np.ndarray:
        """Band average of f sampled at the nodes (last axis)."""
        return np.asarray(f_values) @ self.weights


def monochromatic_design(wavelength_nm: float) -> BandDesign:
    """A measurement at one wavelength."""
    return BandDesign(f"{wavelength_nm:g} nm", np.array([float(wavelength_nm)]), np.array([1.0]))


def unnormalized_node_weights(
    passband: Passband, spectrum_wavelength_nm: np.ndarray, spectrum_flux: np.ndarray, nodes_nm: np.ndarray
) -> np.ndarray:
    """∫ φ_j F★ R [λ] dλ for hat functions φ_j on the nodes (not normalized)."""
    lam = passband.wavelength_nm
    flux = np.interp(lam, spectrum_wavelength_nm, spectrum_flux)
    g = passband.response * flux * (lam if passband.photon_counting else 1.0)
    trapezoid = np.empty_like(lam)
    d = np.diff(lam)
    trapezoid[0], trapezoid[-1] = d[0] / 2, d[-1] / 2
    trapezoid[1:-1] = (d[:-1] + d[1:]) / 2
    mass = g * trapezoid
    index = np.clip(np.searchsorted(nodes_nm, lam, side="right") - 1, 0, nodes_nm.size - 2)
    frac = np.clip((lam - nodes_nm[index]) / (nodes_nm[index + 1] - nodes_nm[index]), 0.0, 1.0)
    weights = np.bincount(index, mass * (1 - frac), minlength=nodes_nm.size)
    weights += np.bincount(index + 1, mass * frac, minlength=nodes_nm.size)
    return weights


def passband_nodes(passband: Passband, n_nodes: int = 24) -> np.ndarray:
    """Node wavelengths spanning a passband's response."""
    return np.linspace(passband.wavelength_nm[0], passband.wavelength_nm[-1], n_nodes)


def band_design(passband: Passband, spectrum: Spectrum, n_nodes: int = 24) -> BandDesign:
    """The :class:`BandDesign` of a passband for a stellar spectrum."""
    nodes = passband_nodes(passband, n_nodes)
    weights = unnormalized_node_weights(passband, spectrum.wavelength_nm, spectrum.flux, nodes)
    total = weights.sum()
    if not total > 0:
        raise InputError(f"the spectrum has no flux in passband {passband.name}")
    return BandDesign(passband.name, nodes, weights / total)


def band_average_serkowski(design: BandDesign, lambda_max_nm: float, k: float) -> float:
    """⟨S⟩ over the band."""
    return float(design.average(serkowski_shape(design.nodes_nm, lambda_max_nm, k)))


@dataclass(frozen=True)
class SerkowskiResult:
    """A Serkowski fit (percent, nm, degrees).

    ``covariance`` is over (q_max, u_max, λmax, K), already multiplied by
    ``inflation²``; rows/columns of fixed parameters are zero.
    """

    status: str
    reason: str
    k_mode: str
    n_meas: int
    q_max: float = float("nan")
    u_max: float = float("nan")
    lambda_max_nm: float = float("nan")
    k: float = float("nan")
    lambda_max_free: bool = False
    k_free: bool = False
    covariance: np.ndarray = field(default_factory=lambda: np.full((4, 4), np.nan), repr=False)
    chi2: float = float("nan")
    dof: int = 0
    chi2_red: float | None = None
    inflation: float = 1.0
    #: The priors used, as ((name, centre, sigma), ...): λmax and K of a fit its data do not constrain.
    priors: tuple[tuple[str, float, float], ...] = ()

    @property
    def has_model(self) -> bool:
        return self.status in MODEL_STATUSES

    @property
    def flags(self) -> tuple[str, ...]:
        """``poor_fit`` (χ²_ν > 3) and ``lambda_max_prior`` (λmax and K from the interstellar prior)."""
        flags = []
        if self.chi2_red is not None and self.chi2_red > POOR_FIT_CHI2_RED:
            flags.append("poor_fit")
        if self.priors:
            flags.append("lambda_max_prior")
        return tuple(flags)

    # The derived values in plain floats (math, not numpy): a catalog refit asks for them once per star, and
    # numpy's per-call cost on scalars was most of it.
    @cached_attribute
    def p_max(self) -> float:
        return math.hypot(self.q_max, self.u_max)

    @cached_attribute
    def p_max_err(self) -> float:
        return polarization_error(self.q_max, self.u_max, self.covariance)

    @cached_attribute
    def pa(self) -> float:
        return pa_of(self.q_max, self.u_max)

    @cached_attribute
    def pa_err(self) -> float:
        """σθ in degrees, at most 90° (no information: p_max at or near zero)."""
        return position_angle_error(self.q_max, self.u_max, self.covariance)

    @property
    def lambda_max_err_nm(self) -> float:
        return math.sqrt(max(float(self.covariance[2, 2]), 0.0))

    @property
    def k_err(self) -> float:
        return math.sqrt(max(float(self.covariance[3, 3]), 0.0))


def polarization_error(q: float, u: float, covariance_qu: np.ndarray) -> float:
    """σ of p = hypot(q, u) from the (q, u) covariance, never below the mean per-component error.

    Far from zero this is the linear (radial) propagation; near p = 0 the radial direction is undefined and
    the linear error vanishes (a measured 0.0 ± 0.1 % would become 0.000 ± 0.000 %), so σp is at least
    sqrt((σq² + σu²)/2), what the (q, u) errors put on p there.
    """
    c00, c11, c01 = _qu_covariance(covariance_qu)
    q, u = float(q), float(u)  # numpy scalars cost several times as much per operation
    floor = 0.5 * (c00 + c11)
    p = math.hypot(q, u)
    radial = (q * q * c00 + u * u * c11 + 2 * q * u * c01) / (p * p) if p > 0 else 0.0
    return math.sqrt(max(radial, floor, 0.0))


def _qu_covariance(covariance) -> tuple[float, float, float]:
    """σq², σu² and cov(q, u) from a covariance whose first two rows and columns are (q, u)'s."""
    return float(covariance[0][0]), float(covariance[1][1]), float(covariance[0][1])


def position_angle_error(q: float, u: float, covariance_qu: np.ndarray) -> float:
    """σθ (degrees) from the (q, u) covariance: the tangential error over 2p, at most 90°."""
    c00, c11, c01 = _qu_covariance(covariance_qu)
    q, u = float(q), float(u)
    p2 = q * q + u * u
    if p2 == 0:
        return MAX_PA_ERROR_DEG
    tangential = (u * u * c00 + q * q * c11 - 2 * q * u * c01) / p2
    return min(RAD_TO_DEG_HALF * math.sqrt(max(tangential, 0.0) / p2), MAX_PA_ERROR_DEG)


@dataclass(frozen=True)
class StarData:
    """Measurements of one star prepared for fitting (percent)."""

    designs: list[BandDesign]
    q: np.ndarray
    u: np.ndarray
    sigma: np.ndarray

    @property
    def n(self) -> int:
        return len(self.designs)

    def stacked(self) -> tuple[np.ndarray, np.ndarray]:
        """Nodes and weights padded to one (n, m) array each (zero weights pad)."""
        return padded_designs(self.designs)


def padded_designs(designs: list[BandDesign], width: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the designs as (len(designs), width) arrays, ``width`` at least the most nodes of
    any (zero weights pad; padded nodes sit at 545 nm, so their logarithm is finite).  Each distinct design
    object is copied in once (the stars of one Teff share their designs: a catalog has a few hundred for
    40,000 stars)."""
    position: dict[int, int] = {}
    distinct: list[BandDesign] = []
    for d in designs:
        if id(d) not in position:
            position[id(d)] = len(distinct)
            distinct.append(d)
    width = max([d.nodes_nm.size for d in distinct] + ([width] if width is not None else []))
    nodes = np.full((len(distinct), width), FIXED_LAMBDA_MAX_NM)
    weights = np.zeros((len(distinct), width))
    for i, d in enumerate(distinct):
        nodes[i, : d.nodes_nm.size] = d.nodes_nm
        weights[i, : d.weights.size] = d.weights
    index = [position[id(d)] for d in designs]
    return nodes[index], weights[index]


def distinct_wavelengths(designs: list[BandDesign]) -> int:
    effective = np.sort([d.effective_wavelength_nm for d in designs])
    return int(1 + np.sum(np.diff(effective) > DISTINCT_WAVELENGTH_NM)) if effective.size else 0


def _solve_linear(data: StarData, k_mode: str) -> tuple[np.ndarray, np.ndarray, float]:
    """The λmax- and K-fixed model is linear in (q_max, u_max): its least-squares solution in closed form."""
    k = k_of_lambda(k_mode, FIXED_LAMBDA_MAX_NM)[0]
    s = np.array([band_average_serkowski(d, FIXED_LAMBDA_MAX_NM, k) for d in data.designs])
    w = 1.0 / data.sigma**2
    norm = float(np.sum(w * s**2))
    q_max, u_max = float(np.sum(w * s * data.q) / norm), float(np.sum(w * s * data.u) / norm)
    chi2 = float(np.sum(w * ((q_max * s - data.q) ** 2 + (u_max * s - data.u) ** 2)))
    cov = np.zeros((4, 4))
    cov[0, 0] = cov[1, 1] = 1.0 / norm
    return np.array([q_max, u_max, FIXED_LAMBDA_MAX_NM, k]), cov, chi2


@dataclass(frozen=True)
class _NonlinearModel:
    """The band-averaged Serkowski model of one star as a function of its free parameters.

    The parameter vector is (q_max, u_max[, ln λmax][, K]): λmax is fitted as ln λmax (always positive, and
    better conditioned).  With ``prior`` both λmax and K are free and two residuals pull them towards the
    interstellar prior (an :class:`InterstellarPrior`: λmax ± its σ, and K towards its prescription ± its σ):
    the maximum a posteriori fit, whose covariance is the posterior's.
    """

    data: StarData
    k_mode: str
    free_lambda: bool
    free_k: bool
    log_nodes: np.ndarray
    weights: np.ndarray
    prior: InterstellarPrior | None = None

    @classmethod
    def of(
        cls,
        data: StarData,
        k_mode: str,
        free_lambda: bool,
        free_k: bool,
        prior: InterstellarPrior | None = None,
    ) -> _NonlinearModel:
        nodes, weights = data.stacked()
        with_prior = prior is not None
        return cls(
            data, k_mode, free_lambda or with_prior, free_k or with_prior, np.log(nodes), weights, prior
        )

    def single_design(self) -> bool:
        """Whether every measurement has the same band shape (the same quadrature nodes and weights)."""
        nodes, weights = self.log_nodes, self.weights
        return bool(np.all(nodes == nodes[0]) and np.all(weights == weights[0]))

    @property
    def prescription(self) -> str:
        return k_prescription(self.k_mode)

    def unpack(self, x):
        lam = float(np.exp(x[2])) if self.free_lambda else FIXED_LAMBDA_MAX_NM
        if self.free_k:
            k, dk = x[3 if self.free_lambda else 2], 0.0
        else:
            k, dk = k_of_lambda(self.k_mode, lam)
        return x[0], x[1], lam, k, dk

    def _shapes(self, lam, k):
        ln = np.log(lam) - self.log_nodes
        return np.exp(-k * ln**2), ln

    def residuals(self, x):
        q_max, u_max, lam, k, _ = self.unpack(x)
        s = np.sum(self.weights * self._shapes(lam, k)[0], axis=1)
        d = self.data
        data = np.concatenate([(q_max * s - d.q) / d.sigma, (u_max * s - d.u) / d.sigma])
        if self.prior is None:
            return data
        k_centre = k_of_lambda(self.prescription, lam)[0]
        return np.concatenate(
            [
                data,
                [
                    (lam - self.prior.lambda_max_nm) / self.prior.lambda_max_sigma_nm,
                    (k - k_centre) / self.prior.k_sigma,
                ],
            ]
        )

    def jacobian(self, x):
        q_max, u_max, lam, k, dk = self.unpack(x)
        s_nodes, ln = self._shapes(lam, k)
        s = np.sum(self.weights * s_nodes, axis=1)
        sigma = self.data.sigma
        columns = [
            np.concatenate([s / sigma, np.zeros_like(s)]),
            np.concatenate([np.zeros_like(s), s / sigma]),
        ]
        if self.free_lambda:
            # dS/d ln λmax = λmax dS/dλmax = S (-2K ln(λmax/λ) - λmax ln² dK/dλmax)
            ds = np.sum(self.weights * s_nodes * (-2 * k * ln - lam * ln**2 * dk), axis=1)
            columns.append(np.concatenate([q_max * ds, u_max * ds]) / np.concatenate([sigma, sigma]))
        if self.free_k:
            ds = np.sum(self.weights * s_nodes * (-(ln**2)), axis=1)
            columns.append(np.concatenate([q_max * ds, u_max * ds]) / np.concatenate([sigma, sigma]))
        jac = np.column_stack(columns)
        if self.prior is None:
            return jac
        dk_centre = k_of_lambda(self.prescription, lam)[1] * lam  # d K_prescription / d ln λmax
        rows = np.array(
            [
                [0.0, 0.0, lam / self.prior.lambda_max_sigma_nm, 0.0],
                [0.0, 0.0, -dk_centre / self.prior.k_sigma, 1.0 / self.prior.k_sigma],
            ]
        )
        return np.vstack([jac, rows])

    def start(self, lambda_start: float) -> np.ndarray:
        """For each λmax on a grid (and K at its prescription or 1.15) q_max and u_max are linear, so the best
        χ² per grid point is closed form (variable projection); the start is the best grid point (the prior's
        centre for a prior fit)."""
        q, u, w = self.data.q, self.data.u, 1.0 / self.data.sigma**2
        with_prior = self.prior is not None
        grid = (
            np.array([self.prior.lambda_max_nm])
            if self.prior is not None
            else (LAMBDA_START_GRID if self.free_lambda else np.array([lambda_start]))
        )
        k_grid = (
            np.array([k_of_lambda(self.prescription if with_prior else self.k_mode, g)[0] for g in grid])
            if (with_prior or not self.free_k)
            else np.full(grid.size, 1.15)
        )
        s_grid = np.einsum(
            "nm,gnm->gn",
            self.weights,
            np.exp(-k_grid[:, None, None] * (np.log(grid)[:, None, None] - self.log_nodes[None]) ** 2),
        )
        norm = s_grid**2 @ w
        qg, ug = (s_grid * q) @ w / norm, (s_grid * u) @ w / norm
        chi2_grid = ((qg[:, None] * s_grid - q) ** 2 + (ug[:, None] * s_grid - u) ** 2) @ w
        best = int(np.argmin(chi2_grid))
        return np.array(
            [qg[best], ug[best]]
            + ([np.log(grid[best])] if self.free_lambda else [])
            + ([k_grid[best]] if self.free_k else [])
        )

    def data_chi2(self, x) -> float:
        """χ² of the measurements alone (without the prior's residuals)."""
        r = self.residuals(x)
        return float(np.sum(r[: 2 * self.data.n] ** 2))

    def covariance(self, jac: np.ndarray, lam: float) -> np.ndarray:
        """(JᵀJ)⁻¹ over (q_max, u_max, λmax, K), zero for fixed parameters; λmax in nm."""
        try:
            cov_free = np.linalg.inv(jac.T @ jac)
        except np.linalg.LinAlgError:
            cov_free = np.linalg.pinv(jac.T @ jac)
        return full_covariance(cov_free, lam, free_lambda=self.free_lambda, free_k=self.free_k)


def full_covariance(cov_free: np.ndarray, lam, *, free_lambda: bool, free_k: bool) -> np.ndarray:
    """The (q_max, u_max, λmax, K) covariance from the free parameters' (q_max, u_max[, ln λmax][, K]),
    zero for fixed parameters, λmax in nm (``cov_free`` may have leading axes, one per star, as ``lam``)."""
    index = np.array([0, 1] + ([2] if free_lambda else []) + ([3] if free_k else []))
    cov = np.zeros(cov_free.shape[:-2] + (4, 4))
    cov[..., index[:, None], index[None, :]] = cov_free
    scale = np.asarray(lam, dtype=float)[..., None]
    cov[..., 2, :] *= scale  # from ln λmax back to λmax
    cov[..., :, 2] *= scale
    return cov


def _solve(
    data: StarData,
    k_mode: str,
    free_lambda: bool,
    free_k: bool,
    lambda_start: float,
    *,
    prior: InterstellarPrior | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares; returns the full parameter vector, its (uninflated) covariance, and the data's χ²."""
    if not (free_lambda or free_k or prior is not None):
        return _solve_linear(data, k_mode)
    model = _NonlinearModel.of(data, k_mode, free_lambda, free_k, prior)
    if prior is not None and model.single_design():
        # One band shape for every measurement: λmax and K only rescale it, which q_max and u_max absorb, so
        # the data's χ² does not depend on them and the maximum a posteriori is the prior's centre with the
        # linear (q_max, u_max) there — exactly the start point (its gradient vanishes).  No iterations.
        x = model.start(lambda_start)
        q_max, u_max, lam, k, _ = model.unpack(x)
        return np.array([q_max, u_max, lam, k]), model.covariance(model.jacobian(x), lam), model.data_chi2(x)
    # Levenberg-Marquardt (MINPACK) from a good start; a λmax that runs off to implausible values is caught
    # by the caller's bound check and refitted with the prior.
    from scipy.optimize import least_squares  # imported here: reading a star's values needs no optimizer

    with np.errstate(over="ignore", invalid="ignore"):
        solution = least_squares(
            model.residuals, model.start(lambda_start), jac=model.jacobian, method="lm", x_scale="jac"
        )
    if model.free_lambda:
        solution.x[2] = np.clip(solution.x[2], *np.log(LAMBDA_MAX_BOUNDS_NM))
    if model.free_k:
        solution.x[-1] = np.clip(solution.x[-1], *K_BOUNDS)
    if not solution.success or not np.all(np.isfinite(solution.x)):
        raise RuntimeError(f"least squares did not converge: {solution.message}")
    q_max, u_max, lam, k, _ = model.unpack(solution.x)
    return (
        np.array([q_max, u_max, lam, k]),
        model.covariance(model.jacobian(solution.x), lam),
        model.data_chi2(solution.x),
    )


def fit_result(
    n: int,
    fitted: tuple[np.ndarray, np.ndarray, float],
    *,
    free_lambda: bool,
    free_k: bool,
    status: str,
    reason: str,
    k_mode: str,
    priors: tuple = (),
) -> SerkowskiResult:
    """The result of a fit of ``n`` measurements (``fitted``: parameters, covariance, data χ²), its covariance
    inflated by sqrt(χ²_ν) when χ²_ν > 1 (ν = 2N − free parameters + priors)."""
    params, cov, chi2 = fitted
    dof = 2 * n - (2 + int(free_lambda) + int(free_k)) + len(priors)
    chi2_red = chi2 / dof if dof > 0 else None
    inflation = covariance_inflation(chi2_red)
    return SerkowskiResult(
        status,
        reason,
        k_mode,
        n,
        params[0],
        params[1],
        params[2],
        params[3],
        free_lambda,
        free_k,
        cov * inflation**2,
        chi2,
        dof,
        chi2_red,
        inflation,
        priors,
    )


def _fixed_fit(data: StarData, k_mode: str) -> SerkowskiResult:
    """The λmax-fixed (linear) fit that classifies a star; K free becomes K = 1.15."""
    mode = k_prescription(k_mode)
    return fit_result(
        data.n,
        _solve(data, mode, False, False, FIXED_LAMBDA_MAX_NM),
        free_lambda=False,
        free_k=False,
        status="lambda_max_fixed",
        reason="",
        k_mode=mode,
    )


def prior_terms(k_mode: str, prior: InterstellarPrior) -> tuple[tuple[str, float, float], ...]:
    """The priors of a prior fit as :attr:`SerkowskiResult.priors` lists them: λmax, and K about the
    prescription (1.15 for K free) at the prior's λmax."""
    prescription = k_prescription(k_mode)
    return (
        ("lambda_max_nm", prior.lambda_max_nm, prior.lambda_max_sigma_nm),
        ("K", k_of_lambda(prescription, prior.lambda_max_nm)[0], prior.k_sigma),
    )


def prior_fit_reason(reason: str, prior: InterstellarPrior) -> str:
    """The reason of a prior fit: why the star takes the prior, and which prior."""
    return (
        f"{reason}; λmax and K from the interstellar prior ({prior.lambda_max_nm:.0f} ± "
        f"{prior.lambda_max_sigma_nm:.0f} nm, K ± {prior.k_sigma:g}) updated by the data"
    )


def weak_reason(p_max_fixed: float) -> str:
    """Why a star whose λmax-fixed fit gives ``p_max_fixed`` (percent) takes the prior (the caller decides)."""
    return (
        f"weakly polarized (p_max {p_max_fixed:.3f} % ≤ {WEAK_P_MAX_PCT} % "
        f"with λmax at {FIXED_LAMBDA_MAX_NM:.0f} nm)"
    )


def underdetermined_reason(distinct: int, n: int) -> str:
    """Why a star with ``distinct`` wavelengths in ``n`` measurements takes the prior."""
    return f"λmax not constrained: {distinct} distinct wavelength(s), {n} measurement(s)"


def lambda_max_constrained(n: int, distinct: int, free_k: bool) -> bool:
    """Whether ``n`` measurements at ``distinct`` wavelengths can constrain λmax (and K when it is free)."""
    return 2 * n >= 3 + int(free_k) and distinct >= 2 + int(free_k)


def _prior_fit(data: StarData, k_mode: str, reason: str, prior: InterstellarPrior) -> SerkowskiResult:
    """λmax and K from the interstellar prior updated by the data (see :class:`_NonlinearModel`)."""
    fitted = _solve(data, k_mode, True, True, prior.lambda_max_nm, prior=prior)
    return fit_result(
        data.n,
        fitted,
        free_lambda=True,
        free_k=True,
        status="lambda_max_prior",
        reason=prior_fit_reason(reason, prior),
        k_mode=k_mode,
        priors=prior_terms(k_mode, prior),
    )


def unconstrained_reason(fit: SerkowskiResult) -> str | None:
    """Why a fitted λmax cannot be kept (at a bound, or too uncertain), or None."""
    lam_lo, lam_hi = LAMBDA_MAX_BOUNDS_NM
    if not (lam_lo * 1.01 < fit.lambda_max_nm < lam_hi * 0.99):
        return f"λmax not constrained ({fit.lambda_max_nm:.0f} nm at its bound)"
    if not (fit.lambda_max_err_nm < MAX_RELATIVE_LAMBDA_ERROR * fit.lambda_max_nm):
        return (
            f"λmax not constrained ({fit.lambda_max_nm:.0f} nm σλmax {fit.lambda_max_err_nm:.0f} nm ≥ "
            f"{100 * MAX_RELATIVE_LAMBDA_ERROR:g} % of λmax)"
        )
    return None


def fit_serkowski(
    data: StarData, k_mode: str = "1.15", prior: InterstellarPrior = ADOPTED_PRIOR
) -> SerkowskiResult:
    """Fit q and u together against the band-averaged Serkowski model.

    Weakly polarized stars (p_max ≤ 0.5 % with λmax at the prior's mean) and
    stars whose λmax is not constrained take λmax and K from ``prior``
    updated by their data (status ``lambda_max_prior``).  λmax counts as
    constrained when the measurements span at least two wavelengths more than
    20 nm apart (three for K free), the fitted λmax is not at a bound, and its
    inflated error is below half its value.  Uncertainties are multiplied by
    sqrt(χ²_ν) when χ²_ν > 1 (ν = 2N - free parameters); never shrunk.
    Never raises for bad data: the status says what happened.
    """
    k_mode = validate_k_mode(k_mode)
    n = data.n
    if n == 0:
        return SerkowskiResult("underdetermined", "no measurements", k_mode, 0)
    if np.any(~np.isfinite(data.q)) or np.any(~np.isfinite(data.u)) or np.any(~(data.sigma > 0)):
        return SerkowskiResult(
            "failed", "non-finite values or non-positive errors in the measurements", k_mode, n
        )

    try:
        free_k = k_mode == "free"
        distinct = distinct_wavelengths(data.designs)
        preliminary = _fixed_fit(data, k_mode)
        if preliminary.p_max <= WEAK_P_MAX_PCT:
            return _prior_fit(data, k_mode, weak_reason(preliminary.p_max), prior)
        if not lambda_max_constrained(n, distinct, free_k):
            return _prior_fit(data, k_mode, underdetermined_reason(distinct, n), prior)
        full = fit_result(
            data.n,
            _solve(data, k_mode, True, free_k, FIXED_LAMBDA_MAX_NM),
            free_lambda=True,
            free_k=free_k,
            status="ok",
            reason="",
            k_mode=k_mode,
        )
        why = unconstrained_reason(full)
        return full if why is None else _prior_fit(data, k_mode, why, prior)
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
        return SerkowskiResult("failed", str(exc), k_mode, n)


class BandPredictionValue(NamedTuple):
    """Predicted polarization in a band (percent, degrees).  A named tuple: a catalog refit makes one per
    star and band, and a frozen dataclass cost several times as much to create."""

    band: str
    p: float
    p_err: float
    p_err_cov: float
    pa: float
    pa_err: float
    q: float
    u: float


def predict_band_polarization(fit: SerkowskiResult, design: BandDesign, band: str) -> BandPredictionValue:
    """Band-averaged prediction with two uncertainties, of which ``p_err`` is the larger.

    The paper's method: the model evaluated at the ±1σ excursions of p_max, λmax and K (those with an
    uncertainty: fitted, or from the prior), contributions added in quadrature — it ignores the parameters'
    correlations.  ``p_err_cov``: the linear propagation of the full covariance to the band's (q, u), with
    :func:`polarization_error` (which does not vanish at p = 0).  polstd adopts the larger as ``p_err``.
    """
    lam, k = fit.lambda_max_nm, fit.k
    # Every (λmax, K) the prediction needs — the fit, the ±1σ excursions, the finite-difference steps — in one
    # array evaluation of the band average (a catalog's predictions call this a hundred thousand times).
    lams, ks = [lam], [k]
    e_lam, h_lam = fit.lambda_max_err_nm, max(1e-3 * lam, 1e-6)
    e_k, h_k = fit.k_err, 1e-4
    if fit.lambda_max_free:
        lams += [lam + e_lam, max(lam - e_lam, 1.0), lam + h_lam, lam - h_lam]
        ks += [k] * 4
    if fit.k_free:
        lams += [lam] * 4
        ks += [k + e_k, max(k - e_k, 1e-6), k + h_k, k - h_k]
    values = iter(_band_averages(fit, design, np.array(lams), np.array(ks)).tolist())
    s = next(values)
    p_max = fit.p_max
    contributions = [s * fit.p_max_err]
    # d(q_band, u_band)/d(q_max, u_max, λmax, K)
    jac = np.zeros((2, 4))
    jac[0, 0] = jac[1, 1] = s
    if fit.lambda_max_free:
        up, down, step_up, step_down = (next(values) for _ in range(4))
        contributions.append(p_max * (up - down) / 2)
        ds = (step_up - step_down) / (2 * h_lam)
        jac[:, 2] = [fit.q_max * ds, fit.u_max * ds]
    if fit.k_free:
        up, down, step_up, step_down = (next(values) for _ in range(4))
        contributions.append(p_max * (up - down) / 2)
        ds = (step_up - step_down) / (2 * h_k)
        jac[:, 3] = [fit.q_max * ds, fit.u_max * ds]
    q, u = fit.q_max * s, fit.u_max * s
    covariance_qu = jac @ fit.covariance @ jac.T
    p_err_paper = float(np.sqrt(np.sum(np.square(contributions))))
    p_err_cov = polarization_error(q, u, covariance_qu)
    return BandPredictionValue(
        band=band,
        p=p_max * s,
        p_err=max(p_err_paper, p_err_cov),
        p_err_cov=p_err_cov,
        pa=fit.pa,
        pa_err=position_angle_error(q, u, covariance_qu),
        q=q,
        u=u,
    )


def _band_averages(fit: SerkowskiResult, design: BandDesign, lams: np.ndarray, ks: np.ndarray) -> np.ndarray:
    """⟨S⟩ over the band at each (λmax, K); K from the fit's prescription when it was not fitted."""
    if not fit.k_free:
        ks = np.broadcast_to(k_of_lambda(fit.k_mode, lams)[0], lams.shape)
    return design.average(serkowski_shape(design.nodes_nm[None, :], lams[:, None], np.asarray(ks)[:, None]))


def serkowski_curve(
    p_max: float, lambda_max_nm: float, k: float, pa_deg: float, wavelength_nm: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Monochromatic model p, q, u (percent) on a wavelength grid."""
    p = p_max * serkowski_shape(wavelength_nm, lambda_max_nm, k)
    two_theta = np.deg2rad(2 * pa_deg)
    return p, p * np.cos(two_theta), p * np.sin(two_theta)
