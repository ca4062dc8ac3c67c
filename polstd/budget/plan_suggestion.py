"""Ranking calibrator triplets of a whole catalog by their plan objective: each member on a date of its own.

A triplet's plan observes each member k on a date of its own, at its two rolls ψ_k ∓ 15° (ψ_k: its nominal roll
that day), and the target at ∓15°; it is judged by the budget averaged over the target grid (``mean``; or its
worst PA, or one PA) under the worse of the two roll signs (``robust``) — the objective of ``polstd plan``
(:mod:`polstd.budget.planning`).  Four stages:

1. **Screening** of every triplet, pair by pair, pruned by a proved bound (:mod:`polstd.budget.plan_screening`):
   the first-order budget of :mod:`polstd.budget.pair_screening`, each pair once and its weak stars through the
   pair's quadratic form.
2. **Refinement** of the best :func:`refine_count` triplets: every one of the pair's candidate geometries and
   every candidate date of the weak star, with the weak star's offset computed exactly (rank-one update: the
   first-order offset errs by 10-20 % at p_w ≈ 0.3 %, and that is the conditioning a first-order screening
   misses) and the objective itself (mean of per-target RMSE, worse sign), one date for both signs.
3. **Screening by Monte Carlo** of the best :data:`SCREEN_MC_FACTOR` × ``confirm``: ``polstd plan``'s own
   small Monte Carlo (:class:`polstd.budget.planning.Screen`, :data:`SCREEN_MC_REALIZATIONS` realizations on
   common random numbers), which has the heavy tails of ill-conditioned calibrations that no first-order
   estimate has: among near-ties it is what ranks like the confirmation.  Then the best
   :data:`SCREEN_FINE_FACTOR` × ``confirm`` of them again with :data:`SCREEN_FINE_REALIZATIONS` realizations:
   the best ``confirm`` of a catalog are often within a few hundredths of a pp of each other, and the small
   Monte Carlo's noise, not its model, was what ranked them differently from the confirmation.
4. **Confirmation** of the best ``confirm`` — at most ``per_pair`` of them sharing a pair of polarized stars,
   each stage keeping the same multiple of ``per_pair`` as of ``confirm`` — by the Monte Carlo (the joint run
   over the target grid under both signs, N realizations), ranked with ties
   (:func:`polstd.budget.triplets.rank_with_ties`).

Stages 1, 3 and 4 run in tasks on the executor (here, or a Dask cluster), with the same result.  Percent and
degrees at the interfaces, percentage points out.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np

from polstd.budget.engine import run_budget_grid
from polstd.budget.geometry import with_sign
from polstd.budget.inputs import BudgetInputs
from polstd.budget.pair_screening import triplet_breakdown
from polstd.budget.plan_screening import (
    ROLL_OFFSETS_DEG,
    PairGeometry,
    PlanPool,
    TaskBest,
    exact_objective_pp,
    objective_pp,
    pair_geometries,
    pair_members,
    run_screening,
    weak_terms,
)
from polstd.budget.planning import SIGNS, TARGET_ROLLS_DEG, PlanObjective, Screen
from polstd.budget.targets import TargetGrid
from polstd.rng import as_seed_sequence

#: Stage 3 runs the plan's small Monte Carlo for this many times ``confirm`` of the refinement's best ...
SCREEN_MC_FACTOR = 4
#: ... with this many realizations (five times ``polstd plan``'s: its tails separate near-ties) ...
SCREEN_MC_REALIZATIONS = 10_000
#: ... then the best this many times ``confirm`` of those again, with this many realizations.  On the synthetic
#: 4,000 × 800 pool (``bench/bench_suggest.py``) the 50 best lie within 0.05 pp: with 10,000 realizations
#: alone the Spearman correlation of stage 3 with an independent N = 200,000 Monte Carlo was 0.71, with
#: 40,000 0.98 (the confirmation's own, at N = 20,000: 0.84-0.93).
SCREEN_FINE_FACTOR = 2
SCREEN_FINE_REALIZATIONS = 40_000


def refine_count(confirm: int) -> int:
    """Triplets kept by the screening for refinement: enough that the refined best ``confirm`` are among them."""
    return max(40 * confirm, 1000)


@dataclass(frozen=True)
class RefinedTriplet:
    """A triplet after refinement: its members (weak index, polarized a, b), the chosen roll options (the
    weak star's fine option, the pair's screening options) and its objective per sign (pp)."""

    number: int
    weak: int
    a: int
    b: int
    weak_option: int
    ia: int
    ib: int
    objective_pp: dict[str, float]
    first_order_pp: float
    #: Stage 3's small Monte Carlo objective per sign (pp), once run.
    monte_carlo_pp: dict[str, float] | None = None

    @property
    def robust_pp(self) -> float:
        return max(self.objective_pp.values())


def refine(pool: PlanPool, best: TaskBest, *, chunk: int = 64) -> list[RefinedTriplet]:
    """Stage 2 for the screening's best: every candidate geometry of the pair × every candidate date of the weak
    star, the weak star's offset exact, the objective itself; best first (ties by triplet number)."""
    models = pool.models()
    out: list[RefinedTriplet] = []
    for start in range(0, best.number.size, chunk):
        out.extend(
            _refine_chunk(pool, models, best.number[start : start + chunk], best.score[start : start + chunk])
        )
    return sorted(out, key=lambda t: (t.robust_pp, t.number))


def _refine_chunk(
    pool: PlanPool, models, numbers: np.ndarray, first_order: np.ndarray
) -> list[RefinedTriplet]:
    w, pair = np.divmod(numbers, pool.pairs)
    a, b = pair_members(pair, pool.polarized.shape[0])
    ia, ib = pair_geometries(pool, a, b)  # (n, L)
    n, width = ia.shape
    weak_options = pool.weak_options.nominal_deg[w]  # (n, Bw)
    bins = weak_options.shape[1]
    # Flattened over (triplet, pair geometry, weak option).
    shape = (n, width, bins)
    t_w = np.broadcast_to(w[:, None, None], shape).ravel()
    t_a, t_b = (np.broadcast_to(x[:, None, None], shape).ravel() for x in (a, b))
    t_ia = np.broadcast_to(ia[:, :, None], shape).ravel()
    t_ib = np.broadcast_to(ib[:, :, None], shape).ravel()
    psi_w = np.broadcast_to(weak_options[:, None, :], shape).ravel()
    valid = (t_ia >= 0) & np.isfinite(psi_w)
    pairs = PairGeometry(t_a, t_b, t_ia, t_ib)
    objective = {
        sign: exact_objective_pp(
            pool, models[sign], pairs, sign, weak=t_w, weak_roll_deg=np.nan_to_num(psi_w)
        )
        for sign in pool.signs
    }
    robust = np.max(np.stack([np.where(valid, objective[s], np.inf) for s in pool.signs]), axis=0).reshape(
        n, -1
    )
    chosen = np.argmin(robust, axis=1)
    out = []
    for i in range(n):
        k = i * width * bins + chosen[i]
        g, o = divmod(int(chosen[i]), bins)
        out.append(
            RefinedTriplet(
                int(numbers[i]),
                int(w[i]),
                int(a[i]),
                int(b[i]),
                o,
                int(ia[i, g]),
                int(ib[i, g]),
                {s: float(objective[s][k]) for s in pool.signs},
                float(100.0 * np.sqrt(first_order[i])),
            )
        )
    return out


def member_rolls(pool: PlanPool, triplet: RefinedTriplet) -> tuple[tuple[float, float], ...]:
    """The plan's rolls (polstd's θ' = θ − φ, before any sign): the three members' pairs, then the target's."""
    psi = (
        float(pool.weak_options.nominal_deg[triplet.weak, triplet.weak_option]),
        float(pool.polarized_options.nominal_deg[triplet.a, triplet.ia]),
        float(pool.polarized_options.nominal_deg[triplet.b, triplet.ib]),
    )
    low, high = ROLL_OFFSETS_DEG
    return (*((p + low, p + high) for p in psi), TARGET_ROLLS_DEG)


def triplet_inputs(pool: PlanPool, triplet: RefinedTriplet, calibrators) -> BudgetInputs:
    """The budget inputs of a refined triplet on its plan's rolls."""
    return replace(
        pool.template,
        calibrators=calibrators,
        rolls_deg=TARGET_ROLLS_DEG,
        member_rolls_deg=member_rolls(pool, triplet),
    )


def _one(pool: PlanPool, triplet: RefinedTriplet):
    """A refined triplet as the arguments of :func:`~polstd.budget.plan_screening.weak_terms`: its pair at
    its options, its weak star and that star's nominal roll."""
    pairs = PairGeometry(*(np.array([v]) for v in (triplet.a, triplet.b, triplet.ia, triplet.ib)))
    return pairs, np.array([triplet.weak]), pool.weak_options.nominal_deg[triplet.weak, [triplet.weak_option]]


def refined_objective_pp(pool: PlanPool, triplet: RefinedTriplet, sign: str) -> float:
    """The refinement's objective (pp) of one triplet under ``sign``."""
    pairs, weak, roll = _one(pool, triplet)
    return float(exact_objective_pp(pool, pool.models()[sign], pairs, sign, weak=weak, weak_roll_deg=roll)[0])


def analytic_terms_pp(
    pool: PlanPool, triplet: RefinedTriplet, sign: str
) -> dict[tuple[str, int | None], float]:
    """The refined first-order breakdown (objective of each term, pp) of a triplet under ``sign``."""
    pairs, weak, roll = _one(pool, triplet)
    terms, p, sigma, beta = weak_terms(pool, pool.models()[sign], pairs, sign, weak=weak, weak_roll_deg=roll)
    breakdown = triplet_breakdown(terms, p, sigma, beta, exact=True)
    return {key: float(objective_pp(pool.objective, value)[0]) for key, value in breakdown.items()}


@dataclass(frozen=True)
class ScreenTask:
    """Stage 3 for one triplet: the plan's small Monte Carlo (:class:`polstd.budget.planning.Screen`, common
    random numbers across triplets) of its inputs on their member rolls (picklable)."""

    inputs: BudgetInputs
    grid: TargetGrid
    objective: PlanObjective
    signs: tuple[str, ...]
    realizations: int
    seed: int


def screen_plan_triplet(task: ScreenTask) -> dict[str, float]:
    """The small Monte Carlo's objective per sign (pp)."""
    screen = Screen.of(
        task.inputs, task.grid, task.objective, task.signs, n=task.realizations, seed=task.seed
    )
    return screen.per_sign(task.inputs.member_rolls_deg)


@dataclass(frozen=True)
class ConfirmTask:
    """The Monte Carlo confirmation of one refined triplet (picklable: runs on a Dask worker)."""

    inputs: BudgetInputs
    grid: TargetGrid
    objective: PlanObjective
    realizations: int
    seed: int


def confirm_plan_triplet(task: ConfirmTask) -> dict[str, Any]:
    """The joint Monte Carlo of a triplet's plan over the objective's targets under both signs: the objective
    per sign (pp), its standard error, and the grid result of the worse sign."""
    targets = task.objective.grid(task.grid)
    out: dict[str, Any] = {"objective_pp": {}, "objective_se_pp": {}, "results": {}}
    for sign in SIGNS:
        result = run_budget_grid(
            with_sign(task.inputs, sign), targets, task.realizations, task.seed, per_term=False
        )
        rmse = np.array([p.total.rmse_pp for p in result.points])
        se = np.array([p.total.rmse_se_pp for p in result.points])
        out["objective_pp"][sign] = task.objective.value(rmse)
        # The points share their draws, so their errors are correlated: the mean of the errors bounds the
        # error of the mean (and the worst point's error is that point's).
        out["objective_se_pp"][sign] = float(
            se[int(np.argmax(rmse))] if task.objective.kind == "worst" else np.mean(se)
        )
        out["results"][sign] = result
    return out


def spearman(x, y) -> float | None:
    """Spearman's rank correlation of two sequences (None with fewer than three values)."""
    if len(x) < 3:
        return None
    from scipy.stats import spearmanr

    value = spearmanr(np.asarray(x, dtype=float), np.asarray(y, dtype=float)).statistic
    return None if not np.isfinite(value) else float(value)


def _mapped(executor, function, tasks, progress, stage: str) -> list:
    """``function`` over ``tasks`` on the executor (here without one), in order, reporting each."""
    from polstd.execution import LocalExecutor
    from polstd.progress import report

    runner = executor if executor is not None else LocalExecutor()
    out = []
    report(progress, stage, 0, len(tasks))
    for k, result in enumerate(runner.map_ordered(function, tasks)):
        out.append(result)
        report(progress, stage, k + 1, len(tasks))
    return out


def monte_carlo_candidates(
    refined: list[RefinedTriplet], confirm: int, per_pair: int
) -> list[RefinedTriplet]:
    """What stage 3 screens: the best :data:`SCREEN_MC_FACTOR` × ``confirm`` refined triplets; with a per-pair
    limit, the pairs of the best :data:`SCREEN_MC_FACTOR` / 2 × ``confirm / per_pair`` (by their best
    triplet), each with its best :data:`SCREEN_MC_FACTOR` × ``per_pair`` — the weak stars of one pair are near
    ties to first order, so stage 3 gets several times more of them than are confirmed."""
    if per_pair <= 0:
        return refined[: SCREEN_MC_FACTOR * confirm]
    pairs: list[tuple[int, int]] = []
    for t in refined:
        if (t.a, t.b) not in pairs:
            pairs.append((t.a, t.b))
    chosen = set(pairs[: (SCREEN_MC_FACTOR // 2) * -(-confirm // per_pair)])
    return _at_most_per_pair([t for t in refined if (t.a, t.b) in chosen], SCREEN_MC_FACTOR * per_pair)


def _at_most_per_pair(triplets: list[RefinedTriplet], per_pair: int) -> list[RefinedTriplet]:
    """The triplets in order, each pair of polarized stars kept at most ``per_pair`` times (0: all)."""
    if per_pair <= 0:
        return list(triplets)
    seen: dict[tuple[int, int], int] = {}
    out = []
    for t in triplets:
        count = seen.get((t.a, t.b), 0)
        if count < per_pair:
            out.append(t)
            seen[(t.a, t.b)] = count + 1
    return out


def monte_carlo_screen(
    pool: PlanPool,
    members,
    n_weak: int,
    refined,
    *,
    seed: int,
    realizations: int,
    executor=None,
    progress=None,
):
    """Stage 3: the plan's own small Monte Carlo (``realizations``) for the refined triplets, best first (ties
    by number)."""
    tasks = [
        ScreenTask(inputs, pool.grid, pool.objective, pool.signs, realizations, seed)
        for inputs in _inputs_of(pool, members, n_weak, refined)
    ]
    stage = f"screening by Monte Carlo (N = {realizations:,})"
    scores = _mapped(executor, screen_plan_triplet, tasks, progress, stage)
    screened = [replace(t, monte_carlo_pp=score) for t, score in zip(refined, scores, strict=True)]
    return sorted(screened, key=lambda t: (max(t.monte_carlo_pp.values()), t.number))


def rank_plan_triplets(
    weak,
    polarized,
    pool: PlanPool,
    *,
    confirm: int,
    realizations: int,
    seed: int,
    per_pair: int = 0,
    reference_realizations: int = 0,
    executor=None,
    progress=None,
) -> dict[str, Any]:
    """Screen, refine, screen by a small Monte Carlo and confirm (see the module docstring); the confirmed
    lines ranked with ties.  ``per_pair`` (0: no limit): at most that many confirmed triplets share a pair of
    polarized stars — the weak stars of a pair are often statistical ties, and alternatives are pairs.
    ``reference_realizations`` (0: none), a check of the ranking: the confirmed triplets' Monte Carlo again on
    independent draws with that many realizations, and the rank correlations with it of the screening and of
    the confirmation (whose own noise bounds what any screening can reach against it)."""
    from polstd.budget.triplets import rank_with_ties

    clock = time.perf_counter()
    # Each stage keeps f × confirm triplets and at most f × per_pair of one pair, so that the confirmed ones
    # span at least confirm / per_pair pairs of polarized stars.
    factor = refine_count(confirm) // confirm
    best = run_screening(
        pool, refine_count(confirm), per_pair=factor * per_pair, executor=executor, progress=progress
    )
    screening_seconds = time.perf_counter() - clock
    members = list(weak) + list(polarized)
    refined = monte_carlo_candidates(refine(pool, best), confirm, per_pair)
    screen = partial(
        monte_carlo_screen, pool, members, len(weak), seed=seed, executor=executor, progress=progress
    )
    screened = screen(refined, realizations=SCREEN_MC_REALIZATIONS)
    finalists = _at_most_per_pair(screened, SCREEN_FINE_FACTOR * per_pair)[: SCREEN_FINE_FACTOR * confirm]
    screened = _at_most_per_pair(screen(finalists, realizations=SCREEN_FINE_REALIZATIONS), per_pair)[:confirm]
    tasks = [
        ConfirmTask(inputs, pool.grid, pool.objective, realizations, seed)
        for inputs in _inputs_of(pool, members, len(weak), screened)
    ]
    confirmations = _mapped(executor, confirm_plan_triplet, tasks, progress, "confirming")
    lines = [plan_line(pool, members, len(weak), t, c) for t, c in zip(screened, confirmations, strict=True)]
    monte_carlo = [line["total_rmse_pp"] for line in lines]
    reference = _reference_correlations(
        tasks, lines, reference_realizations, seed=seed, executor=executor, progress=progress
    )
    return {
        "triplets": pool.triplets,
        "pairs": pool.pairs,
        "pairs_pruned": best.pairs_pruned,
        "triplets_scored": best.triplets_scored,
        "refined": int(best.number.size),
        "screened_by_monte_carlo": len(refined),
        "screened_by_larger_monte_carlo": len(finalists),
        "per_pair": per_pair,
        "screening_seconds": screening_seconds,
        "rank_correlation": {
            key: spearman([line[field] for line in lines], monte_carlo)
            for key, field in (
                ("screening_vs_monte_carlo", "screening_rmse_pp"),
                ("refined_first_order_vs_monte_carlo", "refined_rmse_pp"),
                ("first_order_vs_monte_carlo", "first_order_rmse_pp"),
            )
        }
        | reference,
        "confirmed": rank_with_ties(lines),
    }


#: The random stream of the reference Monte Carlo (independent of the screening's and the confirmation's).
REFERENCE_STREAM = 7


def reference_objectives(
    tasks: list[ConfirmTask], realizations: int, *, seed: int, executor=None, progress=None
) -> list[float]:
    """The worse sign's objective (pp) of each confirmation task run again with ``realizations`` on draws
    independent of the confirmation's (a seed of their own, derived from ``seed``)."""
    # an integer seed (the engine keys its chunks' streams by an integer seed's entropy)
    stream = np.random.SeedSequence(as_seed_sequence(seed).entropy, spawn_key=(REFERENCE_STREAM,))
    independent = int(stream.generate_state(1, np.uint64)[0])
    again = _mapped(
        executor,
        confirm_plan_triplet,
        [replace(task, realizations=realizations, seed=independent) for task in tasks],
        progress,
        "reference Monte Carlo",
    )
    return [max(c["objective_pp"].values()) for c in again]


def _reference_correlations(
    tasks: list[ConfirmTask], lines, realizations: int, *, seed: int, executor, progress
) -> dict[str, Any]:
    """Spearman's ρ of the screening and of the confirmation against the confirmed triplets' Monte Carlo on
    independent draws with ``realizations`` (nothing when 0)."""
    if realizations <= 0:
        return {}
    clock = time.perf_counter()
    reference = reference_objectives(tasks, realizations, seed=seed, executor=executor, progress=progress)
    return {
        "reference_realizations": realizations,
        "reference_seconds": time.perf_counter() - clock,
        "screening_vs_reference": spearman([line["screening_rmse_pp"] for line in lines], reference),
        "monte_carlo_vs_reference": spearman([line["total_rmse_pp"] for line in lines], reference),
    }


def _inputs_of(pool: PlanPool, members, n_weak: int, triplets) -> list[BudgetInputs]:
    """The budget inputs of each triplet on its plan's rolls (``members``: weak first, ``n_weak`` of them)."""
    return [triplet_inputs(pool, t, _calibrators(members, t, n_weak)) for t in triplets]


def _calibrators(members, triplet: RefinedTriplet, n_weak: int):
    roles = ("weak", "polarized", "polarized")
    chosen = (members[triplet.weak], members[n_weak + triplet.a], members[n_weak + triplet.b])
    return tuple(m.as_calibrator(role) for m, role in zip(chosen, roles, strict=True))


def _worst_condition(inputs: BudgetInputs) -> float:
    from polstd.budget.geometry import calibration_matrix, condition_number

    p = inputs.reconstruction_p_frac
    return max(
        condition_number(calibration_matrix(p, inputs.pa_deg, inputs.calibrator_rolls(r)))
        for r in range(len(inputs.rolls_deg))
    )


def plan_line(pool: PlanPool, members, n_weak: int, triplet: RefinedTriplet, confirmation) -> dict[str, Any]:
    """One confirmed triplet, JSON-ready: the members' plan (day index, nominal roll, rolls, PA_APER), the
    Monte Carlo objective per sign and its worse sign's summary, the refined screening and its breakdown."""
    from polstd.budget.report import grid_summary_dict
    from polstd.budget.triplets import RANKING_FLAGS

    chosen = (members[triplet.weak], members[n_weak + triplet.a], members[n_weak + triplet.b])
    days = (
        int(pool.weak_options.day[triplet.weak, triplet.weak_option]),
        int(pool.polarized_options.day[triplet.a, triplet.ia]),
        int(pool.polarized_options.day[triplet.b, triplet.ib]),
    )
    rolls = member_rolls(pool, triplet)
    by_sign = confirmation["objective_pp"]
    worst = max(by_sign, key=lambda sign: by_sign[sign])
    result = confirmation["results"][worst]
    terms = analytic_terms_pp(
        pool, triplet, max(triplet.objective_pp, key=lambda sign: triplet.objective_pp[sign])
    )
    dominant = max(terms, key=lambda key: terms[key])
    flagged = [m.name for m in chosen if set(m.flags) & set(RANKING_FLAGS)]
    points = result.points
    return {
        "weak": chosen[0].name,
        "polarized": [chosen[1].name, chosen[2].name],
        "flagged_members": len(flagged),
        "flagged": flagged,
        "bands_measured": int(sum(m.bands_measured for m in chosen)),
        "total_rmse_pp": float(confirmation["objective_pp"][worst]),
        "total_rmse_se_pp": float(confirmation["objective_se_pp"][worst]),
        "objective_by_sign_pp": {s: float(v) for s, v in confirmation["objective_pp"].items()},
        "worst_sign": worst,
        "bias_pp": float(np.mean([p.total.bias_pp for p in points])),
        "median_pp": float(np.mean([p.total.median_pp for p in points])),
        "fraction_beyond_5pp": float(max(p.total.fraction_beyond_5pp for p in points)),
        "summary": grid_summary_dict(result),
        "screening_rmse_pp": max(triplet.monte_carlo_pp.values()) if triplet.monte_carlo_pp else None,
        "screening_realizations": SCREEN_MC_REALIZATIONS,
        "refined_rmse_pp": triplet.robust_pp,
        "first_order_rmse_pp": triplet.first_order_pp,
        "screening_terms_pp": [
            {"term": key, "star": None if k is None else chosen[k].name, "rmse_pp": value}
            for (key, k), value in terms.items()
        ],
        "dominant_term": dominant[0] + ("" if dominant[1] is None else f" ({chosen[dominant[1]].name})"),
        "dominant_rmse_pp": terms[dominant],
        "condition_number": _worst_condition(confirmation["results"][worst].points[0].inputs),
        "days": list(days),
        "nominal_roll_deg": [float(np.mean(r)) for r in rolls[:3]],
        "member_rolls_deg": [list(r) for r in rolls],
        "member_rolls": ";".join(",".join(repr(float(x)) for x in r) for r in rolls),
    }
