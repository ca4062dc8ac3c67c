"""``polstd ingest measurements``: a table of polarimetry (one row per star and band) into the catalog.

The file is read by :mod:`polstd.io.measurement_files`; stars are found by the
one star matcher (:mod:`polstd.catalog.matching`: Gaia id, identifier, then
position within 2″ unless an identifier contradicts), new stars are created.
The whole file is one transaction: any bad row fails it with
``FILE:LINE: field: reason``, and a file ingested before (same SHA-256)
changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from polstd.catalog.matching import MatchRecord
from polstd.errors import InputError
from polstd.io.measurement_files import KNOWN_COLUMNS, MeasurementRow, parse_measurement_rows
from polstd.io.text_tables import read_table
from polstd.polarimetry.fit_inputs import FitMeasurement
from polstd.polarimetry.star_fits import FitSettings, PrecomputedFits, make_design_factory
from polstd.polarimetry.stokes import qu_from_p_pa
from polstd.progress import StageProgress
from polstd.services.ingest_conflicts import store_or_report_conflict
from polstd.services.refits import RefitSummary, precompute_planned_fits, refit_in
from polstd.services.star_assignment import assign_stars, plan_assignment


@dataclass
class IngestReport:
    """What an ingest did."""

    file: str
    source: str
    sha256: str
    already_ingested: bool
    rows: int = 0
    new_stars: list[str] = field(default_factory=list)
    measurements: int = 0
    ignored_columns: list[str] = field(default_factory=list)
    refits: list[RefitSummary] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "file": self.file,
            "source": self.source,
            "sha256": self.sha256,
            "already_ingested": self.already_ingested,
            "rows": self.rows,
            "measurements": self.measurements,
            "new_stars": self.new_stars,
            "ignored_columns": self.ignored_columns,
            "refits": [r.to_dict() for r in self.refits],
        }


def measurement_values(row: MeasurementRow, star_id: int, source_id: int, reference: str | None) -> dict:
    q, u = qu_from_p_pa(row.p, row.pa)
    return {
        "star_id": star_id,
        "source_id": source_id,
        "filter_name": row.filter_name,
        "wavelength_nm": row.wavelength_nm,
        "q": float(q),
        "u": float(u),
        "q_err": row.p_err,
        "u_err": row.p_err,
        "p": row.p,
        "p_err": row.p_err,
        "pa": row.pa,
        "pa_err": row.pa_err,
        "epoch": row.epoch,
        "kind": "single",
        "original_reference": row.reference or reference,
        "flags": "",
    }


def _store_rows(
    uow, rows: list[MeasurementRow], source_id: int, *, reference: str | None, path: str, report: IngestReport
) -> set[int]:
    assignment = assign_stars(uow, _match_records(rows), attributes=_attributes(rows))
    for i in assignment.unknown:
        raise InputError(
            f"star {rows[i].star!r} is not in the catalog and the row has no ra/dec to create it",
            file=path,
            line=rows[i].line,
            field="ra",
        )
    report.new_stars = assignment.created
    star_ids = assignment.assigned()
    values = [
        measurement_values(row, star_id, source_id, reference)
        for row, star_id in zip(rows, star_ids, strict=True)
    ]
    uow.measurements.insert(values)
    report.measurements = len(values)
    return set(star_ids)


def ingest_measurements(
    uow,
    path: str | Path,
    source_name: str | None = None,
    reference: str | None = None,
    settings: FitSettings = FitSettings(),
    *,
    p_unit: str | None = None,
    progress: StageProgress | None = None,
) -> IngestReport:
    """Ingest a measurement table and refit the stars it touched, in one transaction (p in percent unless
    ``p_unit="fraction"``)."""
    factory = make_design_factory(settings.spectra_dir)
    table = read_table(path)
    rows = parse_measurement_rows(table, factory.library, p_unit=p_unit)
    name = source_name or Path(path).stem
    report = IngestReport(
        file=table.path,
        source=name,
        sha256=table.sha256,
        already_ingested=False,
        rows=len(rows),
        ignored_columns=sorted(set(table.columns) - KNOWN_COLUMNS),
    )
    with uow:  # the fits, computed before the write transaction (other writers do not wait for them)
        ahead = _fits_ahead(
            uow,
            rows,
            table.sha256,
            name=name,
            reference=reference,
            settings=settings,
            factory=factory,
            progress=progress,
        )
    return store_or_report_conflict(
        uow,
        lambda fresh: _store_file(
            uow,
            table,
            rows,
            fresh,
            name=name,
            reference=reference,
            settings=settings,
            factory=factory,
            ahead=ahead,
        ),
        report,
        lambda _: [table.sha256],
    )


def _fits_ahead(uow, rows, sha256, *, name, reference, settings, factory, progress) -> PrecomputedFits | None:
    """The fits of the stars the file touches, from a read of the catalog (None: nothing to fit ahead)."""
    if uow.sources.by_file_sha(sha256) is not None:
        return None
    plan = plan_assignment(uow, _match_records(rows), attributes=_attributes(rows))
    added: dict[int, list[FitMeasurement]] = {}
    for row, target in zip(rows, plan.targets(), strict=True):
        if target is None:
            return None  # the write fails on this row
        values = measurement_values(row, target, 0, reference)
        added.setdefault(target, []).append(FitMeasurement.from_row(values, name))
    return precompute_planned_fits(uow, plan, added, settings=settings, factory=factory, progress=progress)


def _match_records(rows: list[MeasurementRow]) -> list[MatchRecord]:
    return [MatchRecord((row.star,), row.gaia_source_id, row.ra, row.dec) for row in rows]


def _attributes(rows: list[MeasurementRow]) -> list[dict]:
    return [{"bp_rp": r.bp_rp, "v_mag": r.v_mag} for r in rows]


def _store_file(uow, table, rows, report, *, name, reference, settings, factory, ahead) -> IngestReport:
    """The writes of an ingest: one transaction, as a writer."""
    with uow.writes():
        previous = uow.sources.by_file_sha(table.sha256)
        if previous is not None:
            report.already_ingested, report.source = True, previous.name
            return report
        source = uow.sources.by_name(name)
        source_id = (
            source.id
            if source is not None
            else uow.sources.create(kind="user", name=name, reference=reference)
        )
        uow.sources.add_files(source_id, [(Path(table.path).name, table.sha256)])
        touched = _store_rows(uow, rows, source_id, reference=reference, path=table.path, report=report)
        uow.flush()
        report.refits = refit_in(uow, touched, settings, factory, precomputed=ahead)
        uow.commit()
    return report
