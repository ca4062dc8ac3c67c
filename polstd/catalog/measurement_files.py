"""Reading a measurement table: one row per star and band (CSV with ``#`` comments, or ECSV).

Columns (case-insensitive): ``star``, ``filter`` (or ``wavelength_nm`` for a
monochromatic value), ``p``, ``p_err`` (percent), ``pa`` (deg east of north),
optional ``pa_err`` (deg; default 28.65° σp/p), ``ra``, ``dec`` (deg ICRS;
required for a new star), ``reference``, ``epoch`` (ISO 8601, UTC unless a
zone is given), ``gaia_source_id``, ``bp_rp``, ``v``.  Any bad row raises
``FILE:LINE: field: reason``.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from polstd.catalog.identifiers import parse_gaia_source_id
from polstd.errors import InputError
from polstd.io.polarization_units import (
    MIN_UNCERTAINTY_PCT,
    PERCENT_MAX,
    check_guessed_unit,
    check_uncertainty,
    p_scale,
)
from polstd.io.text_tables import (
    PlainLines,
    RawTable,
    RowBlock,
    TableRow,
    line_by_line_block,
    parse_float,
    plain_row_block,
    require_columns,
)
from polstd.names import check_name, name_problem
from polstd.polarimetry.passbands import canonical_filter_name
from polstd.polarimetry.stokes import normalize_pa, pa_error_from_p
from polstd.times import parse_utc

KNOWN_COLUMNS = {
    "star",
    "ra",
    "dec",
    "filter",
    "wavelength_nm",
    "p",
    "p_err",
    "pa",
    "pa_err",
    "reference",
    "epoch",
    "gaia_source_id",
    "bp_rp",
    "v",
}


class MeasurementRow(NamedTuple):
    """A validated row (percent, degrees, nm).  A named tuple: one is made per row of a file, and a frozen
    dataclass's constructor (each of its 15 fields set through ``object.__setattr__``) cost a fifth of
    reading and validating a streamed file."""

    line: int
    star: str
    ra: float | None
    dec: float | None
    filter_name: str
    wavelength_nm: float | None
    p: float
    p_err: float
    pa: float
    pa_err: float
    reference: str | None
    epoch: dt.datetime | None
    gaia_source_id: int | None
    bp_rp: float | None
    v_mag: float | None


def parse_epoch(text: str | None, path: str, line: int) -> dt.datetime | None:
    """An ISO 8601 date/time as aware UTC (UTC when no zone is given; an offset is converted)."""
    return None if text is None else parse_utc(text, field="epoch", file=path, line=line)


def parse_coordinates(row: TableRow, path: str) -> tuple[float | None, float | None]:
    """RA in [0, 360) and Dec in [-90, 90] degrees, both or neither."""
    ra = parse_float(row, "ra", path)
    dec = parse_float(row, "dec", path)
    if (ra is None) != (dec is None):
        raise InputError(
            "give both ra and dec, or neither", file=path, line=row.line, field="dec" if dec is None else "ra"
        )
    if ra is not None and not 0.0 <= ra < 360.0:
        raise InputError(f"must be in [0, 360) degrees, got {ra:g}", file=path, line=row.line, field="ra")
    if dec is not None and not -90.0 <= dec <= 90.0:
        raise InputError(f"must be in [-90, 90] degrees, got {dec:g}", file=path, line=row.line, field="dec")
    return ra, dec


#: Uncertainties this large are not measurements (and overflow the fits): refused.
MAX_UNCERTAINTY = 1e6


def _filter_and_wavelength(row: TableRow, path: str, library) -> tuple[str, float | None]:
    filter_text = row.get("filter")
    wavelength = parse_float(row, "wavelength_nm", path, positive=True)
    if filter_text is None and wavelength is None:
        raise InputError("give a filter or a wavelength_nm", file=path, line=row.line, field="filter")
    if filter_text is None:
        return "mono", wavelength
    if not library.known(filter_text):
        raise InputError(
            f"unknown filter {filter_text!r} (U B V R I J H K, HONIR_V/R/I, CGI1-4 or a pyphot name)",
            file=path,
            line=row.line,
            field="filter",
        )
    return canonical_filter_name(filter_text), (
        wavelength if wavelength is not None else library.get(filter_text).effective_wavelength_nm
    )


def _uncertainty(
    row: TableRow, column: str, path: str, *, required: bool, scale: float = 1.0
) -> float | None:
    value = parse_float(
        row, column, path, required=required, positive=required, minimum=None if required else 0.0
    )
    if value is not None and value * scale >= MAX_UNCERTAINTY:
        raise InputError(
            f"an uncertainty of {value:g} is not a measurement", file=path, line=row.line, field=column
        )
    return None if value is None else value * scale


def _required_uncertainty(row: TableRow, column: str, path: str, *, scale: float = 1.0) -> float:
    value = _uncertainty(row, column, path, required=True, scale=scale)
    assert value is not None  # required: parse_float raised otherwise
    check_uncertainty(value, file=path, line=row.line, field=column)
    return value


def _row(row: TableRow, path: str, library, scale: float) -> MeasurementRow:
    star = row.get("star")
    if star is None:
        raise InputError("missing star name", file=path, line=row.line, field="star")
    check_name(star, field="star", file=path, line=row.line)
    filter_name, wavelength = _filter_and_wavelength(row, path, library)
    p = parse_float(row, "p", path, required=True, minimum=0.0) * scale
    if p > PERCENT_MAX:
        raise InputError(f"above {PERCENT_MAX:g} % ({p:g} %)", file=path, line=row.line, field="p")
    p_err = _required_uncertainty(row, "p_err", path, scale=scale)
    pa = parse_float(row, "pa", path, required=True)
    pa_err = _uncertainty(row, "pa_err", path, required=False)
    ra, dec = parse_coordinates(row, path)
    return MeasurementRow(
        line=row.line,
        star=star,
        ra=ra,
        dec=dec,
        filter_name=filter_name,
        wavelength_nm=wavelength,
        p=p,
        p_err=p_err,
        pa=float(normalize_pa(pa)),
        pa_err=float(pa_error_from_p(p, p_err)) if pa_err is None else pa_err,
        reference=row.get("reference"),
        epoch=parse_epoch(row.get("epoch"), path, row.line),
        gaia_source_id=parse_gaia_source_id(row.get("gaia_source_id"), file=path, line=row.line),
        bp_rp=parse_float(row, "bp_rp", path),
        v_mag=parse_float(row, "v", path),
    )


class _RowByRow(Exception):
    """A block that the columnar reader leaves to the row-by-row one (which reports the first problem)."""


def _cells(rows: Sequence[TableRow], column: str) -> list[str | None]:
    """A column's cells as :meth:`TableRow.get` reads them: stripped, a blank cell None."""
    if isinstance(rows, RowBlock):
        cells = rows.column(column)
        if cells is None:
            return [None] * len(rows)
        return [None if c is None or not (v := c.strip()) else v for c in cells]
    return [None if (v := r.values.get(column)) is None or not (v := v.strip()) else v for r in rows]


def _lines(rows: Sequence[TableRow]) -> list[int]:
    return list(rows.lines) if isinstance(rows, RowBlock) else [r.line for r in rows]


def _numbers(cells: list[str | None], *, required: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Finite floats of a column (NaN where blank) and where it is blank; :class:`_RowByRow` for a cell that
    is not a finite number or a blank where a value is required.  Python's ``float`` parses each cell, as the
    row-by-row reader does, so both give the same numbers."""
    blank = np.fromiter((c is None for c in cells), dtype=bool, count=len(cells))
    if required and blank.any():
        raise _RowByRow
    try:
        values = np.fromiter(
            (np.nan if c is None else float(c) for c in cells), dtype=float, count=len(cells)
        )
    except ValueError:
        raise _RowByRow from None
    if not np.isfinite(values[~blank]).all():
        raise _RowByRow
    return values, blank


def _memo(cells: list[str | None], parse) -> list:
    """``parse`` of each distinct cell once (filters and epochs repeat down a column)."""
    known: dict[str | None, object] = {}
    return [known[c] if c in known else known.setdefault(c, parse(c)) for c in cells]


def _filters(rows: Sequence[TableRow], library) -> tuple[list[str], np.ndarray]:
    """(filter name, wavelength) of every row (``mono`` for a wavelength without a filter); a row with
    neither, or an unknown filter, is left to the row-by-row reader."""
    wavelength, no_wavelength = _numbers(_cells(rows, "wavelength_nm"))
    if not (wavelength[~no_wavelength] > 0).all():
        raise _RowByRow

    def resolve(text):
        if text is None:
            return None
        if not library.known(text):
            raise _RowByRow
        return canonical_filter_name(text), library.get(text).effective_wavelength_nm

    resolved = _memo(_cells(rows, "filter"), resolve)
    names, effective = [], np.empty(len(rows))
    for k, (found, missing) in enumerate(zip(resolved, no_wavelength, strict=True)):
        if found is None and missing:
            raise _RowByRow
        names.append("mono" if found is None else found[0])
        effective[k] = found[1] if found is not None else np.nan
    return names, np.where(no_wavelength, effective, wavelength)


def _or_none(values: np.ndarray, blank: np.ndarray) -> list[float | None]:
    return [None if b else v for v, b in zip(values.tolist(), blank.tolist(), strict=True)]


def _quiet(parse):
    """``parse`` with an InputError turned into :class:`_RowByRow` (the row-by-row reader reports it)."""

    def wrapped(text):
        try:
            return parse(text)
        except InputError:
            raise _RowByRow from None

    return wrapped


def _columnar_rows(rows: Sequence[TableRow], path: str, library, scale: float) -> list[MeasurementRow]:
    """The rows of a block read column by column with the checks of :func:`_row` (the same values);
    :class:`_RowByRow` when any row has a problem."""
    stars = _cells(rows, "star")
    if any(s is None or name_problem(s) is not None for s in stars):
        raise _RowByRow
    filter_names, wavelength = _filters(rows, library)
    p, _ = _numbers(_cells(rows, "p"), required=True)
    p_err, _ = _numbers(_cells(rows, "p_err"), required=True)
    pa, _ = _numbers(_cells(rows, "pa"), required=True)
    pa_err, pa_err_blank = _numbers(_cells(rows, "pa_err"))
    p, p_err = p * scale, p_err * scale
    ra, ra_blank = _numbers(_cells(rows, "ra"))
    dec, dec_blank = _numbers(_cells(rows, "dec"))
    located = ~ra_blank
    if (
        not (p >= 0).all()
        or (p > PERCENT_MAX).any()
        or not (p_err >= MIN_UNCERTAINTY_PCT).all()
        or (p_err >= MAX_UNCERTAINTY).any()
        or not (pa_err[~pa_err_blank] >= 0).all()
        or (pa_err[~pa_err_blank] >= MAX_UNCERTAINTY).any()
        or (ra_blank != dec_blank).any()
        or not ((ra[located] >= 0) & (ra[located] < 360) & (np.abs(dec[located]) <= 90)).all()
    ):
        raise _RowByRow
    pa_err = np.where(pa_err_blank, pa_error_from_p(p, p_err), pa_err)
    epochs = _memo(_cells(rows, "epoch"), _quiet(lambda t: parse_epoch(t, path, 0)))
    gaia = _memo(_cells(rows, "gaia_source_id"), _quiet(lambda t: parse_gaia_source_id(t, file=path, line=0)))
    bp_rp, v_mag = (_or_none(*_numbers(_cells(rows, c))) for c in ("bp_rp", "v"))
    columns = (
        _lines(rows),
        stars,
        _or_none(ra, ra_blank),
        _or_none(dec, dec_blank),
        filter_names,
        wavelength.tolist(),
        p.tolist(),
        p_err.tolist(),
        normalize_pa(pa).tolist(),
        pa_err.tolist(),
        _cells(rows, "reference"),
        epochs,
        gaia,
        bp_rp,
        v_mag,
    )
    return [MeasurementRow(*values) for values in zip(*columns, strict=True)]


def parse_rows(rows: Sequence[TableRow], path: str, library, scale: float) -> list[MeasurementRow]:
    """Validate rows (``scale``: percent per unit of the file's p): column by column, and row by row when
    any row has a problem so that the first one raises ``FILE:LINE: field: reason``."""
    try:
        return _columnar_rows(rows, path, library, scale)
    except _RowByRow:
        return [_row(row, path, library, scale) for row in rows]


def check_measurement_columns(columns: list[str], path: str) -> None:
    """The columns a measurement table must have."""
    require_columns(RawTable(path, columns, [], ""), ["star", "p", "p_err", "pa"])
    if "filter" not in columns and "wavelength_nm" not in columns:
        raise InputError("missing column filter (or wavelength_nm)", file=path, line=1)


def parse_measurement_rows(table: RawTable, library, *, p_unit: str | None = None) -> list[MeasurementRow]:
    """Validate every row; the first problem raises ``FILE:LINE: field: reason``.

    p and p_err are in percent unless ``p_unit`` says ``fraction``; a guessed percent that looks like
    fractions is refused (:mod:`polstd.io.polarization_units`).
    """
    check_measurement_columns(table.columns, table.path)
    scale, known = p_scale(None, p_unit, "percent")
    rows = parse_rows(table.rows, table.path, library, scale)
    if not known:
        check_guessed_unit(
            np.array([r.p for r in rows]), np.array([r.p_err for r in rows]), scale, file=table.path
        )
    return rows


@dataclass
class StreamedUnitCheck:
    """The guessed-unit check of :func:`parse_measurement_rows` over a file read in blocks: the largest p
    and p_err seen, checked once the last block is read."""

    scale: float
    known: bool
    p_max: float = 0.0
    p_err_max: float = 0.0

    def parse(
        self, rows: Sequence[TableRow] | PlainLines, path: str, library, columns: list[str] | None = None
    ) -> list[MeasurementRow]:
        """Validate a block (``columns``: the table's, for a block of :class:`PlainLines`)."""
        if isinstance(rows, PlainLines):
            assert columns is not None
            rows = plain_row_block(rows, columns, path) or line_by_line_block(rows, columns, path)
        return self.note(parse_rows(rows, path, library, self.scale))

    def note(self, parsed: list[MeasurementRow]) -> list[MeasurementRow]:
        """Count in a block validated elsewhere (:func:`parse_plain_lines`)."""
        if parsed:
            self.p_max = max(self.p_max, max(r.p for r in parsed))
            self.p_err_max = max(self.p_err_max, max(r.p_err for r in parsed))
        return parsed

    def finish(self, path: str) -> None:
        if not self.known:
            check_guessed_unit(np.array([self.p_max]), np.array([self.p_err_max]), self.scale, file=path)


def parse_plain_lines(
    block: PlainLines, columns: list[str], path: str, scale: float, library
) -> list[MeasurementRow] | None:
    """The validated rows of a block of plain lines (in a worker process: picklable in and out; any problem
    raises ``FILE:LINE: field: reason`` as :meth:`StreamedUnitCheck.parse` would); None when the lines must be
    read line by line (the caller's :meth:`StreamedUnitCheck.parse` does)."""
    rows = plain_row_block(block, columns, path)
    return None if rows is None else parse_rows(rows, path, library, scale)
