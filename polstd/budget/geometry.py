"""Calibration geometry: the calibrators' Stokes matrix X and the roll choice.

For calibrator k observed at roll φ_r the nominal normalized Stokes vector is
``S_cal,k,r = (1, p_k cos 2θ'_k,r, p_k sin 2θ'_k,r)`` with the
instrument-frame position angle ``θ'_k,r = θ_k - φ_r`` (Mizuki et al. 2026).
X_r stacks the three vectors as columns.  p is a fraction here.

A roll rotates the (Q, U) rows of X by the orthogonal matrix R(-2φ), so the
condition number of X alone does not depend on the roll.  The roll is
therefore chosen by the paper's geometric criterion, made explicit in
:func:`axis_alignment_cost`, and the condition number of the *observed*
calibration matrix ``M X_r`` (which does depend on the roll through the
instrument's unequal Q and U responses and its I→Q leakage) breaks ties.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from polstd.errors import GeometryError
from polstd.polarimetry.stokes import angle_difference_deg, calibration_matrix, normalize_pa

#: Largest condition number of X accepted before the geometry is refused.
MAX_CONDITION_NUMBER = 1.0e4


def condition_number(matrix: np.ndarray) -> float:
    """2-norm condition number (ratio of extreme singular values); inf when singular."""
    singular = np.linalg.svd(np.asarray(matrix, dtype=float), compute_uv=False)
    return float(np.inf) if singular[-1] <= 0 else float(singular[0] / singular[-1])


def axis_alignment_cost(polarized_pa_deg: ArrayLike, nominal_roll_deg: ArrayLike) -> np.ndarray:
    """How far the two polarized calibrators sit from the instrumental Q and U axes.

    At nominal roll φ0 the instrument-frame angles are ``ψ_k = 2(θ_k - φ0)``.
    One star should lie on a Q axis (ψ = 0° or 180°) and the other on a U axis
    (ψ = 90° or 270°); the cost is the smaller, over the two assignments, of
    the sum of squared angular distances (deg²) from the assigned axes.
    Vectorized over ``nominal_roll_deg``.
    """
    pa1, pa2 = (float(x) for x in np.asarray(polarized_pa_deg, dtype=float))
    roll = np.asarray(nominal_roll_deg, dtype=float)
    psi1 = 2.0 * (pa1 - roll)
    psi2 = 2.0 * (pa2 - roll)
    dq1, du1 = angle_difference_deg(psi1, 0.0), angle_difference_deg(psi1, 90.0)
    dq2, du2 = angle_difference_deg(psi2, 0.0), angle_difference_deg(psi2, 90.0)
    return np.minimum(dq1**2 + du2**2, du1**2 + dq2**2)


#: One common roll meets the paper's rule ("the polarized calibrators' instrument-frame PAs aligned with Q and
#: U") when each polarized calibrator's 2θ' is within this angle of its axis: a quarter of the way to the other
#: axis (cos 22.5° = 92 % of its polarization on its axis). fpm's common roll leaves them 17° off, nd's 31°.
COMMON_ROLL_MAX_MISALIGNMENT_DEG = 22.5
#: The budget's geometries: ``auto`` (common when one roll meets the rule, else per member), ``common`` (one
#: nominal roll for all), ``member`` (each member on the date whose nominal roll best meets the rule).
GEOMETRIES = ("auto", "common", "member")


def axis_misalignments_deg(polarized_pa_deg: ArrayLike, rolls_deg: ArrayLike) -> tuple[float, float]:
    """How far (degrees, in 2θ') each polarized calibrator is from its axis, one on Q and the other on U
    under the better assignment, each observed at its own nominal roll (or both at one).

    Parameters
    ----------
    polarized_pa_deg
        The two polarized calibrators' PAs (deg).
    rolls_deg
        Their nominal rolls (deg): one for both, or one each.

    Returns
    -------
    tuple of float
        The two misalignments, in the calibrators' order.
    """
    pa = np.asarray(polarized_pa_deg, dtype=float)
    psi = 2.0 * (pa - np.broadcast_to(np.asarray(rolls_deg, dtype=float), pa.shape))
    q_first = np.abs([angle_difference_deg(psi[0], 0.0), angle_difference_deg(psi[1], 90.0)])
    u_first = np.abs([angle_difference_deg(psi[0], 90.0), angle_difference_deg(psi[1], 0.0)])
    best = q_first if np.sum(q_first**2) <= np.sum(u_first**2) else u_first
    return float(best[0]), float(best[1])


def common_roll_misalignments(polarized_pa_deg: ArrayLike, step_deg: float = 0.01) -> tuple[float, float]:
    """The two polarized calibrators' misalignments (deg, in 2θ') at the common nominal roll that best meets
    the paper's rule (the least sum of squares, as :func:`choose_nominal_roll`'s).

    Parameters
    ----------
    polarized_pa_deg
        The two polarized calibrators' PAs (deg).
    step_deg
        The roll grid's step.

    Returns
    -------
    tuple of float
        The misalignments.
    """
    grid = np.arange(0.0, 180.0, step_deg)
    roll = float(grid[int(np.argmin(axis_alignment_cost(polarized_pa_deg, grid)))])
    return axis_misalignments_deg(polarized_pa_deg, roll)


def member_dates_on_axes(
    pa_deg: ArrayLike, polarized: ArrayLike, nominal_by_member: list[np.ndarray]
) -> tuple[list[int], tuple[float, float]]:
    """The paper's rule per member: each polarized calibrator observed on the date whose nominal roll puts
    its 2θ' closest to its axis (one on Q, the other on U: the assignment with the smaller sum of squares;
    the earliest of tied dates), the weak star on its visible date nearest the first polarized member's.

    Parameters
    ----------
    pa_deg
        The three calibrators' PAs (deg), in the set's order.
    polarized
        Which of them are polarized (two).
    nominal_by_member
        Each calibrator's nominal roll (deg) on each of its visible dates, in date order.

    Returns
    -------
    tuple
        The index of each calibrator's chosen date in its own dates, and the two polarized calibrators'
        misalignments (deg, in 2θ').
    """
    pa = np.asarray(pa_deg, dtype=float)
    which = [k for k, p in enumerate(np.asarray(polarized, dtype=bool)) if p]
    if len(which) != 2:
        raise GeometryError("a calibrator set needs exactly two polarized stars")
    best: tuple[float, list[int], tuple[float, float]] | None = None
    for axes in ((0.0, 90.0), (90.0, 0.0)):
        chosen, misses = [], []
        for k, axis in zip(which, axes, strict=True):
            miss = np.abs(angle_difference_deg(2.0 * (pa[k] - nominal_by_member[k]), axis))
            chosen.append(int(np.argmin(miss)))
            misses.append(float(miss[chosen[-1]]))
        total = misses[0] ** 2 + misses[1] ** 2
        if best is None or total < best[0]:
            best = (total, chosen, (misses[0], misses[1]))
    assert best is not None
    picks = dict(zip(which, best[1], strict=True))
    return [picks.get(k, -1) for k in range(len(pa))], best[2]


@dataclass(frozen=True)
class RollChoice:
    """The rolls at which the calibration is simulated.

    Attributes
    ----------
    nominal_deg
        Nominal roll φ0 (degrees, in [0, 180)).
    rolls_deg
        The observed rolls φ_r = φ0 + offset_r.
    criterion
        How φ0 was obtained.
    alignment_cost_deg2
        :func:`axis_alignment_cost` at φ0.
    """

    nominal_deg: float
    rolls_deg: tuple[float, ...]
    criterion: str
    alignment_cost_deg2: float


def choose_nominal_roll(
    p_frac: ArrayLike,
    pa_deg: ArrayLike,
    polarized: ArrayLike,
    offsets_deg: ArrayLike,
    mueller: np.ndarray,
    *,
    step_deg: float = 0.01,
) -> RollChoice:
    """Nominal roll that puts the polarized calibrators on the instrumental Q and U axes.

    The alignment cost has four equal minima in [0°, 180°) (Q and U swap
    every 45°); among them the one whose worst observed-matrix condition
    number ``max_r cond(M X_r)`` is smallest is taken, then the smallest φ0.

    Parameters
    ----------
    p_frac, pa_deg
        Nominal calibrator polarization (fraction) and position angle (deg),
        as used in X.
    polarized
        Boolean mask of the two polarized calibrators.
    offsets_deg
        Roll offsets about the nominal roll.
    mueller
        Normalized 3x3 (I, Q, U) Mueller matrix.
    """
    pa_deg = np.asarray(pa_deg, dtype=float)
    polarized_pa = pa_deg[np.asarray(polarized, dtype=bool)]
    if polarized_pa.size != 2:
        raise GeometryError("a calibrator set needs exactly two polarized stars")
    grid = np.arange(0.0, 180.0, step_deg)
    cost = axis_alignment_cost(polarized_pa, grid)
    best = cost.min()
    candidates = grid[np.isclose(cost, best, rtol=0.0, atol=1e-6 + 1e-9 * best)]
    # Several adjacent grid points can tie; keep one per distinct minimum.
    distinct = [candidates[0]]
    for value in candidates[1:]:
        if value - distinct[-1] > 2 * step_deg:
            distinct.append(value)
    offsets = np.asarray(offsets_deg, dtype=float)

    def worst_observed_condition(phi0: float) -> float:
        return max(condition_number(mueller @ calibration_matrix(p_frac, pa_deg, phi0 + o)) for o in offsets)

    scores = [worst_observed_condition(phi0) for phi0 in distinct]
    chosen = float(distinct[int(np.argmin(scores))])
    return RollChoice(
        nominal_deg=chosen,
        rolls_deg=tuple(float(chosen + o) for o in offsets),
        criterion="polarized calibrators closest to the instrumental Q and U axes "
        "(least squared distance of 2θ' from the axes); ties broken by the smallest "
        "worst-roll condition number of M·X",
        alignment_cost_deg2=float(best),
    )


def fixed_rolls(
    nominal_deg: float, offsets_deg: ArrayLike, p_frac: ArrayLike, pa_deg: ArrayLike, polarized: ArrayLike
) -> RollChoice:
    """The rolls for a user-given nominal roll."""
    pa_deg = np.asarray(pa_deg, dtype=float)
    polarized_pa = pa_deg[np.asarray(polarized, dtype=bool)]
    offsets = np.asarray(offsets_deg, dtype=float)
    return RollChoice(
        nominal_deg=float(normalize_pa(nominal_deg)),
        rolls_deg=tuple(float(nominal_deg + o) for o in offsets),
        criterion="given by the user",
        alignment_cost_deg2=float(axis_alignment_cost(polarized_pa, nominal_deg)),
    )


def check_geometry(p_frac: ArrayLike, pa_deg: ArrayLike, rolls_deg, names: list[str]) -> float:
    """Worst condition number of X over the rolls (each a scalar or per calibrator); GeometryError when singular."""
    conds = [
        condition_number(calibration_matrix(p_frac, pa_deg, np.asarray(r, dtype=float))) for r in rolls_deg
    ]
    worst = max(conds)
    if not np.isfinite(worst) or worst > MAX_CONDITION_NUMBER:
        p = np.asarray(p_frac, dtype=float) * 100.0
        described = ", ".join(
            f"{n} (p={pp:.3g}%, PA={a:.1f}°)"
            for n, pp, a in zip(names, p, np.asarray(pa_deg, dtype=float), strict=True)
        )
        raise GeometryError(
            f"the calibration matrix X is singular or nearly so (condition number {worst:.3g} > "
            f"{MAX_CONDITION_NUMBER:.0e}): the calibrators must give three independent Stokes vectors; "
            f"check that the polarized stars differ in PA and are polarized: {described}"
        )
    return worst


#: The signs of the roll in the instrument-frame angle θ' = θ ∓ φ (φ = PA_APER): polstd's is ``minus``.
ROLL_SIGNS = ("minus", "plus")
#: What a roll is multiplied by for the engine (θ' = θ − φ) under each sign.
ROLL_SIGN_FACTOR = {"minus": 1.0, "plus": -1.0}


def signed_rolls(member_rolls, sign: str) -> tuple[tuple[float, ...], ...]:
    """The rolls as the engine takes them (θ' = θ − φ): negated under the ``plus`` convention."""
    factor = ROLL_SIGN_FACTOR[sign]
    return tuple(tuple(factor * float(r) for r in rolls) for rolls in member_rolls)


def with_sign(inputs, sign: str):
    """BudgetInputs as the engine takes them under a sign convention (every roll negated under ``plus``)."""
    if sign != "plus":
        return inputs
    member_rolls = None if inputs.member_rolls_deg is None else signed_rolls(inputs.member_rolls_deg, sign)
    return replace(
        inputs, rolls_deg=tuple(-float(r) for r in inputs.rolls_deg), member_rolls_deg=member_rolls
    )
