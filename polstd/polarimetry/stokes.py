"""Normalized Stokes parameters and position angles.

All functions are vectorized over numpy arrays, except :func:`fold_pa_deg`, :func:`qu_of` and
:func:`pa_of`, the same rules for Python floats (what per-star code calls).  Polarization degrees are in
the same unit in and out (percent or fraction: these relations are linear);
angles are in degrees, position angles east of north.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from polstd.arraytypes import Values

__all__ = [
    "angle_difference_deg",
    "fold_pa_deg",
    "normalize_pa",
    "p_pa_from_qu",
    "pa_of",
    "qu_of",
    "pa_error_from_p",
    "qu_from_p_pa",
]


def normalize_pa(pa_deg: Values) -> np.ndarray:
    """Position angle folded into [0, 180) degrees (polarization is a headless vector)."""
    folded = np.mod(np.asarray(pa_deg, dtype=float), 180.0)
    # np.mod can return 180.0 for tiny negative inputs because of rounding.
    return np.where(folded >= 180.0, 0.0, folded)


def fold_pa_deg(pa_deg: float) -> float:
    """:func:`normalize_pa` of one Python float, without numpy's per-call cost (the same rule: Python's ``%``
    is numpy's ``mod``)."""
    folded = pa_deg % 180.0
    return 0.0 if folded >= 180.0 else folded


def qu_from_p_pa(p: Values, pa_deg: Values) -> tuple[np.ndarray, np.ndarray]:
    """Normalized Stokes q, u from polarization degree p and position angle.

    ``q = p cos 2θ``, ``u = p sin 2θ``; q and u come out in the unit of p.
    """
    two_theta = np.deg2rad(2.0 * np.asarray(pa_deg, dtype=float))
    p = np.asarray(p, dtype=float)
    return p * np.cos(two_theta), p * np.sin(two_theta)


def qu_of(p: float, pa_deg: float) -> tuple[float, float]:
    """:func:`qu_from_p_pa` of one value, in Python floats (math, not numpy: a refit converts every
    measurement, and numpy's per-call cost on scalars was most of that)."""
    two_theta = math.radians(2.0 * pa_deg)
    return p * math.cos(two_theta), p * math.sin(two_theta)


def pa_of(q: float, u: float) -> float:
    """The position angle of :func:`p_pa_from_qu` for one (q, u), in Python floats (``np.rad2deg``
    multiplies by 180/π, as this does).  The same value to the last bit or so: on CPUs with AVX-512 numpy's
    arctan2 is its own SIMD code, not the C library's atan2 that :mod:`math` uses."""
    return fold_pa_deg(0.5 * (math.atan2(u, q) * (180.0 / math.pi)))


def p_pa_from_qu(q: Values, u: Values) -> tuple[np.ndarray, np.ndarray]:
    """Polarization degree (unit of q, u) and position angle in [0, 180) degrees."""
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    return np.hypot(q, u), normalize_pa(0.5 * np.rad2deg(np.arctan2(u, q)))


#: The largest PA uncertainty (degrees): the PA of an undetected polarization is uniform over 180°.
MAX_PA_ERROR_DEG = 90.0


def pa_error_from_p(p: Values, p_err: Values) -> np.ndarray:
    """Position-angle uncertainty (degrees) implied by σp: ``σθ = 28.65° σp / p``, at most 90°.

    This is the small-error relation ``σθ = σp / (2p)`` in radians (p and σp in the same unit); at low
    signal-to-noise it grows without bound, while a PA cannot be more uncertain than a uniform one, so it is
    capped at 90° (p = 0 gives 90°).
    """
    p = np.asarray(p, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        error = np.rad2deg(0.5) * np.asarray(p_err, dtype=float) / p
    return np.where(p > 0, np.minimum(error, MAX_PA_ERROR_DEG), MAX_PA_ERROR_DEG)


def angle_difference_deg(a: Values, b: Values, period: float = 180.0) -> np.ndarray:
    """Signed smallest difference ``a - b`` of two angles modulo ``period``, in [-period/2, period/2)."""
    d = np.mod(np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + period / 2.0, period)
    return d - period / 2.0


def calibration_matrix(p: ArrayLike, pa_deg: ArrayLike, roll_deg) -> np.ndarray:
    """X at one roll: columns ``(1, p cos 2(θ-φ), p sin 2(θ-φ))``; p as a fraction.

    ``roll_deg`` is one roll for all three calibrators, or one per calibrator (each observed at its own roll).
    """
    p = np.asarray(p, dtype=float)
    two_theta = np.deg2rad(2.0 * (np.asarray(pa_deg, dtype=float) - roll_deg))
    return np.vstack([np.ones_like(p), p * np.cos(two_theta), p * np.sin(two_theta)])
