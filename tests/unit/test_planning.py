"""The planner's search (pure): a planted optimum, windows, signs, determinism."""

import datetime as dt

import numpy as np
import pytest

from polstd.budget.engine import BudgetInputs, Calibrator
from polstd.budget.geometry import signed_rolls, with_sign
from polstd.budget.planning import (
    PlanObjective,
    Screen,
    coordinate_descent,
    geometry,
    signs_for,
)
from polstd.budget.targets import DEFAULT_PA_GRID_DEG, TargetGrid
from polstd.errors import InputError
from polstd.observing.rolls import MemberCalendar

DAY0 = dt.date(2027, 1, 1)
GRID = TargetGrid((20.0,), DEFAULT_PA_GRID_DEG)


def _calendar(name: str, nominal) -> MemberCalendar:
    nominal = np.asarray(nominal, dtype=float)
    return MemberCalendar(name, tuple(DAY0 + dt.timedelta(days=k) for k in range(nominal.size)), nominal)


def _planted():
    """Two equally polarized calibrators at PA 0°, the weak star unpolarized, the identity instrument:
    member 1 can only be observed at nominal roll 0°, member 2 on dates whose nominal rolls are 0°, 2°, ...,
    178°.  The budget then depends on the angle 2(φ₁ − φ₂) between their instrument-frame Stokes vectors
    only: X is singular when they are parallel or antiparallel (φ₂ = 0° or 90°), and best near
    orthogonal (φ₂ near 45° or 135°; the I row shifts the exact optimum by a few degrees)."""
    calibrators = (
        Calibrator("weak", "weak", 0.0, 0.02, 0.0, 10.0),
        Calibrator("one", "polarized", 4.0, 0.05, 0.0, 0.3),
        Calibrator("two", "polarized", 4.0, 0.05, 0.0, 0.3),
    )
    inputs = BudgetInputs(calibrators=calibrators, mueller=np.eye(3), rolls_deg=(-15.0, 15.0))
    calendars = [_calendar("weak", [0.0]), _calendar("one", [0.0]), _calendar("two", np.arange(0, 180, 2.0))]
    return inputs, calendars


def test_the_planted_optimum_is_found():
    inputs, calendars = _planted()
    screen = Screen.of(inputs, GRID, PlanObjective(), signs_for("robust"), n=3000, seed=4)
    start = ((0, 15.0), (0, 15.0), (5, 15.0))  # member 2 at 10°: nearly parallel to member 1
    best = coordinate_descent(screen, calendars, start)
    # Every date of member 2 at the ends of the range, on the same draws: the search found their minimum.
    scan = [screen.score(geometry(calendars, ((0, 15.0), (0, 15.0), (i, 15.0)))) for i in range(90)]
    assert best.score <= min(scan) + 1e-12
    phi_two = calendars[2].nominal_deg[best.choice[2][0]]
    assert 30.0 <= phi_two % 90.0 <= 60.0  # near orthogonal
    for singular in (0, 45):  # φ₂ = 0° and 90°: parallel and antiparallel Stokes vectors
        assert not np.isfinite(scan[singular]) or scan[singular] > 100 * best.score


def test_same_seed_same_plan_and_scores():
    inputs, calendars = _planted()
    runs = []
    for _ in range(2):
        screen = Screen.of(inputs, GRID, PlanObjective("worst"), ("minus",), n=1000, seed=11)
        runs.append(coordinate_descent(screen, calendars, ((0, 15.0), (0, 15.0), (3, 15.0))))
    assert runs[0] == runs[1]


def test_plus_sign_negates_every_roll():
    inputs, _ = _planted()
    rolls = ((1.0, 2.0), (3.0, 4.0), (5.0, 6.0), (-15.0, 15.0))
    assert signed_rolls(rolls, "plus") == ((-1.0, -2.0), (-3.0, -4.0), (-5.0, -6.0), (15.0, -15.0))
    assert signed_rolls(rolls, "minus") == rolls
    member = with_sign(inputs.__class__(**{**inputs.__dict__, "member_rolls_deg": rolls}), "plus")
    assert member.member_rolls_deg == signed_rolls(rolls, "plus") and member.rolls_deg == (15.0, -15.0)
    with pytest.raises(InputError) as error:
        signs_for("both")
    assert error.value.field == "sign"


def test_windows_are_the_dates_with_the_same_rolls_modulo_180():
    nominal = np.mod(np.arange(0, 400) * 0.98, 360.0)  # about a degree a day, as for a CVZ star
    calendar = _calendar("cvz", nominal)
    index = 40
    windows = calendar.windows(index)
    listed = [d for a, b in windows for d in (a + dt.timedelta(days=k) for k in range((b - a).days + 1))]
    assert calendar.dates[index] in listed
    for day in listed:
        k = (day - DAY0).days
        assert abs((nominal[k] - nominal[index] + 90) % 180 - 90) <= 2.0
    assert len(windows) >= 2  # the same rolls (mod 180°) come back half a year later
    # With the rolls closer together the member has slack: more dates qualify.
    assert sum((b - a).days + 1 for a, b in calendar.windows(index, 5.0)) > len(listed)


def test_objectives():
    assert PlanObjective.parse("mean").value(np.array([1.0, 3.0])) == 2.0
    assert PlanObjective.parse("worst").value(np.array([1.0, 3.0])) == 3.0
    pa = PlanObjective.parse("pa=30")
    assert pa.grid(GRID).pa_deg == (30.0,) and pa.label() == "pa=30"
    with pytest.raises(InputError) as error:
        PlanObjective.parse("median")
    assert error.value.field == "objective"


def test_the_first_order_search_over_every_date_combination_finds_the_planted_optimum():
    from polstd.budget.plan_starts import analytic_starts

    inputs, calendars = _planted()
    (start,) = analytic_starts(inputs, calendars, GRID, PlanObjective(), signs_for("robust"))
    phi_two = calendars[2].nominal_deg[start[2][0]]
    assert 30.0 <= phi_two % 90.0 <= 60.0 and start[2][1] == 15.0
    # and it is the small Monte Carlo's best date of member 2, to that sample's resolution
    screen = Screen.of(inputs, GRID, PlanObjective(), signs_for("robust"), n=3000, seed=4)
    scan = [screen.score(geometry(calendars, ((0, 15.0), (0, 15.0), (i, 15.0)))) for i in range(90)]
    assert screen.score(geometry(calendars, start)) <= 1.03 * min(scan)
