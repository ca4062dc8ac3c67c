"""Literature polarimetry catalogs as uniform star records (pure; vectorized over rows).

Each catalog is read into :class:`CatalogRecord` objects: the names, position
(ICRS deg), Gaia DR3 id, photometry and measurements (percent, degrees) of a
row, with the row's location (``FILE:LINE`` for text files, ``FILE:row N``
otherwise) for error messages.  Missing-value markers (``-``, blanks,
-99.9, -999.9) become None, never numbers.

Catalogs (``CATALOGS``):

* ``heiles2000`` — Heiles (2000, AJ 119, 923; VizieR II/226): one V-band
  (or near-V) value per star, identifiers HD, HIP, BD, CD, CPD.
* ``whittet1992`` — Whittet et al. (1992, ApJ 386, 562; VizieR J/ApJ/386/562):
  UBVRIJHK per star (see :mod:`polstd.catalog.whittet`).
* ``panopoulou2025`` — Panopoulou et al. (2025, ApJS 276, 15; VizieR
  J/ApJS/276/15): one measurement per row, with Gaia DR3 ids, filter and
  original reference.
* ``blinov2023`` — Blinov et al. (2023, A&A 677, A144; VizieR
  J/A+A/677/A144): the RoboPol standards (R band unless a band column says).
* ``table`` — any table with a column mapping.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from astropy import units as u
from astropy.table import Table

from polstd.catalog.identifiers import SuspectIdentifier, parse_gaia_source_id, survey_identifier
from polstd.catalog.sexagesimal import parse_angles
from polstd.catalog.whittet import MISSING, read_whittet1992
from polstd.errors import InputError
from polstd.io.polarization_units import (
    MIN_UNCERTAINTY_PCT,
    PERCENT_MAX,
    above_percent_max,
    check_guessed_unit,
    p_scale,
)
from polstd.io.text_tables import ecsv_data_lines, file_sha256, read_cells
from polstd.names import check_name
from polstd.polarimetry.stokes import normalize_pa

FIELDS = (
    "name",
    "ra",
    "dec",
    "p",
    "p_err",
    "pa",
    "pa_err",
    "band",
    "wavelength_nm",
    "reference",
    "gaia_source_id",
    "v_mag",
    "g_mag",
    "distance_pc",
    "spectral_type",
    "object_type",
)


def column_mapping(pairs: list[str] | None = None, toml_path: str | None = None) -> dict[str, str]:
    """The column mapping of a ``table`` catalog: ``FIELD=COLUMN`` pairs and/or a TOML file with a
    ``[columns]`` table (``field = "column"``).  Every field must be one of :data:`FIELDS`."""
    from polstd.io.text_files import read_toml

    mapping: dict[str, str] = {}
    if toml_path:
        document = read_toml(toml_path, "the column mapping")
        columns = document.get("columns", document)
        if not isinstance(columns, dict) or not all(isinstance(v, str) for v in columns.values()):
            raise InputError('expected a [columns] table of field = "column" pairs', file=toml_path)
        _known_fields(columns, file=toml_path)
        mapping.update(columns)
    for pair in pairs or []:
        field_name, sep, column = pair.partition("=")
        if not sep or not field_name.strip() or not column.strip():
            raise InputError(f"expected FIELD=COLUMN, got {pair!r}", field="map")
        _known_fields({field_name.strip(): column}, file=None)
        mapping[field_name.strip()] = column.strip()
    return mapping


def _known_fields(columns: dict, *, file: str | None) -> None:
    unknown = sorted(set(columns) - set(FIELDS))
    if unknown:
        raise InputError(
            f"unknown field(s) {', '.join(map(repr, unknown))}; the fields are {', '.join(FIELDS)}",
            file=file,
            field="map" if file is None else None,
        )


@dataclass(frozen=True)
class CatalogMeasurement:
    """One polarization value (percent, degrees) and the paper it comes from."""

    band: str
    p: float
    p_err: float | None
    pa: float
    pa_err: float | None
    reference: str
    wavelength_nm: float | None = None
    flags: str = ""


@dataclass
class CatalogRecord:
    """A catalog row (or star) with its measurements."""

    where: str
    names: list[str]
    ra: float
    dec: float
    gaia_source_id: int | None = None
    v_mag: float | None = None
    g_mag: float | None = None
    distance_pc: float | None = None
    spectral_type: str | None = None
    object_type: str | None = None
    measurements: list[CatalogMeasurement] = field(default_factory=list)
    #: The position's quantization (arcsec; None when unknown) and epoch (Julian year).
    position_precision_arcsec: float | None = None
    position_epoch: float | None = None
    #: Catalogue numbers that could not be read without guessing.
    suspect_identifiers: list[SuspectIdentifier] = field(default_factory=list)


@dataclass(frozen=True)
class RejectedRow:
    """A row that could not be read, and why."""

    where: str
    reason: str


@dataclass(frozen=True)
class CatalogSpec:
    """How to read one catalog.

    ``columns`` maps each field to the column names it may have (VizieR
    labels first); ``p_unit`` is used when a column has no unit.
    """

    key: str
    title: str
    reference: str
    bibcode: str
    vizier: str
    columns: dict[str, tuple[str, ...]]
    default_band: str = "V"
    p_unit: str = "percent"
    #: The VizieR table that holds the catalog (None: the catalog's largest table).
    vizier_table: str | None = None


COMMON_COLUMNS = {
    "name": ("Name", "Star", "ID", "Object", "name", "star"),
    "ra": ("RAJ2000", "RA_ICRS", "_RA", "RAdeg", "ra", "RA"),
    "dec": ("DEJ2000", "DE_ICRS", "_DE", "DEdeg", "dec", "Dec", "DE"),
    "p": ("Pol", "P", "PD", "p", "pol"),
    "p_err": ("e_Pol", "e_P", "e_PD", "p_err", "e_pol"),
    "pa": ("PA", "EVPA", "theta", "pa", "Theta"),
    "pa_err": ("e_PA", "e_EVPA", "e_theta", "pa_err"),
    "band": ("Filter", "Band", "Filt", "filter", "band"),
    "wavelength_nm": ("lambda", "Wave", "lam", "wavelength_nm"),
    "reference": ("Ref", "r_Pol", "Bibcode", "BibCode", "ref", "reference"),
    "gaia_source_id": ("GaiaDR3", "Gaia", "DR3Name", "Source", "source_id", "gaia_source_id"),
    "v_mag": ("Vmag", "V", "v_mag"),
    "g_mag": ("Gmag", "G", "g_mag"),
    "distance_pc": ("Dist", "dist", "distance_pc"),
    "spectral_type": ("SpType", "sptype", "spectral_type"),
    "object_type": ("otype", "OType", "object_type"),
}

CATALOGS: dict[str, CatalogSpec] = {
    "heiles2000": CatalogSpec(
        "heiles2000",
        "Heiles 2000",
        "Heiles C. 2000, AJ 119, 923",
        "2000AJ....119..923H",
        "II/226",
        COMMON_COLUMNS,
    ),
    "whittet1992": CatalogSpec(
        "whittet1992",
        "Whittet et al. 1992",
        "Whittet D.C.B. et al. 1992, ApJ 386, 562",
        "1992ApJ...386..562W",
        "J/ApJ/386/562",
        COMMON_COLUMNS,
    ),
    "panopoulou2025": CatalogSpec(
        "panopoulou2025",
        "Panopoulou et al. 2025",
        "Panopoulou G.V. et al. 2025, ApJS 276, 15",
        "2025ApJS..276...15P",
        "J/ApJS/276/15",
        COMMON_COLUMNS,
        default_band="V",
        p_unit="fraction",
    ),
    "blinov2023": CatalogSpec(
        "blinov2023",
        "Blinov et al. 2023",
        "Blinov D. et al. 2023, A&A 677, A144",
        "2023A&A...677A.144B",
        "J/A+A/677/A144",
        COMMON_COLUMNS,
        default_band="R",
        vizier_table="table2",
    ),
    "table": CatalogSpec("table", "user table", "", "", "", COMMON_COLUMNS),
}


def catalog_spec(name: str) -> CatalogSpec:
    """The spec of a catalog name, or InputError listing the known ones."""
    key = name.strip().lower()
    if key not in CATALOGS:
        raise InputError(f"unknown catalog {name!r}: choose one of {', '.join(CATALOGS)}", field="NAME")
    return CATALOGS[key]


# ---- helpers ------------------------------------------------------------------------------------------------


#: Cells that say "no value" (compared after stripping; the case of the words does not matter).
_NO_VALUE = frozenset(MISSING)
_NO_VALUE_WORDS = frozenset({"nan", "--", "none"})


def _text(value) -> str | None:
    if value is None or value is np.ma.masked:  # most cells of a catalog's optional columns
        return None
    text = str(value).strip()
    return None if text in _NO_VALUE or text.lower() in _NO_VALUE_WORDS else text


#: Files read as CSV proper (with each row's physical line); the others through astropy (ECSV keeps its
#: units and types that way, its lines found by the CSV reader).
TEXT_SUFFIXES = (".csv", ".txt", "")


def read_any_table(path: str | Path) -> tuple[Table, list[str]]:
    """An astropy Table from CSV, ECSV, TSV, FITS or VOTable, and where each row is: ``FILE:LINE`` for a text
    table (its physical line), ``FILE:row N`` otherwise."""
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.exists():
        raise InputError("no such file", file=str(path))
    if suffix in TEXT_SUFFIXES:
        columns, numbered = read_cells(path)
        table = Table(
            [typed_column(column) for column in zip(*(row for _, row in numbered), strict=True)],
            names=columns,
        )
        return table, [f"{path}:{line}" for line, _ in numbered]
    formats = {
        ".ecsv": "ascii.ecsv",
        ".fits": "fits",
        ".fit": "fits",
        ".vot": "votable",
        ".xml": "votable",
        ".votable": "votable",
        ".tsv": "ascii.tab",
    }
    try:
        table = Table.read(path, format=formats.get(suffix, "ascii.csv"))
    except Exception as exc:  # astropy raises many exception types for malformed files
        raise InputError(f"cannot read the table: {exc}", file=str(path)) from None
    if len(table) == 0:
        raise InputError("has no data rows", file=str(path))
    if suffix == ".ecsv":
        return table, [f"{path}:{line}" for line in ecsv_data_lines(path, len(table))]
    return table, [f"{path}:row {i + 1}" for i in range(len(table))]


def typed_column(cells: tuple[str | None, ...]) -> np.ma.MaskedArray:
    """A column of text cells as integers, else floats, else text (astropy's order); blank cells masked."""
    stripped = [(c or "").strip() for c in cells]
    mask = np.array([not c for c in stripped], dtype=bool)
    present = [c for c in stripped if c]
    for kind in (int, float):
        try:
            values = [kind(c) for c in present]
        except ValueError:
            continue
        out = np.ma.masked_all(len(cells), dtype=kind)
        out[~mask] = values
        return out
    return np.ma.masked_array([c if c is not None else "" for c in cells], mask=mask, dtype=str)


def _column(table: Table, candidates: tuple[str, ...], mapping: dict[str, str], field_name: str):
    if field_name in mapping:
        name = mapping[field_name]
        if name not in table.colnames:
            raise InputError(
                f"the mapping names column {name!r} for {field_name}, which the table does not have "
                f"(columns: {', '.join(table.colnames)})",
                field=field_name,
            )
        return table[name]
    lower = {c.lower(): c for c in table.colnames}
    for candidate in candidates:
        if candidate in table.colnames:
            return table[candidate]
        if candidate.lower() in lower:
            return table[lower[candidate.lower()]]
    return None


def _floats(column, n: int) -> np.ndarray:
    """Column as floats with NaN for missing markers; non-numbers stay NaN and are reported by the caller."""
    if column is None:
        return np.full(n, np.nan)
    out = np.full(n, np.nan)
    mask = np.ma.getmaskarray(column)
    numeric = column.dtype.kind in "fiu"
    data = np.ma.filled(np.ma.asarray(column).astype(float), np.nan) if numeric else np.asarray(column)
    if data.dtype.kind in "fiu":
        out = data.astype(float)
        out[mask] = np.nan
        out[np.isin(out, (-99.9, -999.9))] = np.nan
        return out
    for i, value in enumerate(data):
        text = None if mask[i] else _text(value)
        if text is not None:
            try:
                out[i] = float(text)
            except ValueError:
                out[i] = np.inf  # marks "present but not a number"
    return out


def sexagesimal_step_arcsec(values, unit) -> np.ndarray:
    """The quantization of sexagesimal positions (arcsec): one unit of the last digit written, in angle
    (RA in seconds of time, × 15; multiply by cos δ for the distance on the sky); NaN where unknown."""
    scale = 15.0 if unit == u.hourangle else 1.0
    out = np.full(len(values), np.nan)
    for i, value in enumerate(python_cells(values) or []):
        text = _text(value)
        if text is None:
            continue
        parts = text.replace(":", " ").split()
        last = parts[-1]
        decimals = len(last.split(".")[1]) if "." in last else 0
        out[i] = scale * 60.0 ** (3 - len(parts)) * 10.0**-decimals
    return out


def sexagesimal_degrees(values, unit) -> np.ndarray:
    """Angles from a column of sexagesimal strings or numbers (:func:`polstd.catalog.sexagesimal.parse_angles`);
    NaN where unparseable.

    Parameters
    ----------
    values
        The column's cells.
    unit
        ``u.hourangle`` (RA) or ``u.deg``.

    Returns
    -------
    numpy.ndarray
        Degrees.
    """
    return parse_angles([_text(value) for value in python_cells(values) or []], unit)


# ---- readers ------------------------------------------------------------------------------------------------


@dataclass
class _RowValues:
    """A catalog table's numbers (NaN where missing, inf where not a number) and each row's first problem."""

    ra: np.ndarray
    dec: np.ndarray
    p: np.ndarray
    p_err: np.ndarray
    pa: np.ndarray
    pa_err: np.ndarray
    reasons: list[str | None]

    def reject(self, mask, reason: str) -> None:
        for i in np.flatnonzero(mask):
            if self.reasons[i] is None:
                self.reasons[i] = reason


def _table_columns(table: Table, spec: CatalogSpec, mapping: dict[str, str], path: str) -> dict:
    cols = {f: _column(table, spec.columns.get(f, ()), mapping, f) for f in FIELDS}
    for required in ("ra", "dec", "p", "pa"):
        if cols[required] is None:
            raise InputError(
                f"no column for {required} (tried {', '.join(spec.columns[required])}; map it with "
                f"--map {required}=COLUMN)",
                file=path,
            )
    return cols


def _row_values(cols: dict, n: int, scale: float) -> _RowValues:
    """The positions and polarimetry of every row, with the reasons that make rows bad."""
    ra_col, dec_col = cols["ra"], cols["dec"]
    if ra_col.dtype.kind in "fiu":
        ra, dec = _floats(ra_col, n), _floats(dec_col, n)
    else:  # sexagesimal text: RA in hours
        ra, dec = sexagesimal_degrees(ra_col, u.hourangle), sexagesimal_degrees(dec_col, u.deg)
    values = _RowValues(
        ra,
        dec,
        _floats(cols["p"], n) * scale,
        _floats(cols["p_err"], n) * scale,
        _floats(cols["pa"], n),
        _floats(cols["pa_err"], n),
        [None] * n,
    )
    values.reject(~np.isfinite(ra) | ~np.isfinite(dec), "ra/dec: unparseable or missing coordinates")
    values.reject((ra < 0) | (ra >= 360) | (dec < -90) | (dec > 90), "ra/dec: coordinates out of range")
    values.reject(np.isinf(values.p) | np.isnan(values.p), "p: missing or not a number")
    values.reject(values.p < 0, "p: negative polarization")
    values.reject(above_percent_max(values.p), f"p: above {PERCENT_MAX:g} %")
    values.reject(np.isinf(values.p_err) | (values.p_err < 0), "p_err: negative or not a number")
    values.reject(~np.isfinite(values.pa), "pa: missing or not a number")
    values.reject(np.isinf(values.pa_err), "pa_err: not a number")
    return values


def _raise_first(reasons: list[str | None], where: list[str]) -> None:
    """InputError ``FILE:LINE: field: reason`` for the first bad row."""
    for i, reason in enumerate(reasons):
        if reason is not None:
            field_name, message = reason.split(": ", 1)
            file, line = split_where(where[i])
            raise InputError(message, file=file, line=line, field=field_name)


def split_where(where: str) -> tuple[str, int | None]:
    """``FILE:LINE`` as (file, line); a place without a line number (``FILE:row 3``) as (place, None)."""
    location, _, line = where.rpartition(":")
    return (location, int(line)) if line.isdigit() else (where, None)


def _gaia_id(column, i: int, *, file: str, line: int | None) -> int | None:
    if column is None:
        return None
    return parse_gaia_source_id(_text(column[i]), file=file, line=line)


def _cell(column, i: int) -> str | None:
    return _text(column[i]) if column is not None else None


def python_cells(column) -> list | None:
    """A column as a list of Python values, None where masked: indexing a masked column row by row costs a
    masked-array view per cell (seconds for a catalog); a list costs nothing."""
    if column is None:
        return None
    data = np.ma.getdata(column).tolist()
    mask = np.ma.getmaskarray(column).tolist()
    return [None if masked else value for value, masked in zip(data, mask, strict=True)]


def _finite_cells(values: np.ndarray) -> list[float | None]:
    """A float column as Python floats, None where not finite."""
    return [x if math.isfinite(x) else None for x in np.asarray(values, dtype=float).tolist()]


@dataclass(frozen=True)
class _RowNumbers:
    """A table's numbers as Python lists (per-row numpy indexing and scalar ufuncs cost more than the
    reading): the position, p and σp (NaN kept: the error flags read it), the PA folded into [0, 180) and
    the optional numbers (None where missing)."""

    ra: list[float]
    dec: list[float]
    p: list[float]
    p_err: list[float]
    pa: list[float]
    optional: dict[str, list[float | None]]

    @classmethod
    def of(cls, values: _RowValues, extra: dict[str, np.ndarray]) -> _RowNumbers:
        optional = {"pa_err": _finite_cells(values.pa_err)} | {f: _finite_cells(a) for f, a in extra.items()}
        return cls(
            values.ra.tolist(),
            values.dec.tolist(),
            values.p.tolist(),
            values.p_err.tolist(),
            normalize_pa(values.pa).tolist(),
            optional,
        )


def _record(i: int, cols: dict, numbers: _RowNumbers, *, spec: CatalogSpec, where: str) -> CatalogRecord:
    file, line = split_where(where)
    gaia_id = _gaia_id(cols["gaia_source_id"], i, file=file, line=line)
    names = [check_name(n, file=file, line=line) for n in [_cell(cols["name"], i)] if n]
    if gaia_id is not None:
        names.append(f"Gaia DR3 {gaia_id}")

    p_err = numbers.p_err[i]
    error = p_err if math.isfinite(p_err) and p_err >= MIN_UNCERTAINTY_PCT else None
    flags = "" if error is not None else ("zero_error" if 0 <= p_err < MIN_UNCERTAINTY_PCT else "no_error")
    reference = _cell(cols["reference"], i) or spec.bibcode or spec.title
    optional = numbers.optional
    measurement = CatalogMeasurement(
        _cell(cols["band"], i) or spec.default_band,
        numbers.p[i],
        error,
        numbers.pa[i],
        optional["pa_err"][i],
        reference,
        optional["wavelength_nm"][i],
        flags,
    )
    return CatalogRecord(
        where=where,
        names=names,
        ra=numbers.ra[i],
        dec=numbers.dec[i],
        gaia_source_id=gaia_id,
        v_mag=optional["v_mag"][i],
        g_mag=optional["g_mag"][i],
        distance_pc=optional["distance_pc"][i],
        spectral_type=_cell(cols["spectral_type"], i),
        object_type=_cell(cols["object_type"], i),
        measurements=[measurement],
    )


def records_from_table(
    table: Table,
    spec: CatalogSpec,
    path: str,
    where: list[str],
    *,
    mapping: dict[str, str] | None = None,
    p_unit: str | None = None,
    skip_bad: bool = False,
    named: bool = True,
) -> tuple[list[CatalogRecord], list[RejectedRow]]:
    """Records of a catalog table (one per row); bad rows raise, or are returned as rejected with ``skip_bad``.

    ``named``: every row must have a name or a Gaia DR3 id (False for a reader that names the rows itself)."""
    n = len(table)
    cols = _table_columns(table, spec, mapping or {}, path)
    if named and cols["name"] is None and cols["gaia_source_id"] is None:
        raise InputError(
            f"no column for name (tried {', '.join(spec.columns.get('name', ()))}) nor gaia_source_id: "
            f"a star needs a name; map it with --map name=COLUMN",
            file=path,
        )
    scale, known = p_scale(getattr(cols["p"], "unit", None), p_unit, spec.p_unit)
    if not known:
        check_guessed_unit(_floats(cols["p"], n), _floats(cols["p_err"], n), scale, file=path)
    values = _row_values(cols, n, scale)
    if not skip_bad:
        _raise_first(values.reasons, where)
    extra = {f: _floats(cols[f], n) for f in ("v_mag", "g_mag", "distance_pc", "wavelength_nm")}
    text_fields = ("name", "gaia_source_id", "reference", "band", "spectral_type", "object_type")
    cols = {**cols, **{f: python_cells(cols[f]) for f in text_fields}}
    numbers = _RowNumbers.of(values, extra)
    records, rejected = [], []
    for i in range(n):
        reason = values.reasons[i]
        if reason is not None:
            rejected.append(RejectedRow(where[i], reason))
        else:
            record = _record(i, cols, numbers, spec=spec, where=where[i])
            if named and not record.names:
                file, line = split_where(where[i])
                raise InputError(
                    "missing star name (and no gaia_source_id)", file=file, line=line, field="name"
                )
            records.append(record)
    return records, rejected


#: Heiles (2000) positions are J2000 with RA to 1 s of time; the epoch of the compiled positions is taken as
#: J2000.0 (the catalogs it compiles do not state one).
HEILES_EPOCH = 2000.0
HEILES_IDENTIFIER_COLUMNS = ("HD", "HIP", "BD", "CD", "CPD")


def _heiles_identifiers(table: Table) -> list[dict[int, tuple]]:
    """Per identifier column (HD, HIP, BD, CD, CPD, in that order): row → (name, suspect) of its filled
    cells (most cells are empty: read column by column, the empty ones cost nothing)."""
    out = []
    for prefix in HEILES_IDENTIFIER_COLUMNS:
        if prefix in table.colnames:
            texts = [_text(cell) for cell in python_cells(table[prefix]) or []]
            out.append({i: survey_identifier(prefix, t) for i, t in enumerate(texts) if t is not None})
    return out


def _heiles_names(identifiers: list[dict[int, tuple]], i: int, record: CatalogRecord) -> None:
    """The identifiers of a Heiles row; unreadable numbers are kept as suspects."""
    names = []
    for column in identifiers:
        name, suspect = column.get(i, (None, None))
        if name:
            names.append(name)
        if suspect:
            record.suspect_identifiers.append(suspect)
    record.names = names or [f"Heiles2000 {record.ra:.4f}{record.dec:+.4f}"]


def _flag_measurements(record: CatalogRecord, flag: str) -> None:
    record.measurements = [
        CatalogMeasurement(
            m.band,
            m.p,
            m.p_err,
            m.pa,
            m.pa_err,
            m.reference,
            m.wavelength_nm,
            ",".join(f for f in (m.flags, flag) if f),
        )
        for m in record.measurements
    ]


def heiles_records(
    table: Table, path: str, where: list[str], *, skip_bad: bool = False
) -> tuple[list[CatalogRecord], list[RejectedRow]]:
    """Heiles (2000) records from its table, in the CSV layout of ../shared/data (sexagesimal J2000) or as
    VizieR II/226 delivers it (degrees): identifiers and the double-star flag come from Heiles' own columns."""
    spec = CATALOGS["heiles2000"]
    steps = None
    if "RA (J2000)" in table.colnames:
        table = table.copy()
        table["RAJ2000"] = sexagesimal_degrees(table["RA (J2000)"], u.hourangle)
        table["DEJ2000"] = sexagesimal_degrees(table["Dec (J2000)"], u.deg)
        steps = (
            sexagesimal_step_arcsec(table["RA (J2000)"], u.hourangle),
            sexagesimal_step_arcsec(table["Dec (J2000)"], u.deg),
        )
    records, rejected = records_from_table(table, spec, path, where, skip_bad=skip_bad, named=False)
    rejected_at = {r.where for r in rejected}
    good = [i for i in range(len(table)) if where[i] not in rejected_at]
    identifiers = _heiles_identifiers(table)
    doubles = python_cells(table["WDSC"]) if "WDSC" in table.colnames else None
    for record, i in zip(records, good, strict=True):
        _heiles_names(identifiers, i, record)
        if record.suspect_identifiers:
            _flag_measurements(record, "suspect_identifier")
        if doubles is not None and str(doubles[i]).strip().lower() == "yes":
            _flag_measurements(record, "double")
        record.position_epoch = HEILES_EPOCH
        if steps is not None:
            record.position_precision_arcsec = float(
                np.hypot(steps[0][i] * np.cos(np.deg2rad(record.dec)), steps[1][i])
            )
    return records, rejected


def read_heiles2000(
    path: str | Path, skip_bad: bool = False
) -> tuple[list[CatalogRecord], list[RejectedRow]]:
    """Heiles (2000) from a file (see :func:`heiles_records`)."""
    table, where = read_any_table(path)
    return heiles_records(table, str(path), where, skip_bad=skip_bad)


def read_whittet1992_records(path: str | Path) -> tuple[list[CatalogRecord], list[RejectedRow]]:
    """Whittet et al. (1992) in the CSV layout of ../shared/data: UBVRIJHK measurements per star."""
    spec = CATALOGS["whittet1992"]
    records = []
    for star in read_whittet1992(path):
        reference = f"{spec.bibcode}:ref{star.reference}" if star.reference else spec.bibcode
        measurements = [
            CatalogMeasurement(b.band, b.p, b.p_err, float(normalize_pa(b.pa)), b.pa_err, reference)
            for b in star.bands
            if b.pa is not None
        ]
        records.append(
            CatalogRecord(
                f"{path}:{star.line}",
                [star.name],
                star.ra_deg,
                star.dec_deg,
                spectral_type=star.spectral_type,
                measurements=measurements,
            )
        )
    return records, []


def load_catalog(
    name: str,
    path: str | None,
    vizier: bool,
    *,
    skip_bad: bool,
    mapping: dict[str, str] | None,
    p_unit: str | None,
) -> tuple[list[CatalogRecord], list[RejectedRow], str, str]:
    """Records of a catalog from a file or VizieR; returns (records, rejected, label, sha256)."""
    spec = catalog_spec(name)
    if vizier:
        if spec.key == "table":
            raise InputError("VizieR needs a named catalog, not 'table'", field="vizier")
        from polstd.catalog.vizier import fetch_vizier_table

        table, raw = fetch_vizier_table(spec.vizier, spec.vizier_table)
        label = f"vizier:{spec.vizier}" + (f"/{spec.vizier_table}" if spec.vizier_table else "")
        where = [f"{label}:row {i + 1}" for i in range(len(table))]
        if spec.key == "heiles2000":  # the same reader as the file
            records, rejected = heiles_records(table, label, where, skip_bad=skip_bad)
        else:
            records, rejected = records_from_table(
                table, spec, label, where, mapping=mapping, p_unit=p_unit, skip_bad=skip_bad
            )
        return records, rejected, label, hashlib.sha256(raw).hexdigest()
    if path is None:
        raise InputError(f"give the catalog FILE or fetch it from VizieR ({spec.vizier})", field="path")
    if spec.key == "heiles2000":
        records, rejected = read_heiles2000(path, skip_bad=skip_bad)
    elif spec.key == "whittet1992" and Path(path).suffix.lower() == ".csv":
        records, rejected = read_whittet1992_records(path)
    else:
        table, where = read_any_table(path)
        records, rejected = records_from_table(
            table,
            spec,
            str(path),
            where,
            mapping=mapping,
            p_unit=p_unit,
            skip_bad=skip_bad,
        )
    return records, rejected, str(path), file_sha256(path)
