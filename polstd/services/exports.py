"""``polstd export``: corgidrp's standard-star file, the calibrator and budget tables, the catalog.

Every file says where its numbers come from: polstd's version, the database, when it was written (UTC), the
value mode and every fit id (astropy ``meta`` in ECSV, VOTable and Parquet; comment lines in CSV and LaTeX;
for corgidrp, comment lines *after* the table, because corgidrp 5.1.1 reads the file with
``pandas.read_csv(path, skipinitialspace=True)``, which takes the first line as the header: a trailing
``#`` line is read as one more row, whose TARGET no observation has).  Files are written atomically and an
existing file is replaced only with ``overwrite``.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
from pathlib import Path
from typing import Any

import numpy as np

from polstd.budget.calibrator_values import SetValues
from polstd.budget.report import TERM_LABELS, code_version
from polstd.errors import InputError
from polstd.io.atomic import write_text, write_with
from polstd.io.latex import escape, latex_table
from polstd.polarimetry.passbands import cgi_band
from polstd.services.candidate_selection import selection_star_ids
from polstd.services.set_values import values_in_band
from polstd.times import iso_utc

DEFAULT_SETS = ("fpm", "nd")


def provenance(uow, resolved: list[SetValues], **extra: Any) -> dict[str, Any]:
    """What an export is made from: polstd's version, the database, the time, the value modes and fit ids,
    and the catalog's instrument (roll) convention."""
    with uow:
        convention = uow.plans.current_convention()
    return {
        "polstd_version": code_version(),
        "instrument_convention": f"{convention.version} (roll sign {convention.sign}; axis offset "
        f"{convention.axis_offset_deg:g} deg)",
        "database": uow.engine.url.render_as_string(hide_password=True),
        "written_at": iso_utc(dt.datetime.now(dt.UTC)),
        "sets": {
            v.name: {
                "band": v.band,
                "values": str(v.mode),
                "members": {m.calibrator.name: m.provenance.to_dict() for m in v.members},
            }
            for v in resolved
        },
        **extra,
    }


def provenance_lines(record: dict[str, Any]) -> list[str]:
    """The provenance as comment lines (one fact per line)."""
    lines = [
        f"polstd {record['polstd_version']}; database {record['database']}; written {record['written_at']}"
    ]
    for name, s in record.get("sets", {}).items():
        members = "; ".join(f"{star}: {_origin_short(p)}" for star, p in s["members"].items())
        lines.append(f"set {name}, Band {s['band']}, values {s['values']}: {members}")
    for key, value in record.items():
        if key not in ("polstd_version", "database", "written_at", "sets"):
            lines.append(f"{key}: {value}")
    return lines


def _origin_short(p: dict[str, Any]) -> str:
    if p["kind"] == "published":
        return f"published ({p['source']}), fit #{p['fit_id']}"
    if p["kind"] == "reference":
        return "fixed reference value"
    constants = f", HONIR constants {'/'.join(p['constants_versions'])}" if p["constants_versions"] else ""
    return f"fit #{p['fit_id']} ({p['status']}{constants})"


def _resolve_sets(uow, set_names, band: str, values: str | None) -> list[SetValues]:
    with uow:
        return [values_in_band(uow, uow.sets.get(name), band, values) for name in set_names]


def corgidrp_rows(resolved: list[SetValues]) -> list[tuple[str, float, float, float, float]]:
    """(TARGET, P, P_err, PA, PA_err) of the members of the sets (each star once), P in %, PA in deg."""
    rows, seen = [], set()
    for values in resolved:
        for member in values.members:
            c = member.calibrator
            if c.name not in seen:
                seen.add(c.name)
                rows.append((c.name, c.p_pct, c.p_err_pct, c.pa_deg, c.pa_err_deg))
    return rows


def _refuse_uncalibrated(resolved: list[SetValues]) -> None:
    built = [(v.name, m) for v in resolved for m in v.members if m.provenance.uncalibrated]
    if built:
        names = ", ".join(f"{m.calibrator.name} (set {s}, fit #{m.provenance.fit_id})" for s, m in built)
        raise InputError(
            f"these values rest on HONIR measurements reduced without instrument constants (the "
            f"identity): {names}; enter the constants and re-ingest, or give --allow-uncalibrated",
            field="allow_uncalibrated",
        )


def export_corgidrp(
    uow,
    band: int | str,
    path: str,
    set_names: list[str] | None = None,
    *,
    values: str | None = None,
    allow_uncalibrated: bool = False,
    overwrite: bool = False,
) -> Path:
    """The file corgidrp's ``generate_mueller_matrix_cal`` reads: ``TARGET, P, P_err, PA, PA_err``."""
    resolved = _resolve_sets(uow, set_names or DEFAULT_SETS, cgi_band(band).name, values)
    if not allow_uncalibrated:
        _refuse_uncalibrated(resolved)
    lines = ["TARGET, P, P_err, PA, PA_err"]
    for name, p, p_err, pa, pa_err in corgidrp_rows(resolved):
        if "," in name or "\n" in name:
            raise InputError(
                f"star name {name!r} contains a comma or a line break, which corgidrp's file cannot hold",
                field="set_names",
            )
        lines.append(f"{name}, {p:.3f}, {p_err:.3f}, {pa:.1f}, {pa_err:.1f}")
    record = provenance(uow, resolved, allow_uncalibrated=allow_uncalibrated)
    # No commas in the trailing lines: pandas reads each as a row, and a second field would turn corgidrp's
    # P column into text.
    lines += [f"# {line.replace(',', ';')}" for line in provenance_lines(record)]
    return write_text(path, "\n".join(lines) + "\n", overwrite=overwrite)


def calibrator_rows(uow, resolved_b1: list[SetValues], resolved_b4: list[SetValues]) -> list[dict[str, Any]]:
    """The paper's calibrator table: name, RA, Dec, d, type, V, BP−RP, p_B1, p_B4, EVPA (with errors)."""
    rows, seen = [], set()
    with uow:
        for b1, b4 in zip(resolved_b1, resolved_b4, strict=True):
            calibrator_set = uow.sets.get(b1.name)
            if any(m.star_id is None for m in calibrator_set.members):
                raise InputError(
                    f"set {calibrator_set.name} holds reference values, not catalog stars", field="set_names"
                )
            stars = {s.id: s for s in uow.stars.by_ids([m.star_id for m in calibrator_set.members])}
            for member, v1, v4 in zip(calibrator_set.members, b1.members, b4.members, strict=True):
                star = stars[member.star_id]
                if star.id in seen:
                    continue
                seen.add(star.id)
                rows.append(
                    {
                        "name": star.name,
                        "ra": star.ra_deg,
                        "dec": star.dec_deg,
                        "distance_pc": star.distance_pc,
                        "type": star.object_type,
                        "V": star.v_mag,
                        "bp_rp": star.bp_rp,
                        "p_b1": v1.calibrator.p_pct,
                        "p_b1_err": v1.calibrator.p_err_pct,
                        "p_b4": v4.calibrator.p_pct,
                        "p_b4_err": v4.calibrator.p_err_pct,
                        "evpa": v1.calibrator.pa_deg,
                        "evpa_err": v1.calibrator.pa_err_deg,
                    }
                )
    return rows


CALIBRATOR_UNITS = {
    "ra": "deg",
    "dec": "deg",
    "distance_pc": "pc",
    "V": "mag",
    "bp_rp": "mag",
    "p_b1": "%",
    "p_b1_err": "%",
    "p_b4": "%",
    "p_b4_err": "%",
    "evpa": "deg",
    "evpa_err": "deg",
}


def _fmt(x, digits) -> str:
    return "--" if x is None else f"{x:.{digits}f}"


def _calibrator_latex(rows: list[dict[str, Any]], record: dict[str, Any]) -> str:
    header = ["Name", "RA", "Dec", "$d$", "Type", "$V$", r"BP$-$RP", r"$p_{\rm B1}$", r"$p_{\rm B4}$", "EVPA"]
    units = ["", "(deg)", "(deg)", "(pc)", "", "(mag)", "(mag)", r"(\%)", r"(\%)", "(deg)"]
    body = [
        [
            r["name"],
            _fmt(r["ra"], 3),
            _fmt(r["dec"], 3),
            _fmt(r["distance_pc"], 1),
            r["type"] or "--",
            _fmt(r["V"], 2),
            _fmt(r["bp_rp"], 2),
            f"{r['p_b1']:.3f} ± {r['p_b1_err']:.3f}",
            f"{r['p_b4']:.3f} ± {r['p_b4_err']:.3f}",
            f"{r['evpa']:.1f} ± {r['evpa_err']:.1f}",
        ]
        for r in rows
    ]
    sets = ", ".join(record["sets"])
    return latex_table(
        header,
        body,
        caption=f"Calibrators of {sets} (polstd)",
        label=f"tab:calibrators-{sets}",
        comments=provenance_lines(record),
        header_tex=True,
        units=units,
    )


def calibrator_table(rows: list[dict[str, Any]], record: dict[str, Any]):
    """An astropy Table with units, masked where a value is unknown, and the provenance in ``meta``."""
    from astropy.table import MaskedColumn, Table

    table = Table(meta={"provenance": record})
    for key in [
        "name",
        "ra",
        "dec",
        "distance_pc",
        "type",
        "V",
        "bp_rp",
        "p_b1",
        "p_b1_err",
        "p_b4",
        "p_b4_err",
        "evpa",
        "evpa_err",
    ]:
        values = [r[key] for r in rows]
        mask = [v is None for v in values]
        if key in ("name", "type"):
            table[key] = MaskedColumn([v or "" for v in values], mask=mask, dtype=str)
        else:
            table[key] = MaskedColumn(
                [np.nan if v is None else v for v in values],
                mask=mask,
                dtype=float,
                unit=CALIBRATOR_UNITS[key],
            )
    return table


def export_calibrator_table(
    uow, set_names: list[str], fmt: str, path: str, *, values: str | None = None, overwrite: bool = False
) -> Path:
    """The calibrator table as CSV, ECSV or LaTeX."""
    if fmt not in ("csv", "ecsv", "latex"):
        raise InputError(f"unknown format {fmt!r}: csv, ecsv or latex", field="fmt")
    b1, b4 = _resolve_sets(uow, set_names, "1", values), _resolve_sets(uow, set_names, "4", values)
    rows = calibrator_rows(uow, b1, b4)
    record = provenance(uow, b1 + b4)
    if fmt == "latex":
        return write_text(path, _calibrator_latex(rows, record), overwrite=overwrite)
    table = calibrator_table(rows, record)
    if fmt == "csv":
        table.meta = {"comments": provenance_lines(record)}
    return _write_astropy(table, path, {"csv": "ascii.csv", "ecsv": "ascii.ecsv"}[fmt], overwrite)


def _write_astropy(table, path: str, fmt: str, overwrite: bool) -> Path:
    def write(temporary: Path) -> None:
        try:
            table.write(temporary, format=fmt, overwrite=True)
        except ImportError as exc:
            raise InputError(f"this format needs an optional package: {exc}", file=path) from None

    return write_with(path, write, overwrite=overwrite)


MEMBER_LABELS = ("weak", "pol. 1", "pol. 2")


def _row_labels(terms: list[dict[str, Any]]) -> list[str]:
    """Every row labelled: the term, and for a calibrator's term which member (weak, pol. 1, pol. 2)."""
    seen: dict[str, int] = {}
    labels = []
    for term in terms:
        label = TERM_LABELS.get(term["term"], term["term"])
        if term.get("star") is not None:
            index = seen.get(term["term"], 0)
            seen[term["term"]] = index + 1
            label += f" ({MEMBER_LABELS[index] if index < 3 else index + 1})"
        labels.append(label)
    return labels


def _budget_rows(reports: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    if len({tuple(t["term"] for t in r["terms"]) for r in reports}) != 1:
        raise InputError("the runs have different sets of terms and cannot share a table", field="run_ids")
    header = ["Error term"] + [
        x for r in reports for x in (f"CBE {r['set']} B{r['band']}", f"LPF rms {r['set']} B{r['band']} [pp]")
    ]  # the CSV header; the LaTeX table splits it in two rows (see export_budget_table)
    body = []
    for i, label in enumerate(_row_labels(reports[0]["terms"])):
        row = [label]
        for r in reports:
            row += [r["terms"][i].get("input", ""), f"{r['terms'][i]['rmse_pp']:.2f}"]
        body.append(row)
    body.append(["Total LPF rms"] + [x for r in reports for x in ("", f"{r['total']['rmse_pp']:.2f}")])
    body.append(["Total LPF offset"] + [x for r in reports for x in ("", f"{r['total']['bias_pp']:+.2f}")])
    return header, body


def _run_provenance(uow, reports: list[dict[str, Any]]) -> dict[str, Any]:
    record = provenance(uow, [])
    record["runs"] = "; ".join(
        f"#{r['id']}: set {r['set']}, Band {r['band']}, values {r['config'].get('values', 'current')}, N "
        f"{r['realizations']:,}, seed {r['seed']}, polstd {r['code_version']}, fits "
        + ", ".join(
            f"{c['star']} {_origin_short(c['provenance'])}"
            if c.get("provenance")
            else f"{c['star']} {c.get('origin', '')}"
            for c in r["config"]["calibrators"]
        )
        + (" (STALE)" if r.get("stale") else "")
        for r in reports
    )
    return record


def export_budget_runs(uow, run_ids: list[int], fmt: str, path: str, *, overwrite: bool = False) -> Path:
    """Saved budget runs as the paper's budget table: error term, then CBE and LPF rms per run."""
    from polstd.services.budget_listing import saved_run_report

    if fmt not in ("csv", "latex"):
        raise InputError(f"unknown format {fmt!r} for a budget table: csv or latex", field="fmt")
    reports = [saved_run_report(uow, i) for i in run_ids]
    header, body = _budget_rows(reports)
    record = _run_provenance(uow, reports)
    if fmt == "latex":
        caption = "LPF error budget (percentage points); runs " + ", ".join(
            f"{r['id']} ({r['set']}, Band {r['band']}, N = {r['realizations']:,}, seed {r['seed']})"
            for r in reports
        )
        names = [escape(f"{r['set']} B{r['band']}") for r in reports]
        text = latex_table(
            ["Error term"] + ["CBE", "LPF rms"] * len(reports),
            body,
            caption=caption,
            label="tab:budget-" + "-".join(str(i) for i in run_ids),
            alignment="l" + "cc" * len(reports),
            comments=provenance_lines(record),
            units=[""] + [x for name in names for x in (name, f"{name} [pp]")],
        )
        return write_text(path, text, overwrite=overwrite)
    buffer = io.StringIO()
    for line in provenance_lines(record):
        buffer.write(f"# {line}\n")
    writer = csv.writer(buffer)
    writer.writerow(header)
    writer.writerows(body)
    return write_text(path, buffer.getvalue(), overwrite=overwrite)


CATALOG_UNITS = {
    "ra": "deg",
    "dec": "deg",
    "ecl_lat": "deg",
    "G": "mag",
    "bp_rp": "mag",
    "parallax": "mas",
    "distance": "pc",
    "V": "mag",
    "p_max": "%",
    "p_max_err": "%",
    "lambda_max": "nm",
    "lambda_max_err": "nm",
    "pa": "deg",
    "pa_err": "deg",
    **{f"p_b{b}": "%" for b in "1234"},
    **{f"p_b{b}_err": "%" for b in "1234"},
}
TEXT_COLUMNS = ("name", "object_type", "fit_status", "fit_flags")


def _catalog_columns(stars, fits, predictions) -> dict[str, list]:
    columns: dict[str, list] = {
        k: []
        for k in (
            "name",
            "ra",
            "dec",
            "ecl_lat",
            "gaia_source_id",
            "G",
            "bp_rp",
            "ruwe",
            "parallax",
            "distance",
            "V",
            "object_type",
            "fit_id",
            "fit_status",
            "fit_flags",
            "p_max",
            "p_max_err",
            "lambda_max",
            "lambda_max_err",
            "K",
            "pa",
            "pa_err",
            "chi2_red",
            *[f"p_b{b}" for b in "1234"],
            *[f"p_b{b}_err" for b in "1234"],
        )
    }
    for star in stars:
        fit = fits.get(star.id)
        for key, value in (
            ("name", star.name),
            ("ra", star.ra_deg),
            ("dec", star.dec_deg),
            ("ecl_lat", star.ecl_lat_deg),
            ("gaia_source_id", star.gaia_source_id),
            ("G", star.gaia_g),
            ("bp_rp", star.bp_rp),
            ("ruwe", star.ruwe),
            ("parallax", star.parallax_mas),
            ("distance", star.distance_pc),
            ("V", star.v_mag),
            ("object_type", star.object_type),
        ):
            columns[key].append(value)
        for key, attribute in (
            ("fit_id", "id"),
            ("fit_status", "status"),
            ("fit_flags", "flags"),
            ("p_max", "p_max"),
            ("p_max_err", "p_max_err"),
            ("lambda_max", "lambda_max_nm"),
            ("lambda_max_err", "lambda_max_err_nm"),
            ("K", "k"),
            ("pa", "pa"),
            ("pa_err", "pa_err"),
            ("chi2_red", "chi2_red"),
        ):
            columns[key].append(getattr(fit, attribute) if fit else None)
        for b in "1234":
            value = predictions[star.id].get(b)
            columns[f"p_b{b}"].append(value.p if value else None)
            columns[f"p_b{b}_err"].append(value.p_err if value else None)
    return columns


def catalog_table(columns: dict[str, list], record: dict[str, Any]):
    """The catalog as an astropy Table: masked columns of the right types, units, provenance in ``meta``."""
    from astropy.table import MaskedColumn, Table

    table = Table(meta={"provenance": record})
    for key, values in columns.items():
        mask = [v is None for v in values]
        if key in TEXT_COLUMNS:
            table[key] = MaskedColumn([v or "" for v in values], mask=mask, dtype=str)
        elif key in ("gaia_source_id", "fit_id"):
            table[key] = MaskedColumn([v or 0 for v in values], mask=mask, dtype=np.int64)
        else:
            table[key] = MaskedColumn(
                [np.nan if v is None else v for v in values],
                mask=mask,
                dtype=float,
                unit=CATALOG_UNITS.get(key),
            )
    return table


def export_catalog(
    uow, fmt: str, path: str, selection: str | None = None, *, overwrite: bool = False
) -> Path:
    """Stars with their current fits and CGI-band predictions as an astropy Table with units."""
    formats = {"ecsv": "ascii.ecsv", "votable": "votable", "parquet": "parquet"}
    if fmt not in formats:
        raise InputError(f"unknown catalog format {fmt!r}: ecsv, votable or parquet", field="fmt")
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError("parquet export needs pyarrow: pip install 'polstd[parquet]'") from None
    ids, _ = selection_star_ids(uow, selection or None)
    with uow:
        stars = uow.stars.by_ids(ids)
        fits = uow.fits.current(ids)
        predictions = uow.fits.band_values(ids, ("1", "2", "3", "4"))
    record = provenance(
        uow,
        [],
        values="current",
        selection=selection or "all stars",
        fit_ids=sorted(f.id for f in fits.values()),
    )
    table = catalog_table(_catalog_columns(stars, fits, predictions), record)
    if fmt == "votable":  # VOTable meta must be flat text
        table.meta = {"description": "; ".join(provenance_lines(record))}
    return _write_astropy(table, path, formats[fmt], overwrite)
