"""Monte Carlo error budget of the LPF reconstructed with an on-sky Mueller-matrix calibration.

This is the model of Mizuki et al. (2026, Sect. 5), after Zellem et al.
(2022), vectorized over Monte Carlo realizations:

* calibrator k at roll r has the nominal Stokes vector
  ``S_cal,k,r = (1, p_cal,k cos 2θ', p_cal,k sin 2θ')`` with
  ``θ' = θ_cal,k - φ_r`` and a simulated one ``S_sim,k,r`` with p and θ drawn
  once per realization from N(p_cal, σp), N(θ_cal, σθ) (the same draw at
  every roll).  The weak star is reconstructed as unpolarized unless
  ``weak_as_measured``;
* ``S_obs = T [F A M S_sim + ε]`` with the analyzer matrix A, the
  channel-to-Stokes matrix T, the detector response
  ``F = diag(f0, f90, f45, f135)``, ``f = (1 + δ_flat)(1 + δ_CTI)``, shared
  by the three calibrators at one roll and redrawn at each roll; the target
  has its own F.  ε is Gaussian with σ = noise fraction × channel intensity;
* ``M_est,r = Y_r X_r⁻¹``, ``S_est,r = M_est,r⁻¹ S_obs,r`` and
  ``Δp = mean_r sqrt(Q²+U²)/I - p_true``.

Units: the public inputs are in percent and degrees (:class:`BudgetInputs`);
the simulation works in fractions and radians; results are reported in
percentage points (pp).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from polstd.budget.inputs import BudgetInputs, Calibrator, first_of_group, validate_realizations
from polstd.budget.statistics import Diagnostics, ErrorStatistics, diagnose, heavy_tail_warnings
from polstd.budget.targets import GridSummary, TargetGrid
from polstd.execution import Executor, LocalExecutor
from polstd.rng import as_seed_sequence

__all__ = [
    "BudgetGridResult",
    "BudgetInputs",
    "BudgetResult",
    "Calibrator",
    "ErrorDraws",
    "ErrorSwitches",
    "lpf_error",
    "lpf_errors",
    "reconstruction_error",
    "run_budget",
    "run_budget_grid",
    "simulate",
]

#: Stokes (I, Q, U) to the 0°, 90°, 45°, 135° analyzer channels.
ANALYZER = 0.5 * np.array([[1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 0.0, 1.0], [1.0, 0.0, -1.0]])
#: Channels back to Stokes (I, Q, U).
CHANNELS_TO_STOKES = np.array([[0.5, 0.5, 0.5, 0.5], [1.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -1.0]])

#: Realizations simulated at once; part of the algorithm (the random streams
#: are keyed by chunk), so changing it changes the numbers for a given seed.
DEFAULT_CHUNK = 65_536

TERM_KEYS = ("calibrator_lpf", "calibrator_pa", "flat_field", "cti", "target_noise", "calibrator_noise")


@dataclass(frozen=True)
class ErrorSwitches:
    """Which error sources are on in a run (the others are exactly zero)."""

    calibrator_lpf: tuple[bool, bool, bool] = (False, False, False)
    calibrator_pa: tuple[bool, bool, bool] = (False, False, False)
    flat_field: bool = False
    cti: bool = False
    target_noise: bool = False
    calibrator_noise: tuple[bool, bool, bool] = (False, False, False)

    @classmethod
    def all_on(cls) -> ErrorSwitches:
        return cls((True,) * 3, (True,) * 3, True, True, True, (True,) * 3)


@dataclass(frozen=True)
class Term:
    """One line of the budget: an error source run alone."""

    key: str
    star_index: int | None
    switches: ErrorSwitches
    stream: int


def budget_terms() -> list[Term]:
    """The per-term runs, in the order of the paper's budget table.

    ``stream`` keys each run's random numbers, so a term's result does not
    depend on which other terms are run.
    """
    terms: list[Term] = []

    def one_hot(k: int) -> tuple[bool, bool, bool]:
        return tuple(i == k for i in range(3))  # type: ignore[return-value]

    for k in range(3):
        terms.append(Term("calibrator_lpf", k, ErrorSwitches(calibrator_lpf=one_hot(k)), 100 + k))
    for k in range(3):
        terms.append(Term("calibrator_pa", k, ErrorSwitches(calibrator_pa=one_hot(k)), 200 + k))
    terms.append(Term("flat_field", None, ErrorSwitches(flat_field=True), 300))
    terms.append(Term("cti", None, ErrorSwitches(cti=True), 400))
    terms.append(Term("target_noise", None, ErrorSwitches(target_noise=True), 500))
    for k in range(3):
        terms.append(Term("calibrator_noise", k, ErrorSwitches(calibrator_noise=one_hot(k)), 600 + k))
    return terms


JOINT_STREAM = 0


@dataclass
class ErrorDraws:
    """The random part of n realizations (None where a source is off).

    Attributes
    ----------
    p_sim, theta_sim_deg
        Simulated calibrator p (fraction) and θ (deg), shape (3, n), rows of
        switched-off calibrators hold the nominal value.
    f_cal
        Calibrator detector response, shape (3, R, 4, n): one draw broadcast to the three calibrators when
        the response is shared, a draw each when it is per visit.
    f_target
        Target detector response, shape (R, 4, n).
    eps_cal
        Calibrator photometric noise as a fraction of channel intensity,
        shape (3, R, 4, n).
    eps_target
        The same for the target, shape (R, 4, n).
    """

    n: int
    p_sim: np.ndarray | None = None
    theta_sim_deg: np.ndarray | None = None
    f_cal: np.ndarray | None = None
    f_target: np.ndarray | None = None
    eps_cal: np.ndarray | None = None
    eps_target: np.ndarray | None = None


def _standard_normals(switched_on, n: int, rng: np.random.Generator) -> np.ndarray:
    """(3, n) standard normals for the calibrators switched on (zeros for the others), in calibrator order."""
    z = np.zeros((3, n))
    for k in range(3):
        if switched_on[k]:
            z[k] = rng.standard_normal(n)
    return z


def qu_perturbed(p, pa_deg, radial, tangential) -> tuple[np.ndarray, np.ndarray]:
    """(p, PA) after displacing (q, u) = p (cos 2θ, sin 2θ) by ``radial`` along it and ``tangential``
    across it (same units as p): the weak star's draw, defined at p = 0 too (a PA of its own then)."""
    two = np.deg2rad(2.0 * np.asarray(pa_deg, dtype=float))
    cos, sin = np.cos(two), np.sin(two)
    q = (p + radial) * cos - tangential * sin
    u = (p + radial) * sin + tangential * cos
    return np.hypot(q, u), np.rad2deg(0.5 * np.arctan2(u, q))


def _calibrator_values(
    cals, switches: ErrorSwitches, n: int, rng: np.random.Generator, weak_draw: str = "qu"
) -> tuple[np.ndarray, np.ndarray]:
    """Simulated p (fraction) and θ (deg) of the calibrators, (3, n) each.

    The polarized stars are drawn as in the paper, p ~ N(p, σp) and θ ~ N(θ, σθ).  The weak star is drawn
    in (q, u): its LPF term displaces it along its polarization by N(0, σp), its PA term across it by
    N(0, σp) — an isotropic error in (q, u), which a p and a θ drawn separately are not near p = 0 (where
    its PA error, capped at 90°, means nothing); with ``weak_draw="paper"`` it is drawn as the polarized
    stars are.  The random numbers are the same in either case.
    """
    z_p = _standard_normals(switches.calibrator_lpf, n, rng)
    z_t = _standard_normals(switches.calibrator_pa, n, rng)
    p = np.empty((3, n))  # a batch's per-triplet values broadcast into it
    theta = np.empty((3, n))
    for k, c in enumerate(cals):
        sigma_p = c.p_err_pct / 100.0
        if c.role == "weak" and weak_draw == "qu":
            p[k], theta[k] = qu_perturbed(c.p_pct / 100.0, c.pa_deg, sigma_p * z_p[k], sigma_p * z_t[k])
        else:
            p[k] = c.p_pct / 100.0 + sigma_p * z_p[k]
            theta[k] = c.pa_deg + c.pa_err_deg * z_t[k]
    return p, theta


def _detector(
    inputs: BudgetInputs, switches: ErrorSwitches, shape: tuple[int, ...], rng: np.random.Generator
) -> np.ndarray | None:
    """f = (1 + δ_flat)(1 + δ_CTI) per channel, None when both are off."""
    f = None
    if switches.flat_field:
        f = 1.0 + (inputs.flat_pct / 100.0) * rng.standard_normal(shape)
    if switches.cti:
        cti = 1.0 + (inputs.cti_pct / 100.0) * rng.standard_normal(shape)
        f = cti if f is None else f * cti
    return f


def _calibrator_detector(
    inputs: BudgetInputs, switches: ErrorSwitches, n_rolls: int, n: int, rng: np.random.Generator
) -> np.ndarray | None:
    """f of the three calibrators, (3, R, 4, n): shared (one draw, the same random numbers as before the
    per-visit model existed), per visit, or shared within each of the window's groups (a draw per visit,
    each calibrator taking its group's first member's: per visit's random numbers)."""
    groups = inputs.response_groups
    if groups == (0, 0, 0):
        shared = _detector(inputs, switches, (n_rolls, 4, n), rng)
        return None if shared is None else np.broadcast_to(shared, (3, n_rolls, 4, n))
    per_visit = _detector(inputs, switches, (3, n_rolls, 4, n), rng)
    first = first_of_group(groups)
    return per_visit if per_visit is None or first == [0, 1, 2] else per_visit[first]


def _target_detector(
    inputs: BudgetInputs, switches: ErrorSwitches, n_rolls: int, n: int, rng: np.random.Generator
) -> np.ndarray | None:
    if inputs.target_detector_per_roll:
        return _detector(inputs, switches, (n_rolls, 4, n), rng)
    once = _detector(inputs, switches, (1, 4, n), rng)
    return None if once is None else np.broadcast_to(once, (n_rolls, 4, n))


def _calibrator_noise(
    inputs: BudgetInputs, switches: ErrorSwitches, n_rolls: int, n: int, rng: np.random.Generator
) -> np.ndarray:
    eps = np.zeros((3, n_rolls, 4, n))
    for k in range(3):
        if switches.calibrator_noise[k]:
            eps[k] = (inputs.noise_cal_pct[k] / 100.0) * rng.standard_normal((n_rolls, 4, n))
    return eps


def draw_errors(
    inputs: BudgetInputs, switches: ErrorSwitches, n: int, rng: np.random.Generator
) -> ErrorDraws:
    """Draw the random errors of n realizations, in a fixed order, only for sources that are on."""
    cals = inputs.calibrators
    n_rolls = len(inputs.rolls_deg)
    draws = ErrorDraws(n=n)
    if any(switches.calibrator_lpf) or any(switches.calibrator_pa):
        draws.p_sim, draws.theta_sim_deg = _calibrator_values(cals, switches, n, rng, inputs.weak_draw)
    draws.f_cal = _calibrator_detector(inputs, switches, n_rolls, n, rng)
    draws.f_target = _target_detector(inputs, switches, n_rolls, n, rng)
    if any(switches.calibrator_noise):
        draws.eps_cal = _calibrator_noise(inputs, switches, n_rolls, n, rng)
    if switches.target_noise:
        draws.eps_target = (inputs.noise_target_pct / 100.0) * rng.standard_normal((n_rolls, 4, n))
    return draws


def _observe(am: np.ndarray, q, u, f, eps):
    """Observed (I, Q, U) of normalized Stokes (1, q, u): T [F A M S + ε], component-wise.

    ``am`` is A·M (4x3); f has shape (4, n) or is None (F = 1); eps has shape
    (4, n) or is None and is a fraction of each channel's intensity.
    """
    channels = []
    for j in range(4):
        c = am[j, 0] + am[j, 1] * q + am[j, 2] * u
        o = c if f is None else f[j] * c
        if eps is not None:
            o = o + c * eps[j]
        channels.append(o)
    o0, o90, o45, o135 = channels
    return 0.5 * (o0 + o90 + o45 + o135), o0 - o90, o45 - o135


def lpf_error(inputs: BudgetInputs, draws: ErrorDraws) -> np.ndarray:
    """Δp (fraction) of each realization: reconstructed minus true target LPF (the target of ``inputs``)."""
    return lpf_errors(inputs, draws, np.array([[inputs.target_p_pct, inputs.target_pa_deg]]))[0]


def lpf_errors(inputs: BudgetInputs, draws: ErrorDraws, targets: np.ndarray) -> np.ndarray:
    """Δp (fraction) of each realization for each target (``targets``: (T, 2) p in percent and PA in
    degrees), shape (T, n); every target sees the same calibrations (common random numbers).

    Vectorized over realizations and targets; the loop runs over the (two) rolls and the three calibrators
    only.  The 3x3 solve uses Cramer's rule: ``Y⁻¹ s = (s·(c2×c3), s·(c3×c1), s·(c1×c2)) / det Y`` for the
    columns c_k of Y, so ``S_est = X Y⁻¹ S_obs``.  Each element is computed exactly as for one target.
    """
    am = ANALYZER @ np.asarray(inputs.mueller, dtype=float)
    cals = inputs.calibrators
    p_nominal = np.array([c.p_pct for c in cals], dtype=float) / 100.0
    p_reconstruction = inputs.reconstruction_p_frac
    pa_nominal = np.array([c.pa_deg for c in cals], dtype=float)
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    p_true = targets[:, :1] / 100.0  # (T, 1): broadcast against the realizations
    target_pa = targets[:, 1:]
    total = 0.0
    per_roll = []  # the corgidrp reconstruction solves one matrix from every roll's frames
    for r in range(len(inputs.rolls_deg)):
        member_rolls = inputs.calibrator_rolls(r)
        columns = []
        for k, c in enumerate(cals):
            p = p_nominal[k] if draws.p_sim is None else draws.p_sim[k]
            theta = c.pa_deg if draws.theta_sim_deg is None else draws.theta_sim_deg[k]
            two = np.deg2rad(2.0 * (theta - member_rolls[k]))
            columns.append(
                _observe(
                    am,
                    p * np.cos(two),
                    p * np.sin(two),
                    None if draws.f_cal is None else draws.f_cal[k, r],
                    None if draws.eps_cal is None else draws.eps_cal[k, r],
                )
            )
        two_t = np.deg2rad(2.0 * (target_pa - inputs.target_roll(r)))
        s_i, s_q, s_u = _observe(
            am,
            p_true * np.cos(two_t),
            p_true * np.sin(two_t),
            None if draws.f_target is None else draws.f_target[r],
            None if draws.eps_target is None else draws.eps_target[r],
        )
        # X's columns (1, p cos 2θ', p sin 2θ') written out (the values may be arrays).
        two_x = np.deg2rad(2.0 * (pa_nominal - member_rolls))
        xq, xu = p_reconstruction * np.cos(two_x), p_reconstruction * np.sin(two_x)
        if inputs.reconstruction == "corgidrp":
            per_roll.append((columns, (s_i, s_q, s_u), xq, xu))
        else:
            total = total + _full_lpf(columns, (s_i, s_q, s_u), xq, xu)
    if per_roll:
        total = _corgidrp_lpf(per_roll)
    return np.broadcast_to(total / len(inputs.rolls_deg) - p_true, (targets.shape[0], draws.n)).astype(float)


def adjugate_rows(columns):
    """The rows of adj(C) for a 3x3 matrix given by its columns (c1, c2, c3): c2×c3, c3×c1, c1×c2, and
    det C (the values may be arrays)."""
    (i1, q1, u1), (i2, q2, u2), (i3, q3, u3) = columns
    a23 = (q2 * u3 - u2 * q3, u2 * i3 - i2 * u3, i2 * q3 - q2 * i3)
    a31 = (q3 * u1 - u3 * q1, u3 * i1 - i3 * u1, i3 * q1 - q3 * i1)
    a12 = (q1 * u2 - u1 * q2, u1 * i2 - i1 * u2, i1 * q2 - q1 * i2)
    det = i1 * a23[0] + q1 * a23[1] + u1 * a23[2]
    return (a23, a31, a12), det


def _full_lpf(columns, observed, xq, xu):
    """The target's LPF with the full 3x3 solve: S_est = X Y⁻¹ S_obs (Cramer's rule for Y⁻¹ S_obs)."""
    s_i, s_q, s_u = observed
    rows, det = adjugate_rows(columns)
    y = [(s_i * a[0] + s_q * a[1] + s_u * a[2]) / det for a in rows]
    i_est = y[0] + y[1] + y[2]
    q_est = xq[0] * y[0] + xq[1] * y[1] + xq[2] * y[2]
    u_est = xu[0] * y[0] + xu[1] * y[1] + xu[2] * y[2]
    return np.hypot(q_est, u_est) / i_est


def _corgidrp_lpf(per_roll):
    """The target's LPF summed over the rolls with corgidrp 5.1.1's ``generate_mueller_matrix_cal``: one
    six-element matrix (the I row fixed to (1, 0, 0), M01 = M02 = 0) fitted by least squares to every roll's
    calibrator frames — their fractional Stokes (Q/I, U/I) = M_qu (1, q', u') with the references rotated by
    each roll — then the target's (q, u) solved at each roll with it.  ``per_roll``: per roll the calibrators'
    observed columns, the target's observed (I, Q, U) and the references' rotated (q', u')."""
    # Normal equations G m = h over all the frames: G = Σ x xᵀ, h = Σ x f for the rows x = (1, q', u').
    frames = [
        ((1.0, xq[k], xu[k]), q / i, u / i)
        for columns, _, xq, xu in per_roll
        for k, (i, q, u) in enumerate(columns)
    ]
    gram = [[sum(x[a] * x[b] for x, _, _ in frames) for b in range(3)] for a in range(3)]
    rows, det = adjugate_rows([(gram[0][c], gram[1][c], gram[2][c]) for c in range(3)])  # G symmetric
    h_q = [sum(x[a] * fq for x, fq, _ in frames) for a in range(3)]
    h_u = [sum(x[a] * fu for x, _, fu in frames) for a in range(3)]
    m_q = [sum(rows[a][c] * h_q[c] for c in range(3)) / det for a in range(3)]
    m_u = [sum(rows[a][c] * h_u[c] for c in range(3)) / det for a in range(3)]
    total = 0.0
    for _, (s_i, s_q, s_u), _, _ in per_roll:
        t_q, t_u = s_q / s_i - m_q[0], s_u / s_i - m_u[0]
        det2 = m_q[1] * m_u[2] - m_q[2] * m_u[1]
        q_est = (t_q * m_u[2] - m_q[2] * t_u) / det2
        u_est = (m_q[1] * t_u - m_u[1] * t_q) / det2
        total = total + np.hypot(q_est, u_est)
    return total


ProgressCallback = Callable[[int], None]


def simulate(
    inputs: BudgetInputs,
    switches: ErrorSwitches,
    n: int,
    seed,
    stream: int,
    *,
    chunk_size: int = DEFAULT_CHUNK,
    progress: ProgressCallback | None = None,
    out: np.ndarray | None = None,
    targets: np.ndarray | None = None,
    executor: Executor | None = None,
) -> np.ndarray:
    """Δp (fraction) for n realizations of one run, simulated in chunks (into ``out`` when given: the runs of
    a budget share one buffer, so N = 10⁷ allocates 80 MB once, not once per run).  With ``targets``
    ((T, 2): p %, PA °) the result is (T, n), every target on the same draws; else (n,) for the target
    of ``inputs``.  ``executor`` runs the chunks (:mod:`polstd.execution`: here, or on a Dask cluster).

    Chunk c of run ``stream`` draws from ``SeedSequence(entropy, spawn_key=(stream, c))``,
    so the numbers depend only on the seed, the run and N — not on where the chunks run.  Memory is
    bounded by the chunk size plus the output.
    """
    n = validate_realizations(n)
    grid = np.array([[inputs.target_p_pct, inputs.target_pa_deg]]) if targets is None else targets
    grid = np.asarray(grid, dtype=float).reshape(-1, 2)
    buffer = np.empty((grid.shape[0], n)) if out is None else out.reshape(-1)[: grid.shape[0] * n]
    buffer = buffer.reshape(grid.shape[0], n)
    tasks = chunk_tasks(inputs, switches, n, seed, stream, chunk_size=chunk_size, targets=grid)
    runner = executor if executor is not None else LocalExecutor()
    for task, dp in zip(tasks, runner.map_ordered(simulate_chunk, tasks), strict=True):
        buffer[:, task.start : task.start + task.size] = dp
        if progress is not None:
            progress(task.size * grid.shape[0])
    return buffer[0] if targets is None else buffer


def chunk_tasks(
    inputs: BudgetInputs,
    switches: ErrorSwitches,
    n: int,
    seed,
    stream: int,
    *,
    chunk_size: int,
    targets: np.ndarray,
) -> list[ChunkTask]:
    """The chunks of one run of n realizations at ``targets``."""
    entropy = as_seed_sequence(seed).entropy
    return [
        ChunkTask(inputs, switches, min(chunk_size, n - start), entropy, stream, chunk, targets, start)
        for chunk, start in enumerate(range(0, n, chunk_size))
    ]


@dataclass(frozen=True)
class ChunkTask:
    """One chunk of a run: everything a worker needs to simulate it (picklable)."""

    inputs: BudgetInputs
    switches: ErrorSwitches
    size: int
    entropy: Any
    stream: int
    chunk: int
    targets: np.ndarray
    start: int = 0


def simulate_chunk(task: ChunkTask) -> np.ndarray:
    """Δp (fraction) of one chunk, (T, size): its draws keyed by (seed, run, chunk), wherever it runs."""
    sequence = np.random.SeedSequence(task.entropy, spawn_key=(task.stream, task.chunk))
    rng = np.random.Generator(np.random.PCG64(sequence))
    draws = draw_errors(task.inputs, task.switches, task.size, rng)
    return lpf_errors(task.inputs, draws, task.targets)


@dataclass(frozen=True)
class TermResult:
    """A budget line: which source, for which star, and its statistics."""

    key: str
    star: str | None
    input_value: str
    stats: ErrorStatistics


@dataclass(frozen=True)
class BudgetResult:
    """The full budget: per-term lines, the joint run, and diagnostics."""

    inputs: BudgetInputs
    realizations: int
    seed: int
    terms: list[TermResult]
    total: ErrorStatistics
    quadrature_sum_pp: float
    diagnostics: Diagnostics
    warnings: list[str] = field(default_factory=list)


def input_value_text(inputs: BudgetInputs, term: Term) -> str:
    """The 'CBE' column: the adopted value of the error source."""
    if term.star_index is not None:
        c = inputs.calibrators[term.star_index]
        if term.key == "calibrator_lpf":
            decimals = 3 if c.p_pct < 1 else 2
            return f"{c.p_pct:.{decimals}f} ± {c.p_err_pct:.{decimals}f} %"
        if term.key == "calibrator_pa":
            return f"{c.pa_deg:.1f} ± {c.pa_err_deg:.1f}°"
        return f"{inputs.noise_cal_pct[term.star_index]:.3g} %"
    return {
        "flat_field": f"{inputs.flat_pct:.3g} %",
        "cti": f"{inputs.cti_pct:.3g} %",
        "target_noise": f"{inputs.noise_target_pct:.3g} %",
    }[term.key]


def run_budget(
    inputs: BudgetInputs,
    realizations: int,
    seed: int,
    *,
    per_term: bool = True,
    chunk_size: int = DEFAULT_CHUNK,
    progress: ProgressCallback | None = None,
    executor: Executor | None = None,
) -> BudgetResult:
    """Run every error term alone, then all together.

    Parameters
    ----------
    inputs
        The configuration (percent and degrees).
    realizations
        N, the realizations of each run.
    seed
        Integer seed; the same seed and inputs give identical numbers.
    per_term
        Also run the per-term lines (the joint run is always made).
    progress
        Called with the number of realizations finished after each chunk.
    executor
        Where the chunks run (:mod:`polstd.execution`; default here): the numbers do not depend on it.
    """
    grid = TargetGrid((inputs.target_p_pct,), (inputs.target_pa_deg,))
    return run_budget_grid(
        inputs,
        grid,
        realizations,
        seed,
        per_term=per_term,
        chunk_size=chunk_size,
        progress=progress,
        executor=executor,
    ).points[0]


#: A grid's Δp buffer holds at most this many values (8 bytes each: 200 MB); a larger grid × N runs its
#: targets in groups, each group drawing the same random numbers again.
MAX_GRID_BUFFER_VALUES = 25_000_000


@dataclass(frozen=True)
class BudgetGridResult:
    """A budget at every point of a :class:`TargetGrid` (one :class:`BudgetResult` per point, in the grid's
    order), every point on the same random numbers."""

    grid: TargetGrid
    points: list[BudgetResult]

    @property
    def summary(self) -> GridSummary:
        """The joint run's RMSE over the grid: its mean and its worst point."""
        return GridSummary.of([r.total.rmse_pp for r in self.points], self.grid.points)

    def term_summaries(self) -> list[tuple[TermResult, GridSummary]]:
        """Each budget line (as at the first point) with its RMSE over the grid."""
        if not self.points or not self.points[0].terms:
            return []
        return [
            (line, GridSummary.of([r.terms[k].stats.rmse_pp for r in self.points], self.grid.points))
            for k, line in enumerate(self.points[0].terms)
        ]


def run_budget_grid(
    inputs: BudgetInputs,
    grid: TargetGrid,
    realizations: int,
    seed: int,
    *,
    per_term: bool = True,
    chunk_size: int = DEFAULT_CHUNK,
    progress: ProgressCallback | None = None,
    executor: Executor | None = None,
) -> BudgetGridResult:
    """The budget of :func:`run_budget` at every target of ``grid`` (``inputs``' own target is ignored),
    with common random numbers: a term's draws are the same at every point.  ``progress`` is told the
    realizations finished, summed over the targets (:func:`total_realizations`)."""
    realizations = validate_realizations(realizations)
    point_inputs = [replace(inputs, target_p_pct=p, target_pa_deg=pa) for p, pa in grid.points]  # validated
    targets = grid.as_array()
    group = max(1, min(targets.shape[0], MAX_GRID_BUFFER_VALUES // realizations))
    # Each run's Δp, reduced to its statistics before the next run.
    buffer = np.empty(group * realizations)
    runs = _GridRuns(inputs, targets, realizations, seed, group, buffer, chunk_size, progress, executor)
    term_runs = budget_terms() if per_term else []
    *term_stats, joint = runs.statistics(
        [(term.switches, term.stream) for term in term_runs] + [(ErrorSwitches.all_on(), JOINT_STREAM)]
    )
    lines = list(zip(term_runs, term_stats, strict=True))
    diagnostics = diagnose(inputs)
    points = []
    for t, at_point in enumerate(point_inputs):
        point_terms = [
            TermResult(
                term.key,
                None if term.star_index is None else inputs.calibrators[term.star_index].name,
                input_value_text(inputs, term),
                stats[t],
            )
            for term, stats in lines
        ]
        quadrature = (
            float(np.sqrt(sum(line.stats.rmse_pp**2 for line in point_terms)))
            if point_terms
            else float("nan")
        )
        points.append(
            BudgetResult(
                inputs=at_point,
                realizations=realizations,
                seed=int(seed),
                terms=point_terms,
                total=joint[t],
                quadrature_sum_pp=quadrature,
                diagnostics=diagnostics,
                warnings=heavy_tail_warnings(joint[t], diagnostics),
            )
        )
    return BudgetGridResult(grid, points)


@dataclass(frozen=True)
class _GridRuns:
    """The runs of a grid budget: its targets, simulated ``group`` at a time into one shared buffer."""

    inputs: BudgetInputs
    targets: np.ndarray
    realizations: int
    seed: int
    group: int
    buffer: np.ndarray
    chunk_size: int
    progress: ProgressCallback | None
    executor: Executor | None = None

    def statistics(self, runs: list[tuple[ErrorSwitches, int]]) -> list[list[ErrorStatistics]]:
        """Every run (switches, stream) at every target: their statistics, in the runs' order.  The chunks
        of all the runs go to the executor as one ordered stream (a cluster works ahead while this
        process reduces a finished run), and each run's Δp is reduced as soon as it is complete."""
        firsts = range(0, self.targets.shape[0], self.group)
        blocks = [(k, first) for k in range(len(runs)) for first in firsts]
        tasks_of = {
            (k, first): chunk_tasks(
                self.inputs,
                runs[k][0],
                self.realizations,
                self.seed,
                runs[k][1],
                chunk_size=self.chunk_size,
                targets=self.targets[first : first + self.group],
            )
            for k, first in blocks
        }
        stream = [task for block in blocks for task in tasks_of[block]]
        results = (self.executor or LocalExecutor()).map_ordered(simulate_chunk, stream)
        stats: list[list[ErrorStatistics]] = [[] for _ in runs]
        for k, first in blocks:
            rows = min(self.group, self.targets.shape[0] - first)
            dp = self.buffer[: rows * self.realizations].reshape(rows, self.realizations)
            for task in tasks_of[(k, first)]:
                dp[:, task.start : task.start + task.size] = next(results)
                if self.progress is not None:
                    self.progress(task.size * rows)
            stats[k] += [ErrorStatistics.from_samples(row, overwrite=True) for row in dp]
        return stats


def total_realizations(realizations: int, targets: int = 1, per_term: bool = True) -> int:
    """The realizations a budget simulates, summed over its targets (for progress bars)."""
    return total_runs(per_term) * realizations * targets


def total_runs(per_term: bool = True) -> int:
    """Number of Monte Carlo runs in a budget (for progress bars)."""
    return (len(budget_terms()) if per_term else 0) + 1


def reconstruction_error(inputs: BudgetInputs) -> dict[str, Any]:
    """What corgidrp's six-element model (I row (1, 0, 0)) costs against the full 3x3 solve, without noise:
    per roll, the largest difference of its fitted Q and U rows from the full solve's, the I-row elements
    it leaves out (M01, M02), and the target's LPF offset it adds (percentage points; the reconstruction's
    one matrix from every roll, as the budget runs it)."""
    am = ANALYZER @ np.asarray(inputs.mueller, dtype=float)
    p_frac = np.array([c.p_pct for c in inputs.calibrators], dtype=float) / 100.0
    pa = np.array([c.pa_deg for c in inputs.calibrators], dtype=float)
    p_x = inputs.reconstruction_p_frac
    qu_error, i_row = [], []
    for r in range(len(inputs.rolls_deg)):
        two = np.deg2rad(2.0 * (pa - inputs.calibrator_rolls(r)))
        observed = np.array(
            [
                _observe(am, p_frac[k] * np.cos(two[k]), p_frac[k] * np.sin(two[k]), None, None)
                for k in range(3)
            ]
        ).T  # (3 Stokes, 3 calibrators)
        x = np.vstack([np.ones(3), p_x * np.cos(two), p_x * np.sin(two)])
        x_inverse = np.linalg.inv(x)
        full = observed @ x_inverse
        six = (observed[1:] / observed[0]) @ x_inverse
        qu_error.append(float(np.max(np.abs(six - full[1:]))))
        i_row.append([float(full[0, 1]), float(full[0, 2])])
    noiseless = ErrorDraws(n=1)
    offsets = {
        name: float(lpf_error(replace(inputs, reconstruction=name), noiseless)[0])
        for name in ("full", "corgidrp")
    }
    return {
        "qu_rows_max_abs": qu_error,
        "i_row_ignored": i_row,
        "lpf_offset_pp": 100.0 * (offsets["corgidrp"] - offsets["full"]),
    }
