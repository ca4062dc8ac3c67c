"""Screening calibrator triplets fast: first-order propagation of the budget, vectorized over triplets.

For every triplet the deterministic offset Δp₀ (all errors off: what treating
the weak star as unpolarized costs) is computed with the budget engine itself,
then the derivative of Δp with respect to each of the ~50 random variables of
the model (calibrator p and θ, each detector-response channel of calibrators
and target at each roll, each photometric-noise channel) by a forward
difference, one engine pass per variable over all triplets at once.  Each term's
screening RMSE is ``sqrt(Δp₀² + Σ (∂Δp/∂x σ_x)²)`` over its variables, the total
the same over all of them.  This is exact for small errors and misses the
heavy tails of ill-conditioned triplets, so the best ones are confirmed with
the full Monte Carlo.  Fractions inside, percentage points out.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from polstd.budget.engine import BudgetInputs, Calibrator, ErrorDraws, lpf_error, qu_perturbed

STEP = {"p": 1e-5, "theta": 1e-3, "f": 1e-5, "eps": 1e-5}
TERM_ORDER = ("calibrator_lpf", "calibrator_pa", "flat_field", "cti", "target_noise", "calibrator_noise")


def alignment_roll_deg(pa_a, pa_b) -> np.ndarray:
    """The nominal roll of :func:`polstd.geometry.axis_alignment_cost` in closed form, vectorized.

    The cost is least when the pair's mean instrument-frame PA is 22.5° (mod 45°), the mean taken along the
    shorter arc between the two axial PAs; the smallest such roll in [0°, 45°) is returned (the four
    equivalent minima differ only through the instrument's small Q/U asymmetry).
    """
    pa_a, pa_b = np.asarray(pa_a, dtype=float), np.asarray(pa_b, dtype=float)
    delta = np.mod(pa_b - pa_a, 180.0)
    delta = np.where(delta > 90.0, delta - 180.0, delta)
    return np.mod(pa_a + delta / 2.0 - 22.5, 45.0)


@dataclass
class Screening:
    """Per-triplet screening estimates (pp), arrays over triplets."""

    offset_pp: np.ndarray
    total_rmse_pp: np.ndarray
    term_rmse_pp: dict[tuple[str, int | None], np.ndarray]

    @property
    def dominant_term(self) -> np.ndarray:
        keys = list(self.term_rmse_pp)
        stacked = np.stack([self.term_rmse_pp[k] for k in keys])
        return np.array(
            [
                f"{keys[i][0]}" + ("" if keys[i][1] is None else f"[{keys[i][1]}]")
                for i in np.argmax(stacked, axis=0)
            ]
        )


def batch_inputs(
    p_pct: np.ndarray,
    p_err_pct: np.ndarray,
    pa_deg: np.ndarray,
    pa_err_deg: np.ndarray,
    *,
    template: BudgetInputs,
    rolls: tuple[np.ndarray, ...],
) -> BudgetInputs:
    """A BudgetInputs whose calibrator values are arrays (3, n): one item per triplet."""
    roles = ("weak", "polarized", "polarized")
    weak, first, second = (
        Calibrator(f"member {k + 1}", roles[k], p_pct[k], p_err_pct[k], pa_deg[k], pa_err_deg[k])
        for k in range(3)
    )
    # The rolls, like the values, are arrays (one per triplet): BudgetInputs' fields broadcast.
    return replace(
        template,
        calibrators=(weak, first, second),
        rolls_deg=rolls,  # type: ignore[arg-type]
        member_rolls_deg=None,
    )


def _pa_variance(derivative, p0: np.ndarray, th0: np.ndarray, k: int, *, c, n: int) -> np.ndarray:
    """The PA term's first-order variance: in θ for a polarized star, across (q, u) by σp for the weak one
    (as the Monte Carlo draws it, :func:`polstd.budget.engine.qu_perturbed`)."""
    theta = th0.copy()
    if c.role != "weak":
        theta[k] += STEP["theta"]
        return (derivative(ErrorDraws(n=n, theta_sim_deg=theta), STEP["theta"]) * c.pa_err_deg) ** 2
    p = p0.copy()
    p[k], theta[k] = qu_perturbed(p0[k], th0[k], 0.0, STEP["p"])
    return (derivative(ErrorDraws(n=n, p_sim=p, theta_sim_deg=theta), STEP["p"]) * c.p_err_pct / 100.0) ** 2


def screen(inputs: BudgetInputs, n: int) -> Screening:
    """First-order budget of a batch (see module docstring); ``inputs`` from :func:`batch_inputs`."""
    cals = inputs.calibrators
    n_rolls = len(inputs.rolls_deg)
    base = lpf_error(inputs, ErrorDraws(n=n))
    p0 = np.array([np.broadcast_to(c.p_pct, (n,)) for c in cals], dtype=float) / 100.0
    th0 = np.array([np.broadcast_to(c.pa_deg, (n,)) for c in cals], dtype=float)
    variance: dict[tuple[str, int | None], np.ndarray] = {}

    def add(key, values):
        variance[key] = variance.get(key, 0.0) + values

    def derivative(draws: ErrorDraws, step: float) -> np.ndarray:
        return (lpf_error(inputs, draws) - base) / step

    for k, c in enumerate(cals):
        p = p0.copy()
        p[k] += STEP["p"]
        add(
            ("calibrator_lpf", k),
            (derivative(ErrorDraws(n=n, p_sim=p), STEP["p"]) * c.p_err_pct / 100.0) ** 2,
        )
        add(("calibrator_pa", k), _pa_variance(derivative, p0, th0, k, c=c, n=n))
    flat, cti = inputs.flat_pct / 100.0, inputs.cti_pct / 100.0
    noise_cal = np.array(inputs.noise_cal_pct) / 100.0
    noise_target = inputs.noise_target_pct / 100.0
    target_rolls: list[int | None] = list(range(n_rolls)) if inputs.target_detector_per_roll else [None]
    groups = inputs.response_groups
    members = [[k for k in range(3) if groups[k] == g] for g in sorted(set(groups))]  # who moves together
    for j in range(4):
        for r in range(n_rolls):
            for member in members:  # each group's calibrators' response moves together
                f = np.ones((3, n_rolls, 4, n))
                f[member, r, j] += STEP["f"]
                g = derivative(ErrorDraws(n=n, f_cal=f), STEP["f"])
                add(("flat_field", None), (g * flat) ** 2)
                add(("cti", None), (g * cti) ** 2)
            for k in range(3):
                eps = np.zeros((3, n_rolls, 4, n))
                eps[k, r, j] = STEP["eps"]
                add(
                    ("calibrator_noise", k),
                    (derivative(ErrorDraws(n=n, eps_cal=eps), STEP["eps"]) * noise_cal[k]) ** 2,
                )
            eps_t = np.zeros((n_rolls, 4, n))
            eps_t[r, j] = STEP["eps"]
            add(
                ("target_noise", None),
                (derivative(ErrorDraws(n=n, eps_target=eps_t), STEP["eps"]) * noise_target) ** 2,
            )
        for target_roll in target_rolls:
            f = np.ones((n_rolls, 4, n))
            if target_roll is None:
                f[:, j] += STEP["f"]
            else:
                f[target_roll, j] += STEP["f"]
            g = derivative(ErrorDraws(n=n, f_target=f), STEP["f"])
            add(("flat_field", None), (g * flat) ** 2)
            add(("cti", None), (g * cti) ** 2)
    offset_pp = base * 100.0
    term_rmse = {key: np.sqrt(offset_pp**2 + v * 1e4) for key, v in variance.items()}
    total = np.sqrt(offset_pp**2 + sum(variance.values()) * 1e4)
    ordered = dict(sorted(term_rmse.items(), key=lambda kv: (TERM_ORDER.index(kv[0][0]), kv[0][1] or 0)))
    return Screening(offset_pp, total, ordered)
