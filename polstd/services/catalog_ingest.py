"""``polstd ingest catalog``: literature catalogs into the catalog database, merged and deduplicated.

Records are read by :mod:`polstd.catalog.readers`, assigned to stars by the one
star matcher (:mod:`polstd.catalog.matching`), and their measurements
deduplicated by :mod:`polstd.catalog.listings`.  Everything is one transaction
with bulk inserts; the touched stars are refitted in one batch.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# Imported with this (ingest-only) module, before an ingest's records exist: astropy parses "J2000" while
# importing its coordinates, and the exceptions it catches on the way would keep the frames of the ingest
# that first needs an ecliptic latitude (new stars), and all their records, in reference cycles until the
# collector runs. (Not in star_assignment: the night listings import it, and would pay 0.6 s for it.)
import astropy.coordinates  # noqa: F401
import numpy as np

from polstd.catalog.identifiers import normalize_identifier
from polstd.catalog.listings import band_name, listings_agree
from polstd.catalog.matching import MatchRecord, MatchRecordCache
from polstd.catalog.readers import CatalogRecord, RejectedRow, catalog_spec, load_catalog, split_where
from polstd.errors import InputError
from polstd.garbage_collection import cyclic_gc_paused
from polstd.polarimetry.fit_inputs import FitMeasurement
from polstd.polarimetry.star_fits import FitSettings, make_design_factory
from polstd.polarimetry.stokes import pa_error_from_p
from polstd.progress import StageProgress
from polstd.services.ingest_conflicts import store_or_report_conflict
from polstd.services.refits import ReadAhead, RefitSummary, precompute_planned_fits, refit_in
from polstd.services.star_assignment import assign_stars, plan_assignment
from polstd.services.watched_sets import moved_stars, queue_watched_budgets


@dataclass(frozen=True)
class Conflict:
    """Two listings of what looks like one measurement that disagree."""

    star: str
    band: str
    reference: str
    existing: tuple[float, float]
    incoming: tuple[float, float]
    where: str


@dataclass
class CatalogReport:
    """What a catalog ingest did."""

    catalog: str
    source: str
    file: str
    already_ingested: bool = False
    rows: int = 0
    new_stars: int = 0
    matched_stars: int = 0
    measurements: int = 0
    duplicates: int = 0
    conflicts: list[Conflict] = field(default_factory=list)
    rejected: list[RejectedRow] = field(default_factory=list)
    rejected_file: str | None = None
    refits: list[RefitSummary] = field(default_factory=list)
    #: Catalogue numbers that could not be read (the rows are kept, flagged ``suspect_identifier``).
    suspect_identifiers: list[dict[str, str]] = field(default_factory=list)
    #: The budget jobs of watched sets queued because a refit moved a member's current fit.
    watched_budget_jobs: list[int] = field(default_factory=list)

    @property
    def refit_statuses(self) -> dict[str, int]:
        statuses: dict[str, int] = {}
        for refit in self.refits:
            statuses[refit.status] = statuses.get(refit.status, 0) + 1
        return statuses

    def to_dict(self) -> dict[str, Any]:
        return {
            "catalog": self.catalog,
            "source": self.source,
            "file": self.file,
            "already_ingested": self.already_ingested,
            "rows": self.rows,
            "new_stars": self.new_stars,
            "matched_stars": self.matched_stars,
            "measurements": self.measurements,
            "duplicates": self.duplicates,
            "conflicts": [c.__dict__ for c in self.conflicts],
            "rejected": [r.__dict__ for r in self.rejected],
            "rejected_file": self.rejected_file,
            "suspect_identifiers": self.suspect_identifiers,
            "refits": self.refit_statuses,
            "watched_budget_jobs": self.watched_budget_jobs,
        }


def _known_bands(
    records: list[CatalogRecord], library, skip_bad: bool, report: CatalogReport
) -> list[CatalogRecord]:
    """Records whose bands are known filters, or monochromatic with a wavelength; others are bad rows."""
    kept = []
    known = {
        band: band_name(band, library) is not None
        for band in {m.band for r in records for m in r.measurements}
    }
    for record in records:
        bad = next(
            (
                f"unknown filter {m.band!r} and no wavelength"
                for m in record.measurements
                if not known[m.band] and m.wavelength_nm is None
            ),
            None,
        )
        if bad is None:
            kept.append(record)
        elif skip_bad:
            report.rejected.append(RejectedRow(record.where, f"band: {bad}"))
        else:
            file, line = split_where(record.where)
            raise InputError(bad, file=file, line=line, field="band")
    return kept


def _write_rejected(rejected: list[RejectedRow], path: str | None, label: str, *, vizier: bool) -> str:
    """The rejected rows as CSV: at ``path``, else beside the input (``NAME.rejected.csv``; in the working
    folder for a VizieR download).  Written whole or not at all; an existing regular file is replaced."""
    from polstd.io.atomic import write_text

    if path:
        target = Path(path)
    else:
        name = f"{Path(label).stem if not vizier else label.replace('/', '_')}.rejected.csv"
        target = Path(name) if vizier else Path(label).with_name(name)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["where", "reason"])
    for row in rejected:
        writer.writerow([row.where, row.reason])
    return str(write_text(target, buffer.getvalue(), overwrite=True))


def _match_record(record: CatalogRecord) -> MatchRecord:
    return MatchRecord(tuple(record.names), record.gaia_source_id, record.ra, record.dec)


def _record_attributes(records: list[CatalogRecord], source: str) -> list[dict[str, Any]]:
    return [
        {
            "v_mag": r.v_mag,
            "gaia_g": r.g_mag,
            "distance_pc": r.distance_pc,
            "spectral_type": r.spectral_type,
            "object_type": r.object_type,
            "position_epoch": r.position_epoch,
            "position_precision_arcsec": r.position_precision_arcsec,
            "position_source": f"catalog: {source}",
        }
        for r in records
    ]


def _assign(
    uow, records: list[CatalogRecord], report: CatalogReport, matches: MatchRecordCache, planned
) -> list[int]:
    assignment = assign_stars(
        uow, matches.of(records), attributes=_record_attributes(records, report.source), planned=planned
    )
    report.matched_stars, report.new_stars = assignment.matched_stars, len(assignment.created)
    return assignment.assigned()  # every record has a position: all assigned


def _measurement_row(m, star_id: int, source_id: int, *, filter_name: str, wavelength, flags: str) -> dict:
    pa_err = m.pa_err if m.pa_err is not None else (float(pa_error_from_p(m.p, m.p_err)) if m.p_err else None)
    two_theta = np.deg2rad(2 * m.pa)
    return {
        "star_id": star_id,
        "source_id": source_id,
        "filter_name": filter_name,
        "wavelength_nm": wavelength,
        "q": m.p * np.cos(two_theta),
        "u": m.p * np.sin(two_theta),
        "q_err": m.p_err,
        "u_err": m.p_err,
        "p": m.p,
        "p_err": m.p_err,
        "pa": m.pa,
        "pa_err": pa_err,
        "kind": "single",
        "original_reference": m.reference[:128],
        "flags": flags,
    }


def _add_measurements(uow, records, star_of, source_id: int, *, library, report: CatalogReport) -> set[int]:
    star_ids = sorted(set(star_of))
    rows = _measurement_rows(
        records,
        star_of,
        source_id,
        existing=uow.measurements.keys(star_ids),
        names=uow.stars.name_map(star_ids),
        library=library,
        report=report,
    )
    uow.measurements.insert(rows)
    report.measurements = len(rows)
    return {row["star_id"] for row in rows}


def _measurement_rows(
    records, star_of, source_id: int, *, existing: dict, names: dict, library, report: CatalogReport
) -> list[dict]:
    """The measurement rows of the records (``star_of``: each record's star): a listing already stored
    (same star, filter and original reference) with the same values is a duplicate, with other values a
    conflict (stored, flagged).  Counts them in ``report``."""
    rows = []
    bands: dict[str, str | None] = {}  # a catalog has a few bands and references, repeated on every row
    references: dict[str, str] = {}
    for record, star_id in zip(records, star_of, strict=True):
        for m in record.measurements:
            if m.band not in bands:
                bands[m.band] = band_name(m.band, library)
            if m.reference not in references:
                references[m.reference] = normalize_identifier(m.reference)
            band = bands[m.band]
            filter_name = band or "mono"
            key = (star_id, filter_name, references[m.reference])
            flags = m.flags
            if key in existing:
                if listings_agree(existing[key], m.p, m.p_err, m.pa, m.pa_err):
                    report.duplicates += 1
                    continue
                report.conflicts.append(
                    Conflict(
                        names.get(star_id, str(star_id)),
                        filter_name,
                        m.reference,
                        (existing[key][0], existing[key][2]),
                        (m.p, m.pa),
                        record.where,
                    )
                )
                flags = ",".join(f for f in (m.flags, "conflict") if f)
            else:
                existing[key] = (m.p, m.p_err, m.pa, m.pa_err)
            wavelength = m.wavelength_nm if band is None else library.get(band).effective_wavelength_nm
            rows.append(
                _measurement_row(
                    m, star_id, source_id, filter_name=filter_name, wavelength=wavelength, flags=flags
                )
            )
    return rows


def _fits_ahead(
    uow, command: IngestCatalog, records, *, digest: str, source: str, factory, matches: MatchRecordCache
) -> ReadAhead | None:
    """Where the records go and the fits of the stars they touch, from a read of the catalog before the
    write transaction (None: the file was ingested before)."""
    if uow.sources.by_file_sha(digest) is not None:
        return None
    scratch = CatalogReport(catalog="", source=source, file="", rows=0)
    records = _known_bands(records, factory.library, True, scratch)
    plan = plan_assignment(uow, matches.of(records), attributes=_record_attributes(records, source))
    targets = plan.targets()
    existing_ids = sorted({t for t in targets if t is not None and t >= 0})
    rows = _measurement_rows(
        records,
        targets,
        0,
        existing=uow.measurements.keys(existing_ids),
        names={},
        library=factory.library,
        report=scratch,
    )
    added: dict[int, list[FitMeasurement]] = {}
    for row in rows:
        added.setdefault(row["star_id"], []).append(FitMeasurement.from_row(row, source))
    return ReadAhead(
        plan,
        precompute_planned_fits(
            uow, plan, added, settings=command.settings, factory=factory, progress=command.progress
        ),
    )


@dataclass(frozen=True, kw_only=True)
class IngestCatalog:
    """The command of ``polstd ingest catalog``: which catalog, from where, and how to read it."""

    name: str
    path: str | None = None
    vizier: bool = False
    skip_bad: bool = False
    rejected_file: str | None = None
    source_name: str | None = None
    reference: str | None = None
    mapping: dict[str, str] | None = None
    p_unit: str | None = None
    settings: FitSettings = field(default_factory=FitSettings)
    #: Told ("fitting", done, total) during the refit (the CLI's progress bar).
    progress: StageProgress | None = None


def ingest_catalog(uow, name: str, path: str | None = None, **options: Any) -> CatalogReport:
    """Ingest a literature catalog and refit the stars it touched, in one transaction (the options are the
    fields of :class:`IngestCatalog`)."""
    return run_ingest_catalog(uow, IngestCatalog(name=name, path=path, **options))


def run_ingest_catalog(uow, command: IngestCatalog) -> CatalogReport:
    """Run an :class:`IngestCatalog` command."""
    with cyclic_gc_paused():  # the catalog's records, matches and fits live until the end: no garbage
        report = _run_ingest_catalog(uow, command)
    report.watched_budget_jobs = queue_watched_budgets(uow, moved_stars(report.refits))
    return report


def _run_ingest_catalog(uow, command: IngestCatalog) -> CatalogReport:
    spec = catalog_spec(command.name)
    records, rejected, label, digest = load_catalog(
        command.name,
        command.path,
        command.vizier,
        skip_bad=command.skip_bad,
        mapping=command.mapping,
        p_unit=command.p_unit,
    )
    source_label = (
        (command.source_name or spec.title)
        if spec.key != "table"
        else (command.source_name or Path(label).stem)
    )
    report = CatalogReport(
        catalog=spec.key,
        source=source_label,
        file=label,
        rows=len(records) + len(rejected),
        rejected=rejected,
    )
    factory, matches = make_design_factory(command.settings.spectra_dir), MatchRecordCache(_match_record)
    with uow:  # the fits, computed before the write transaction (other writers do not wait for them)
        ahead = _fits_ahead(
            uow, command, records, digest=digest, source=source_label, factory=factory, matches=matches
        )
    return store_or_report_conflict(
        uow,
        lambda fresh: _store_catalog(
            uow,
            command,
            records,
            fresh,
            label=label,
            digest=digest,
            factory=factory,
            ahead=ahead,
            matches=matches,
        ),
        report,
        lambda _: [digest],
    )


@contextmanager
def _rejected_file_removed_on_failure(report: CatalogReport) -> Iterator[None]:
    """If the writes fail, the ingest did not happen: the list of its rejected rows must not stay behind."""
    try:
        yield
    except BaseException:
        if report.rejected_file:
            Path(report.rejected_file).unlink(missing_ok=True)
            report.rejected_file = None
        raise


def _store_catalog(
    uow,
    command: IngestCatalog,
    records,
    report: CatalogReport,
    *,
    label: str,
    digest: str,
    factory,
    ahead,
    matches,
) -> CatalogReport:
    """The writes of a catalog ingest: one transaction, as a writer."""
    spec = catalog_spec(command.name)
    source_label = report.source
    with _rejected_file_removed_on_failure(report), uow.writes():
        previous = uow.sources.by_file_sha(digest)
        if previous is not None:
            report.already_ingested, report.source = True, previous.name
            return report
        records = _known_bands(records, factory.library, command.skip_bad, report)
        report.suspect_identifiers = [
            {"where": r.where, "column": s.column, "value": s.value, "reason": s.reason}
            for r in records
            for s in r.suspect_identifiers
        ]
        source = uow.sources.by_name(source_label)
        source_id = (
            source.id
            if source is not None
            else uow.sources.create(
                kind="literature",
                name=source_label,
                reference=command.reference or spec.reference or None,
                bibcode=spec.bibcode or None,
            )
        )
        uow.sources.add_files(source_id, [(Path(label).name if not command.vizier else label, digest)])
        star_of = _assign(uow, records, report, matches, ahead.plan if ahead else None)
        touched = _add_measurements(uow, records, star_of, source_id, library=factory.library, report=report)
        uow.flush()
        if report.rejected:
            report.rejected_file = _write_rejected(
                report.rejected, command.rejected_file, label, vizier=command.vizier
            )
        report.refits = refit_in(
            uow, touched, command.settings, factory, precomputed=ahead.fits if ahead else None
        )
        uow.commit()
    return report
