"""Is a polarization column in percent or a fraction?  The one rule for every reader.

A column's own unit decides (``%``; ``---`` or dimensionless for a fraction); without one, the user's
``p_unit`` (``--p-unit``), else the catalog's default.  A guessed unit is checked against the values: a
column read as percent whose values are all below 0.5 with errors all below 0.05 looks like fractions,
and a column read as fractions with a value above 1 cannot be one; either is refused with a message that
names ``--p-unit`` (give it to read the column as you say).  Any p above 100 % is refused.
"""

from __future__ import annotations

import numpy as np

from polstd.errors import InputError

PERCENT_MAX = 100.0
#: The smallest polarization uncertainty (percent) a measurement may carry: 10⁻⁶ %, a hundred times finer
#: than the best stellar polarimeters reach (~10⁻⁴ %). Finer errors are typing or unit errors, and their
#: inverse squares (the fits' weights) overflow: a HONIR row with q_err = 1e-300 stored NaN.
MIN_UNCERTAINTY_PCT = 1e-6
#: A percent column this small everywhere (values and errors) is probably a fraction.
FRACTION_LOOKING_P, FRACTION_LOOKING_ERR = 0.5, 0.05
P_UNITS = ("percent", "fraction")


def check_uncertainty(value: float, *, file: str | None, line: int | None, field: str) -> None:
    """Refuse an uncertainty (percent) below :data:`MIN_UNCERTAINTY_PCT`, in one line naming where it is."""
    if not value >= MIN_UNCERTAINTY_PCT:
        raise InputError(
            f"an uncertainty of {value:.3g} % is below {MIN_UNCERTAINTY_PCT:g} %: finer than any polarimeter "
            f"measures (check the value and its unit)",
            file=file,
            line=line,
            field=field,
        )


def p_scale(unit: str | None, p_unit: str | None, default: str) -> tuple[float, bool]:
    """(factor to percent, whether the unit is known rather than guessed)."""
    text = str(unit or "").strip()
    if text in ("%", "percent"):
        return 1.0, True
    if text in ("---", "dimensionless", "fraction"):
        return 100.0, True
    if p_unit is not None:
        if p_unit not in P_UNITS:
            raise InputError(f"must be percent or fraction, got {p_unit!r}", field="p_unit")
        return (100.0 if p_unit == "fraction" else 1.0), True
    return (100.0 if default == "fraction" else 1.0), False


def check_guessed_unit(
    p_raw: np.ndarray, p_err_raw: np.ndarray, scale: float, *, file: str, field: str = "p"
) -> None:
    """InputError naming ``--p-unit`` when the guessed unit contradicts the values (see module docstring)."""
    p = p_raw[np.isfinite(p_raw)]
    errors = p_err_raw[np.isfinite(p_err_raw)]
    if p.size == 0:
        return
    if (
        scale == 1.0
        and np.all(p < FRACTION_LOOKING_P)
        and (errors.size == 0 or np.all(errors < FRACTION_LOOKING_ERR))
    ):
        raise InputError(
            f"read as percent, every value is below {FRACTION_LOOKING_P} and every error below "
            f"{FRACTION_LOOKING_ERR}: these look like fractions; say which with --p-unit fraction or "
            f"--p-unit percent",
            file=file,
            field=field,
        )
    if scale == 100.0 and np.any(p > 1.0):
        raise InputError(
            f"read as a fraction, a value is above 1 ({float(p.max()):g}): give --p-unit percent",
            file=file,
            field=field,
        )


def above_percent_max(p_pct: np.ndarray) -> np.ndarray:
    """Where p exceeds 100 % (refused)."""
    with np.errstate(invalid="ignore"):
        return np.asarray(p_pct, dtype=float) > PERCENT_MAX
