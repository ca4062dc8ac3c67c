"""The plan objective's catalog-scale ranking: the pruning bound never drops a triplet of the best K; the
refinement chooses the weak star's date."""

import numpy as np
import pytest

from polstd.budget import plan_screening, plan_suggestion
from polstd.budget.planning import PlanObjective
from polstd.budget.targets import DEFAULT_PA_GRID_DEG, TargetGrid
from polstd.budget.triplets import PoolMember, default_template


def synthetic_pool(n_weak: int, n_polarized: int, seed: int, *, signs=("minus", "plus")):
    rng = np.random.default_rng(seed)
    weak = [
        PoolMember(f"w{i}", "weak", rng.uniform(0.0, 0.45), rng.uniform(0.02, 0.1), rng.uniform(0, 180), 5.0)
        for i in range(n_weak)
    ]
    polarized = [
        PoolMember(f"p{i}", "polarized", rng.uniform(2, 5), rng.uniform(0.05, 0.3), rng.uniform(0, 180), 1.0)
        for i in range(n_polarized)
    ]
    days = 120
    members = n_weak + n_polarized
    # Each star's nominal roll drifts through the period at its own rate, and some days it is not visible.
    nominal = np.mod(
        rng.uniform(0, 360, (members, 1)) + rng.uniform(0.2, 1.5, (members, 1)) * np.arange(days), 360
    )
    visible = rng.uniform(size=(members, days)) > 0.3
    pool = plan_screening.plan_pool(
        weak,
        polarized,
        visible,
        nominal,
        template=default_template("1"),
        grid=TargetGrid((20.0,), DEFAULT_PA_GRID_DEG),
        objective=PlanObjective(),
        signs=signs,
    )
    return weak, polarized, pool


@pytest.mark.parametrize(
    ("signs", "per_pair"), [(("minus", "plus"), 0), (("minus",), 0), (("minus", "plus"), 3)]
)
def test_pruned_screening_keeps_exactly_the_exhaustive_best(monkeypatch, signs, per_pair):
    _, _, pool = synthetic_pool(30, 25, seed=4, signs=signs)
    # Small tasks and batches, so that both the split and the bound are exercised.
    monkeypatch.setattr(plan_screening, "PAIRS_PER_TASK", 37)
    monkeypatch.setattr(plan_screening, "TRIPLETS_PER_BATCH", 90)
    keep = 40
    pruned = plan_screening.run_screening(pool, keep, per_pair=per_pair)
    scores = plan_screening.exhaustive_scores(pool, per_pair)
    numbers = np.arange(scores.size)
    expected = np.lexsort((numbers, scores))[:keep]
    assert pruned.number.tolist() == expected.tolist()
    assert np.array_equal(pruned.score, scores[expected])
    # The bound does prune (less with a per-pair limit: the kept triplets spread over more pairs).
    assert pruned.pairs_pruned > (0.3 if per_pair else 0.5) * pool.pairs
    assert pruned.triplets_scored < (0.7 if per_pair else 0.6) * pool.triplets
    if per_pair:
        _, pair = np.divmod(pruned.number, pool.pairs)
        assert np.bincount(pair).max() == per_pair


def test_the_bound_is_below_every_triplet_of_its_pair():
    _, _, pool = synthetic_pool(20, 15, seed=9)
    pair_number = np.arange(pool.pairs)
    a, b = plan_screening.pair_members(pair_number, pool.polarized.shape[0])
    forms = plan_screening.pair_forms(pool, pool.models(), a, b)
    bound = plan_screening.pair_lower_bound(pool, forms)
    scores = plan_screening.weak_scores(pool, forms, plan_screening.weak_best_cosine(pool), pair_number)
    assert np.all(bound[:, None] <= scores)
    # and it is tight for the pool's least weak star when that star is also the least polarized and least
    # uncertain one (here: some pair reaches it within 10 %).
    assert np.min(scores.min(axis=1) / bound) < 1.1


def test_the_screening_does_not_depend_on_how_the_pool_is_split(monkeypatch):
    _, _, pool = synthetic_pool(12, 20, seed=2)
    one = plan_screening.run_screening(pool, 25)
    monkeypatch.setattr(plan_screening, "PAIRS_PER_TASK", 11)
    many = plan_screening.run_screening(pool, 25)
    assert one.number.tolist() == many.number.tolist() and np.array_equal(one.score, many.score)
    assert one.ia.tolist() == many.ia.tolist() and one.ib.tolist() == many.ib.tolist()


def test_refinement_picks_the_weak_date_that_minimizes_the_worse_sign():
    _, _, pool = synthetic_pool(6, 8, seed=3)
    best = plan_screening.run_screening(pool, 30)
    refined = plan_suggestion.refine(pool, best)
    assert [t.robust_pp for t in refined] == sorted(t.robust_pp for t in refined)
    first = refined[0]
    for sign in pool.signs:
        assert plan_suggestion.refined_objective_pp(pool, first, sign) == pytest.approx(
            first.objective_pp[sign]
        )
    # Every other candidate date of the weak star is no better under the worse of the two signs.
    for option in np.flatnonzero(np.isfinite(pool.weak_options.nominal_deg[first.weak])):
        trial = plan_suggestion.RefinedTriplet(
            first.number, first.weak, first.a, first.b, int(option), first.ia, first.ib, {}, 0.0
        )
        worse = max(plan_suggestion.refined_objective_pp(pool, trial, s) for s in pool.signs)
        assert worse >= first.robust_pp - 1e-9


def test_the_ranking_confirms_the_best_of_the_larger_monte_carlo_and_checks_itself(monkeypatch):
    weak, polarized, pool = synthetic_pool(8, 10, seed=5)
    monkeypatch.setattr(plan_suggestion, "SCREEN_MC_REALIZATIONS", 400)
    monkeypatch.setattr(plan_suggestion, "SCREEN_FINE_REALIZATIONS", 1600)
    stages = []
    mapped = plan_suggestion._mapped

    def recording(executor, function, tasks, progress, stage):
        stages.append((stage, [getattr(t, "realizations", None) for t in tasks]))
        return mapped(executor, function, tasks, progress, stage)

    monkeypatch.setattr(plan_suggestion, "_mapped", recording)
    ranked = plan_suggestion.rank_plan_triplets(
        weak, polarized, pool, confirm=4, realizations=800, seed=11, reference_realizations=800
    )
    names = [name for name, _ in stages]
    assert names[-4:] == [
        "screening by Monte Carlo (N = 400)",
        "screening by Monte Carlo (N = 1,600)",
        "confirming",
        "reference Monte Carlo",
    ]
    # the larger Monte Carlo screens twice `confirm` of the small one's best, and the confirmed are its best
    assert ranked["screened_by_larger_monte_carlo"] == len(stages[-3][1]) == 8
    assert set(stages[-3][1]) == {1600} and set(stages[-1][1]) == {800}
    confirmed = ranked["confirmed"]
    assert len(confirmed) == 4
    correlations = ranked["rank_correlation"]
    assert correlations["reference_realizations"] == 800 and correlations["reference_seconds"] > 0
    for key in ("screening_vs_reference", "monte_carlo_vs_reference"):
        assert -1.0 <= correlations[key] <= 1.0


def test_the_reference_monte_carlo_draws_its_own_numbers():
    weak, polarized, pool = synthetic_pool(6, 8, seed=3)
    members = list(weak) + list(polarized)
    refined = plan_suggestion.refine(pool, plan_screening.run_screening(pool, 3))
    tasks = [
        plan_suggestion.ConfirmTask(inputs, pool.grid, pool.objective, 1000, 5)
        for inputs in plan_suggestion._inputs_of(pool, members, len(weak), refined)
    ]
    confirmed = [max(plan_suggestion.confirm_plan_triplet(t)["objective_pp"].values()) for t in tasks]
    reference = plan_suggestion.reference_objectives(tasks, 1000, seed=5)
    # the same N, other draws: close, not equal; and the same seed gives the same reference again
    assert all(r != c for r, c in zip(reference, confirmed, strict=True))
    assert np.allclose(reference, confirmed, rtol=0.3)
    assert plan_suggestion.reference_objectives(tasks, 1000, seed=5) == reference
    assert plan_suggestion.reference_objectives(tasks, 1000, seed=6) != reference
