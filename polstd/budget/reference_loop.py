"""The error-budget model written literally, one realization at a time.

This is the straightforward per-realization loop a typical analysis script
would use (explicit 3x3 matrices and ``numpy.linalg.inv``).  It exists to
validate the vectorized engine in :mod:`polstd.budget.engine` on the same random
draws and as the baseline of ``bench/bench_budget.py``; it is far too slow
for production use.  Fractions and degrees, like :func:`polstd.budget.lpf_error`.
"""

from __future__ import annotations

import numpy as np

from polstd.budget.engine import ANALYZER, CHANNELS_TO_STOKES, BudgetInputs, ErrorDraws
from polstd.budget.geometry import calibration_matrix


def stokes_vector(p: float, pa_deg: float, roll_deg: float) -> np.ndarray:
    """Normalized (1, p cos 2θ', p sin 2θ') with θ' = θ - φ."""
    two = np.deg2rad(2.0 * (pa_deg - roll_deg))
    return np.array([1.0, p * np.cos(two), p * np.sin(two)])


def lpf_error_loop(inputs: BudgetInputs, draws: ErrorDraws) -> np.ndarray:
    """Δp (fraction) of each realization, computed with a Python loop over realizations."""
    mueller = np.asarray(inputs.mueller, dtype=float)
    cals = inputs.calibrators
    p_true = inputs.target_p_pct / 100.0
    out = np.empty(draws.n)
    for i in range(draws.n):
        p_est = []
        for r in range(len(inputs.rolls_deg)):
            rolls = inputs.calibrator_rolls(r)
            x = calibration_matrix(inputs.reconstruction_p_frac, inputs.pa_deg, rolls)
            y = np.empty((3, 3))
            for k, c in enumerate(cals):
                p = c.p_pct / 100.0 if draws.p_sim is None else draws.p_sim[k, i]
                theta = c.pa_deg if draws.theta_sim_deg is None else draws.theta_sim_deg[k, i]
                channels = ANALYZER @ mueller @ stokes_vector(p, theta, rolls[k])
                f = np.ones(4) if draws.f_cal is None else draws.f_cal[k, r, :, i]
                eps = np.zeros(4) if draws.eps_cal is None else draws.eps_cal[k, r, :, i] * channels
                y[:, k] = CHANNELS_TO_STOKES @ (np.diag(f) @ channels + eps)
            channels = ANALYZER @ mueller @ stokes_vector(p_true, inputs.target_pa_deg, inputs.target_roll(r))
            f = np.ones(4) if draws.f_target is None else draws.f_target[r, :, i]
            eps = np.zeros(4) if draws.eps_target is None else draws.eps_target[r, :, i] * channels
            s_obs = CHANNELS_TO_STOKES @ (np.diag(f) @ channels + eps)
            m_est = y @ np.linalg.inv(x)
            s_est = np.linalg.inv(m_est) @ s_obs
            p_est.append(np.hypot(s_est[1], s_est[2]) / s_est[0])
        out[i] = np.mean(p_est) - p_true
    return out
