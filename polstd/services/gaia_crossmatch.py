"""``polstd gaia``: cross-match the catalog with Gaia DR3, online (astroquery.gaia) or offline."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from polstd.catalog.gaia import (
    MATCH_RADIUS_ARCSEC,
    NEIGHBOUR_RADIUS_ARCSEC,
    UPLOAD_TABLE,
    GaiaQueryStar,
    crossmatch_adql,
    reduce_crossmatch,
    upload_table,
)
from polstd.catalog.readers import read_any_table
from polstd.errors import InputError
from polstd.progress import StageProgress
from polstd.progress import report as progress_report
from polstd.services.refits import fit_input_signature, refit_if_inputs_changed
from polstd.services.watched_sets import moved_stars, queue_watched_budgets

BATCH = 5000


@dataclass
class GaiaReport:
    """What a cross-match did: counts, how the counterparts were found, what could not be matched and why,
    and the stars refitted because their Teff now comes from Gaia BP−RP."""

    queried: int = 0
    matched: int = 0
    with_neighbours: int = 0
    conflicts: list[str] = field(default_factory=list)
    batches: int = 0
    methods: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    refitted: list[str] = field(default_factory=list)
    #: The budget jobs of watched sets queued because a refit moved a member's current fit.
    watched_budget_jobs: list[int] = field(default_factory=list)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def parse_radius(text: str) -> float:
    """``"2arcsec"``, ``"2″"`` or ``"2"`` → arcseconds."""
    value = str(text).strip().lower().replace("″", "").replace("arcsec", "").replace('"', "").strip()
    try:
        radius = float(value)
    except ValueError:
        raise InputError(f"expected a radius such as 2arcsec, got {text!r}", field="radius_arcsec") from None
    if not 0 < radius <= NEIGHBOUR_RADIUS_ARCSEC:
        raise InputError(
            f"the match radius must be in (0, {NEIGHBOUR_RADIUS_ARCSEC:g}] arcsec, got {radius:g}",
            field="radius_arcsec",
        )
    return radius


def _store(uow, result, radius: float, where: str, report: GaiaReport) -> None:
    """Store one result in one transaction, and refit (in it) the measured stars whose Teff source changed."""
    matches = reduce_crossmatch(result, radius, NEIGHBOUR_RADIUS_ARCSEC, where)
    with uow.writes():
        before = {s.id: fit_input_signature(s) for s in uow.stars.by_ids(matches)}
        updated, conflicts = uow.stars.store_gaia_matches(matches.values())
        refits = refit_if_inputs_changed(uow, before, updated)
        report.refitted += [r.star for r in refits]
        names = uow.stars.name_map([m.star_id for m in matches.values() if m.note])
        uow.commit()
    report.watched_budget_jobs += queue_watched_budgets(uow, moved_stars(refits))
    report.matched += len(updated)
    report.with_neighbours += sum(bool(m.neighbours) for m in matches.values())
    report.conflicts += conflicts
    for match in matches.values():
        if match.method and match.star_id in updated:
            report.methods[match.method] = report.methods.get(match.method, 0) + 1
        if match.note:
            report.notes.append(f"{names.get(match.star_id, match.star_id)}: {match.note}")


def _stars_without_gaia(uow) -> list[GaiaQueryStar]:
    with uow:
        return uow.stars.without_gaia()


def crossmatch_online(
    uow,
    radius_arcsec: float = MATCH_RADIUS_ARCSEC,
    gaia=None,
    batch: int = BATCH,
    progress: StageProgress | None = None,
) -> GaiaReport:
    """Query the Gaia archive for the stars without Gaia data, a batch of stars per uploaded table (each
    batch's result stored in a transaction of its own; no transaction is open during a query); ``progress``
    is told ("Gaia archive", stars done, stars)."""
    if gaia is None:
        from astroquery.gaia import Gaia

        gaia = Gaia
    stars = _stars_without_gaia(uow)
    report = GaiaReport(queried=len(stars))
    query = crossmatch_adql()
    for start in range(0, len(stars), batch):
        chunk = stars[start : start + batch]
        table = upload_table(chunk, radius_arcsec)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"{UPLOAD_TABLE}.vot"
            table.write(path, format="votable")
            try:
                job = gaia.launch_job_async(
                    query, upload_resource=str(path), upload_table_name=UPLOAD_TABLE, verbose=False
                )
                result = job.get_results()
            except Exception as exc:  # network and archive errors come in many types
                raise InputError(
                    f"the Gaia archive query failed: {exc}; use 'polstd gaia query --write FILE' "
                    f"and 'polstd gaia import RESULT' instead"
                ) from None
        _store(uow, result, radius_arcsec, "Gaia archive result", report)
        report.batches += 1
        progress_report(progress, "Gaia archive", min(start + batch, len(stars)), len(stars))
    return report


def write_query(uow, path: str | Path, radius_arcsec: float = MATCH_RADIUS_ARCSEC) -> tuple[Path, Path, int]:
    """Write the ADQL (``FILE``) and its upload table (``FILE`` with ``.upload.vot``) for offline use."""
    path = Path(path)
    stars = _stars_without_gaia(uow)
    if not stars:
        raise InputError("every star already has Gaia data; nothing to query")
    from polstd.io.offline_queries import write_query_files

    path, upload = write_query_files(
        path,
        f"polstd Gaia DR3 cross-match: upload {{upload}} as table {UPLOAD_TABLE}",
        crossmatch_adql(),
        upload_table(stars, radius_arcsec),
    )
    return path, upload, len(stars)


def import_result(uow, path: str | Path, radius_arcsec: float = MATCH_RADIUS_ARCSEC) -> GaiaReport:
    """Import the result (VOTable or CSV) of the query written by :func:`write_query`."""
    table, _ = read_any_table(path)
    report = GaiaReport(queried=len(set(table["star_id"])) if "star_id" in table.colnames else 0, batches=1)
    _store(uow, table, radius_arcsec, str(path), report)
    return report
