"""``polstd ingest honir``: a HONIR night into the catalog; the HONIR constants; the nights.

The files are read and reduced by :mod:`polstd.honir.night_files`; objects are
found by the one star matcher (identifier, then 5″ when the file gives
coordinates); unknown objects fail the night unless ``create_unknown``.  A
night is a source (HONIR, Kanata 1.5-m, the night date, the files with their
SHA-256, the constants version).  The same files again change nothing; other
files for an ingested night are refused unless ``replace``, which swaps the
night's measurements in the same transaction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from polstd.catalog.matching import HONIR_MATCH_RADIUS_ARCSEC, MatchRecord
from polstd.errors import InputError, PolstdError
from polstd.honir.constants import read_constants_table, validate_constants
from polstd.honir.night_files import (
    INSTRUMENT,
    SITE,
    TELESCOPE,
    CombinedRow,
    NightFiles,
    combine_star_band,
    first_set_per_object,
    group_by_star_band,
    read_night,
)
from polstd.honir.reduction import InstrumentConstants
from polstd.polarimetry.fit_inputs import FIT_KINDS, FitMeasurement
from polstd.polarimetry.star_fits import FitSettings, PrecomputedFits, make_design_factory
from polstd.progress import StageProgress
from polstd.services.ingest_conflicts import store_or_report_conflict
from polstd.services.refits import RefitSummary, precompute_planned_fits, refit_in
from polstd.services.star_assignment import assign_stars, new_matcher, plan_assignment
from polstd.services.watched_sets import moved_stars, queue_watched_budgets

IDENTITY_NOTE = (
    "no HONIR constants entered: the identity was used (efficiency 1, no instrumental polarization, "
    "PA zero point 0); enter them with 'polstd honir constants set|import'"
)


@dataclass
class NightReport:
    """What a night ingest did."""

    night: str
    source: str
    files: list[str]
    already_ingested: bool = False
    replaced: bool = False
    constants_version: str = ""
    constants_note: str = ""
    sets: int = 0
    combined: list[CombinedRow] = field(default_factory=list)
    new_stars: list[str] = field(default_factory=list)
    refits: list[RefitSummary] = field(default_factory=list)
    #: The SHA-256 of each file (what makes a re-ingest "already ingested").
    sha256s: list[str] = field(default_factory=list)
    #: Budget jobs queued for the watched sets this night moved (:mod:`polstd.services.watched_sets`).
    watched_jobs: list[int] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "night": self.night,
            "source": self.source,
            "files": self.files,
            "already_ingested": self.already_ingested,
            "replaced": self.replaced,
            "constants_version": self.constants_version,
            "constants_note": self.constants_note,
            "sets": self.sets,
            "combined": [c.__dict__ for c in self.combined],
            "new_stars": self.new_stars,
            "refits": [r.to_dict() for r in self.refits],
            "watched_budget_jobs": self.watched_jobs,
        }


def constants_by_band(uow, version: str | None) -> tuple[dict[str, InstrumentConstants], str, str]:
    """The constants to apply per band, their version, and a note for the output."""
    rows = uow.honir_constants.version(version)
    if version is not None and not rows:
        raise InputError(
            f"no HONIR constants version {version!r} (see 'polstd honir constants show')",
            field="constants_version",
        )
    if not rows:
        return {}, "identity", IDENTITY_NOTE
    constants = {
        r.band: InstrumentConstants(r.version, r.band, r.efficiency, r.q_inst, r.u_inst, r.pa_zero_deg)
        for r in rows
    }
    return constants, rows[0].version, f"HONIR constants version {rows[0].version}"


def _night_source(uow, night: NightFiles, name: str, replace: bool, report: NightReport) -> int | None:
    """The night's source id (None when these exact files were ingested before); replaced contents' stars are
    returned through ``report`` (``replaced``). The source's row lock, taken here, protects the replace's
    delete-then-insert against a concurrent replacer of the same night."""
    source = uow.sources.by_name(name, lock=True)
    if source is not None:
        if {f.sha256 for f in source.files} == night.hashes and not replace:
            report.already_ingested = True
            return None
        if not replace:
            raise InputError(
                f"night {night.date} was ingested before from other files; give --replace to replace "
                f"its measurements with these files",
                file=night.path,
            )
        report.replaced = True
        return source.id
    for digest in night.hashes:
        earlier = uow.sources.by_file_sha(digest)
        if earlier is not None:
            raise InputError(f"this file was already ingested as part of {earlier.name}", file=night.path)
    return uow.sources.create(
        kind="night", name=name, instrument=INSTRUMENT, telescope=TELESCOPE, site=SITE, night_date=night.date
    )


def _honir_matcher(uow):
    """The matcher of a night's objects: 5″ (the pointing's precision), nearest star only."""
    return new_matcher(uow, HONIR_MATCH_RADIUS_ARCSEC, nearest_only=True)


def _refuse_contradicted(uow, matcher, unknown: list) -> None:
    """One line for the first unknown object whose position is a catalog star that its name contradicts
    (another number of the same catalogue): such a name is never attached to a neighbour."""
    for s in unknown:
        found = matcher.contradicting_neighbour(MatchRecord((s.object,), None, s.ra, s.dec))
        if found is None:
            continue
        star_id, separation = found
        star = uow.stars.get(uow.stars.name_map([star_id])[star_id])
        raise InputError(
            f"object {s.object!r} is {separation:.1f}″ from {star.name}, whose identifiers number the same "
            f"catalogue differently ({', '.join(star.identifiers)}): not attached "
            f"to any star; correct the name, or give --create-unknown to make it a new star",
            file=s.file,
            line=s.line,
            field="object",
        )


def _objects(uow, night: NightFiles, create_unknown: bool, report: NightReport) -> dict[str, int]:
    """Normalized object name → star id, creating the unknown objects when allowed."""
    first = first_set_per_object(night.sets)
    records = [MatchRecord((s.object,), None, s.ra, s.dec) for s in first.values()]
    matcher = _honir_matcher(uow)
    assignment = assign_stars(uow, records, create=False, matcher=matcher)
    unknown = [list(first.values())[i] for i in assignment.unknown]
    if unknown and not create_unknown:
        _refuse_contradicted(uow, matcher, unknown)
        raise InputError(
            f"unknown object(s) not in the catalog: {', '.join(s.object for s in unknown)}; add them "
            f"first or give --create-unknown (with ra/dec)",
            file=night.path,
        )
    for s in unknown:
        if s.ra is None:
            raise InputError(
                f"cannot create {s.object!r}: the night gives no ra/dec for it",
                file=s.file,
                line=s.line,
                field="ra",
            )
    if unknown:
        created = assign_stars(
            uow, [MatchRecord((s.object,), None, s.ra, s.dec) for s in unknown], matcher=matcher
        )
        report.new_stars = created.created
        for i, star_id in zip(assignment.unknown, created.star_ids, strict=True):
            assignment.star_ids[i] = star_id
    return dict(zip(first, assignment.assigned(), strict=True))


def _store_sets(
    uow, night: NightFiles, source_id: int, star_of: dict[str, int], *, library, report: NightReport
) -> set[int]:
    rows, touched = [], set()
    for (star_id, band), members in group_by_star_band(night.sets, star_of).items():
        filter_name = f"HONIR_{band}"
        measurement_rows, combined = combine_star_band(
            members, filter_name, library.get(filter_name).effective_wavelength_nm
        )
        rows += [{**row, "star_id": star_id, "source_id": source_id} for row in measurement_rows]
        report.combined.append(combined)
        touched.add(star_id)
    uow.measurements.insert(rows)
    report.sets = len(night.sets)
    return touched


def ingest_night(
    uow,
    path: str | Path,
    *,
    create_unknown: bool = False,
    replace: bool = False,
    constants_version: str | None = None,
    settings: FitSettings = FitSettings(),
    progress: StageProgress | None = None,
    by: str | None = None,
) -> NightReport:
    """Ingest a HONIR night (a file or a directory) and refit its stars, in one transaction; then queue the
    budgets of the watched sets whose members' fits moved (``by``: who ingested, for the audit log)."""
    factory = make_design_factory(settings.spectra_dir)
    report = NightReport(night="", source="", files=[])
    with uow:  # the fits, computed before the write transaction (other writers do not wait for them)
        ahead = _fits_ahead(
            uow,
            path,
            create_unknown=create_unknown,
            replace=replace,
            constants_version=constants_version,
            settings=settings,
            factory=factory,
            progress=progress,
        )
    stored = store_or_report_conflict(
        uow,
        lambda fresh: _store_night(
            uow,
            path,
            fresh,
            create_unknown=create_unknown,
            replace=replace,
            constants_version=constants_version,
            settings=settings,
            factory=factory,
            ahead=ahead,
        ),
        report,
        lambda fresh: fresh.sha256s,
    )
    stored.watched_jobs = queue_watched_budgets(uow, moved_stars(stored.refits), by=by)
    return stored


def _fits_ahead(
    uow, path, *, create_unknown: bool, replace: bool, constants_version, settings, factory, progress
) -> PrecomputedFits | None:
    """The fits of the night's stars from a read of the catalog (None when the night cannot be planned so:
    the write transaction then reports why, or fits inside)."""
    try:
        constants, _, _ = constants_by_band(uow, constants_version)
        night = read_night(path, constants)
    except PolstdError:
        return None
    name = f"HONIR night {night.date.isoformat()}"
    if uow.sources.by_name(name) is not None and not replace:
        return None
    first = first_set_per_object(night.sets)
    records = [MatchRecord((s.object,), None, s.ra, s.dec) for s in first.values()]
    matcher = _honir_matcher(uow)
    known = plan_assignment(uow, records, create=False, matcher=matcher)
    unknown = [i for i, star_id in enumerate(known.star_of) if star_id is None]
    if unknown and (not create_unknown or any(records[i].ra is None for i in unknown)):
        return None
    plan = known
    targets: list[int | None] = list(known.star_of)
    if unknown:
        plan = plan_assignment(uow, [records[i] for i in unknown], matcher=matcher)
        for i, target in zip(unknown, plan.targets(), strict=True):
            targets[i] = target
    star_of = {key: int(t) for key, t in zip(first, targets, strict=True) if t is not None}
    if len(star_of) != len(first):
        return None
    added: dict[int, list[FitMeasurement]] = {}
    for (star_id, band), members in group_by_star_band(night.sets, star_of).items():
        filter_name = f"HONIR_{band}"
        rows, _ = combine_star_band(
            members, filter_name, factory.library.get(filter_name).effective_wavelength_nm
        )
        added.setdefault(star_id, []).extend(
            FitMeasurement.from_row(row, name) for row in rows if row["kind"] in FIT_KINDS
        )
    return precompute_planned_fits(
        uow,
        plan,
        added,
        settings=settings,
        factory=factory,
        progress=progress,
        replaced_source=name if replace else None,
    )


def _store_night(
    uow,
    path,
    report: NightReport,
    *,
    create_unknown: bool,
    replace: bool,
    constants_version: str | None,
    settings: FitSettings,
    factory,
    ahead: PrecomputedFits | None,
) -> NightReport:
    """The writes of a night: one transaction, as a writer (``report`` is filled in place)."""
    with uow.writes():
        constants, version, note = constants_by_band(uow, constants_version)
        night = read_night(path, constants)
        name = f"HONIR night {night.date.isoformat()}"
        report.night, report.source, report.files = (
            night.date.isoformat(),
            name,
            [t.path for t in night.tables],
        )
        report.constants_version, report.constants_note = version, note
        report.sha256s = [t.sha256 for t in night.tables]
        source_id = _night_source(uow, night, name, replace, report)
        if source_id is None:
            return report
        touched = set(uow.sources.delete_contents(source_id)) if report.replaced else set()
        uow.sources.update(
            source_id,
            constants_version=version,
            meta={"files": [Path(t.path).name for t in night.tables], "constants_note": note},
        )
        uow.sources.add_files(source_id, [(Path(t.path).name, t.sha256) for t in night.tables])
        star_of = _objects(uow, night, create_unknown, report)
        touched |= _store_sets(uow, night, source_id, star_of, library=factory.library, report=report)
        uow.flush()
        report.refits = refit_in(uow, touched, settings, factory, precomputed=ahead)
        uow.commit()
    return report


# ---- constants -------------------------------------------------------------------------------------------


def _add_constants(uow, row, where: dict) -> None:
    if any(r.band == row.band for r in uow.honir_constants.version(row.version)):
        raise InputError(
            f"constants version {row.version!r} already has band {row.band}; versions are immutable, "
            f"enter a new version",
            field="version",
            **where,
        )
    uow.honir_constants.add(
        version=row.version,
        band=row.band,
        efficiency=row.efficiency,
        q_inst=row.q_inst,
        u_inst=row.u_inst,
        pa_zero_deg=row.pa_zero_deg,
        note=row.note,
    )


def set_constants(
    uow,
    version: str,
    band: str,
    *,
    efficiency: float,
    q_inst: float,
    u_inst: float,
    pa_zero_deg: float,
    note: str | None = None,
) -> None:
    """Add one band of a constants version (a version, once written, is not changed)."""
    row = validate_constants(
        version, band, efficiency=efficiency, q_inst=q_inst, u_inst=u_inst, pa_zero_deg=pa_zero_deg, note=note
    )
    with uow.writes():
        _add_constants(uow, row, {})
        uow.commit()


def import_constants(uow, path: str | Path) -> int:
    """Import a constants table, all rows or none."""
    rows = read_constants_table(path)
    with uow.writes():
        for line, row in rows:
            _add_constants(uow, row, {"file": str(path), "line": line})
        uow.commit()
    return len(rows)
