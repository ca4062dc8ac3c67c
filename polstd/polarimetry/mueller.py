"""Mueller matrices of the CGI polarimetric channel.

The built-in matrices are the Roman Coronagraph optical-model, pupil-averaged
4x4 (I, Q, U, V) Mueller matrices at 575 nm (Band 1) and 825 nm (Band 4) from
the public document "Roman Coronagraph Optical Model Mueller Matrices 450 to
950 nm" (roman.ipac.caltech.edu), as used by Mizuki et al. (2026).  The error
budget works with the (I, Q, U) 3x3 block normalized by M00, because the
calibrators' and the target's Stokes vectors are normalized to I = 1.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from polstd.errors import InputError
from polstd.polarimetry.passbands import TopHatBand, cgi_band

#: Optical-model 4x4 Mueller matrices (I, Q, U, V) at the band centres.
MODEL_MUELLER_4X4: dict[str, np.ndarray] = {
    "1": np.array(
        [
            [0.67450, 0.00623, 0.0, 0.0],
            [-0.00623, -0.67448, 0.00001, 0.00001],
            [0.0, 0.0, 0.67213, -0.05384],
            [0.0, 0.0, -0.05384, -0.67211],
        ]
    ),
    "4": np.array(
        [
            [0.63956, 0.00284, 0.0, -0.00001],
            [-0.00284, -0.63895, -0.00002, 0.00006],
            [0.0, -0.00003, 0.57627, -0.27492],
            [0.0, 0.0, -0.27496, -0.57568],
        ]
    ),
}


@dataclass(frozen=True)
class MuellerChoice:
    """A 3x3 normalized (I, Q, U) Mueller matrix and where it came from."""

    matrix: np.ndarray
    description: str


def reduce_to_iqu(m4: np.ndarray) -> np.ndarray:
    """The (I, Q, U) 3x3 block of a 4x4 Mueller matrix, normalized by M00."""
    m4 = np.asarray(m4, dtype=float)
    return m4[:3, :3] / m4[0, 0]


def band_average_mueller(wavelength_nm: np.ndarray, matrices: np.ndarray, band: TopHatBand) -> np.ndarray:
    """Mean of tabulated Mueller matrices over a top-hat band.

    Each element is linearly interpolated in wavelength and averaged with
    uniform weight over the band (a top-hat response and a flat spectrum).

    Parameters
    ----------
    wavelength_nm
        Strictly increasing wavelengths (nm), shape (n,).
    matrices
        Matrices at those wavelengths, shape (n, 4, 4).
    band
        The passband; it must lie inside the tabulated range.
    """
    grid = np.linspace(band.lower_nm, band.upper_nm, 401)
    flat = matrices.reshape(len(wavelength_nm), -1)
    interpolated = np.stack(
        [np.interp(grid, wavelength_nm, flat[:, j]) for j in range(flat.shape[1])], axis=1
    )
    return np.trapezoid(interpolated, grid, axis=0).reshape(matrices.shape[1:]) / (grid[-1] - grid[0])


def load_mueller_table(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a JSON Mueller table with ``wavelength_nm`` and 4x4 ``matrices``.

    Raises
    ------
    InputError
        Naming the file and the field when the file is unreadable, not JSON,
        or its arrays have the wrong shape, non-finite values, or wavelengths
        that are not strictly increasing.
    """
    from polstd.io.text_files import read_text

    path = Path(path)
    name = str(path)
    try:
        document = json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}", file=name, line=exc.lineno) from None
    except RecursionError:
        raise InputError("not valid JSON here: nested too deeply", file=name) from None
    if not isinstance(document, dict):
        raise InputError("expected a JSON object with 'wavelength_nm' and 'matrices'", file=name)
    for key in ("wavelength_nm", "matrices"):
        if key not in document:
            raise InputError("missing", file=name, field=key)
    wavelength = _numbers(document["wavelength_nm"], name, "wavelength_nm", "a list of numbers")
    matrices = _numbers(document["matrices"], name, "matrices", "a list of 4x4 numeric matrices")
    if wavelength.ndim != 1 or wavelength.size < 2:
        raise InputError("must be a list of at least two wavelengths", file=name, field="wavelength_nm")
    if matrices.shape != (wavelength.size, 4, 4):
        raise InputError(
            f"must hold one 4x4 matrix per wavelength (expected shape ({wavelength.size}, 4, 4), got {matrices.shape})",
            file=name,
            field="matrices",
        )
    if not np.all(np.isfinite(wavelength)) or np.any(np.diff(wavelength) <= 0):
        raise InputError("must be finite and strictly increasing", file=name, field="wavelength_nm")
    if not np.all(np.isfinite(matrices)):
        raise InputError("contains non-finite values", file=name, field="matrices")
    _physical(matrices, wavelength, name)
    return wavelength, matrices


def _numbers(value, name: str, key: str, expected: str) -> np.ndarray:
    """JSON numbers as a float array: a string (even "1.0"), a boolean or a null is refused, not converted."""
    cells = np.asarray(value, dtype=object)
    bad = next((v for v in cells.ravel() if isinstance(v, bool) or not isinstance(v, int | float)), None)
    if bad is not None or cells.size == 0:
        found = f" (found {bad!r})" if bad is not None else ""
        raise InputError(f"must be {expected}{found}", file=name, field=key)
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"must be {expected}", file=name, field=key) from None


#: A Mueller element may exceed M00 by rounding only: |Mij| <= M00 for any physical (passive) system.
MUELLER_ROUNDING = 1e-6


def _physical(matrices: np.ndarray, wavelength: np.ndarray, name: str) -> None:
    m00 = matrices[:, 0, 0]
    if not np.all(m00 > 0):
        at = wavelength[np.argmax(~(m00 > 0))]
        raise InputError(f"M00 must be positive (at {at:g} nm)", file=name, field="matrices")
    excess = np.max(np.abs(matrices), axis=(1, 2)) / m00
    if np.any(excess > 1 + MUELLER_ROUNDING):
        at = wavelength[np.argmax(excess)]
        raise InputError(
            f"not a physical Mueller matrix at {at:g} nm: an element exceeds M00 ({excess.max():.3g} x M00)",
            file=name,
            field="matrices",
        )


#: Above this condition number the (I, Q, U) matrix cannot be inverted to calibrate anything.
MAX_MUELLER_CONDITION = 1e8


def resolve_mueller(spec: str, band: int | str) -> MuellerChoice:
    """The normalized 3x3 Mueller matrix selected by ``--mueller``.

    Parameters
    ----------
    spec
        ``"model"`` (the built-in optical-model matrix at the band centre),
        ``"identity"``, or the path of a JSON table (band-averaged over the
        band's top-hat).
    band
        CGI band (1-4).
    """
    top_hat = cgi_band(band)
    if spec == "identity":
        return MuellerChoice(np.eye(3), "identity")
    if spec == "model":
        if top_hat.name not in MODEL_MUELLER_4X4:
            raise InputError(
                f"the built-in optical-model Mueller matrix exists for Bands 1 and 4 only; "
                f"give --mueller FILE for Band {top_hat.name}",
                field="mueller",
            )
        return MuellerChoice(
            reduce_to_iqu(MODEL_MUELLER_4X4[top_hat.name]), f"CGI optical model at {top_hat.center_nm:.0f} nm"
        )
    wavelength, matrices = load_mueller_table(spec)
    if top_hat.lower_nm < wavelength[0] or top_hat.upper_nm > wavelength[-1]:
        raise InputError(
            f"covers {wavelength[0]:g}-{wavelength[-1]:g} nm, not all of Band {top_hat.name} "
            f"({top_hat.lower_nm:.1f}-{top_hat.upper_nm:.1f} nm)",
            file=str(spec),
            field="wavelength_nm",
        )
    m4 = band_average_mueller(wavelength, matrices, top_hat)
    if not m4[0, 0] > 0:
        raise InputError("M00 of the band-averaged matrix is not positive", file=str(spec), field="matrices")
    m3 = reduce_to_iqu(m4)
    if not np.linalg.cond(m3) < MAX_MUELLER_CONDITION:
        raise InputError(
            f"the band-averaged (I, Q, U) matrix of Band {top_hat.name} is singular: it cannot be calibrated",
            file=str(spec),
            field="matrices",
        )
    return MuellerChoice(
        m3, f"{Path(spec).name} averaged over {top_hat.lower_nm:.1f}-{top_hat.upper_nm:.1f} nm"
    )
