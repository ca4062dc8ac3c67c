"""The plan in time: the greedy pp-versus-time path, the goal's point and the marks (synthetic budgets)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from polstd.budget.observing_time import (
    CurvePoint,
    Overheads,
    TimeGoal,
    VisitOption,
    choose_point,
    curve_marks,
    greedy_path,
)
from polstd.errors import InputError

LADDER = (1.0, 0.5, 0.25, 0.125)


def options(cost_per_step: tuple[float, float, float]):
    """Visit options whose cost grows as 1/σ² times each member's price (no exposure model needed)."""
    return [
        [VisitOption(noise, SimpleNamespace(), price / noise**2) for noise in LADDER]
        for price in cost_per_step
    ]


def quadrature_budget(weights):
    return lambda noise: math.sqrt(1.0 + sum(w * s**2 for w, s in zip(weights, noise, strict=True)))


def test_the_path_tightens_first_the_member_that_buys_most_per_second():
    # member 1 weighs 100x in the budget at the same price: its steps come first
    path = greedy_path(options((1.0, 1.0, 1.0)), quadrature_budget((1.0, 100.0, 1.0)), ["a", "b", "c"])
    assert path[0].steps == (0, 0, 0)
    assert path[1].steps == (0, 1, 0) and path[2].steps == (0, 2, 0)
    assert all(
        b.total_s > a.total_s and b.budget_pp < a.budget_pp for a, b in zip(path, path[1:], strict=False)
    )
    assert path[-1].steps == (3, 3, 3)


def test_when_no_single_step_helps_all_members_tighten_together():
    # a budget that only falls when all three tighten (the loosest member dominates)
    path = greedy_path(options((1.0, 1.0, 1.0)), lambda noise: max(noise), ["a", "b", "c"])
    assert path[1].steps == (1, 1, 1)


def test_an_unreachable_member_is_refused_naming_it():
    opts = options((1.0, 1.0, 1.0))
    opts[2] = [None] * len(LADDER)
    with pytest.raises(InputError, match="c reaches none of the noise levels"):
        greedy_path(opts, quadrature_budget((1, 1, 1)), ["a", "b", "c"])


def curve():
    return [CurvePoint((i, i, i), 100.0 * (i + 1), 3.0 / (i + 1)) for i in range(6)]  # 3, 1.5, 1, 0.75 ...


def test_a_goal_takes_the_first_point_that_meets_it_when_confirmed():
    point, value, met = choose_point(curve(), TimeGoal(goal_pp=1.0), lambda p: p.budget_pp * 1.1)
    assert met and point.total_s == 400.0 and value <= 1.0  # 1.0 screened, 1.1 confirmed: the next point


def test_a_time_budget_takes_the_last_point_within_it():
    point, _, met = choose_point(curve(), TimeGoal(time_budget_h=250 / 3600), lambda p: p.budget_pp)
    assert met and point.total_s == 200.0
    _, _, met = choose_point(curve(), TimeGoal(time_budget_h=50 / 3600), lambda p: p.budget_pp)
    assert not met


def test_the_marks_are_the_least_time_to_each_level():
    marks = curve_marks(curve(), floor_pp=0.5)
    assert marks["2 pp"] == 200.0 and marks["1.5 pp"] == 200.0
    assert marks["1.3x floor (0.65 pp)"] == 500.0  # 0.6 pp at 500 s is the first at or below 0.65
    assert curve_marks(curve(), floor_pp=0.1)["1.3x floor (0.13 pp)"] is None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"goal_pp": 2.0, "time_budget_h": 3.0}, "not both"),
        ({"goal_pp": -1.0}, r"in \(0, 100\] pp"),
        ({"time_budget_h": 1e9}, "within 0..10000 h"),
    ],
)
def test_bad_goals_are_refused(kwargs, message):
    with pytest.raises(InputError, match=message):
        TimeGoal(**kwargs)


def test_overheads_are_bounded():
    with pytest.raises(InputError, match="within 0..86400 s"):
        Overheads(visit_s=-1.0)
