"""Where ``polstd plan``'s search starts: the geometry that is best over *every* date combination to first order.

The planner's coordinate descent (:mod:`polstd.budget.planning`) improves one member's date at a time on a small
Monte Carlo, so it can end in the basin it started in.  This module searches every combination of the members'
candidate dates at once with the closed-form budget of :mod:`polstd.budget.pair_screening`, in two steps:

1. every roll combination of the two polarized stars, with the weak star at its best own date through the pair's
   quadratic form (as the suggestion's screening, :mod:`polstd.budget.plan_screening`);
2. the best :data:`REFINED_PAIRS` of them × every candidate date of the weak star, linearized about its true
   (q, u) (its offset exact) and judged by the objective itself under the worse sign.

The best few are starts for the descent, beside the set's default geometry and the first visible dates.
"""

from __future__ import annotations

import numpy as np

from polstd.budget.inputs import BudgetInputs
from polstd.budget.plan_objective import PlanObjective
from polstd.budget.plan_screening import (
    ROLL_OFFSETS_DEG,
    PairGeometry,
    PlanPool,
    RollOptions,
    exact_objective_pp,
    forms_at,
    weak_scores,
)
from polstd.budget.targets import TargetGrid
from polstd.observing.rolls import MemberCalendar

#: Roll combinations of the pair carried to step 2.
REFINED_PAIRS = 64


def calendar_options(calendar: MemberCalendar) -> RollOptions:
    """A member's candidate dates (its calendar's, :meth:`MemberCalendar.candidates`) as roll options: the
    nominal roll of each and its index in the calendar."""
    index = calendar.candidates()
    return RollOptions(calendar.nominal_deg[index][None, :], index[None, :])


def _pool(
    inputs: BudgetInputs, calendars: list[MemberCalendar], grid: TargetGrid, objective, signs
) -> PlanPool:
    values = np.array(
        [[c.p_pct, c.p_err_pct, c.pa_deg, c.pa_err_deg] for c in inputs.calibrators], dtype=float
    )
    weak, first, second = (calendar_options(c) for c in calendars)
    width = max(first.day.shape[1], second.day.shape[1])

    def padded(options: RollOptions) -> RollOptions:
        extra = width - options.day.shape[1]
        return RollOptions(
            np.pad(options.nominal_deg, ((0, 0), (0, extra)), constant_values=np.nan),
            np.pad(options.day, ((0, 0), (0, extra)), constant_values=-1),
        )

    first, second = padded(first), padded(second)
    polarized = RollOptions(
        np.vstack([first.nominal_deg, second.nominal_deg]), np.vstack([first.day, second.day])
    )
    return PlanPool(values[:1], values[1:], weak, polarized, inputs, grid, objective, signs)


def _pair_step(pool: PlanPool) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: the option indices (ia, ib) of the :data:`REFINED_PAIRS` best roll combinations."""
    valid_a = np.flatnonzero(pool.polarized_options.day[0] >= 0)
    valid_b = np.flatnonzero(pool.polarized_options.day[1] >= 0)
    ia, ib = (x.ravel() for x in np.meshgrid(valid_a, valid_b, indexing="ij"))
    pairs = PairGeometry(np.zeros(ia.size, dtype=int), np.ones(ia.size, dtype=int), ia, ib)
    forms = forms_at(pool, pool.models(), pairs)
    scores = weak_scores(pool, forms, pool.weak_cosine, np.arange(ia.size))[:, 0]
    best = np.lexsort((np.arange(ia.size), scores))[:REFINED_PAIRS]
    return ia[best], ib[best]


def analytic_starts(
    inputs: BudgetInputs,
    calendars: list[MemberCalendar],
    grid: TargetGrid,
    objective: PlanObjective,
    signs: tuple[str, ...],
    *,
    keep: int = 1,
) -> list[tuple[tuple[int, float], ...]]:
    """The ``keep`` best date choices (calendar indices, each at the ends of the roll range) over every
    combination of the members' candidate dates, to first order (see the module docstring)."""
    pool = _pool(inputs, calendars, grid, objective, signs)
    ia, ib = _pair_step(pool)
    weak_options = np.flatnonzero(pool.weak_options.day[0] >= 0)
    # Every kept pair combination × every weak date, flattened.
    t_ia, t_w = (x.ravel() for x in np.meshgrid(ia, weak_options, indexing="ij"))
    t_ib = np.repeat(ib, weak_options.size)
    pairs = PairGeometry(np.zeros(t_ia.size, dtype=int), np.ones(t_ia.size, dtype=int), t_ia, t_ib)
    weak, roll = np.zeros(t_w.size, dtype=int), pool.weak_options.nominal_deg[0, t_w]
    models = pool.models()
    robust = np.max(
        np.stack(
            [exact_objective_pp(pool, models[s], pairs, s, weak=weak, weak_roll_deg=roll) for s in pool.signs]
        ),
        axis=0,
    )
    order = np.lexsort((np.arange(robust.size), robust))[:keep]
    days = pool.weak_options.day[0], pool.polarized_options.day[0], pool.polarized_options.day[1]
    return [
        tuple((int(d[i]), ROLL_OFFSETS_DEG[1]) for d, i in zip(days, (t_w[k], t_ia[k], t_ib[k]), strict=True))
        for k in order
        if np.isfinite(robust[k])
    ]
