"""``polstd ingest measurements``: a table of polarimetry (one row per star and band) into the catalog.

The file is read by :mod:`polstd.catalog.measurement_files`; stars are found by the
one star matcher (:mod:`polstd.catalog.matching`: Gaia id, identifier, then
position within 2″ unless an identifier contradicts), new stars are created.
The whole file is one transaction: any bad row fails it with
``FILE:LINE: field: reason``, and a file ingested before (same SHA-256)
changes nothing.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from concurrent.futures.process import BrokenProcessPool
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# Imported with this (ingest-only) module, before an ingest's records exist: astropy parses "J2000" while
# importing its coordinates, and the exceptions it catches on the way would keep the frames of the ingest
# that first needs an ecliptic latitude (new stars), and all their records, in reference cycles until the
# collector runs. (Not in star_assignment: the night listings import it, and would pay 0.6 s for it.)
import astropy.coordinates  # noqa: F401

from polstd.catalog.matching import IdentifierKeys, MatchRecord, MatchRecordCache
from polstd.catalog.measurement_files import (
    KNOWN_COLUMNS,
    MeasurementRow,
    parse_measurement_rows,
    parse_plain_lines,
)
from polstd.errors import InputError
from polstd.garbage_collection import cyclic_gc_paused
from polstd.io.polarization_units import p_scale
from polstd.io.text_files import check_input_file
from polstd.io.text_tables import PlainLines, file_digest, read_table
from polstd.polarimetry.fit_inputs import FitMeasurement
from polstd.polarimetry.star_fits import BackgroundFits, FitSettings, fit_stars, make_design_factory
from polstd.polarimetry.stokes import qu_of
from polstd.progress import StageProgress
from polstd.progress import report as report_progress
from polstd.services.ingest_conflicts import store_or_report_conflict
from polstd.services.refits import (
    ReadAhead,
    RefitSummary,
    precompute_planned_fits,
    refit_in,
    refit_inputs,
    store_refits,
)
from polstd.services.star_assignment import assign_stars, plan_assignment
from polstd.services.watched_sets import moved_stars, queue_watched_budgets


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
    #: Refits by status (all of them, also when ``refits`` lists only the first ones: a streamed file).
    refit_counts: dict[str, int] = field(default_factory=dict)
    #: Refits not listed in ``refits`` (a streamed file lists at most MAX_LISTED_REFITS).
    refits_omitted: int = 0
    #: Budget jobs queued for the watched sets this file moved (:mod:`polstd.services.watched_sets`).
    watched_jobs: list[int] = field(default_factory=list)
    streamed: bool = False
    #: The stars, not listed in ``refits``, whose current fit this file moved (the watched sets see them too).
    unlisted_moved: set[str] = field(default_factory=set, repr=False)

    def moved_stars(self) -> set[str]:
        """Every star (canonical name) whose current fit this file moved, listed or not."""
        return moved_stars(self.refits) | self.unlisted_moved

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
            "refit_counts": self.refit_counts or _counts(self.refits),
            "watched_budget_jobs": self.watched_jobs,
            "refits_omitted": self.refits_omitted,
            "streamed": self.streamed,
        }


def _counts(refits: list[RefitSummary]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for refit in refits:
        counts[refit.status] = counts.get(refit.status, 0) + 1
    return counts


def measurement_columns(
    rows: list[MeasurementRow], star_ids: list[int], source_id: int, reference: str | None
) -> dict[str, list]:
    """The stored columns of the rows (column → one value per row: inserted without a dict per row).  q and u
    with :func:`~polstd.polarimetry.stokes.qu_of`, one row's floats at a time (numpy's arrays are not
    always the same to the last bit)."""
    count = len(rows)
    transposed = [list(c) for c in zip(*rows, strict=True)] or [[] for _ in MeasurementRow._fields]
    fields = dict(zip(MeasurementRow._fields, transposed, strict=True))
    q, u = [list(c) for c in zip(*map(qu_of, fields["p"], fields["pa"]), strict=True)] or [[], []]
    references = fields["reference"] if reference is None else [r or reference for r in fields["reference"]]
    return {
        "star_id": star_ids,
        "source_id": [source_id] * count,
        "filter_name": fields["filter_name"],
        "wavelength_nm": fields["wavelength_nm"],
        "q": q,
        "u": u,
        "q_err": fields["p_err"],
        "u_err": fields["p_err"],
        "p": fields["p"],
        "p_err": fields["p_err"],
        "pa": fields["pa"],
        "pa_err": fields["pa_err"],
        "epoch": fields["epoch"],
        "kind": ["single"] * count,
        "original_reference": references,
        "flags": [""] * count,
    }


def _store_rows(
    uow,
    rows: list[MeasurementRow],
    source_id: int,
    *,
    reference: str | None,
    path: str,
    report: IngestReport,
    matches: MatchRecordCache,
    matcher=None,
    planned=None,
) -> set[int]:
    assignment = assign_stars(
        uow, matches.of(rows), attributes=_attributes(rows), matcher=matcher, planned=planned
    )
    for i in assignment.unknown:
        raise InputError(
            f"star {rows[i].star!r} is not in the catalog and the row has no ra/dec to create it",
            file=path,
            line=rows[i].line,
            field="ra",
        )
    report.new_stars = assignment.created
    star_ids = assignment.assigned()
    uow.measurements.insert_columns(measurement_columns(rows, star_ids, source_id, reference), len(rows))
    report.measurements = len(rows)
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
    by: str | None = None,
) -> IngestReport:
    """Ingest a measurement table and refit the stars it touched, in one transaction (p in percent unless
    ``p_unit="fraction"``).  A CSV file above :data:`STREAM_MIN_BYTES` is read and stored in blocks
    (:func:`ingest_streamed`: memory bounded whatever its size).  Then queue the budgets of the watched sets
    whose members' fits moved (``by``: who ingested)."""
    check_input_file(path)  # a pipe or a binary file: refused before it is hashed (2 GB of NUL took 10 s)
    report = _ingest_measurements(
        uow, path, source_name, reference, settings, p_unit=p_unit, progress=progress
    )
    report.watched_jobs = queue_watched_budgets(uow, report.moved_stars(), by=by)
    return report


def _ingest_measurements(
    uow,
    path: str | Path,
    source_name: str | None,
    reference: str | None,
    settings: FitSettings,
    *,
    p_unit: str | None,
    progress: StageProgress | None,
) -> IngestReport:
    factory = make_design_factory(settings.spectra_dir)
    if _large_csv(path):
        return ingest_streamed(
            uow,
            path,
            source_name,
            reference,
            settings,
            p_unit=p_unit,
            progress=progress,
            factory=factory,
        )
    with cyclic_gc_paused():  # the file's rows, records and fits live until the end: no garbage
        return _ingest_whole_file(
            uow, path, source_name, reference, settings, p_unit=p_unit, progress=progress, factory=factory
        )


def _ingest_whole_file(uow, path, source_name, reference, settings, *, p_unit, progress, factory):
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
    matches = _match_records(IdentifierKeys())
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
            matches=matches,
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
            matches=matches,
        ),
        report,
        lambda _: [table.sha256],
    )


def _fits_ahead(
    uow, rows, sha256, *, name, reference, settings, factory, progress, matches
) -> ReadAhead | None:
    """Where the rows go and the fits of the stars they touch, from a read of the catalog (None: nothing to
    work out ahead)."""
    if uow.sources.by_file_sha(sha256) is not None:
        return None
    plan = plan_assignment(uow, matches.of(rows), attributes=_attributes(rows))
    targets = [target for target in plan.targets() if target is not None]
    if len(targets) != len(rows):
        return None  # the write fails on a row that has no star
    added: dict[int, list[FitMeasurement]] = {}
    columns = measurement_columns(rows, targets, 0, reference)
    for target, measurement in zip(targets, FitMeasurement.from_columns(columns, name), strict=True):
        added.setdefault(target, []).append(measurement)
    return ReadAhead(
        plan, precompute_planned_fits(uow, plan, added, settings=settings, factory=factory, progress=progress)
    )


def _match_records(keys_of: IdentifierKeys) -> MatchRecordCache[MeasurementRow]:
    """The rows' match records, their names normalized through ``keys_of`` (one for the whole file)."""
    return MatchRecordCache(
        lambda row: MatchRecord.with_keys((row.star,), keys_of, row.gaia_source_id, row.ra, row.dec)
    )


def _attributes(rows: list[MeasurementRow]) -> list[dict]:
    return [{"bp_rp": r.bp_rp, "v_mag": r.v_mag} for r in rows]


def _source_of_file(uow, path, report: IngestReport, *, name: str, reference: str | None) -> int | None:
    """In the writer's transaction: the source the file's measurements go to (created when new), with the
    file recorded under it; None when this content was ingested before (``report`` then says so)."""
    previous = uow.sources.by_file_sha(report.sha256)
    if previous is not None:
        report.already_ingested, report.source = True, previous.name
        return None
    source = uow.sources.by_name(name)
    source_id = (
        source.id if source is not None else uow.sources.create(kind="user", name=name, reference=reference)
    )
    uow.sources.add_files(source_id, [(Path(path).name, report.sha256)])
    return source_id


def _store_file(
    uow, table, rows, report, *, name, reference, settings, factory, ahead, matches
) -> IngestReport:
    """The writes of an ingest: one transaction, as a writer."""
    with uow.writes():
        source_id = _source_of_file(uow, table.path, report, name=name, reference=reference)
        if source_id is None:
            return report
        touched = _store_rows(
            uow,
            rows,
            source_id,
            reference=reference,
            path=table.path,
            report=report,
            matches=matches,
            planned=ahead.plan if ahead else None,
        )
        uow.flush()
        report.refits = refit_in(uow, touched, settings, factory, precomputed=ahead.fits if ahead else None)
        uow.commit()
    return report


#: Files above this size are ingested in blocks (the smaller ones are read whole, and their fits are
#: computed before the write transaction).
STREAM_MIN_BYTES = 4 * 1024 * 1024
#: Rows read, matched and stored at a time, and stars refitted at a time, in a streamed ingest.  A block of
#: refits holds each star's inputs, fit, predictions and summary: 20,000 stars of ten measurements took
#: 390 MB, 5,000 take 48 MB, at the same speed (``bench/bench_measurements.py``).
STREAM_BLOCK_ROWS = 50_000
REFIT_BLOCK_STARS = 5_000
#: A streamed ingest's report lists the refits of at most this many stars (all are counted).
MAX_LISTED_REFITS = 1_000


def _large_csv(path) -> bool:
    """Whether a file is a CSV above :data:`STREAM_MIN_BYTES` (one that cannot be read says no: the
    whole-file reader then reports why, in one line)."""
    try:
        if Path(path).stat().st_size <= STREAM_MIN_BYTES:
            return False
        with open(path, "rb") as handle:
            return handle.read(7) != b"# %ECSV"
    except OSError:
        return False


def ingest_streamed(
    uow,
    path,
    source_name: str | None = None,
    reference: str | None = None,
    settings: FitSettings = FitSettings(),
    *,
    p_unit: str | None = None,
    progress: StageProgress | None = None,
    factory=None,
) -> IngestReport:
    """A measurement CSV of any size in one transaction, read :data:`STREAM_BLOCK_ROWS` rows at a time:
    each block validated, matched (one matcher for the whole file, so a star created by one block is
    found by the next) and stored; then the touched stars refitted :data:`REFIT_BLOCK_STARS` at a time.
    Memory is bounded by the blocks and the catalog's matcher, not by the file.  The fits are computed
    inside the write transaction (holding a whole file's inputs ahead would not be bounded).  ``progress``
    is told ("reading", rows, rows estimated), then ("fitting", stars, stars)."""
    factory = factory or make_design_factory(settings.spectra_dir)
    digest, lines = file_digest(path)
    name = source_name or Path(path).stem
    report = IngestReport(file=str(path), source=name, sha256=digest, already_ingested=False, streamed=True)
    return store_or_report_conflict(
        uow,
        lambda fresh: _store_streamed(
            uow,
            path,
            fresh,
            name=name,
            reference=reference,
            settings=settings,
            factory=factory,
            p_unit=p_unit,
            progress=progress,
            lines=lines,
        ),
        report,
        lambda _: [digest],
    )


def _store_streamed(uow, path, report, *, name, reference, settings, factory, p_unit, progress, lines):
    from polstd.budget.report import code_version

    with uow.writes():
        source_id = _source_of_file(uow, path, report, name=name, reference=reference)
        if source_id is None:
            return report
        # started before the reading, so that its start-up overlaps it
        with (
            BackgroundFits(settings, code_version())
            if BackgroundFits.worthwhile(lines - 1)
            else nullcontext()
        ) as background:
            touched = _store_blocks(
                uow,
                path,
                report,
                source_id,
                reference=reference,
                factory=factory,
                p_unit=p_unit,
                progress=progress,
                lines=lines,
                background=background,
            )
            uow.flush()
            _refit_in_blocks(
                uow,
                sorted(touched),
                settings,
                factory,
                progress=progress,
                report=report,
                background=background,
            )
        uow.commit()
    return report


def _store_blocks(
    uow, path, report, source_id, *, reference, factory, p_unit, progress, lines, background=None
) -> set[int]:
    """Read, check, match and store the file's rows a block at a time; returns the stars they went to.  With
    ``background`` (a :class:`~polstd.polarimetry.star_fits.BackgroundFits`), its worker validates the
    plain blocks, one ahead of the block stored here."""
    from polstd.catalog.measurement_files import StreamedUnitCheck, check_measurement_columns
    from polstd.io.text_tables import streamed_csv_table
    from polstd.services.star_assignment import new_matcher

    scale, known = p_scale(None, p_unit, "percent")
    units = StreamedUnitCheck(scale, known)
    matcher, keys_of = new_matcher(uow), IdentifierKeys()
    touched: set[int] = set()
    with streamed_csv_table(path, STREAM_BLOCK_ROWS, keep_plain=background is not None) as (columns, blocks):
        check_measurement_columns(columns, str(path))
        report.ignored_columns = sorted(set(columns) - KNOWN_COLUMNS)
        parsed = _validated_blocks(
            blocks, columns, units, str(path), library=factory.library, background=background
        )
        for rows in parsed:
            block_report = IngestReport(
                file=str(path), source=report.source, sha256="", already_ingested=False
            )
            with cyclic_gc_paused():  # per block: the collector runs between blocks
                touched |= _store_rows(
                    uow,
                    rows,
                    source_id,
                    reference=reference,
                    path=str(path),
                    report=block_report,
                    matches=_match_records(keys_of),  # one plan per block: no records to share
                    matcher=matcher,
                )
            report.rows += len(rows)
            report.measurements += block_report.measurements
            report.new_stars += block_report.new_stars
            report_progress(progress, "reading", report.rows, max(lines - 1, report.rows))
    units.finish(str(path))
    return touched


def _validated_blocks(blocks, columns, units, path: str, *, library, background) -> Iterator[list]:
    """Each block's validated rows, in the file's order.  A block of plain lines is sent to ``background``'s
    worker (once it has started) as soon as it is read, and its rows are asked for after the block before it
    is stored: the worker validates while this process matches and stores.  Any other block, or one the
    worker could not take, is validated here when its turn comes."""
    pending: deque = deque()  # (block, the worker's future or None), in the file's order
    for block in blocks:
        sent = background is not None and isinstance(block, PlainLines) and background.ready()
        future = (
            background.call_with_library(parse_plain_lines, block, columns, path, units.scale)
            if sent
            else None
        )
        pending.append((block, future))
        if len(pending) > 1:
            yield _validated(*pending.popleft(), columns=columns, units=units, path=path, library=library)
    while pending:
        yield _validated(*pending.popleft(), columns=columns, units=units, path=path, library=library)


def _validated(block, future, *, columns, units, path: str, library) -> list:
    if future is not None:
        try:
            rows = future.result()
        except BrokenProcessPool:
            rows = None
        if rows is not None:
            return units.note(rows)
    with cyclic_gc_paused():
        return units.parse(block, path, library, columns)


def _refit_in_blocks(
    uow, star_ids: list[int], settings, factory, *, progress, report: IngestReport, background=None
) -> None:
    """Refit the stars :data:`REFIT_BLOCK_STARS` at a time.  With ``background`` (a
    :class:`~polstd.polarimetry.star_fits.BackgroundFits`) as a pipeline: a block is fitted in the worker
    while this process stores the block before it and reads the block after."""
    blocks = [star_ids[k : k + REFIT_BLOCK_STARS] for k in range(0, len(star_ids), REFIT_BLOCK_STARS)]
    counts: dict[str, int] = {}
    fitting: list[tuple] = []  # (inputs, pending fits) of the blocks sent to the worker and not yet stored
    if background is not None and len(blocks) < 2:
        background = None  # nothing to overlap: fitted here
    for k, block in enumerate(blocks):
        if background is None:
            with cyclic_gc_paused():
                stored = [refit_in(uow, block, settings, factory)]
        else:
            inputs = refit_inputs(uow, block)
            fitting.append((inputs, background.submit(inputs.stars)))
            # store every block but the one just sent (all of them after the last)
            ready, fitting = (fitting, []) if k + 1 == len(blocks) else (fitting[:-1], fitting[-1:])
            stored = [_store_background(uow, *entry, settings=settings, factory=factory) for entry in ready]
        for summaries in stored:
            _count_refits(summaries, counts, report)
        report_progress(progress, "fitting", sum(counts.values()), len(star_ids))
    report.refit_counts = counts
    report.refits_omitted = len(star_ids) - len(report.refits)


def _store_background(uow, inputs, fits, *, settings, factory) -> list[RefitSummary]:
    """Store a block fitted in the background (fitted here if the worker could not run)."""
    from polstd.budget.report import code_version

    with cyclic_gc_paused():
        try:
            fitted = fits.result()
        except BrokenProcessPool:
            fitted = fit_stars(inputs.stars, settings, code_version(), factory)
        return store_refits(uow, inputs, fitted)


def _count_refits(summaries: list[RefitSummary], counts: dict[str, int], report: IngestReport) -> None:
    for summary in summaries:
        counts[summary.status] = counts.get(summary.status, 0) + 1
    listed = max(MAX_LISTED_REFITS - len(report.refits), 0)
    report.refits += summaries[:listed]
    report.unlisted_moved |= moved_stars(summaries[listed:])
