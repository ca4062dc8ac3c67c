"""The first-order budget of a calibrator triplet in closed form: a pair of polarized stars first, then every
weak star of the pair at once, through a quadratic form of its (q, u).

At roll r the target's estimate is ``S_est = X Y⁻¹ S_obs`` with ``Y = M'(X + ΔS) + noise`` (M' = T·A·M, the
instrument seen through the analyzer).  To first order in every error source, with ``K = X⁻¹ s_t`` (the target
written in the calibrators' columns, where conditioning enters: K grows as X becomes singular),

    ΔS_est = M'⁻¹ (Δs_obs − Σ_k K_k Δy_k),

so that

* a calibrator's p or θ error, Δy_k = M' Δs_k, moves the estimate by −K_k Δs_k, whatever the instrument;
* the weak star, reconstructed as unpolarized while its true (q, u) is w, moves it by −K_w (0, w'_r) with w'_r
  its instrument-frame (q, u) at roll r: the deterministic offset and its random error are both linear in w;
* the detector response f, when shared by the calibrators at one roll: Σ_k K_k c_k = c_t (the channel
  intensities add up as the Stokes vectors do), so its error is the target's channels times (δf_target − δf_cal);
  drawn per visit, each calibrator's enters as its photometric noise does,
  independent of the calibrators;
* photometric noise: calibrator k's enters weighted by K_k, the target's directly.

Δp_r = g_r · ΔS_est with g_r = (−p_t, cos 2θ'_t, sin 2θ'_t), and Δp = mean_r Δp_r.  The weak star's
contribution, averaged over the target grid, is ``σ_w² E + wᵀ G w`` with ``E`` and the 2×2 ``G`` the pair's
(:class:`PairTerms`): a pair is computed once and all its weak stars are scored by a few operations each.
Fractions inside; the scores are in percentage points.  Tested against forward differences of the Monte Carlo's
own engine (:mod:`polstd.budget.screening`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polstd.budget.engine import ANALYZER, CHANNELS_TO_STOKES, TERM_KEYS, adjugate_rows


@dataclass(frozen=True)
class ScreeningModel:
    """What the first-order budget depends on besides the calibrators: the instrument, the detector and noise
    levels (percent, as in :class:`~polstd.budget.inputs.BudgetInputs`), the targets ((T, 2): p %, PA °) and
    the target's rolls (engine convention θ' = θ − φ)."""

    mueller: np.ndarray
    targets: np.ndarray
    target_rolls_deg: tuple[float, ...]
    flat_pct: float = 0.5
    cti_pct: float = 1.0
    noise_target_pct: float = 1.0
    noise_cal_pct: tuple[float, float, float] = (0.33, 0.33, 0.33)
    target_detector_per_roll: bool = True
    detector_response: str = "shared"

    @classmethod
    def of(cls, inputs, targets: np.ndarray, target_rolls_deg) -> ScreeningModel:
        """The model of a :class:`~polstd.budget.inputs.BudgetInputs` (its noise, detector and instrument)."""
        return cls(
            np.asarray(inputs.mueller, dtype=float),
            np.asarray(targets, dtype=float).reshape(-1, 2),
            tuple(float(r) for r in target_rolls_deg),
            inputs.flat_pct,
            inputs.cti_pct,
            inputs.noise_target_pct,
            tuple(float(x) for x in inputs.noise_cal_pct),  # type: ignore[arg-type]
            inputs.target_detector_per_roll,
            inputs.detector_response,
        )

    @property
    def analyzer_mueller(self) -> np.ndarray:
        """A·M (4×3): Stokes to channel intensities."""
        return ANALYZER @ self.mueller

    @property
    def channel_response(self) -> np.ndarray:
        """M'⁻¹ T (3×4): an error in the channels to an error in the estimated Stokes vector."""
        return np.linalg.solve(CHANNELS_TO_STOKES @ self.analyzer_mueller, CHANNELS_TO_STOKES)


def _target_stokes(model: ScreeningModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per target and roll (T, R, 1): the target's p and its instrument-frame (q, u)."""
    p = model.targets[:, 0][:, None, None] / 100.0
    two = np.deg2rad(
        2.0 * (model.targets[:, 1][:, None, None] - np.array(model.target_rolls_deg)[None, :, None])
    )
    return p, p * np.cos(two), p * np.sin(two)


def _rotate(angle_rad, x, y):
    cos, sin = np.cos(angle_rad), np.sin(angle_rad)
    return x * cos - y * sin, x * sin + y * cos


@dataclass(frozen=True)
class Linearization:
    """The estimate's linearization at the nominal state, per target, roll and triplet (T, R, n): the
    coefficients K' = S₀⁻¹ s_t of the calibrators (weak, a, b), the gradient g' = ∇p · X S₀⁻¹ of the estimated
    LPF with respect to the calibration's Stokes errors, the estimated LPF, and the calibrators' true
    instrument-frame (q, u) (3, R, n)."""

    k: np.ndarray
    g: np.ndarray
    p_est: np.ndarray
    q: np.ndarray
    u: np.ndarray


def linearize(model: ScreeningModel, q: np.ndarray, u: np.ndarray) -> Linearization:
    """Linearize at the calibrators' true instrument-frame (q, u) (3, R, n: weak, a, b), with X's weak
    column (1, 0, 0)."""
    _, tq, tu = _target_stokes(model)
    ones = np.ones_like(q[0])
    rows, det = adjugate_rows([(ones, q[k], u[k]) for k in range(3)])
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = [tuple(c / det for c in row) for row in rows]  # rows of S₀⁻¹
        shape = np.broadcast_shapes(tq.shape, q[0].shape)
        k = np.stack([np.broadcast_to(row[0] + row[1] * tq + row[2] * tu, shape) for row in inverse])
        est_q, est_u = k[1] * q[1] + k[2] * q[2], k[1] * u[1] + k[2] * u[2]
        p_est = np.hypot(est_q, est_u)
        g = (-p_est, est_q / p_est, est_u / p_est)
    # gᵀ X S₀⁻¹: X's columns are the true ones but the weak star's, (1, 0, 0).
    gx = (g[0], g[0] + g[1] * q[1] + g[2] * u[1], g[0] + g[1] * q[2] + g[2] * u[2])
    g_cal = np.stack([sum(gx[m] * inverse[m][j] for m in range(3)) for j in range(3)])
    return Linearization(k, g_cal, p_est, q, u)


def _noise_terms(model: ScreeningModel, lin: Linearization) -> dict[tuple[str, int | None], np.ndarray]:
    """Every calibrator's noise, the detector and the target's noise, per target (T, n) (fractions²)."""
    n_rolls = lin.q.shape[1]
    am = model.analyzer_mueller
    response = model.channel_response
    v = np.stack([sum(lin.g[i] * response[i, j] for i in range(3)) for j in range(4)])  # (4, T, R, n)
    terms: dict[tuple[str, int | None], np.ndarray] = {}
    per_member = []  # each calibrator's channels' weight, squared: its noise's, and its own detector's
    for m in range(3):
        channels = np.stack([am[j, 0] + am[j, 1] * lin.q[m] + am[j, 2] * lin.u[m] for j in range(4)])[:, None]
        weighted = lin.k[m][None] * v * channels / n_rolls
        per_member.append(np.sum(weighted**2, axis=(0, 2)))
        terms[("calibrator_noise", m)] = per_member[-1] * (model.noise_cal_pct[m] / 100.0) ** 2
    _, tq, tu = _target_stokes(model)
    target = v * np.stack([am[j, 0] + am[j, 1] * tq + am[j, 2] * tu for j in range(4)]) / n_rolls
    per_roll = np.sum(target**2, axis=(0, 2))
    shared = per_roll if model.target_detector_per_roll else np.sum(np.sum(target, axis=2) ** 2, axis=0)
    # the calibrators' F (redrawn at each roll): shared, it moves their channels as it moves the target's; per
    # visit, each calibrator's as its noise does
    # (a window's groups depend on the candidates' dates, which this model does not see: it screens a window
    # as per visit, and the plan's Monte Carlo stages group each candidate by its dates)
    calibrators = per_roll if model.detector_response == "shared" else sum(per_member)
    detector = calibrators + shared
    terms[("flat_field", None)] = detector * (model.flat_pct / 100.0) ** 2
    terms[("cti", None)] = detector * (model.cti_pct / 100.0) ** 2
    terms[("target_noise", None)] = per_roll * (model.noise_target_pct / 100.0) ** 2
    return terms


@dataclass(frozen=True)
class PairTerms:
    """A pair's first-order budget per target (fractions², arrays (T, n) over targets and pairs).

    ``terms`` holds the per-term variances but the weak star's own p and θ errors (the pair's p and θ errors,
    every calibrator's noise, the detector and the target).  ``jw`` (2, T, n) is J̃: the weak star's (q, u)
    error, in its frame at roll offset 0 (:func:`weak_phase`), moves Δp by J̃·δw, so its random error enters
    as σ_w² |J̃|² — and, linearized about an unpolarized weak star, its (q, u) w itself as (J̃·w)².  ``offset``
    (T, n) is the exact deterministic offset at the linearization point (0 about an unpolarized weak star)."""

    terms: dict[tuple[str, int | None], np.ndarray]
    jw: np.ndarray
    offset: np.ndarray

    @property
    def pair_variance(self) -> np.ndarray:
        """(T, n): every term but the weak star's p and θ errors."""
        return np.sum(np.stack(list(self.terms.values())), axis=0)

    @property
    def weak_error(self) -> np.ndarray:
        """(T, n): |J̃|², the weak star's random error enters as σ_w² times it."""
        return self.jw[0] ** 2 + self.jw[1] ** 2

    def form_parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c, ρ, χ) (n,) of the target-averaged ``mean_T (J̃·u(β))² = c + ρ cos(2β − χ)``."""
        g11, g22 = np.mean(self.jw[0] ** 2, axis=0), np.mean(self.jw[1] ** 2, axis=0)
        g12 = np.mean(self.jw[0] * self.jw[1], axis=0)
        return (g11 + g22) / 2.0, np.hypot((g11 - g22) / 2.0, g12), np.arctan2(g12, (g11 - g22) / 2.0)


def weak_frame_qu(p_frac, beta, weak_roll_offsets_deg) -> tuple[np.ndarray, np.ndarray]:
    """The weak star's instrument-frame (q, u) (R, n) at each roll, from its LPF and frame angle β."""
    offsets = np.deg2rad(2.0 * np.asarray(weak_roll_offsets_deg, dtype=float))[:, None]
    p = np.asarray(p_frac, dtype=float)
    return p * np.cos(np.asarray(beta) - offsets), p * np.sin(np.asarray(beta) - offsets)


def pair_terms(
    model: ScreeningModel,
    *,
    p_frac,
    p_err_frac,
    pa_deg,
    pa_err_deg,
    rolls_deg,
    weak_roll_offsets_deg,
    weak_qu=None,
) -> PairTerms:
    """The first-order budget of pairs (see the module docstring): ``p_frac``, ``p_err_frac``, ``pa_deg``,
    ``pa_err_deg`` (2, n) of the polarized stars, ``rolls_deg`` (2, R, n) their rolls and
    ``weak_roll_offsets_deg`` (R,) the weak star's rolls about its own nominal roll (engine convention: the
    weak star's nominal roll enters through its frame angle, :func:`weak_phase`).  Linearized about an
    unpolarized weak star, or about the weak star's true instrument-frame ``weak_qu`` ((q, u), each (R, n):
    :func:`weak_frame_qu`), which also gives the exact offset."""
    two_alpha = np.deg2rad(
        2.0 * (np.asarray(pa_deg, dtype=float)[:, None, :] - np.asarray(rolls_deg, dtype=float))
    )
    p = np.asarray(p_frac, dtype=float)
    pair_q, pair_u = p[:, None, :] * np.cos(two_alpha), p[:, None, :] * np.sin(two_alpha)
    weak_q, weak_u = (np.zeros_like(pair_q[0]),) * 2 if weak_qu is None else weak_qu
    shape = pair_q[0].shape
    lin = linearize(
        model,
        np.stack([np.broadcast_to(weak_q, shape), pair_q[0], pair_q[1]]),
        np.stack([np.broadcast_to(weak_u, shape), pair_u[0], pair_u[1]]),
    )
    terms: dict[tuple[str, int | None], np.ndarray] = {}
    for m in range(2):
        cos, sin = np.cos(two_alpha[m]), np.sin(two_alpha[m])
        along = np.mean(-lin.k[m + 1] * (lin.g[1] * cos + lin.g[2] * sin), axis=1)
        across = (
            np.mean(-lin.k[m + 1] * 2.0 * p[m] * (lin.g[2] * cos - lin.g[1] * sin), axis=1) * np.pi / 180.0
        )
        terms[("calibrator_lpf", m + 1)] = along**2 * np.asarray(p_err_frac, dtype=float)[m] ** 2
        terms[("calibrator_pa", m + 1)] = across**2 * np.asarray(pa_err_deg, dtype=float)[m] ** 2
    terms.update(_noise_terms(model, lin))
    offsets = np.deg2rad(2.0 * np.asarray(weak_roll_offsets_deg, dtype=float))[None, :, None]  # (1, R, 1)
    jq, ju = _rotate(offsets, lin.g[1], lin.g[2])
    jw = np.stack([-np.mean(lin.k[0] * jq, axis=1), -np.mean(lin.k[0] * ju, axis=1)])  # (2, T, n)
    p_target, _, _ = _target_stokes(model)
    offset = np.mean(lin.p_est, axis=1) - p_target[:, 0]
    return PairTerms(terms, jw, offset)


def weak_phase(pa_deg, nominal_roll_deg, sign: float = 1.0):
    """β = 2(θ_w − s φ_w): the angle of the weak star's (q, u) in the frame of :class:`PairTerms` (``sign``
    ±1: the roll's sign in the engine convention)."""
    return np.deg2rad(
        2.0 * (np.asarray(pa_deg, dtype=float) - sign * np.asarray(nominal_roll_deg, dtype=float))
    )


def weak_offset(terms: PairTerms, p_frac, beta) -> np.ndarray:
    """(J̃·w)² per target (T, n): the first-order squared offset of a weak star of LPF ``p_frac`` at frame
    angle ``beta`` (radians)."""
    along = terms.jw[0] * np.cos(beta) + terms.jw[1] * np.sin(beta)
    return (np.asarray(p_frac) * along) ** 2


def triplet_breakdown(
    terms: PairTerms, p_frac, p_err_frac, beta, *, exact: bool = False
) -> dict[tuple[str, int | None], np.ndarray]:
    """Per-term MSE (offset² + variance, fractions², (T, n)) of pairs with one weak star each: the weak star's
    random error split as the Monte Carlo draws it, along its polarization (its LPF term) and across it (its
    PA term).  With ``exact`` the terms were linearized about the weak star's true (q, u) and the offset is
    theirs (exact); else the offset is the first-order (J̃·w)² about an unpolarized weak star."""
    offset2 = weak_offset(terms, p_frac, beta) if exact is False else terms.offset**2
    along = terms.jw[0] * np.cos(beta) + terms.jw[1] * np.sin(beta)
    across = -terms.jw[0] * np.sin(beta) + terms.jw[1] * np.cos(beta)
    sigma2 = np.asarray(p_err_frac) ** 2
    out = {key: value + offset2 for key, value in terms.terms.items()}
    out[("calibrator_lpf", 0)] = offset2 + sigma2 * along**2
    out[("calibrator_pa", 0)] = offset2 + sigma2 * across**2
    return dict(sorted(out.items(), key=lambda kv: (TERM_KEYS.index(kv[0][0]), kv[0][1] or 0)))


def triplet_mse(terms: PairTerms, p_frac, p_err_frac, beta, *, exact: bool = False) -> np.ndarray:
    """The total MSE (fractions², (T, n)) of pairs with their weak stars (``exact`` as in
    :func:`triplet_breakdown`)."""
    offset2 = weak_offset(terms, p_frac, beta) if exact is False else terms.offset**2
    return terms.pair_variance + np.asarray(p_err_frac) ** 2 * terms.weak_error + offset2
