"""Budget-optimal rolls and dates for a calibrator set (pure: no database).

Each member k is observed on a date d of its own, at its two rolls φ_nom,k(d) ∓ 15° (the ends of Roman's
allowed range, as in the paper).  A plan chooses the three dates to minimize the budget itself over a grid
of target PAs (``mean``: the RMSE averaged over the grid, ``worst``: its largest value, or ``pa=DEG``: one
target) — not cond(X), which is only a diagnostic.

The search
    Candidate dates are those on which the member is visible; dates whose nominal rolls agree modulo 180°
    to :data:`ROLL_BIN_DEG` are one candidate (a roll and the roll + 180° give the same instrument-frame
    angles 2θ', so the same budget), represented by its earliest date.  Every candidate is scored by a
    small Monte Carlo (``screen_n`` realizations of the joint run) on common random numbers: one set of
    draws for every candidate, so differences between candidates are the geometry's.  The search is
    coordinate descent over the members from several starts (the set's default geometry, every member's
    first visible date, and the best over every combination of candidate dates to first order:
    :mod:`polstd.budget.plan_starts`), until no member's date improves.  The best few plans are then confirmed with the full
    Monte Carlo by the caller.
The sign
    polstd's convention is θ' = θ − φ (``minus``); corgidrp's ``generate_mueller_matrix_cal`` uses θ + φ
    (``plus``).  Under ``plus`` every roll enters with the opposite sign.  ``robust`` (the default)
    minimizes the worse of the two; the result reports both.

Angles in degrees, budgets in percentage points.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from polstd.budget.configuration import PreparedBudget
from polstd.budget.engine import (
    BudgetGridResult,
    ErrorDraws,
    ErrorSwitches,
    draw_errors,
    lpf_errors,
    reconstruction_error,
    run_budget_grid,
    simulate,
)
from polstd.budget.geometry import ROLL_SIGNS, signed_rolls, with_sign
from polstd.budget.inputs import BudgetInputs, first_of_group, window_groups
from polstd.budget.plan_objective import TARGET_ROLLS_DEG, PlanObjective
from polstd.budget.plan_starts import analytic_starts
from polstd.budget.report import grid_summary_dict, grid_terms_summary
from polstd.budget.targets import TargetGrid
from polstd.errors import InputError
from polstd.observing.rolls import MemberCalendar
from polstd.observing.roman import ROLL_HALF_RANGE_DEG
from polstd.rng import as_seed_sequence

#: The signs of the roll in θ' = θ ∓ φ.
SIGNS = ROLL_SIGNS
#: Screening stream (apart from the budget's streams), and the floor's.
SCREEN_STREAM = 950
FLOOR_STREAM = 960


def signs_for(sign: str) -> tuple[str, ...]:
    """The signs a plan is optimized for: one, or both (``robust``: the worse of the two)."""
    if sign == "robust":
        return SIGNS
    if sign in SIGNS:
        return (sign,)
    raise InputError(f"choose robust, minus or plus, got {sign!r}", field="sign")


@dataclass(frozen=True)
class Screen:
    """The small Monte Carlo that scores candidate geometries, on one set of draws."""

    inputs: BudgetInputs
    targets: np.ndarray
    objective: PlanObjective
    signs: tuple[str, ...]
    draws: ErrorDraws = field(repr=False)

    @classmethod
    def of(
        cls,
        inputs: BudgetInputs,
        grid: TargetGrid,
        objective: PlanObjective,
        signs: tuple[str, ...],
        *,
        n: int,
        seed,
    ) -> Screen:
        entropy = as_seed_sequence(seed).entropy
        rng = np.random.Generator(
            np.random.PCG64(np.random.SeedSequence(entropy, spawn_key=(SCREEN_STREAM,)))
        )
        base = replace(inputs, member_rolls_deg=None, rolls_deg=TARGET_ROLLS_DEG)
        if base.detector_response == "window":  # a draw per visit, grouped per candidate by its dates
            base = replace(base, detector_groups=(0, 1, 2))
        draws = draw_errors(base, ErrorSwitches.all_on(), n, rng)
        return cls(base, objective.grid(grid).as_array(), objective, signs, draws)

    def per_sign(self, member_rolls, groups: tuple[int, int, int] | None = None) -> dict[str, float]:
        """The objective (pp) of a geometry (three calibrators' roll pairs, then the target's) per sign; with
        ``groups`` (a window's), the calibrators of a group share their first member's detector response."""
        draws = self.draws
        if groups is not None and draws.f_cal is not None:
            draws = replace(draws, f_cal=draws.f_cal[first_of_group(groups)])
        out = {}
        for sign in self.signs:
            inputs = self.inputs.with_member_rolls(signed_rolls(member_rolls, sign))
            dp = lpf_errors(inputs, draws, self.targets)
            with np.errstate(over="ignore", invalid="ignore"):
                rmse = 100.0 * np.sqrt(np.mean(dp * dp, axis=1))
            out[sign] = self.objective.value(np.where(np.isfinite(rmse), rmse, np.inf))
        return out

    def score(self, member_rolls) -> float:
        """The worse of the signs' objectives (pp)."""
        return max(self.per_sign(member_rolls).values())

    def score_choice(self, calendars: list[MemberCalendar], choice: Choice) -> float:
        """The worse of the signs' objectives (pp) of a plan's choice of dates and rolls (its window groups)."""
        groups = choice_groups(self.inputs, calendars, choice)
        return max(self.per_sign(geometry(calendars, choice), groups).values())


def choice_groups(
    inputs: BudgetInputs, calendars: list[MemberCalendar], choice
) -> tuple[int, int, int] | None:
    """A window's response groups for a choice of dates (None for the shared and per-visit models)."""
    if inputs.detector_response != "window":
        return None
    dates = [calendars[k].dates[choice[k][0]] for k in range(3)]
    return window_groups(dates, float(inputs.detector_window_days or 0.0))


def choice_inputs(inputs: BudgetInputs, calendars: list[MemberCalendar], choice) -> BudgetInputs:
    """The inputs of a choice: its member rolls, and a window's groups from its dates."""
    groups = choice_groups(inputs, calendars, choice)
    chosen = replace(inputs, member_rolls_deg=geometry(calendars, choice))
    return chosen if groups is None else replace(chosen, detector_groups=groups)


#: One member's observation in a plan: its date (an index into its calendar) and the half-separation of
#: its two rolls about the nominal roll (degrees).
Observation = tuple[int, float]
Choice = tuple[Observation, Observation, Observation]
#: The half-separations a plan tries (the paper observes at the ends of the range: 15°).
HALF_SEPARATIONS_DEG = (ROLL_HALF_RANGE_DEG, 10.0, 5.0)


def geometry(calendars: list[MemberCalendar], choice: Choice) -> tuple[tuple[float, ...], ...]:
    """The member rolls of a choice of one observation per member (then the target's rolls)."""
    return (*(calendars[k].rolls(*choice[k]) for k in range(3)), TARGET_ROLLS_DEG)


@dataclass(frozen=True)
class PlanCandidate:
    """A choice of one observation per member and its screening score (pp)."""

    choice: Choice
    score: float


def _member_options(calendar: MemberCalendar, current: Observation) -> list[Observation]:
    """What one member may change to: any candidate date at its current separation, or another separation
    at its current date."""
    index, half = current
    dates = [(int(i), half) for i in calendar.candidates() if int(i) != index]
    return dates + [(index, h) for h in HALF_SEPARATIONS_DEG if h != half]


def coordinate_descent(
    screen: Screen, calendars: list[MemberCalendar], start: Choice, max_sweeps: int = 6
) -> PlanCandidate:
    """Improve one member's observation at a time (the others fixed) until a sweep over the three members
    changes nothing."""
    choice = list(start)
    best = screen.score_choice(calendars, tuple(choice))  # type: ignore[arg-type]
    for _ in range(max_sweeps):
        improved = False
        for k in range(3):
            for option in _member_options(calendars[k], choice[k]):
                trial = list(choice)
                trial[k] = option
                score = screen.score_choice(calendars, tuple(trial))  # type: ignore[arg-type]
                if score < best - 1e-12:
                    best, choice, improved = score, trial, True
        if not improved:
            break
    return PlanCandidate(tuple(choice), best)  # type: ignore[arg-type]


def search_plans(
    screen: Screen, calendars: list[MemberCalendar], starts: list[Choice], keep: int = 3
) -> list[PlanCandidate]:
    """The best distinct plans found by coordinate descent from each start, best first."""
    found: dict[Choice, PlanCandidate] = {}
    for start in starts:
        candidate = coordinate_descent(screen, calendars, start)
        found.setdefault(candidate.choice, candidate)
    return sorted(found.values(), key=lambda c: c.score)[:keep]


def nearest_roll_index(calendar: MemberCalendar, roll_deg: float) -> int:
    """The first date whose nominal roll is nearest ``roll_deg`` modulo 180°."""
    distance = np.abs((calendar.nominal_deg - roll_deg + 90.0) % 180.0 - 90.0)
    return int(np.argmin(distance))


#: Perfect calibrators: only the detector and the target's noise (the floor a plan is compared with).
FLOOR_SWITCHES = ErrorSwitches(flat_field=True, cti=True, target_noise=True)


@dataclass(frozen=True)
class GeometryBudget:
    """A geometry's confirmed budget over the objective's targets under each sign, and its floor (the same
    geometry with perfect calibrators)."""

    inputs: BudgetInputs
    by_sign: dict[str, BudgetGridResult]
    floor_pp: dict[str, float]
    objective: PlanObjective

    def value(self, sign: str) -> float:
        return self.objective.value(np.array([r.total.rmse_pp for r in self.by_sign[sign].points]))

    def robust_value(self, signs: tuple[str, ...]) -> float:
        return max(self.value(s) for s in signs)


def confirm(
    inputs: BudgetInputs,
    grid: TargetGrid,
    objective: PlanObjective,
    *,
    n: int,
    seed,
    progress=None,
    executor=None,
) -> GeometryBudget:
    """The full budget (every term, then the joint run) of a geometry at the objective's targets under both
    signs, and the floor."""
    targets = objective.grid(grid)
    by_sign, floor = {}, {}
    for sign in SIGNS:
        signed = with_sign(inputs, sign)
        by_sign[sign] = run_budget_grid(signed, targets, n, seed, progress=progress, executor=executor)
        dp = simulate(signed, FLOOR_SWITCHES, n, seed, FLOOR_STREAM, targets=targets.as_array())
        floor[sign] = objective.value(100.0 * np.sqrt(np.mean(dp * dp, axis=1)))
    return GeometryBudget(inputs, by_sign, floor, objective)


@dataclass(frozen=True)
class SetPlan:
    """A calibrator set's plan: one date (and its two rolls) per member, screened and confirmed, with the
    set's default geometry (``before``) and the floor beside it."""

    prepared: PreparedBudget
    calendars: list[MemberCalendar]
    objective: PlanObjective
    signs: tuple[str, ...]
    choice: Choice
    screen_n: int
    screen_score_pp: float
    before: GeometryBudget
    after: GeometryBudget
    alternatives: list[PlanCandidate]
    #: The plan in observing time (:func:`polstd.budget.plan_time.plan_in_time`), or None.
    time: dict[str, Any] | None = None

    @property
    def member_rolls_deg(self) -> tuple[tuple[float, ...], ...]:
        return geometry(self.calendars, self.choice)

    def member_rolls_option(self) -> str:
        """The rolls as ``polstd budget --member-rolls`` takes them (θ' = θ − φ)."""
        return ";".join(",".join(repr(float(r)) for r in pair) for pair in self.member_rolls_deg)

    def to_dict(self) -> dict[str, Any]:
        from polstd.budget.report import code_version

        prepared = self.prepared
        rolls = self.member_rolls_deg
        members = []
        for k, (calendar, value) in enumerate(zip(self.calendars, prepared.set_values.members, strict=True)):
            index, half = self.choice[k]
            members.append(
                {
                    "star": calendar.name,
                    "role": value.calibrator.role,
                    "date": calendar.dates[index].isoformat(),
                    "windows": [[a.isoformat(), b.isoformat()] for a, b in calendar.windows(index, half)],
                    "nominal_roll_deg": float(calendar.nominal_deg[index]),
                    "rolls_deg": list(rolls[k]),
                    "pa_aper_deg": [float(np.mod(r, 360.0)) for r in rolls[k]],
                }
            )
        worst_sign = max(self.signs, key=self.after.value)
        return {
            "set": prepared.set_values.name,
            "band": int(prepared.set_values.band),
            "objective": self.objective.label(),
            "sign": "robust" if len(self.signs) == 2 else self.signs[0],
            "optimized_for": list(self.signs),
            "convention": {
                "minus": "θ' = θ − PA_APER (polstd, corgidrp's science step, corgisim)",
                "plus": "θ' = θ + PA_APER (corgidrp 5.1.1 generate_mueller_matrix_cal)",
                "pa_aper": "position angle (east of north) of the instrument reference axis: the Sun's "
                f"position angle at the star + the axis offset ({prepared.request.axis_offset_deg:g}°), "
                f"∓ {ROLL_HALF_RANGE_DEG:g}°",
                "axis_offset_deg": prepared.request.axis_offset_deg,
                "version": (prepared.convention or {}).get("version"),
            },
            "members": members,
            "target_rolls_deg": list(TARGET_ROLLS_DEG),
            "member_rolls": self.member_rolls_option(),
            "member_rolls_deg": [list(pair) for pair in rolls],
            "calibrators": [m.to_dict() for m in prepared.set_values.members],
            "values": str(prepared.set_values.mode),
            "targets": {
                "p_pct": list(self.before.by_sign["minus"].grid.p_pct),
                "pa_deg": list(self.before.by_sign["minus"].grid.pa_deg),
            },
            "screening": {
                "realizations": self.screen_n,
                "objective_pp": self.screen_score_pp,
                "alternatives": [
                    {
                        "dates": [self.calendars[k].dates[c.choice[k][0]].isoformat() for k in range(3)],
                        "objective_pp": c.score,
                    }
                    for c in self.alternatives
                ],
            },
            "realizations": self.after.by_sign["minus"].points[0].realizations,
            "seed": self.after.by_sign["minus"].points[0].seed,
            "code_version": code_version(),
            "reconstruction": prepared.inputs.reconstruction,
            "reconstruction_error": reconstruction_error(replace(prepared.inputs, member_rolls_deg=rolls)),
            "before": _geometry_dict(self.before),
            "after": _geometry_dict(self.after),
            "summary": grid_summary_dict(self.after.by_sign[worst_sign]),
            "summary_sign": worst_sign,
            "calibrator_noise_pct": list(self.after.inputs.noise_cal_pct),
            "detector_response": {
                "model": self.after.inputs.detector_response,
                "window_days": self.after.inputs.detector_window_days,
                "groups": list(self.after.inputs.response_groups),
            },
            "time": self.time,
        }


def _geometry_dict(budget: GeometryBudget) -> dict[str, Any]:
    out = {}
    for sign, result in budget.by_sign.items():
        value = budget.value(sign)
        out[sign] = {
            "objective_pp": value,
            "floor_pp": budget.floor_pp[sign],
            "ratio_to_floor": value / budget.floor_pp[sign] if budget.floor_pp[sign] > 0 else None,
            "summary": grid_summary_dict(result),
            "terms_summary": grid_terms_summary(result),
        }
    return out


def make_plan(
    prepared: PreparedBudget,
    calendars: list[MemberCalendar],
    *,
    objective: PlanObjective = PlanObjective(),
    sign: str = "robust",
    screen_n: int = 2000,
    seed=None,
    keep: int = 3,
    progress=None,
    executor=None,
) -> SetPlan:
    """Plan a prepared set (its values, Mueller matrix, noise and target grid; ``prepared.request`` gives
    the confirmation's N and the seed unless ``seed``): screen, search, and confirm the best ``keep``."""
    if len(calendars) != 3:
        raise InputError("a plan needs the three members' calendars", field="set_name")
    signs = signs_for(sign)
    grid = prepared.target_grid
    seed = prepared.request.seed if seed is None else seed
    n = prepared.request.realizations
    screen = Screen.of(prepared.inputs, grid, objective, signs, n=screen_n, seed=seed)
    default_roll = float(np.mean(prepared.inputs.rolls_deg))
    half = ROLL_HALF_RANGE_DEG
    # The best over every combination of candidate dates, to first order: a start, and confirmed as it is
    # too (the descent on the small Monte Carlo can leave it for a geometry only the small sample prefers).
    analytic = analytic_starts(prepared.inputs, calendars, grid, objective, signs)
    starts = [
        tuple((nearest_roll_index(c, default_roll), half) for c in calendars),
        ((0, half), (0, half), (0, half)),  # every member on its first visible date
        *analytic,
    ]
    candidates = search_plans(screen, calendars, starts, keep)  # type: ignore[arg-type]
    found = {c.choice for c in candidates}
    candidates += [
        PlanCandidate(choice, screen.score_choice(calendars, choice))  # type: ignore[arg-type]
        for choice in analytic
        if choice not in found
    ]
    before = confirm(prepared.inputs, grid, objective, n=n, seed=seed, progress=progress, executor=executor)
    confirmed = [
        (
            c,
            confirm(
                choice_inputs(prepared.inputs, calendars, c.choice),
                grid,
                objective,
                n=n,
                seed=seed,
                progress=progress,
                executor=executor,
            ),
        )
        for c in candidates
    ]
    best, after = min(confirmed, key=lambda pair: pair[1].robust_value(signs))
    return SetPlan(
        prepared, calendars, objective, signs, best.choice, screen_n, best.score, before, after, candidates
    )
