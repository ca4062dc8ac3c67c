"""Readers of literature polarimetry catalogs in the layouts of ``../shared/data/literature/`` (pure).

Missing values (``-``, blanks, -99.9, -999.9) become None, never numbers.
Percent and degrees; coordinates ICRS degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from astropy import units as u

from polstd.catalog.sexagesimal import parse_angles
from polstd.errors import InputError

WHITTET_BANDS = ("U", "B", "V", "R", "I", "J", "H", "K")
MISSING = {"", "-", "--", "-99.9", "-999.9", "nan", "NaN"}
#: No catalog number (percent, degrees, magnitudes, µm) is anywhere near this: a bigger one is a damaged cell.
MAX_CATALOG_VALUE = 1e6
#: The columns a Whittet et al. (1992) file must have.
WHITTET_REQUIRED = ("Star", "RA (J2000)", "Dec (J2000)")


def missing_to_none(text: str | None) -> str | None:
    """None for the catalogs' missing-value markers."""
    if text is None:
        return None
    text = text.strip()
    return None if text in MISSING else text


def optional_float(text: str | None, path: str, line: int, column: str) -> float | None:
    """A number or None for a missing value; InputError naming file, line and column otherwise (a NaN or
    infinite cell is reported, not taken for a missing value: the catalogs write ``-`` for those)."""
    if text is not None and text.strip().lower().lstrip("+-") in ("nan", "inf", "infinity"):
        raise InputError(
            f"not a finite number: {text.strip()!r} (a missing value is '-' or blank)",
            file=path,
            line=line,
            field=column,
        )
    value = missing_to_none(text)
    if value is None:
        return None
    try:
        number = float(value)
    except ValueError:
        raise InputError(f"not a number: {value!r}", file=path, line=line, field=column) from None
    if abs(number) > MAX_CATALOG_VALUE:
        raise InputError(f"out of range: {value!r}", file=path, line=line, field=column)
    return number


def sexagesimal_to_deg(ra_text: str, dec_text: str, path: str, line: int) -> tuple[float, float]:
    """RA (h m s, or h:m:s) and Dec (d m s) to degrees, with the catalog readers' parser."""
    ra = float(parse_angles([ra_text.strip()], u.hourangle)[0])
    if not math.isfinite(ra):
        raise InputError(f"unparseable right ascension {ra_text!r}", file=path, line=line, field="RA")
    dec = float(parse_angles([dec_text.strip()], u.deg)[0])
    if not math.isfinite(dec):
        raise InputError(f"unparseable declination {dec_text!r}", file=path, line=line, field="Dec")
    if not (0 <= ra < 360 and -90 <= dec <= 90):
        raise InputError(f"coordinates out of range: {ra_text} {dec_text}", file=path, line=line, field="RA")
    return ra, dec


@dataclass(frozen=True)
class BandPolarization:
    """p ± σp (percent) and PA ± σPA (deg) in one band."""

    band: str
    p: float
    p_err: float
    pa: float | None
    pa_err: float | None


@dataclass(frozen=True)
class WhittetStar:
    """A row of Whittet et al. (1992): multi-band polarization and the published Serkowski fit."""

    line: int
    name: str
    ra_deg: float
    dec_deg: float
    spectral_type: str | None
    ebv: float | None
    reference: str | None
    notes: str | None
    bands: list[BandPolarization] = field(default_factory=list)
    published: dict[str, float | None] = field(default_factory=dict)


def read_whittet1992(path: str | Path) -> list[WhittetStar]:
    """Read the Whittet et al. (1992) CSV layout (``P% (U)``, ``PA (U)`` ... ``K``; published fit columns).

    The published ``Pmax``, ``lambda_max`` (µm → nm here), ``K.1`` and their
    errors are kept apart in ``published``: for comparison only.
    """
    from polstd.io.text_tables import read_cells

    path = str(path)
    columns, numbered = read_cells(path)
    missing = [c for c in WHITTET_REQUIRED if c not in columns]
    if missing:
        raise InputError(
            f"missing column(s) {', '.join(missing)}: not the Whittet et al. (1992) layout", file=path, line=1
        )
    stars = []
    for line, cells in numbered:
        row = {c: v or "" for c, v in zip(columns, cells, strict=True)}
        name = (row.get("Star") or "").strip()
        if not name:
            raise InputError("missing star name", file=path, line=line, field="Star")
        ra, dec = sexagesimal_to_deg(row["RA (J2000)"], row["Dec (J2000)"], path, line)
        bands = []
        for band in WHITTET_BANDS:
            p = optional_float(row.get(f"P% ({band})"), path, line, f"P% ({band})")
            p_err = optional_float(row.get(f"P% error ({band})"), path, line, f"P% error ({band})")
            if p is None or p_err is None:
                continue
            if p < 0 or p_err <= 0:
                raise InputError(
                    f"p must be ≥ 0 and its error > 0, got {p} ± {p_err}",
                    file=path,
                    line=line,
                    field=f"P% ({band})",
                )
            bands.append(
                BandPolarization(
                    band,
                    p,
                    p_err,
                    optional_float(row.get(f"PA ({band})"), path, line, f"PA ({band})"),
                    optional_float(row.get(f"PA error ({band})"), path, line, f"PA error ({band})"),
                )
            )
        lam = optional_float(row.get("lambda_max"), path, line, "lambda_max")
        lam_err = optional_float(row.get("lambda_max error"), path, line, "lambda_max error")
        published = {
            "p_max": optional_float(row.get("Pmax"), path, line, "Pmax"),
            "p_max_err": optional_float(row.get("Pmax error"), path, line, "Pmax error"),
            "lambda_max_nm": None if lam is None else lam * 1000.0,
            "lambda_max_err_nm": None if lam_err is None else lam_err * 1000.0,
            "K": optional_float(row.get("K.1"), path, line, "K.1"),
            "K_err": optional_float(row.get("K error"), path, line, "K error"),
        }
        # One row (HD 147343) lists its fit as 0.0 ± 0.0 everywhere: no fit, not a zero fit.
        if published["p_max_err"] == 0.0 and published["p_max"] == 0.0:
            published = dict.fromkeys(published)
        stars.append(
            WhittetStar(
                line,
                name,
                ra,
                dec,
                missing_to_none(row.get("Spectral Type")),
                optional_float(row.get("E(B-V)"), path, line, "E(B-V)"),
                missing_to_none(row.get("Reference")),
                missing_to_none(row.get("Notes")),
                bands,
                published,
            )
        )
    return stars
