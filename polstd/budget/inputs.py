"""What the error budget is given: the calibrators, the instrument, the rolls and the error sources.

Units: percent and degrees at this interface (the simulation converts to
fractions and radians).  :class:`BudgetInputs` is the one place where the
inputs are validated; its errors name the parameter (``flat_pct``), and the
command line maps parameter names to its flags.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from polstd.errors import InputError

#: Roles of the three members of a calibrator set, in order.
ROLES = ("weak", "polarized", "polarized")


@dataclass(frozen=True)
class Calibrator:
    """One calibrator as the budget sees it (percent and degrees).

    Attributes
    ----------
    name
        Star name (or label of a reference value).
    role
        ``"weak"`` or ``"polarized"``.
    p_pct, p_err_pct
        Polarization degree and its 1σ uncertainty, percent.
    pa_deg, pa_err_deg
        Position angle east of north and its 1σ uncertainty, degrees.
    """

    name: str
    role: str
    p_pct: float
    p_err_pct: float
    pa_deg: float
    pa_err_deg: float


#: How the Mueller matrix is estimated from the calibrators.
RECONSTRUCTIONS = ("full", "corgidrp")


def reconstruction_p_frac(calibrators, weak_as_measured: bool = False) -> np.ndarray:
    """p_cal,k (fractions) adopted in X: the weak star counts as unpolarized unless ``weak_as_measured``.

    This is the one home of the paper's assumption ``p_cal,1 = 0`` (Mizuki et al. 2026, Sect. 5.1).
    Shape (3,), or (3, n) for a batch whose calibrator values are arrays.
    """
    p = np.array([c.p_pct for c in calibrators], dtype=float) / 100.0
    if not weak_as_measured:
        weak = np.array([c.role == "weak" for c in calibrators]).reshape(
            (len(calibrators),) + (1,) * (p.ndim - 1)
        )
        p = np.where(weak, 0.0, p)
    return p


@dataclass(frozen=True)
class BudgetInputs:
    """Everything the error budget depends on, besides N and the seed.

    Attributes
    ----------
    calibrators
        The three calibrators, weak first.
    mueller
        Normalized (I, Q, U) 3x3 Mueller matrix of the instrument.
    rolls_deg
        Telescope roll angles φ_r (degrees).
    target_p_pct, target_pa_deg
        The simulated target (percent, degrees).
    flat_pct, cti_pct
        1σ residual flat-field and CTI errors per channel (percent).
    noise_target_pct
        Photometric noise of the target per channel, percent of the
        channel intensity.
    noise_cal_pct
        The same for each calibrator (three values).
    weak_as_measured
        Reconstruct the weak star with its measured p instead of p = 0.
    target_detector_per_roll
        Redraw the target's F at each roll (True) or keep one F for both.
    member_rolls_deg
        Optional per-member rolls: four tuples (the three calibrators, then the
        target) of one roll per observation, θ'_k,r = θ_k − φ_k,r; None: every
        member at ``rolls_deg``.
    """

    calibrators: tuple[Calibrator, Calibrator, Calibrator]
    mueller: np.ndarray
    rolls_deg: tuple[float, ...]
    target_p_pct: float = 20.0
    target_pa_deg: float = 30.0
    flat_pct: float = 0.5
    cti_pct: float = 1.0
    noise_target_pct: float = 1.0
    noise_cal_pct: tuple[float, float, float] = (0.33, 0.33, 0.33)
    weak_as_measured: bool = False
    target_detector_per_roll: bool = True
    #: How the weak star's catalog errors are drawn (:data:`WEAK_DRAWS`): ``qu`` (an isotropic error of σp in
    #: (q, u): its PA error means nothing near p = 0) or ``paper`` (p ~ N(p, σp), θ ~ N(θ, σθ), as the paper
    #: draws every calibrator).
    weak_draw: str = "qu"
    #: The calibrators' detector response (flat field and CTI) at a roll (:data:`DETECTOR_RESPONSES`): ``shared``
    #: by the three (the paper's common-region assumption: the same pixels, a response stable between the
    #: visits) or ``per-visit`` (drawn for each calibrator: visits months apart, a response that drifts).
    detector_response: str = "shared"
    #: ``window``: which calibrators share a response (the same label: their visits within the window of each
    #: other, :func:`window_groups`); the window itself, in days, for the record.
    detector_groups: tuple[int, int, int] | None = None
    detector_window_days: float | None = None
    #: How M is estimated: ``full`` (the 3x3 solve) or ``corgidrp`` (six elements, M01 = M02 = 0).
    reconstruction: str = "full"
    member_rolls_deg: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self):
        validate_inputs(self)

    def with_member_rolls(self, member_rolls_deg: tuple[tuple[float, ...], ...] | None) -> BudgetInputs:
        """The same inputs on other member rolls.  Only the rolls are validated again: a plan's search scores
        thousands of geometries of one validated set, and re-checking the calibrators each time cost a
        third of its run time."""
        clone = copy.copy(self)
        object.__setattr__(clone, "member_rolls_deg", member_rolls_deg)  # frozen: the dataclass's own way
        _validate_rolls(clone)
        return clone

    def calibrator_rolls(self, r: int) -> np.ndarray:
        """φ_k,r of the three calibrators at roll index r (each on its own date when member rolls are given).

        Shape (3,), or (3, n) when the rolls are arrays (one value per triplet in a batch).
        """
        if self.member_rolls_deg is None:
            return np.array([self.rolls_deg[r]] * 3, dtype=float)
        return np.array([self.member_rolls_deg[k][r] for k in range(3)], dtype=float)

    def target_roll(self, r: int) -> float:
        """φ of the target at roll index r."""
        return self.rolls_deg[r] if self.member_rolls_deg is None else self.member_rolls_deg[3][r]

    @property
    def response_groups(self) -> tuple[int, int, int]:
        """Which calibrators share a detector response: (0, 0, 0) shared, (0, 1, 2) per visit, or the window's."""
        if self.detector_response == "shared":
            return (0, 0, 0)
        if self.detector_response == "per-visit" or self.detector_groups is None:
            return (0, 1, 2)
        return self.detector_groups

    @property
    def reconstruction_p_frac(self) -> np.ndarray:
        """p_cal,k (fractions) used in X (:func:`reconstruction_p_frac`)."""
        return reconstruction_p_frac(self.calibrators, self.weak_as_measured)

    @property
    def pa_deg(self) -> np.ndarray:
        """Nominal calibrator position angles (degrees)."""
        return np.array([c.pa_deg for c in self.calibrators])


#: The ways the weak star's catalog errors can be drawn (BudgetInputs.weak_draw).
WEAK_DRAWS = ("qu", "paper")
#: The calibrators' detector-response models (BudgetInputs.detector_response).
DETECTOR_RESPONSES = ("shared", "per-visit", "window")
#: The longest window a correlated response may be given (days): ten years.
MAX_WINDOW_DAYS = 3650.0


def parse_detector_response(text: str) -> tuple[str, float | None]:
    """``shared``, ``per-visit`` or ``window:DAYS`` (visits within DAYS of each other share the response).

    Parameters
    ----------
    text
        The option as given.

    Returns
    -------
    tuple
        The model and the window (days; None but for ``window``).
    """
    value = str(text).strip().lower()
    if value in ("shared", "per-visit"):
        return value, None
    if value.startswith("window:"):
        try:
            days = float(value[7:])
        except ValueError:
            days = float("nan")
        if 0 <= days <= MAX_WINDOW_DAYS:
            return "window", days
    raise InputError(
        f"choose shared, per-visit or window:DAYS (0 to {MAX_WINDOW_DAYS:g} days), got {text!r}",
        field="detector_response",
    )


def first_of_group(groups: tuple[int, int, int]) -> list[int]:
    """For each calibrator, the first calibrator of its response group, whose per-visit draw it takes."""
    return [groups.index(g) for g in groups]


def window_groups(dates, window_days: float) -> tuple[int, int, int]:
    """The calibrators' response groups from their visit dates: a visit within ``window_days`` of another in
    the group joins it (single linkage along the dates); labels by first appearance.

    Parameters
    ----------
    dates
        The three calibrators' visit dates (:class:`datetime.date`).
    window_days
        The window.

    Returns
    -------
    tuple of int
        A label per calibrator, (0, 0, 0) when all share a response.
    """
    order = sorted(range(3), key=lambda k: dates[k])
    cluster = {order[0]: 0}
    for previous, k in zip(order, order[1:], strict=False):
        near = abs((dates[k] - dates[previous]).days) <= window_days
        cluster[k] = cluster[previous] if near else cluster[previous] + 1
    first_seen: dict[int, int] = {}
    labels = []
    for k in range(3):
        labels.append(first_seen.setdefault(cluster[k], len(first_seen)))
    return labels[0], labels[1], labels[2]


def _check_non_negative(name: str, value) -> None:
    if not np.all(np.isfinite(value)) or np.any(np.asarray(value) < 0):
        raise InputError(f"must be a non-negative number, got {value}", field=name)


def _validate_calibrators(cals) -> None:
    if len(cals) != 3:
        raise InputError(f"a calibrator set has three members, got {len(cals)}", field="calibrators")
    roles = [c.role for c in cals]
    if tuple(roles) != ROLES:
        raise InputError(
            f"a calibrator set needs one weak (first) and two polarized stars, got roles {roles}",
            field="calibrators",
        )
    for c in cals:  # the values may be arrays (a batch of triplets)
        for label, value in (
            ("p", c.p_pct),
            ("p_err", c.p_err_pct),
            ("pa", c.pa_deg),
            ("pa_err", c.pa_err_deg),
        ):
            if not np.all(np.isfinite(value)):
                raise InputError(f"calibrator {c.name}: {label} is not a finite number", field="calibrators")
        if (
            np.any(np.asarray(c.p_pct) < 0)
            or np.any(np.asarray(c.p_err_pct) < 0)
            or np.any(np.asarray(c.pa_err_deg) < 0)
        ):
            raise InputError(
                f"calibrator {c.name}: p and the uncertainties must not be negative", field="calibrators"
            )
        if np.any(np.asarray(c.p_pct) >= 100):
            raise InputError(f"calibrator {c.name}: p must be below 100 %", field="calibrators")


def _validate_rolls(inputs: BudgetInputs) -> None:
    if len(inputs.rolls_deg) < 1 or not np.all(np.isfinite(np.asarray(inputs.rolls_deg, dtype=float))):
        raise InputError("at least one finite roll angle is needed", field="rolls_deg")
    if inputs.member_rolls_deg is not None:
        rolls = inputs.member_rolls_deg
        if (
            len(rolls) != 4
            or any(len(r) != len(inputs.rolls_deg) for r in rolls)
            or not all(np.all(np.isfinite(x)) for r in rolls for x in r)
        ):
            raise InputError(
                "one finite roll per observation for each calibrator and the target", field="member_rolls_deg"
            )


def validate_inputs(inputs: BudgetInputs) -> None:
    """InputError, naming the parameter, for anything the model cannot use."""
    if inputs.weak_draw not in WEAK_DRAWS:
        raise InputError(f"choose qu or paper, got {inputs.weak_draw!r}", field="weak_draw")
    if inputs.detector_response not in DETECTOR_RESPONSES:
        raise InputError(
            f"choose shared, per-visit or window, got {inputs.detector_response!r}", field="detector_response"
        )
    groups = inputs.detector_groups
    if groups is not None and (
        len(groups) != 3 or not all(isinstance(g, int) and 0 <= g <= 2 for g in groups)
    ):
        raise InputError(f"one group label 0-2 per calibrator, got {groups}", field="detector_groups")
    _validate_calibrators(inputs.calibrators)
    for name in ("flat_pct", "cti_pct", "noise_target_pct", "target_p_pct"):
        _check_non_negative(name, getattr(inputs, name))
    if len(inputs.noise_cal_pct) != 3:
        raise InputError(f"one value per calibrator, got {inputs.noise_cal_pct}", field="noise_cal_pct")
    _check_non_negative("noise_cal_pct", inputs.noise_cal_pct)
    if inputs.target_p_pct >= 100:
        raise InputError(f"must be below 100 %, got {inputs.target_p_pct}", field="target_p_pct")
    if not np.isfinite(inputs.target_pa_deg):
        raise InputError(f"must be a finite angle, got {inputs.target_pa_deg}", field="target_pa_deg")
    _validate_rolls(inputs)
    if inputs.reconstruction not in RECONSTRUCTIONS:
        raise InputError(f"choose full or corgidrp, got {inputs.reconstruction!r}", field="reconstruction")
    m = np.asarray(inputs.mueller, dtype=float)
    # (a batch of triplets keeps one Mueller matrix)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise InputError("must be a finite 3x3 matrix", field="mueller")


#: What one realization of one target point costs in memory while a budget runs (bytes: the measured
#: 10-13 B on 2026-12-24, rounded up; docs/performance.md), beside a fixed ~150 MB.
BYTES_PER_DRAW = 16
BASE_MEMORY_BYTES = 150e6


@dataclass(frozen=True)
class BudgetLimits:
    """The largest budget a caller may ask for, checked before any work: realizations per run, target points
    (target LPFs × PAs), and their product, which sets the memory (:data:`BYTES_PER_DRAW`). The command
    line's defaults allow about 3.4 GB; ``polstd serve`` has smaller ones (its ``--max-*`` options)."""

    realizations: int = 100_000_000
    target_points: int = 1_000
    draws: int = 200_000_000

    def check(self, realizations: int, target_points: int) -> None:
        """InputError naming the option and the bound when the budget is larger than allowed.

        Parameters
        ----------
        realizations
            N, the realizations per run (already validated as a positive integer).
        target_points
            The number of simulated targets.
        """
        if realizations > self.realizations:
            raise InputError(
                f"at most {self.realizations:,} realizations, got {realizations:,}", field="realizations"
            )
        if target_points > self.target_points:
            raise InputError(
                f"at most {self.target_points:,} target points (target LPFs × PAs), got {target_points:,}",
                field="target_pa_deg",
            )
        draws = realizations * target_points
        if draws > self.draws:
            gigabytes = (BASE_MEMORY_BYTES + BYTES_PER_DRAW * draws) / 1e9
            raise InputError(
                f"realizations × target points = {draws:,} is above {self.draws:,} (it would need about "
                f"{gigabytes:.1f} GB): lower the realizations or the targets",
                field="realizations",
            )


def validate_realizations(n: int) -> int:
    """N, the realizations per run: a positive integer."""
    if (
        isinstance(n, bool)
        or not isinstance(n, int | float | np.integer | np.floating)
        or not math.isfinite(n)
    ):
        raise InputError(f"must be a positive number of realizations, got {n!r}", field="realizations")
    if int(n) != n or n <= 0:
        raise InputError(f"must be a positive number of realizations, got {n}", field="realizations")
    return int(n)
