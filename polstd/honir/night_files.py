"""A HONIR night's files: validating them and reducing them to sets (pure; no database).

A file (CSV or ECSV, case-insensitive columns, ``#`` comments) is either

* photometry, one row per frame and star: ``object, date_obs, band, set,
  hwp_deg, flux_o, flux_o_err, flux_e, flux_e_err`` [``ra, dec, exptime,
  rotator_deg``], reduced with the ratio method and the HONIR constants; or
* reduced, one row per set: ``object, date_obs, band, set, q, q_err, u,
  u_err`` (percent, already instrument-calibrated) [``ra, dec``].

A directory is every ``*.csv``/``*.ecsv`` file in it, as one night.  Every bad
frame or row raises ``FILE:LINE: field: reason``.  See
:mod:`polstd.honir.reduction` for the reduction.
"""

from __future__ import annotations

import datetime as dt
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from polstd.catalog.identifiers import normalize_identifier
from polstd.catalog.measurement_files import parse_coordinates
from polstd.errors import InputError
from polstd.honir.reduction import (
    HONIR_BANDS,
    HWP_ANGLES,
    InstrumentConstants,
    apply_constants,
    combine_sets,
    night_date,
    ratio_stokes,
)
from polstd.io.polarization_units import PERCENT_MAX, check_uncertainty
from polstd.io.text_tables import RawTable, parse_float, read_table
from polstd.polarimetry.stokes import p_pa_from_qu, pa_error_from_p
from polstd.times import parse_utc

PHOTOMETRY_COLUMNS = [
    "object",
    "date_obs",
    "band",
    "set",
    "hwp_deg",
    "flux_o",
    "flux_o_err",
    "flux_e",
    "flux_e_err",
]
REDUCED_COLUMNS = ["object", "date_obs", "band", "set", "q", "q_err", "u", "u_err"]
INSTRUMENT, TELESCOPE, SITE = "HONIR", "Kanata 1.5-m", "Higashi-Hiroshima Observatory"
REDUCED_CONSTANTS = "reduced-input"
#: The files of a night folder that are read (and the only uploads the service accepts).
TABLE_SUFFIXES = (".csv", ".ecsv")


@dataclass
class SetValue:
    """One reduced set (percent), before combination."""

    file: str
    line: int
    object: str
    band: str
    set_number: int
    epoch: dt.datetime
    ra: float | None
    dec: float | None
    q: float
    u: float
    q_err: float
    u_err: float
    constants_version: str


@dataclass
class CombinedRow:
    """A star's combined value in one band, for the report."""

    star: str
    band: str
    n_sets: int
    q: float
    u: float
    q_err: float
    u_err: float
    p: float
    p_debiased: float
    pa: float
    pa_err: float
    error_from: str
    outlier_sets: list[int]


#: The largest integer a cell may hold: a 32-bit signed integer, what both backends store in an INTEGER
#: column (SQLite took 2³¹ and PostgreSQL refused it with a traceback).
MAX_INTEGER_CELL = 2**31 - 1


def _int_cell(row, column: str, path: str) -> int:
    value = parse_float(row, column, path, required=True)
    if not math.isfinite(value) or value != int(value):
        raise InputError(f"not an integer: {row.get(column)!r}", file=path, line=row.line, field=column)
    if not 1 <= value <= MAX_INTEGER_CELL:
        raise InputError(
            f"must be from 1 to {MAX_INTEGER_CELL:,}, got {row.get(column)}",
            file=path,
            line=row.line,
            field=column,
        )
    return int(value)


def _band(row, path: str) -> str:
    band = (row.get("band") or "").upper()
    if band not in HONIR_BANDS:
        raise InputError(
            f"unknown band {row.get('band')!r}: HONIR bands are {', '.join(HONIR_BANDS)}",
            file=path,
            line=row.line,
            field="band",
        )
    return band


def _object(row, path: str) -> str:
    name = row.get("object")
    if name is None:
        raise InputError("missing object name", file=path, line=row.line, field="object")
    return name


def _date(row, path: str) -> dt.datetime:
    text = row.get("date_obs")
    if text is None:
        raise InputError("missing date", file=path, line=row.line, field="date_obs")
    return parse_utc(text, field="date_obs", file=path, line=row.line)


def reduce_photometry(table: RawTable, constants: dict[str, InstrumentConstants]) -> list[SetValue]:
    """Validate frames, group them into sets, apply the ratio method and the constants."""
    path = table.path
    frames: dict[tuple[str, str, int], dict[float, tuple]] = defaultdict(dict)
    first_line: dict[tuple[str, str, int], int] = {}
    for row in table.rows:
        name, band = _object(row, path), _band(row, path)
        set_number = _int_cell(row, "set", path)
        hwp = parse_float(row, "hwp_deg", path, required=True)
        angle = next((a for a in HWP_ANGLES if abs(hwp - a) < 1e-6), None)
        if angle is None:
            raise InputError(
                f"HWP angle {hwp:g} is not one of 0, 45, 22.5, 67.5",
                file=path,
                line=row.line,
                field="hwp_deg",
            )
        fluxes = [
            parse_float(row, c, path, required=True, positive=True)
            for c in ("flux_o", "flux_o_err", "flux_e", "flux_e_err")
        ]
        when = _date(row, path)
        ra, dec = parse_coordinates(row, path)
        rotator = parse_float(row, "rotator_deg", path)
        key = (normalize_identifier(name), band, set_number)
        if angle in frames[key]:
            raise InputError(
                f"duplicated frame: {name} {band} set {set_number} HWP {angle:g}° already on line "
                f"{frames[key][angle][-1]}",
                file=path,
                line=row.line,
                field="hwp_deg",
            )
        first_line.setdefault(key, row.line)
        frames[key][angle] = (name, fluxes, when, ra, dec, rotator, row.line)
    sets = []
    for key, by_angle in frames.items():
        missing = [a for a in HWP_ANGLES if a not in by_angle]
        if missing:
            any_frame = next(iter(by_angle.values()))
            raise InputError(
                f"set {key[2]} of {any_frame[0]} in {key[1]} lacks HWP angle(s) "
                f"{', '.join(f'{a:g}' for a in missing)}° (a set needs all four)",
                file=path,
                line=first_line[key],
                field="hwp_deg",
            )
        ordered = [by_angle[a] for a in HWP_ANGLES]
        flux = np.array([f[1] for f in ordered])  # (4, [o, o_err, e, e_err])
        with np.errstate(all="ignore"):  # absurd fluxes overflow: check_stokes below names the set
            q, u, q_err, u_err = ratio_stokes(
                flux[None, :, 0], flux[None, :, 2], flux[None, :, 1], flux[None, :, 3]
            )
        rotators = [f[5] for f in ordered if f[5] is not None]
        rotator = float(np.mean(rotators)) if rotators else None
        band_constants = constants.get(key[1], InstrumentConstants.identity(key[1]))
        q, u, q_err, u_err = apply_constants(q, u, q_err, u_err, band_constants, rotator_deg=rotator)
        check_stokes(q[0], u[0], q_err[0], u_err[0], file=path, line=first_line[key], field="flux")
        times = [f[2] for f in ordered]
        epoch = min(times) + (max(times) - min(times)) / 2
        positions = [(f[3], f[4]) for f in ordered if f[3] is not None]
        ra, dec = positions[0] if positions else (None, None)
        sets.append(
            SetValue(
                path,
                first_line[key],
                ordered[0][0],
                key[1],
                key[2],
                epoch,
                ra,
                dec,
                float(q[0]),
                float(u[0]),
                float(q_err[0]),
                float(u_err[0]),
                band_constants.version,
            )
        )
    return sets


def check_stokes(q, u, q_err, u_err, *, file: str, line: int | None, field: str) -> None:
    """Refuse a set whose q, u (percent) or their errors are not finite, or beyond 100 %: fluxes of 1e308 or
    1e-308, or an efficiency of 1e-300, give numbers no polarimeter measures, and must not be stored."""
    values = np.array([q, u, q_err, u_err], dtype=float)
    if not np.all(np.isfinite(values)):
        raise InputError(
            "gives a non-finite q, u or error (check the fluxes and the constants' efficiency)",
            file=file,
            line=line,
            field=field,
        )
    p = float(np.hypot(values[0], values[1]))
    if not p < PERCENT_MAX or not (min(values[2:]) > 0 and max(values[2:]) <= PERCENT_MAX):
        raise InputError(
            f"gives p = {p:.6g} % (q = {values[0]:.3g} %, u = {values[1]:.3g} %, errors {values[2]:.3g}, "
            f"{values[3]:.3g} %): no star is {PERCENT_MAX:g} % polarized (check the fluxes)",
            file=file,
            line=line,
            field=field,
        )
    check_uncertainty(float(min(values[2:])), file=file, line=line, field=field)


def read_reduced(table: RawTable) -> list[SetValue]:
    """Validate reduced rows (one per set, already instrument-calibrated)."""
    path = table.path
    seen: dict[tuple[str, str, int], int] = {}
    sets = []
    for row in table.rows:
        name, band = _object(row, path), _band(row, path)
        set_number = _int_cell(row, "set", path)
        key = (normalize_identifier(name), band, set_number)
        if key in seen:
            raise InputError(
                f"duplicated set: {name} {band} set {set_number} already on line {seen[key]}",
                file=path,
                line=row.line,
                field="set",
            )
        seen[key] = row.line
        q, u = parse_float(row, "q", path, required=True), parse_float(row, "u", path, required=True)
        q_err = parse_float(row, "q_err", path, required=True, positive=True)
        u_err = parse_float(row, "u_err", path, required=True, positive=True)
        check_uncertainty(q_err, file=path, line=row.line, field="q_err")
        check_uncertainty(u_err, file=path, line=row.line, field="u_err")
        ra, dec = parse_coordinates(row, path)
        check_stokes(q, u, q_err, u_err, file=path, line=row.line, field="q")
        sets.append(
            SetValue(
                path,
                row.line,
                name,
                band,
                set_number,
                _date(row, path),
                ra,
                dec,
                q,
                u,
                q_err,
                u_err,
                REDUCED_CONSTANTS,
            )
        )
    return sets


def night_files(path: str | Path) -> list[Path]:
    """The file, or the CSV/ECSV files of a directory (sorted)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in TABLE_SUFFIXES and p.is_file())
        if not files:
            raise InputError("no .csv or .ecsv files in the night directory", file=str(path))
        return files
    if not path.exists():
        raise InputError("no such file or directory", file=str(path))
    return [path]


@dataclass(frozen=True)
class NightFiles:
    """A night's files read and reduced: the sets, the night's date and the files' contents."""

    path: str
    tables: tuple[RawTable, ...]
    sets: tuple[SetValue, ...]
    date: dt.date

    @property
    def hashes(self) -> set[str]:
        return {t.sha256 for t in self.tables}


def _sets_of(table: RawTable, constants: dict[str, InstrumentConstants]) -> list[SetValue]:
    columns = set(table.columns)
    if set(PHOTOMETRY_COLUMNS) <= columns:
        return reduce_photometry(table, constants)
    if set(REDUCED_COLUMNS) <= columns:
        return read_reduced(table)
    missing_phot = [c for c in PHOTOMETRY_COLUMNS if c not in columns]
    missing_red = [c for c in REDUCED_COLUMNS if c not in columns]
    raise InputError(
        f"neither HONIR photometry (missing {', '.join(missing_phot)}) nor reduced q/u "
        f"(missing {', '.join(missing_red)})",
        file=table.path,
        line=1,
    )


def read_night(path: str | Path, constants: dict[str, InstrumentConstants]) -> NightFiles:
    """Every file of a night (a file or a directory), validated and reduced; one night only."""
    tables = [read_table(file) for file in night_files(path)]
    sets = [s for table in tables for s in _sets_of(table, constants)]
    if not sets:
        raise InputError("no observations in the night", file=str(path))
    dates = {night_date(s.epoch) for s in sets}
    if len(dates) > 1:
        raise InputError(
            f"the files span several nights ({', '.join(sorted(map(str, dates)))}); ingest each "
            f"night separately",
            file=str(path),
        )
    return NightFiles(str(path), tuple(tables), tuple(sets), dates.pop())


def _set_row(s: SetValue, outlier: bool, filter_name: str, wavelength: float) -> dict:
    p, pa = p_pa_from_qu(s.q, s.u)
    p_err = max(s.q_err, s.u_err)
    return {
        "filter_name": filter_name,
        "wavelength_nm": wavelength,
        "q": s.q,
        "u": s.u,
        "q_err": s.q_err,
        "u_err": s.u_err,
        "p": float(p),
        "p_err": p_err,
        "pa": float(pa),
        "pa_err": float(pa_error_from_p(p, p_err)),
        "epoch": s.epoch,
        "set_number": s.set_number,
        "kind": "set",
        "constants_version": s.constants_version,
        "flags": "outlier" if outlier else "",
    }


def combine_star_band(
    members: list[SetValue], filter_name: str, wavelength: float
) -> tuple[list[dict], CombinedRow]:
    """The sets of one star and band combined: the measurement rows (each set, then the combination; no star
    or source ids) and the report's row."""
    members = sorted(members, key=lambda s: s.set_number)
    combined = combine_sets(
        [s.q for s in members], [s.u for s in members], [s.q_err for s in members], [s.u_err for s in members]
    )
    rows = [
        _set_row(s, index in combined.outliers, filter_name, wavelength) for index, s in enumerate(members)
    ]
    epochs = [s.epoch for s in members]
    flags = [f"error={combined.error_from}"]
    if combined.outliers:
        flags.append("outlier_sets=" + "/".join(str(members[i].set_number) for i in combined.outliers))
    rows.append(
        {
            "filter_name": filter_name,
            "wavelength_nm": wavelength,
            "q": combined.q,
            "u": combined.u,
            "q_err": combined.q_err,
            "u_err": combined.u_err,
            "p": combined.p,
            "p_err": combined.p_err,
            "pa": combined.pa,
            "pa_err": combined.pa_err,
            "epoch": min(epochs) + (max(epochs) - min(epochs)) / 2,
            "set_number": None,
            "kind": "combined",
            "constants_version": members[0].constants_version,
            "flags": ",".join(flags),
        }
    )
    report = CombinedRow(
        star=members[0].object,
        band=members[0].band,
        n_sets=combined.n_sets,
        q=combined.q,
        u=combined.u,
        q_err=combined.q_err,
        u_err=combined.u_err,
        p=combined.p,
        p_debiased=combined.p_debiased,
        pa=combined.pa,
        pa_err=combined.pa_err,
        error_from=combined.error_from,
        outlier_sets=[members[i].set_number for i in combined.outliers],
    )
    return rows, report


def first_set_per_object(sets) -> dict[str, SetValue]:
    """The first set of each object (by normalized name): what the matcher is given for it."""
    first: dict[str, SetValue] = {}
    for s in sets:
        first.setdefault(normalize_identifier(s.object), s)
    return first


def group_by_star_band(sets, star_of: dict[str, int]) -> dict[tuple[int, str], list[SetValue]]:
    """Sets grouped by (star id, band), the star found by the object's normalized name."""
    grouped: dict[tuple[int, str], list[SetValue]] = defaultdict(list)
    for s in sets:
        grouped[(star_of[normalize_identifier(s.object)], s.band)].append(s)
    return dict(sorted(grouped.items()))
