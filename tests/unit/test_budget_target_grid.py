"""Budgets for any target: a grid of target PAs (and LPFs) on common random numbers."""

import numpy as np
import pytest
from helpers import fpm_calibrators

import polstd.budget.engine as engine
from polstd.budget.engine import (
    BudgetInputs,
    ErrorSwitches,
    run_budget,
    run_budget_grid,
    simulate,
)
from polstd.budget.targets import DEFAULT_PA_GRID_DEG, TargetGrid, parse_target_p, parse_target_pa
from polstd.errors import InputError
from polstd.polarimetry.mueller import resolve_mueller

FPM = fpm_calibrators()


def _inputs(**changes) -> BudgetInputs:
    values = dict(calibrators=FPM, mueller=resolve_mueller("model", "1").matrix, rolls_deg=(148.4, 178.4))
    return BudgetInputs(**{**values, **changes})


def test_the_default_grid_is_twelve_pas_over_0_to_165():
    assert parse_target_pa("all") == DEFAULT_PA_GRID_DEG
    assert DEFAULT_PA_GRID_DEG == tuple(float(15 * k) for k in range(12))
    assert parse_target_pa("30") == (30.0,) and parse_target_pa("0, 90") == (0.0, 90.0)
    assert parse_target_p("5,20") == (5.0, 20.0)
    with pytest.raises(InputError) as error:
        parse_target_pa("north")
    assert error.value.field == "target_pa_deg"


def test_every_target_sees_the_same_random_numbers():
    """Two copies of one target give identical rows; each row is exactly the one-target simulation."""
    inputs = _inputs()
    targets = np.array([[20.0, 0.0], [20.0, 30.0], [20.0, 30.0], [5.0, 90.0]])
    dp = simulate(inputs, ErrorSwitches.all_on(), 3000, 11, 0, chunk_size=1000, targets=targets)
    assert dp.shape == (4, 3000)
    assert np.array_equal(dp[1], dp[2])
    for (p, pa), row in zip(targets, dp, strict=True):
        single = _inputs(target_p_pct=p, target_pa_deg=pa)
        assert np.array_equal(row, simulate(single, ErrorSwitches.all_on(), 3000, 11, 0, chunk_size=1000))
    assert not np.array_equal(dp[0], dp[1])  # the targets differ in PA: their errors do


def test_a_grid_point_is_the_single_target_budget_and_the_summary_is_over_the_grid():
    grid = TargetGrid((20.0,), DEFAULT_PA_GRID_DEG)
    result = run_budget_grid(_inputs(), grid, 4000, 5, chunk_size=1500)
    assert [(r.inputs.target_p_pct, r.inputs.target_pa_deg) for r in result.points] == grid.points
    at_30 = result.points[2]
    single = run_budget(_inputs(target_pa_deg=30.0), 4000, 5, chunk_size=1500)
    assert at_30.total == single.total and at_30.terms == single.terms
    totals = [r.total.rmse_pp for r in result.points]
    summary = result.summary
    assert summary.mean_rmse_pp == pytest.approx(np.mean(totals), rel=1e-12)
    assert summary.worst_rmse_pp == max(totals)
    assert summary.worst_target_pa_deg == DEFAULT_PA_GRID_DEG[int(np.argmax(totals))]
    assert max(totals) > 1.3 * min(totals)  # the fpm geometry favours some PAs: the grid matters
    lines = result.term_summaries()
    assert len(lines) == 12
    for k, (line, line_summary) in enumerate(lines):
        values = [r.terms[k].stats.rmse_pp for r in result.points]
        assert line.key == result.points[0].terms[k].key
        assert line_summary.worst_rmse_pp == max(values)


def test_grouping_the_targets_to_bound_memory_does_not_change_the_numbers(monkeypatch):
    grid = TargetGrid((5.0, 20.0), (0.0, 45.0, 90.0))
    whole = run_budget_grid(_inputs(), grid, 2000, 3, per_term=False, chunk_size=700)
    monkeypatch.setattr(engine, "MAX_GRID_BUFFER_VALUES", 2 * 2000)  # two targets at a time
    grouped = run_budget_grid(_inputs(), grid, 2000, 3, per_term=False, chunk_size=700)
    assert [r.total for r in whole.points] == [r.total for r in grouped.points]


def test_every_target_is_validated_before_anything_runs():
    with pytest.raises(InputError) as error:
        run_budget_grid(_inputs(), TargetGrid((20.0, 100.0), (30.0,)), 1000, 1)
    assert error.value.field == "target_p_pct"
