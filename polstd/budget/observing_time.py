"""A plan in observing time: what each calibrator visit costs for a noise level, and where time lowers the
budget most (pure: the catalog's stars arrive as :class:`~polstd.exposure.calculator.StarBrightness`).

Each member is observed once, at the plan's two rolls. A visit at per-channel noise σ costs, per roll, both
Wollaston prisms' frames with their per-frame overhead (:func:`polstd.exposure.calculator.exposure`, the
cheapest ND filter in the ``nd`` scenario), plus the visit's overhead (slew, settle, acquisition) and one
roll change.  The budget at noises (σ₁, σ₂, σ₃) is the joint Monte Carlo run at the plan's geometry over the
objective's targets, the worse roll sign.  From every member at its loosest reachable step of
:data:`NOISE_LADDER_PCT`, the path tightens, one step at a time, the member whose next step buys the largest
budget decrease per second (all three together when no single step lowers the budget: at loose noise the
others dominate); the path is the pp-versus-time curve, and a goal picks its point.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from polstd.errors import InputError
from polstd.exposure.calculator import ExposureRequest, ExposureResult, StarBrightness, visits_over_nd_filters

#: The per-channel noise steps (%) a plan chooses from, loosest first: 1 % to 0.01 % in steps of 0.1 dex.
NOISE_LADDER_PCT = tuple(float(x) for x in np.geomspace(1.0, 0.01, 21))
#: Per member visit: slew to the star, settle and acquire it (s). No public source gives the CGI's value for
#: a calibration visit: a placeholder, set with --visit-overhead-s.
DEFAULT_VISIT_OVERHEAD_S = 1800.0
#: A roll change between the two rolls of a visit (s): a placeholder as well (--roll-change-s).
DEFAULT_ROLL_CHANGE_S = 600.0
#: The budget levels whose time the curve marks (pp), and the multiple of the floor.
MARK_LEVELS_PP = (2.0, 1.5)
MARK_FLOOR_MULTIPLE = 1.3
#: The most full-size confirmations a goal may take along the path.
MAX_CONFIRMATIONS = 6
MAX_TIME_BUDGET_H = 10_000.0


@dataclass(frozen=True)
class Overheads:
    """The overheads of a calibrator visit besides its frames (s).

    Attributes
    ----------
    visit_s
        Slew, settle and acquisition, once per member.
    roll_change_s
        Each change of roll within a visit.
    """

    visit_s: float = DEFAULT_VISIT_OVERHEAD_S
    roll_change_s: float = DEFAULT_ROLL_CHANGE_S

    def __post_init__(self) -> None:
        for name in ("visit_s", "roll_change_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 <= value <= 86_400):
                raise InputError(f"must be within 0..86400 s, got {value}", field=name)


@dataclass(frozen=True)
class TimeGoal:
    """``goal_pp``: the least time whose budget is at most it; ``time_budget_h``: the lowest budget within it."""

    goal_pp: float | None = None
    time_budget_h: float | None = None

    def __post_init__(self) -> None:
        if self.goal_pp is not None and self.time_budget_h is not None:
            raise InputError("give either --goal-pp or --time-budget-h, not both", field="goal_pp")
        if self.goal_pp is not None and not (math.isfinite(self.goal_pp) and 0 < self.goal_pp <= 100):
            raise InputError(f"must be a budget in (0, 100] pp, got {self.goal_pp}", field="goal_pp")
        h = self.time_budget_h
        if h is not None and not (math.isfinite(h) and 0 < h <= MAX_TIME_BUDGET_H):
            raise InputError(f"must be within 0..{MAX_TIME_BUDGET_H:g} h, got {h}", field="time_budget_h")

    @property
    def given(self) -> bool:
        return self.goal_pp is not None or self.time_budget_h is not None


@dataclass(frozen=True)
class VisitOption:
    """One member's visit at one noise step: its exposure (both prisms, one roll) and its cost."""

    noise_pct: float
    result: ExposureResult
    cost_s: float


def cheapest_visit(star: StarBrightness, request: ExposureRequest) -> ExposureResult | None:
    """The request's visit of least wall-clock time over the scenario's ND filters (None when none reaches it).

    Parameters
    ----------
    star
        V and the spectrum.
    request
        The configuration and its noise goal (its ``nd`` is tried with each filter in the ``nd`` scenario).

    Returns
    -------
    ExposureResult or None
        The cheapest visit.
    """
    visits, _ = visits_over_nd_filters(star, request)  # a refused filter is not an option at this noise
    return min(visits, key=lambda v: v.visit_wall_s) if visits else None


def visit_options(
    star: StarBrightness,
    request: ExposureRequest,
    overheads: Overheads,
    rolls: int,
    ladder: Sequence[float] = NOISE_LADDER_PCT,
) -> list[VisitOption | None]:
    """Each noise step's visit for ``star`` (None where no setting reaches it).

    Parameters
    ----------
    star
        V and the spectrum.
    request
        The band, scenario, enclosed fraction and throughput scale (its goal is replaced by each step).
    overheads
        The visit's overheads.
    rolls
        Rolls per visit.
    ladder
        The noise steps (%).

    Returns
    -------
    list
        A :class:`VisitOption` or None per step.
    """
    out: list[VisitOption | None] = []
    for noise in ladder:
        result = cheapest_visit(star, replace(request, noise_pct=noise, exposure_s=None, frames=None))
        if result is None:
            out.append(None)
            continue
        cost = rolls * result.visit_wall_s + overheads.visit_s + (rolls - 1) * overheads.roll_change_s
        out.append(VisitOption(noise, result, cost))
    return out


@dataclass(frozen=True)
class CurvePoint:
    """A point of the pp-versus-time curve: each member's step, the total time and the budget."""

    steps: tuple[int, int, int]
    total_s: float
    budget_pp: float


@dataclass
class TimeAllocation:
    """The curve, the chosen point and how it was chosen."""

    options: list[list[VisitOption | None]]
    curve: list[CurvePoint]
    chosen: CurvePoint
    confirmed_pp: float
    goal: TimeGoal
    goal_met: bool
    marks: dict[str, float | None] = field(default_factory=dict)

    def noise_pct(self, point: CurvePoint | None = None) -> tuple[float, float, float]:
        return steps_noise(self.options, (point or self.chosen).steps)

    def option(self, member: int, step: int) -> VisitOption:
        return reachable_option(self.options, member, step)


def _start(options: list[list[VisitOption | None]], names: Sequence[str]) -> tuple[int, int, int]:
    steps = []
    for k, member in enumerate(options):
        reachable = [i for i, o in enumerate(member) if o is not None]
        if not reachable:
            raise InputError(
                f"{names[k]} reaches none of the noise levels {NOISE_LADDER_PCT[0]:g}-{NOISE_LADDER_PCT[-1]:g} % "
                "(it saturates, or needs more than one activity's frames): try the other scenario",
                field="set_name",
            )
        steps.append(reachable[0])
    return tuple(steps)  # type: ignore[return-value]


def reachable_option(options: list[list[VisitOption | None]], member: int, step: int) -> VisitOption:
    """A member's visit at a step the path reached (never None there)."""
    option = options[member][step]
    assert option is not None  # the path only visits reachable steps
    return option


def steps_noise(options: list[list[VisitOption | None]], steps) -> tuple[float, float, float]:
    """The three members' noise (%) at their steps."""
    a, b, c = (reachable_option(options, k, s).noise_pct for k, s in enumerate(steps))
    return a, b, c


def steps_total_s(options: list[list[VisitOption | None]], steps) -> float:
    """The three members' visits' cost (s) at their steps."""
    return float(sum(reachable_option(options, k, s).cost_s for k, s in enumerate(steps)))


def greedy_path(
    options: list[list[VisitOption | None]],
    budget_pp: Callable[[tuple[float, float, float]], float],
    names: Sequence[str],
) -> list[CurvePoint]:
    """The pp-versus-time path: from the loosest steps, tighten the member whose next step buys most.

    Parameters
    ----------
    options
        Per member, the visit of each noise step (None where unreachable).
    budget_pp
        The budget (pp) at the three members' noises (%).
    names
        The members, for messages.

    Returns
    -------
    list of CurvePoint
        The path, time increasing, budget decreasing.
    """
    steps = _start(options, names)

    def point(s: tuple[int, int, int]) -> CurvePoint:
        return CurvePoint(s, steps_total_s(options, s), budget_pp(steps_noise(options, s)))

    path = [point(steps)]
    while True:
        current = path[-1]
        best: tuple[float, CurvePoint] | None = None
        for k in range(3):
            nxt = current.steps[k] + 1
            if nxt >= len(options[k]) or options[k][nxt] is None:
                continue
            trial = point(tuple(nxt if i == k else s for i, s in enumerate(current.steps)))  # type: ignore[arg-type]
            gain = current.budget_pp - trial.budget_pp
            rate = gain / max(trial.total_s - current.total_s, 1e-9)
            if gain > 0 and (best is None or rate > best[0]):
                best = (rate, trial)
        if best is None:  # no single member's step helps (at a loose start the others dominate): all together
            joint = tuple(min(s + 1, len(options[k]) - 1) for k, s in enumerate(current.steps))
            if joint == current.steps or any(options[k][s] is None for k, s in enumerate(joint)):
                return path
            best = (0.0, point(joint))  # type: ignore[arg-type]
        path.append(best[1])


def curve_marks(curve: list[CurvePoint], floor_pp: float) -> dict[str, float | None]:
    """The least time on the curve to each marked level (None where the curve does not reach it)."""
    levels = {f"{level:g} pp": level for level in MARK_LEVELS_PP}
    levels[f"{MARK_FLOOR_MULTIPLE:g}x floor ({MARK_FLOOR_MULTIPLE * floor_pp:.2f} pp)"] = (
        MARK_FLOOR_MULTIPLE * floor_pp
    )
    return {
        label: next((p.total_s for p in curve if p.budget_pp <= level), None)
        for label, level in levels.items()
    }


def choose_point(
    curve: list[CurvePoint],
    goal: TimeGoal,
    confirm_pp: Callable[[CurvePoint], float],
) -> tuple[CurvePoint, float, bool]:
    """The curve's point for the goal, confirmed with the full Monte Carlo; whether the goal is met.

    Parameters
    ----------
    curve
        The screened path.
    goal
        ``goal_pp`` or ``time_budget_h``.
    confirm_pp
        The full budget at a point.

    Returns
    -------
    tuple
        The point, its confirmed budget (pp), and whether it meets the goal.
    """
    if goal.time_budget_h is not None:
        within = [p for p in curve if p.total_s <= goal.time_budget_h * 3600.0]
        point = within[-1] if within else curve[0]
        return point, confirm_pp(point), bool(within)
    assert goal.goal_pp is not None
    first = next((i for i, p in enumerate(curve) if p.budget_pp <= goal.goal_pp), len(curve) - 1)
    for i in range(first, min(first + MAX_CONFIRMATIONS, len(curve))):
        value = confirm_pp(curve[i])
        if value <= goal.goal_pp:
            return curve[i], value, True
    last = curve[min(first + MAX_CONFIRMATIONS, len(curve)) - 1]
    return last, confirm_pp(last), False


def visits_dict(allocation: TimeAllocation, names: Sequence[str], dates: Sequence[str], rolls) -> list[dict]:
    """The JSON rows of the chosen point's visits: one per member and roll."""
    rows = []
    for k, step in enumerate(allocation.chosen.steps):
        option = allocation.option(k, step)
        result = option.result
        for roll in rolls[k]:
            for prism in result.prisms:
                s = prism.settings
                rows.append(
                    {
                        "star": names[k],
                        "date": dates[k],
                        "roll_deg": float(roll),
                        "prism": prism.prism,
                        "nd": result.nd,
                        "frame_time_s": s.frame_time_s,
                        "frames": s.frames,
                        "em_gain": s.em_gain,
                        "mode": s.mode,
                        "exposure_s": s.exposure_s,
                        "wall_s": s.wall_s,
                        "noise_pct": 100.0 * s.noise_frac,
                    }
                )
    return rows
