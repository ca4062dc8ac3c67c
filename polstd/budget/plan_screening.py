"""Stage 1 of the plan-objective suggestion (:mod:`polstd.budget.plan_suggestion`): every triplet of a pool
screened pair by pair, pruned by a proved bound.

Pairs of polarized candidates are screened in tasks of :data:`PAIRS_PER_TASK` pairs that run here or on a Dask
cluster.  Each polarized star's candidate rolls are binned to :data:`SCREEN_ROLL_BIN_DEG`; for a pair, the
:data:`PAIR_GEOMETRIES` roll combinations of best-conditioned X under both signs are scored by the first-order
budget of :mod:`polstd.budget.pair_screening` with the pool's median weak star, and the best is the pair's
geometry.  Every weak star of the pair is then scored at once through the pair's quadratic form
``σ_w² E + p_w² (c + ρ cos(2β − χ))``, at the weak star's best own date (the least cosine over its candidate
rolls, tabulated per weak star on :data:`CHI_BINS` values of χ).

Pruning (proved in :func:`pair_lower_bound`, tested against the exhaustive ranking): a pair whose lower bound —
its own terms plus the least weak-star terms any weak star of the pool can add — exceeds the worst of a task's
best ``keep`` screening scores cannot hold a triplet of the best ``keep``, and its weak stars are not scored.
Memory: at most :data:`TRIPLETS_PER_BATCH` triplets are scored at once, whatever the pool.  Percent and degrees
at the interfaces, fractions² inside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polstd.budget.configuration import DEFAULT_ROLL_OFFSETS_DEG
from polstd.budget.geometry import ROLL_SIGN_FACTOR
from polstd.budget.inputs import BudgetInputs
from polstd.budget.pair_screening import (
    PairTerms,
    ScreeningModel,
    pair_terms,
    triplet_mse,
    weak_frame_qu,
    weak_phase,
)
from polstd.budget.plan_objective import TARGET_ROLLS_DEG, PlanObjective
from polstd.budget.targets import TargetGrid
from polstd.budget.triplets import count_triplets, pair_members
from polstd.cached_attribute import cached_attribute

#: A polarized star's candidate rolls (modulo 180°) are binned to this for the screening (degrees).
SCREEN_ROLL_BIN_DEG = 10.0
#: A weak star's candidate rolls are binned to this (its date is chosen per triplet, so finer).
WEAK_ROLL_BIN_DEG = 5.0
#: Roll combinations of a pair scored by the first-order budget (the best-conditioned under both signs).
PAIR_GEOMETRIES = 8
#: Values of χ on which each weak star's best own-date cosine is tabulated.
CHI_BINS = 72
#: Pairs of polarized stars per screening task.
PAIRS_PER_TASK = 4096
#: Triplets scored at once (memory: a few arrays of this many values).
TRIPLETS_PER_BATCH = 1_000_000
#: The engine's sign factor of each convention (θ' = θ − sφ in the engine's own θ − φ).
SIGN_FACTOR = ROLL_SIGN_FACTOR
#: A member's two rolls about its nominal roll: the ends of the allowed range, as ``polstd plan``'s.
ROLL_OFFSETS_DEG = DEFAULT_ROLL_OFFSETS_DEG


@dataclass(frozen=True)
class RollOptions:
    """Each member's candidate nominal rolls (members × bins, NaN where the member has none in a bin of roll
    modulo 180°) and the day (index into the date grid, −1 where none) of each: its earliest such day."""

    nominal_deg: np.ndarray
    day: np.ndarray

    @classmethod
    def of(cls, visible: np.ndarray, nominal_deg: np.ndarray, bin_deg: float) -> RollOptions:
        bins = int(round(180.0 / bin_deg))
        index = np.floor(np.mod(nominal_deg, 180.0) / bin_deg).astype(int) % bins
        day = np.full((visible.shape[0], bins), -1, dtype=np.int64)
        for b in range(bins):
            hit = visible & (index == b)
            first = np.argmax(hit, axis=1)
            day[:, b] = np.where(hit.any(axis=1), first, -1)
        rows = np.arange(visible.shape[0])[:, None]
        nominal = np.where(day >= 0, nominal_deg[rows, np.maximum(day, 0)], np.nan)
        return cls(nominal, day)


@dataclass(frozen=True)
class PlanPool:
    """The candidates: (p %, σp %, PA °, σPA °) per weak and per polarized star, their roll options (screening
    bins for the polarized stars, the plan's finer bins for the weak stars) and the screening's settings."""

    weak: np.ndarray
    polarized: np.ndarray
    weak_options: RollOptions
    polarized_options: RollOptions
    template: BudgetInputs
    grid: TargetGrid
    objective: PlanObjective
    signs: tuple[str, ...]

    @property
    def pairs(self) -> int:
        return count_triplets(1, self.polarized.shape[0])

    @property
    def triplets(self) -> int:
        return count_triplets(self.weak.shape[0], self.polarized.shape[0])

    @cached_attribute
    def weak_cosine(self) -> dict[str, np.ndarray]:
        """:func:`weak_best_cosine`, computed once per pool (every screening task uses it; computed before the
        tasks are sent, it travels with the pool to a cluster's workers)."""
        return weak_best_cosine(self)

    def models(self) -> dict[str, ScreeningModel]:
        """The first-order model of each sign (its target rolls in the engine's convention)."""
        targets = self.objective.grid(self.grid).as_array()
        return {
            s: ScreeningModel.of(self.template, targets, tuple(SIGN_FACTOR[s] * r for r in TARGET_ROLLS_DEG))
            for s in self.signs
        }


def _combination_quality(pool: PlanPool, a, b) -> np.ndarray:
    """(n, B, B): the worse over the signs of |sin 2(θ'_a − θ'_b)| of each roll combination (−1 where none)."""
    pol, options = pool.polarized, pool.polarized_options
    per_sign = []
    for sign in pool.signs:
        s = SIGN_FACTOR[sign]
        alpha_a = pol[a, 2][:, None] - s * options.nominal_deg[a]
        alpha_b = pol[b, 2][:, None] - s * options.nominal_deg[b]
        per_sign.append(np.abs(np.sin(np.deg2rad(2.0 * (alpha_a[:, :, None] - alpha_b[:, None, :])))))
    quality = np.min(np.stack(per_sign), axis=0)
    return np.where(np.isfinite(quality), quality, -1.0)


def pair_geometries(pool: PlanPool, a, b) -> tuple[np.ndarray, np.ndarray]:
    """The :data:`PAIR_GEOMETRIES` candidate roll combinations of each pair: option indices (n, L) of a and b
    (−1 where the pair has fewer)."""
    quality = _combination_quality(pool, a, b)
    bins = quality.shape[2]
    flat = quality.reshape(quality.shape[0], -1)
    order = np.argsort(-flat, axis=1, kind="stable")[:, :PAIR_GEOMETRIES]
    valid = np.take_along_axis(flat, order, axis=1) > 0
    ia, ib = np.divmod(order, bins)
    return np.where(valid, ia, -1), np.where(valid, ib, -1)


@dataclass(frozen=True)
class PairGeometry:
    """Pairs (a, b: polarized star indices, arrays) at roll options (ia, ib: −1 where none)."""

    a: np.ndarray
    b: np.ndarray
    ia: np.ndarray
    ib: np.ndarray


def pair_rolls(pool: PlanPool, pairs: PairGeometry, sign: str) -> np.ndarray:
    """(2, R, n) the engine-convention rolls of pairs at their option indices."""
    options = pool.polarized_options
    psi = np.stack(
        [
            options.nominal_deg[pairs.a, np.maximum(pairs.ia, 0)],
            options.nominal_deg[pairs.b, np.maximum(pairs.ib, 0)],
        ]
    )
    return SIGN_FACTOR[sign] * (psi[:, None, :] + np.array(ROLL_OFFSETS_DEG)[None, :, None])


def pair_terms_at(
    pool: PlanPool, model: ScreeningModel, pairs: PairGeometry, sign: str, weak_qu=None
) -> PairTerms:
    """The first-order terms of pairs at their roll options under ``sign`` (about an unpolarized weak star, or
    the weak star's ``weak_qu``: :func:`polstd.budget.pair_screening.pair_terms`)."""
    pol, a, b = pool.polarized, pairs.a, pairs.b
    return pair_terms(
        model,
        p_frac=np.stack([pol[a, 0], pol[b, 0]]) / 100.0,
        p_err_frac=np.stack([pol[a, 1], pol[b, 1]]) / 100.0,
        pa_deg=np.stack([pol[a, 2], pol[b, 2]]),
        pa_err_deg=np.stack([pol[a, 3], pol[b, 3]]),
        rolls_deg=pair_rolls(pool, pairs, sign),
        weak_roll_offsets_deg=tuple(SIGN_FACTOR[sign] * r for r in ROLL_OFFSETS_DEG),
        weak_qu=weak_qu,
    )


def objective_pp(objective: PlanObjective, mse: np.ndarray) -> np.ndarray:
    """The objective (pp) of per-target MSEs (T, n, fractions²), along the targets (inf where not finite)."""
    return objective.values(100.0 * np.sqrt(np.where(np.isfinite(mse), mse, np.inf)))


def weak_terms(pool: PlanPool, model: ScreeningModel, pairs: PairGeometry, sign: str, *, weak, weak_roll_deg):
    """The terms of pairs with weak stars ``weak`` (indices, (n,)) on their nominal rolls ``weak_roll_deg``
    (n,), linearized about each weak star's true (q, u) (its offset exact); (terms, p, σ, β) of the weak stars."""
    s = SIGN_FACTOR[sign]
    beta = weak_phase(pool.weak[weak, 2], weak_roll_deg, s)
    p, sigma = pool.weak[weak, 0] / 100.0, pool.weak[weak, 1] / 100.0
    qu = weak_frame_qu(p, beta, tuple(s * r for r in ROLL_OFFSETS_DEG))
    return pair_terms_at(pool, model, pairs, sign, weak_qu=qu), p, sigma, beta


def exact_objective_pp(
    pool: PlanPool, model: ScreeningModel, pairs: PairGeometry, sign: str, *, weak, weak_roll_deg
) -> np.ndarray:
    """The objective (pp, (n,)) of pairs with their weak stars (as :func:`weak_terms`), under ``sign``."""
    terms, p, sigma, beta = weak_terms(pool, model, pairs, sign, weak=weak, weak_roll_deg=weak_roll_deg)
    with np.errstate(invalid="ignore", over="ignore"):
        return objective_pp(pool.objective, triplet_mse(terms, p, sigma, beta, exact=True))


@dataclass(frozen=True)
class PairForms:
    """Per pair and sign (n,): the pair's own terms P, the weak star's error factor E and the form (c, ρ, χ),
    target-averaged (fractions²), at the pair's chosen geometry (options ia, ib)."""

    own: dict[str, np.ndarray]
    error: dict[str, np.ndarray]
    c: dict[str, np.ndarray]
    rho: dict[str, np.ndarray]
    chi: dict[str, np.ndarray]
    ia: np.ndarray
    ib: np.ndarray

    def take(self, index) -> PairForms:
        """The forms of the pairs at ``index``."""
        parts = [
            {s: v[index] for s, v in part.items()}
            for part in (self.own, self.error, self.c, self.rho, self.chi)
        ]
        own, error, c, rho, chi = parts
        return PairForms(own=own, error=error, c=c, rho=rho, chi=chi, ia=self.ia[index], ib=self.ib[index])


def forms_at(pool: PlanPool, models: dict[str, ScreeningModel], pairs: PairGeometry) -> PairForms:
    """The target-averaged forms of pairs at their roll options, per sign."""
    parts = {}
    for sign in pool.signs:
        terms = pair_terms_at(pool, models[sign], pairs, sign)
        parts[sign] = (
            np.mean(terms.pair_variance, axis=0),
            np.mean(terms.weak_error, axis=0),
            *terms.form_parts(),
        )
    own, error, c, rho, chi = ({s: parts[s][i] for s in pool.signs} for i in range(5))
    return PairForms(own=own, error=error, c=c, rho=rho, chi=chi, ia=pairs.ia, ib=pairs.ib)


def pair_forms(pool: PlanPool, models: dict[str, ScreeningModel], a, b) -> PairForms:
    """Choose each pair's geometry among its candidates (the least worse-sign first-order budget with the
    pool's median weak star, at its orientation average) and return its forms."""
    ia, ib = pair_geometries(pool, a, b)
    n, width = ia.shape
    candidates = forms_at(
        pool, models, PairGeometry(np.repeat(a, width), np.repeat(b, width), ia.ravel(), ib.ravel())
    )
    p_typical = np.median(pool.weak[:, 0]) / 100.0
    sigma_typical = np.median(pool.weak[:, 1]) / 100.0
    typical = np.max(
        np.stack(
            [
                candidates.own[s] + sigma_typical**2 * candidates.error[s] + p_typical**2 * candidates.c[s]
                for s in pool.signs
            ]
        ),
        axis=0,
    )
    typical = np.where((ia.ravel() >= 0) & np.isfinite(typical), typical, np.inf).reshape(n, width)
    pick = np.arange(n) * width + np.argmin(typical, axis=1)
    return candidates.take(pick)


def weak_best_cosine(pool: PlanPool) -> dict[str, np.ndarray]:
    """Per sign (weak stars × :data:`CHI_BINS`): the least cos(2β − χ) over the weak star's candidate rolls, β
    its frame angle on that date (:func:`polstd.budget.pair_screening.weak_phase`)."""
    chi = np.linspace(-np.pi, np.pi, CHI_BINS, endpoint=False)
    out = {}
    for sign in pool.signs:
        beta = weak_phase(pool.weak[:, 2][:, None], pool.weak_options.nominal_deg, SIGN_FACTOR[sign])
        least = np.full((beta.shape[0], CHI_BINS), np.inf)
        for option in range(beta.shape[1]):  # a running minimum: memory (weak stars × χ) only
            cosine = np.cos(2.0 * beta[:, option, None] - chi[None, :])
            least = np.minimum(least, np.where(np.isnan(cosine), np.inf, cosine))
        out[sign] = least
    return out


def chi_bin(chi: np.ndarray) -> np.ndarray:
    """The :data:`CHI_BINS` bin nearest each χ (radians)."""
    finite = np.nan_to_num(np.asarray(chi, dtype=float))  # a singular pair's NaN: its scores are inf anyway
    return np.round((finite + np.pi) / (2.0 * np.pi) * CHI_BINS).astype(int) % CHI_BINS


def pair_lower_bound(pool: PlanPool, forms: PairForms) -> np.ndarray:
    """A pair's lowest possible screening score (fractions²) over every weak star of the pool: its own terms
    plus σ_min² E plus p_min² (c − ρ).  Every term of a triplet's score is at least this — σ_w ≥ σ_min,
    p_w ≥ p_min, E ≥ 0 and c − ρ ≥ 0 (the least eigenvalue of a positive semi-definite form), and the cosine
    ≥ −1 — so no triplet of the pair scores below it, under either sign (the robust score is the larger)."""
    sigma_min = np.min(pool.weak[:, 1]) / 100.0
    p_min = np.min(pool.weak[:, 0]) / 100.0
    bound = np.max(
        np.stack(
            [
                forms.own[s] + sigma_min**2 * forms.error[s] + p_min**2 * (forms.c[s] - forms.rho[s])
                for s in pool.signs
            ]
        ),
        axis=0,
    )
    return np.where(np.isfinite(bound), bound, np.inf)


def weak_scores(pool: PlanPool, forms: PairForms, cosine: dict[str, np.ndarray], rows) -> np.ndarray:
    """(pairs ``rows``, weak stars): the robust screening score (fractions²) of every weak star with each pair."""
    p2 = (pool.weak[:, 0] / 100.0) ** 2
    s2 = (pool.weak[:, 1] / 100.0) ** 2
    out = np.full((np.size(rows), p2.size), -np.inf)
    for s in pool.signs:
        best = cosine[s].T[chi_bin(forms.chi[s][rows])]  # (rows, weak)
        value = (
            forms.own[s][rows, None]
            + s2[None, :] * forms.error[s][rows, None]
            + p2[None, :] * (forms.c[s][rows, None] + forms.rho[s][rows, None] * best)
        )
        np.maximum(out, value, out=out)
    return np.where(np.isfinite(out), out, np.inf)


@dataclass(frozen=True)
class PairTask:
    """One screening task: pairs ``first`` … ``first + count − 1`` of the pool, keeping the best ``keep``, at
    most ``per_pair`` of them with one pair of polarized stars (0: no limit)."""

    pool: PlanPool
    first: int
    count: int
    keep: int
    per_pair: int = 0


@dataclass(frozen=True)
class TaskBest:
    """A task's best triplets (score in fractions², triplet number = weak × pairs + pair, the pair's roll
    options) and what it did: pairs pruned by the bound, triplets scored."""

    score: np.ndarray
    number: np.ndarray
    ia: np.ndarray
    ib: np.ndarray
    pairs_pruned: int
    triplets_scored: int


def _keep_best(score, number, ia, ib, keep: int):
    """The ``keep`` lowest (score, number) — ties by the triplet number, so the result does not depend on how
    the pool was split into tasks."""
    order = np.lexsort((number, score))[:keep]
    return score[order], number[order], ia[order], ib[order]


def best_of_each_pair(scores: np.ndarray, per_pair: int) -> np.ndarray:
    """(pairs, weak stars): True for each pair's ``per_pair`` best weak stars (ties: the earlier weak star),
    all True without a limit (0)."""
    if per_pair <= 0 or per_pair >= scores.shape[1]:
        return np.ones(scores.shape, dtype=bool)
    chosen = np.argsort(scores, axis=1, kind="stable")[:, :per_pair]
    mask = np.zeros(scores.shape, dtype=bool)
    np.put_along_axis(mask, chosen, True, axis=1)
    return mask


def screen_pair_task(task: PairTask) -> TaskBest:
    """Screen one task's pairs (see the module docstring): pairs by increasing lower bound, every weak star of
    each, stopping when the bound exceeds the worst kept score."""
    pool = task.pool
    n_weak = pool.weak.shape[0]
    pair_number = np.arange(task.first, task.first + task.count, dtype=np.int64)
    a, b = pair_members(pair_number, pool.polarized.shape[0])
    forms = pair_forms(pool, pool.models(), a, b)
    bound = pair_lower_bound(pool, forms)
    order = np.lexsort((pair_number, bound))
    cosine = pool.weak_cosine
    batch = max(1, TRIPLETS_PER_BATCH // n_weak)
    kept = (
        np.empty(0),
        np.empty(0, dtype=np.int64),
        np.empty(0, dtype=np.int64),
        np.empty(0, dtype=np.int64),
    )
    scored, pairs_scored = 0, 0
    for start in range(0, order.size, batch):
        rows = order[start : start + batch]
        rows = rows[np.isfinite(bound[rows])]
        if kept[0].size >= task.keep:
            rows = rows[bound[rows] <= kept[0][-1]]
        if rows.size == 0:
            break  # the pairs are in increasing bound: every later one is pruned too
        pairs_scored += rows.size
        scores = weak_scores(pool, forms, cosine, rows)
        numbers = np.arange(n_weak, dtype=np.int64)[None, :] * pool.pairs + pair_number[rows][:, None]
        ia = np.broadcast_to(forms.ia[rows][:, None], scores.shape)
        ib = np.broadcast_to(forms.ib[rows][:, None], scores.shape)
        finite = np.isfinite(scores) & best_of_each_pair(scores, task.per_pair)
        scored += scores.size
        kept = _keep_best(
            np.concatenate([kept[0], scores[finite]]),
            np.concatenate([kept[1], numbers[finite]]),
            np.concatenate([kept[2], ia[finite]]),
            np.concatenate([kept[3], ib[finite]]),
            task.keep,
        )
    return TaskBest(*kept, pairs_pruned=int(order.size - pairs_scored), triplets_scored=scored)


def screening_tasks(pool: PlanPool, keep: int, per_pair: int = 0) -> list[PairTask]:
    return [
        PairTask(pool, first, min(PAIRS_PER_TASK, pool.pairs - first), keep, per_pair)
        for first in range(0, pool.pairs, PAIRS_PER_TASK)
    ]


def merge_tasks(results: list[TaskBest], keep: int) -> TaskBest:
    """The best ``keep`` of all tasks (the same whatever the split)."""
    score, number, ia, ib = _keep_best(
        np.concatenate([r.score for r in results]),
        np.concatenate([r.number for r in results]),
        np.concatenate([r.ia for r in results]),
        np.concatenate([r.ib for r in results]),
        keep,
    )
    return TaskBest(
        score,
        number,
        ia,
        ib,
        sum(r.pairs_pruned for r in results),
        sum(r.triplets_scored for r in results),
    )


def exhaustive_scores(pool: PlanPool, per_pair: int = 0) -> np.ndarray:
    """Every triplet's screening score (fractions²), by triplet number, with no pruning (for tests of the
    bound on small pools); inf for those beyond each pair's ``per_pair`` best."""
    pair_number = np.arange(pool.pairs, dtype=np.int64)
    a, b = pair_members(pair_number, pool.polarized.shape[0])
    forms = pair_forms(pool, pool.models(), a, b)
    scores = weak_scores(pool, forms, pool.weak_cosine, np.arange(pool.pairs))
    return np.where(best_of_each_pair(scores, per_pair), scores, np.inf).T.ravel()


def plan_pool(
    weak,
    polarized,
    visible: np.ndarray,
    nominal_deg: np.ndarray,
    *,
    template: BudgetInputs,
    grid: TargetGrid,
    objective: PlanObjective,
    signs: tuple[str, ...],
) -> PlanPool:
    """The pool of :class:`~polstd.budget.triplets.PoolMember` lists, with ``visible`` and ``nominal_deg``
    (members × days, weak first) on the daily grid."""
    members = list(weak) + list(polarized)
    values = np.array([[m.p_pct, m.p_err_pct, m.pa_deg, m.pa_err_deg] for m in members], dtype=float)
    n = len(weak)
    return PlanPool(
        values[:n],
        values[n:],
        RollOptions.of(visible[:n], nominal_deg[:n], WEAK_ROLL_BIN_DEG),
        RollOptions.of(visible[n:], nominal_deg[n:], SCREEN_ROLL_BIN_DEG),
        template,
        grid,
        objective,
        signs,
    )


def run_screening(pool: PlanPool, keep: int, *, per_pair: int = 0, executor=None, progress=None) -> TaskBest:
    """Stage 1 over every pair, in tasks (here, or on the executor's cluster); the same result either way.
    The best ``keep``, at most ``per_pair`` with one pair of polarized stars (0: no limit)."""
    from polstd.execution import LocalExecutor
    from polstd.progress import report

    runner = executor if executor is not None else LocalExecutor()
    pool.weak_cosine  # noqa: B018  computed once here, so that every task (and worker) has it
    tasks = screening_tasks(pool, keep, per_pair)
    results, done = [], 0
    # The stage names the pool's triplet count, so it is shown before any work; the count is of pairs.
    stage = f"screening {pool.triplets:,} triplets: pairs"
    report(progress, stage, 0, pool.pairs)
    for task, result in zip(tasks, runner.map_ordered(screen_pair_task, tasks), strict=True):
        results.append(result)
        done += task.count
        report(progress, stage, done, pool.pairs)
    return merge_tasks(results, keep)
