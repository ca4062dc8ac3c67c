"""Sexagesimal angles (``h:m:s``, ``d m s``, ``d:m``, a number) to degrees: the one parser of every catalog reader.

The cells written as one to three numbers are split by hand, all at once (numpy reads the numbers; astropy's
parser is 40× slower); astropy's :class:`~astropy.coordinates.Angle` reads anything else (e.g. ``12h30m``).
"""

from __future__ import annotations

import numpy as np
from astropy import units as u
from astropy.coordinates import Angle

#: The parts a cell of one or two numbers lacks.
ZEROS = {1: ("0", "0"), 2: ("0",)}


def _numeric_cells(texts: list[str | None]) -> tuple[np.ndarray, np.ndarray | None]:
    """The cells written as one to three numbers and their degrees (missing parts are 0), all at once; None
    when one of them is not a number (every cell is then left to astropy)."""
    parts = [t.replace(":", " ").split() if t is not None else () for t in texts]
    rows = np.array([1 <= len(p) <= 3 for p in parts], dtype=bool)
    padded = (p if len(p) == 3 else [*p, *ZEROS[len(p)]] for p, ok in zip(parts, rows, strict=True) if ok)
    try:
        numbers = np.array([x for p in padded for x in p], dtype=float).reshape(-1, 3)
    except ValueError:
        return rows, None
    good = np.all((numbers[:, 1:] >= 0) & (numbers[:, 1:] < 60), axis=1)
    sign = np.array([(t or "").lstrip().startswith("-") for t, ok in zip(texts, rows, strict=True) if ok])
    degrees = np.where(sign, -1.0, 1.0) * (
        np.abs(numbers[:, 0]) + (numbers[:, 1] / 60.0 + numbers[:, 2] / 3600.0)
    )
    rows[np.flatnonzero(rows)[~good]] = False  # out-of-range minutes or seconds: left to astropy
    return rows, degrees[good]


def parse_angles(texts: list[str | None], unit) -> np.ndarray:
    """Degrees of sexagesimal texts (None: no value); NaN where nothing can read a text.

    Parameters
    ----------
    texts
        The cells, stripped (None where missing).
    unit
        ``u.hourangle`` (RA: the value is × 15) or ``u.deg``.

    Returns
    -------
    numpy.ndarray
        Degrees.
    """
    scale = 15.0 if unit == u.hourangle else 1.0
    out = np.full(len(texts), np.nan)
    done, degrees = _numeric_cells(texts)
    if degrees is not None:
        out[done] = degrees * scale
    else:
        done[:] = False
    for i in np.flatnonzero(~done).tolist():
        text = texts[i]
        if text is None:
            continue
        try:
            out[i] = Angle(text.replace(":", " "), unit=unit).deg
        except (ValueError, u.UnitsError):
            pass
    return out
