"""The Serkowski fits of stars measured at several wavelengths, many at once (pure numpy).

:func:`polstd.polarimetry.serkowski.fit_serkowski` fits one star with MINPACK's Levenberg-Marquardt:
about 2 ms a star, nearly all of it the solver's fixed cost per call, which a compilation of multi-band
stars pays tens of thousands of times.  :func:`fit_multi_band_stars` runs the same fits — the same
model and parameters (q_max, u_max, ln λmax[, K]), the same start (the best point of the λmax grid by
variable projection), the same classification (weak, λmax not constrained, at a bound, too uncertain),
bounds, covariance, inflation, statuses and reasons — with one Levenberg-Marquardt iteration over arrays
of stars.  Each star's iteration stops when the χ² reduction left to make is negligible
(:data:`DECREMENT_TOLERANCE`), which is tighter than MINPACK's default stopping rules: the two agree to a
small fraction of each parameter's uncertainty (a test compares them on real Whittet stars), and the batch
agrees with MINPACK run to tolerances of 1e-15 more closely still.  Each star's iteration is its own
(damping included): a star gets the same fit alone or in a batch.
A star the iteration does not settle (no convergence in :data:`MAX_ITERATIONS`, a singular or degenerate
normal matrix — a χ² flat in λmax, see :data:`INVERSE_TOLERANCE` —, a non-finite value) and a star whose
measurements share one band shape get ``None``: the caller fits those with :func:`fit_serkowski`
(measured: none of 1,500 synthetic V+R and BVRI stars with K = 1.15, 7 % with Wilking's K).  Where χ² is
flat in λmax the two solvers stop a little apart, so the reason of a star whose λmax is not constrained,
which quotes the discarded fit's λmax and σλmax rounded to 1 nm, can differ in that last digit (1 to 4
stars in 1,500).  Percent, nm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polstd.polarimetry.batched_predictions import band_average
from polstd.polarimetry.serkowski import (
    ADOPTED_PRIOR,
    FIXED_LAMBDA_MAX_NM,
    K_BOUNDS,
    LAMBDA_MAX_BOUNDS_NM,
    LAMBDA_START_GRID,
    WEAK_P_MAX_PCT,
    InterstellarPrior,
    SerkowskiResult,
    StarData,
    distinct_wavelengths,
    fit_result,
    full_covariance,
    k_of_lambda,
    k_prescription,
    lambda_max_constrained,
    padded_designs,
    prior_fit_reason,
    prior_terms,
    unconstrained_reason,
    underdetermined_reason,
    validate_k_mode,
    weak_reason,
)

#: A star's iteration has converged when the χ² reduction that a full Gauss-Newton step would still make
#: (the Newton decrement gᵀ(JᵀJ)⁻¹g, in χ² units: the parameters are then within about its square root of
#: their optimum, in units of their σ) is at most this, plus :data:`RELATIVE_DECREMENT` of the χ² (what
#: rounding leaves on a large χ²).  MINPACK stops on its ftol, xtol and gtol tests, all 1e-8, earlier.
DECREMENT_TOLERANCE = 1e-14
RELATIVE_DECREMENT = 1e-12
#: Iterations after which a star that has not converged is left to the one-star fit.
MAX_ITERATIONS = 100
#: Stars fitted together (the start's grid evaluation holds stars × 40 λmax × measurements × nodes values).
CHUNK_STARS = 256


@dataclass(frozen=True)
class MultiBandStars:
    """S stars' measurements as (S, M) arrays and their band designs as (S, M, W) nodes and weights,
    padded: a padded measurement has zero weights and a zero inverse σ (no residual, no derivative)."""

    log_nodes: np.ndarray
    weights: np.ndarray
    q: np.ndarray
    u: np.ndarray
    inv_sigma: np.ndarray
    n: np.ndarray
    distinct: np.ndarray

    @classmethod
    def of(cls, stars: list[StarData]) -> MultiBandStars:
        size = len(stars)
        width = max(d.nodes_nm.size for star in stars for d in star.designs)
        depth = max(star.n for star in stars)
        nodes = np.full((size, depth, width), FIXED_LAMBDA_MAX_NM)
        weights = np.zeros((size, depth, width))
        values = np.zeros((3, size, depth))
        for i, star in enumerate(stars):
            nodes[i, : star.n], weights[i, : star.n] = padded_designs(star.designs, width)
            values[:, i, : star.n] = star.q, star.u, 1.0 / star.sigma
        return cls(
            np.log(nodes),
            weights,
            values[0],
            values[1],
            values[2],
            np.array([star.n for star in stars]),
            np.array([distinct_wavelengths(star.designs) for star in stars]),
        )

    def take(self, index: np.ndarray) -> MultiBandStars:
        return MultiBandStars(
            *(
                getattr(self, f)[index]
                for f in ("log_nodes", "weights", "q", "u", "inv_sigma", "n", "distinct")
            )
        )

    def single_design(self) -> np.ndarray:
        """Per star: whether all its measurements have the same band shape."""
        real = self.inv_sigma > 0
        same = np.all(self.log_nodes == self.log_nodes[:, :1], axis=2) & np.all(
            self.weights == self.weights[:, :1], axis=2
        )
        return np.all(same | ~real, axis=1)


@dataclass(frozen=True)
class _Problem:
    """The least-squares problem of a group of stars: parameters (q_max, u_max, ln λmax[, K]), with K a
    parameter when ``fit_k`` (else from the prescription), and the prior's two residuals when ``prior``."""

    stars: MultiBandStars
    k_mode: str
    fit_k: bool
    prior: InterstellarPrior | None = None

    @property
    def prescription(self) -> str:
        return k_prescription(self.k_mode)

    def unpack(self, x: np.ndarray):
        lam = np.exp(x[:, 2])
        if self.fit_k:
            return x[:, 0], x[:, 1], lam, x[:, 3], np.zeros_like(lam)
        k, dk = k_of_lambda(self.k_mode, lam)
        return x[:, 0], x[:, 1], lam, np.broadcast_to(k, lam.shape), np.broadcast_to(dk, lam.shape)

    def evaluate(self, index: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (s, R) and Jacobian (s, R, P) of the stars ``index`` at ``x`` (s, P)."""
        stars = self.stars.take(index)
        q_max, u_max, lam, k, dk = self.unpack(x)
        ln = np.log(lam)[:, None, None] - stars.log_nodes
        shape = stars.weights * np.exp(-k[:, None, None] * ln**2)
        s = shape.sum(axis=2)
        isig = stars.inv_sigma
        residuals = [(q_max[:, None] * s - stars.q) * isig, (u_max[:, None] * s - stars.u) * isig]
        zeros = np.zeros_like(s)
        columns = [np.concatenate([s * isig, zeros], axis=1), np.concatenate([zeros, s * isig], axis=1)]
        # dS/d ln λmax = S (-2K ln(λmax/λ) - λmax ln² dK/dλmax)
        derivatives = [
            np.sum(
                shape * (-2 * k[:, None, None] * ln - lam[:, None, None] * ln**2 * dk[:, None, None]), axis=2
            )
        ]
        if self.fit_k:
            derivatives.append(np.sum(shape * -(ln**2), axis=2))
        for ds in derivatives:
            columns.append(np.concatenate([q_max[:, None] * ds * isig, u_max[:, None] * ds * isig], axis=1))
        r, jac = np.concatenate(residuals, axis=1), np.stack(columns, axis=2)
        if self.prior is None:
            return r, jac
        return self._with_prior(self.prior, r, jac, lam, k)

    def _with_prior(self, prior: InterstellarPrior, r, jac, lam, k):
        k_centre, dk_centre = k_of_lambda(self.prescription, lam)
        prior_r = np.stack(
            [(lam - prior.lambda_max_nm) / prior.lambda_max_sigma_nm, (k - k_centre) / prior.k_sigma], axis=1
        )
        prior_jac = np.zeros((lam.size, 2, 4))
        prior_jac[:, 0, 2] = lam / prior.lambda_max_sigma_nm
        prior_jac[:, 1, 2] = -np.broadcast_to(dk_centre, lam.shape) * lam / prior.k_sigma
        prior_jac[:, 1, 3] = 1.0 / prior.k_sigma
        return np.concatenate([r, prior_r], axis=1), np.concatenate([jac, prior_jac], axis=1)

    def start(self) -> np.ndarray:
        """:meth:`polstd.polarimetry.serkowski._NonlinearModel.start` for every star: the best point of the
        λmax grid (the prior's centre for a prior fit), with q_max and u_max linear there."""
        stars = self.stars
        if self.prior is not None:
            grid = np.array([self.prior.lambda_max_nm])
            k_grid = np.array([k_of_lambda(self.prescription, g)[0] for g in grid])
        else:
            grid = LAMBDA_START_GRID
            k_grid = (
                np.full(grid.size, 1.15)
                if self.fit_k
                else np.array([k_of_lambda(self.k_mode, g)[0] for g in grid])
            )
        s_grid = band_average(
            stars.log_nodes[:, None], stars.weights[:, None], grid[:, None], k_grid[:, None]
        )
        w = (stars.inv_sigma**2)[:, None, :]  # (S, 1, M) against s_grid (S, G, M)
        q, u = stars.q[:, None, :], stars.u[:, None, :]
        with np.errstate(invalid="ignore", divide="ignore"):
            norm = np.sum(s_grid**2 * w, axis=2)
            qg, ug = np.sum(s_grid * q * w, axis=2) / norm, np.sum(s_grid * u * w, axis=2) / norm
        chi2 = np.sum(((qg[..., None] * s_grid - q) ** 2 + (ug[..., None] * s_grid - u) ** 2) * w, axis=2)
        best = np.argmin(np.where(np.isfinite(chi2), chi2, np.inf), axis=1)
        rows = np.arange(best.size)
        x = [qg[rows, best], ug[rows, best], np.log(grid[best])]
        if self.fit_k:
            x.append(k_grid[best])
        return np.stack(x, axis=1)


def _solve_each(matrices: np.ndarray, right: np.ndarray) -> np.ndarray:
    """X with ``matrices[i] @ X[i] = right[i]`` for every star (``right``: (S, P) vectors or (S, P, K)
    matrices); NaN for a singular matrix (which numpy's batched solve would raise on for the whole batch)."""
    vectors = right.ndim == matrices.ndim - 1
    columns = right[..., None] if vectors else right
    try:
        solved = np.linalg.solve(matrices, columns)
    except np.linalg.LinAlgError:
        solved = np.full(columns.shape, np.nan)
        for i, (matrix, rhs) in enumerate(zip(matrices, columns, strict=True)):
            try:
                solved[i] = np.linalg.solve(matrix, rhs)
            except np.linalg.LinAlgError:
                continue
    return solved[..., 0] if vectors else solved


def _converged(hessian: np.ndarray, gradient: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Per star: whether the Newton decrement is within :data:`DECREMENT_TOLERANCE` (not when JᵀJ is
    singular)."""
    newton = _solve_each(hessian, gradient)
    decrement = np.sum(gradient * newton, axis=1)
    return np.isfinite(decrement) & (decrement <= DECREMENT_TOLERANCE + RELATIVE_DECREMENT * cost)


def _levenberg_marquardt(problem: _Problem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimize each star's sum of squared residuals from ``x`` (S, P): Marquardt's damping scaled by the
    largest diagonal of JᵀJ seen (as MINPACK scales by the Jacobian's columns), Nielsen's update of the
    damping.  Returns the solution and, per star, whether it converged."""
    size, n_par = x.shape
    x = x.copy()
    everyone = np.arange(size)
    r, jac = problem.evaluate(everyone, x)
    cost = np.sum(r**2, axis=1)
    hessian = np.einsum("sri,srj->sij", jac, jac)
    gradient = np.einsum("sri,sr->si", jac, r)
    scale = np.diagonal(hessian, axis1=1, axis2=2).copy()
    damping, growth = np.full(size, 1e-3), np.full(size, 2.0)
    done = _converged(hessian, gradient, cost)
    for _ in range(MAX_ITERATIONS):
        active = np.flatnonzero(~done)
        if active.size == 0:
            break
        system = hessian[active] + damping[active, None, None] * (scale[active, :, None] * np.eye(n_par))
        step = -_solve_each(system, gradient[active])  # NaN for a singular system: refused below
        trial = x[active] + step
        r_new, jac_new = problem.evaluate(active, trial)
        cost_new = np.sum(r_new**2, axis=1)
        predicted = -(
            2 * np.sum(step * gradient[active], axis=1)
            + np.einsum("si,sij,sj->s", step, hessian[active], step)
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            gain = (cost[active] - cost_new) / predicted
        accept = np.isfinite(cost_new) & (cost_new <= cost[active]) & (gain > 0)
        taken, refused = active[accept], active[~accept]
        x[taken], r_taken, jac_taken = trial[accept], r_new[accept], jac_new[accept]
        cost[taken] = cost_new[accept]
        hessian[taken] = np.einsum("sri,srj->sij", jac_taken, jac_taken)
        gradient[taken] = np.einsum("sri,sr->si", jac_taken, r_taken)
        scale[taken] = np.maximum(scale[taken], np.diagonal(hessian[taken], axis1=1, axis2=2))
        damping[taken] *= np.maximum(1 / 3, 1 - (2 * gain[accept] - 1) ** 3)
        growth[taken] = 2.0
        damping[refused] *= growth[refused]
        growth[refused] *= 2.0
        done[taken] = _converged(hessian[taken], gradient[taken], cost[taken])
        done[refused] |= ~np.isfinite(damping[refused]) | (damping[refused] > 1e30)
    converged = done & np.all(np.isfinite(x), axis=1) & (damping <= 1e30)
    return x, converged


def _solve_group(problem: _Problem) -> list[tuple[np.ndarray, np.ndarray, float] | None]:
    """Each star's (parameters (q_max, u_max, λmax, K), covariance, data χ²), or None when the iteration
    did not settle it — what :func:`polstd.polarimetry.serkowski._solve` returns for one star."""
    with np.errstate(over="ignore", invalid="ignore"):
        x, converged = _levenberg_marquardt(problem, problem.start())
    x[:, 2] = np.clip(x[:, 2], *np.log(LAMBDA_MAX_BOUNDS_NM))
    if problem.fit_k:
        x[:, -1] = np.clip(x[:, -1], *K_BOUNDS)
    everyone = np.arange(x.shape[0])
    r, jac = problem.evaluate(everyone, x)
    q_max, u_max, lam, k, _ = problem.unpack(x)
    chi2 = np.sum(r[:, : 2 * problem.stars.q.shape[1]] ** 2, axis=1).tolist()
    cov = _covariances(jac, lam, problem.fit_k)
    settled = converged & np.all(np.isfinite(cov), axis=(1, 2))
    params = np.stack([q_max, u_max, lam, k], axis=1)
    return [(params[i], cov[i], chi2[i]) if ok else None for i, ok in enumerate(settled.tolist())]


#: The covariance of a star is kept when (JᵀJ)(JᵀJ)⁻¹ is the identity to this (each element) and its diagonal
#: is positive; else the star goes to the one-star fit, whose pseudo-inverse handles a degenerate JᵀJ (a χ²
#: flat in λmax, where a batched inverse is rounding noise).
INVERSE_TOLERANCE = 1e-6


def _covariances(jac: np.ndarray, lam: np.ndarray, fit_k: bool) -> np.ndarray:
    """(JᵀJ)⁻¹ of each star over (q_max, u_max, λmax, K), zero for a fixed K, λmax in nm (NaN: singular or
    too ill-conditioned to trust, see :data:`INVERSE_TOLERANCE`)."""
    hessian = np.einsum("sri,srj->sij", jac, jac)
    inverse = _solve_each(hessian, np.broadcast_to(np.eye(hessian.shape[1]), hessian.shape))
    with np.errstate(invalid="ignore", over="ignore"):
        identity = np.abs(hessian @ inverse - np.eye(hessian.shape[1])).max(axis=(1, 2))
    trusted = (identity <= INVERSE_TOLERANCE) & np.all(np.diagonal(inverse, axis1=1, axis2=2) > 0, axis=1)
    inverse[~trusted] = np.nan
    return full_covariance(inverse, lam, free_lambda=True, free_k=fit_k)


def _preliminary_p_max(stars: MultiBandStars, k_mode: str) -> np.ndarray:
    """p_max of the λmax- and K-fixed linear fit that classifies each star (K free: K = 1.15)."""
    k_fixed = k_of_lambda(k_prescription(k_mode), FIXED_LAMBDA_MAX_NM)[0]
    s = band_average(stars.log_nodes, stars.weights, np.full(stars.q.shape, FIXED_LAMBDA_MAX_NM), k_fixed)
    w = stars.inv_sigma**2
    norm = np.sum(w * s**2, axis=1)
    return np.hypot(np.sum(w * s * stars.q, axis=1) / norm, np.sum(w * s * stars.u, axis=1) / norm)


def _fit_chunk(stars: MultiBandStars, k_mode: str, prior: InterstellarPrior) -> list[SerkowskiResult | None]:
    free_k = k_mode == "free"
    results: list[SerkowskiResult | None] = [None] * stars.n.size
    reasons: dict[int, str] = {}
    full = []
    for i, (p_fixed, n, distinct) in enumerate(
        zip(
            _preliminary_p_max(stars, k_mode).tolist(), stars.n.tolist(), stars.distinct.tolist(), strict=True
        )
    ):
        if p_fixed <= WEAK_P_MAX_PCT:
            reasons[i] = weak_reason(p_fixed)
        elif not lambda_max_constrained(n, distinct, free_k):
            reasons[i] = underdetermined_reason(distinct, n)
        else:
            full.append(i)
    if full:
        fitted = _solve_group(_Problem(stars.take(np.array(full)), k_mode, free_k))
        for i, solution in zip(full, fitted, strict=True):
            if solution is None:
                continue
            result = fit_result(
                int(stars.n[i]),
                solution,
                free_lambda=True,
                free_k=free_k,
                status="ok",
                reason="",
                k_mode=k_mode,
            )
            why = unconstrained_reason(result)
            if why is None:
                results[i] = result
            else:
                reasons[i] = why
    if reasons:
        order = sorted(reasons)
        fitted = _solve_group(_Problem(stars.take(np.array(order)), k_mode, True, prior))
        for i, solution in zip(order, fitted, strict=True):
            if solution is not None:
                results[i] = fit_result(
                    int(stars.n[i]),
                    solution,
                    free_lambda=True,
                    free_k=True,
                    status="lambda_max_prior",
                    reason=prior_fit_reason(reasons[i], prior),
                    k_mode=k_mode,
                    priors=prior_terms(k_mode, prior),
                )
    return results


def fit_multi_band_stars(
    stars: list[StarData], k_mode: str = "1.15", prior: InterstellarPrior = ADOPTED_PRIOR
) -> list[SerkowskiResult | None]:
    """:func:`~polstd.polarimetry.serkowski.fit_serkowski` of every star (finite values, positive σ), in
    chunks of :data:`CHUNK_STARS` stars of similar size; None for a star left to the one-star fit."""
    k_mode = validate_k_mode(k_mode)
    results: list[SerkowskiResult | None] = [None] * len(stars)
    order = sorted(range(len(stars)), key=lambda i: stars[i].n)
    for first in range(0, len(order), CHUNK_STARS):
        chunk = np.array(order[first : first + CHUNK_STARS])
        arrays = MultiBandStars.of([stars[i] for i in chunk])
        several = ~arrays.single_design()  # one band shape: fit_serkowski's closed form, one star at a time
        if several.any():
            for i, result in zip(
                chunk[several].tolist(), _fit_chunk(arrays.take(several), k_mode, prior), strict=True
            ):
                results[i] = result
    return results
