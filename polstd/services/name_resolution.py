"""``polstd resolve``: names through SIMBAD (astroquery's TAP, uploaded batches, cached), online or offline.

A name asked is first looked up in the cache (``simbad_objects``); only the
others go to SIMBAD, in batches of uploaded names with no transaction open
during a query.  The answers are cached, found or not, and applied to the
catalog stars that hold the names (:func:`polstd.catalog.simbad.star_update`)
in one transaction per batch, which also refits the measured stars whose
Teff source or object type changed.  A name that is not in the catalog is
only resolved and reported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from polstd.catalog.identifiers import display_identifier, normalize_identifier
from polstd.catalog.readers import read_any_table
from polstd.catalog.simbad import (
    UPLOAD_TABLE,
    SimbadObject,
    StarIdentity,
    names_table,
    reduce_result,
    resolve_adql,
    star_update,
)
from polstd.errors import InputError
from polstd.services.refits import fit_input_signature, refit_if_inputs_changed
from polstd.services.watched_sets import moved_stars, queue_watched_budgets
from polstd.sky import ecliptic_latitude

BATCH = 5000
MAX_NAME_LENGTH = 128
_NOT_FOUND = SimbadObject("", False)


@dataclass
class ResolvedName:
    """One name asked: the catalog star that holds it (if any) and SIMBAD's answer."""

    name: str
    star: str | None
    simbad: SimbadObject

    def to_dict(self) -> dict:
        return {"name": self.name, "star": self.star, **self.simbad.to_dict()}


@dataclass
class ResolveReport:
    """What a resolution did."""

    asked: int = 0
    from_cache: int = 0
    queried: int = 0
    batches: int = 0
    names: list[ResolvedName] = field(default_factory=list)
    stars_updated: list[str] = field(default_factory=list)
    identifiers_added: int = 0
    positions_adopted: int = 0
    problems: list[str] = field(default_factory=list)
    refitted: list[str] = field(default_factory=list)
    #: The stars whose current fit the refits moved, and the watched sets' budget jobs queued for them.
    moved: set[str] = field(default_factory=set)
    watched_budget_jobs: list[int] = field(default_factory=list)
    #: Names of no catalog star that SIMBAD does not know, and catalog stars none of whose names it knows.
    not_found: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "asked": self.asked,
            "from_cache": self.from_cache,
            "queried": self.queried,
            "batches": self.batches,
            "not_found": self.not_found,
            "stars_updated": self.stars_updated,
            "identifiers_added": self.identifiers_added,
            "positions_adopted": self.positions_adopted,
            "problems": self.problems,
            "refitted": self.refitted,
            "watched_budget_jobs": self.watched_budget_jobs,
            "names": [n.to_dict() for n in self.names],
        }


@dataclass
class _Targets:
    """The names to resolve: each catalog star with its names (canonical first), and names of no star."""

    stars: list[StarIdentity]
    loose: list[str]

    def names(self) -> list[str]:
        names = [n for s in self.stars for n in dict.fromkeys((s.name, *s.identifiers))] + self.loose
        return list(dict.fromkeys(names))


def _missing(targets: _Targets, cached: dict[str, SimbadObject]) -> list[str]:
    """The names to ask SIMBAD: those not cached, of the loose names and of the stars none of whose names is
    cached as found (a star SIMBAD knows by one name is resolved)."""
    missing = []
    for star in targets.stars:
        names = list(dict.fromkeys((star.name, *star.identifiers)))
        if not any(cached.get(normalize_identifier(n), _NOT_FOUND).found for n in names):
            missing += [n for n in names if normalize_identifier(n) not in cached]
    missing += [n for n in targets.loose if normalize_identifier(n) not in cached]
    return list(dict.fromkeys(missing))


def _targets(uow, names: list[str] | None, all_stars: bool, star_ids) -> _Targets:
    for name in names or []:
        if len(name) > MAX_NAME_LENGTH:
            raise InputError(
                f"a name of {len(name)} characters (at most {MAX_NAME_LENGTH}): {name[:40]}...", field="names"
            )
    with uow:
        ids = set(uow.stars.all_ids() if all_stars else (star_ids or []))
        loose = []
        for name in names or []:
            star_id = uow.stars.find_id(name)
            if star_id is None:
                loose.append(display_identifier(name))
            else:
                ids.add(star_id)
        if not ids and not loose:
            raise InputError("name one or more stars, or give --all", field="names")
        return _Targets(uow.stars.identities(ids), loose)


def _cached(uow, keys, refresh: bool) -> dict[str, SimbadObject]:
    if refresh:
        return {}
    with uow:
        return uow.simbad.get(keys)


def _query(simbad, names: list[str]) -> dict[str, SimbadObject]:
    if simbad is None:
        from astroquery.simbad import Simbad

        simbad = Simbad
    try:
        result = simbad.query_tap(
            resolve_adql(), maxrec=max(2 * len(names), 10000), **{UPLOAD_TABLE: names_table(names)}
        )
    except Exception as exc:  # network and service errors come in many types
        raise InputError(
            f"the SIMBAD query failed: {exc}; use 'polstd resolve --write FILE.adql NAME...' and "
            f"'polstd resolve import RESULT' instead"
        ) from None
    answers = reduce_result(result, "SIMBAD result")
    return {
        normalize_identifier(n): answers.get(
            normalize_identifier(n), SimbadObject(display_identifier(n), False)
        )
        for n in names
    }


def _answer_for(star: StarIdentity, answers: dict[str, SimbadObject]) -> SimbadObject | None:
    """The first found answer among the star's names (canonical first), else the canonical name's."""
    keys = [normalize_identifier(n) for n in dict.fromkeys((star.name, *star.identifiers))]
    found = [answers[k] for k in keys if k in answers and answers[k].found]
    return found[0] if found else answers.get(keys[0])


def _apply(uow, targets: _Targets, answers: dict[str, SimbadObject], report: ResolveReport) -> None:
    """Apply the answers to the stars (in the caller's open unit of work)."""
    wanted = [
        (star, obj) for star in targets.stars if (obj := _answer_for(star, answers)) is not None and obj.found
    ]
    owners = uow.stars.identifier_owners(
        normalize_identifier(n) for _, obj in wanted for n in (obj.main_id, *obj.identifiers) if n
    )
    before = {s.id: fit_input_signature(s) for s in uow.stars.by_ids(s.star_id for s, _ in wanted)}
    identifiers: list[dict[str, Any]] = []
    fills: list[tuple[int, dict[str, Any]]] = []
    positions: list[tuple[int, dict[str, Any]]] = []
    for star, obj in wanted:
        update = star_update(star, obj, owners)
        owners.update({normalize_identifier(n): star.star_id for n in update.identifiers})
        identifiers += [{"star_id": star.star_id, "name": n} for n in update.identifiers]
        fills.append((star.star_id, update.fill))
        if update.position is not None:
            positions.append((star.star_id, update.position))
        report.problems += [f"{star.name}: {p}" for p in update.problems]
        if update.identifiers or update.fill or update.position:
            report.stars_updated.append(star.name)
    uow.stars.add_identifiers(identifiers)
    uow.stars.fill_missing(fills)
    if positions:
        beta = ecliptic_latitude([p["ra_deg"] for _, p in positions], [p["dec_deg"] for _, p in positions])
        for (star_id, position), lat in zip(positions, beta, strict=True):
            uow.stars.set_values(star_id, {**position, "ecl_lat_deg": float(lat)})
    report.identifiers_added += len(identifiers)
    report.positions_adopted += len(positions)
    refits = refit_if_inputs_changed(uow, before, [s.star_id for s, _ in wanted])
    report.refitted += [r.star for r in refits]
    report.moved |= moved_stars(refits)


def _store(
    uow, targets: _Targets, answers: dict[str, SimbadObject], new: list[SimbadObject], report: ResolveReport
) -> None:
    with uow.writes():
        uow.simbad.store(new)
        _apply(uow, targets, answers, report)
        uow.commit()
    report.watched_budget_jobs += queue_watched_budgets(uow, report.moved)
    held = {normalize_identifier(n): s.name for s in targets.stars for n in (s.name, *s.identifiers)}
    report.names = [
        ResolvedName(
            display_identifier(n), held.get(normalize_identifier(n)), answers[normalize_identifier(n)]
        )
        for n in targets.names()
        if normalize_identifier(n) in answers
    ]
    report.not_found = [s.name for s in targets.stars if not (_answer_for(s, answers) or _NOT_FOUND).found]
    report.not_found += [
        n for n in targets.loose if not answers.get(normalize_identifier(n), _NOT_FOUND).found
    ]


def resolve_names(
    uow,
    names: list[str] | None = None,
    *,
    all_stars: bool = False,
    star_ids=None,
    refresh: bool = False,
    simbad=None,
    batch: int = BATCH,
) -> ResolveReport:
    """Resolve names (and every name of the catalog stars named, or of ``star_ids``, or of all stars) through
    SIMBAD, from the cache where possible (``refresh`` asks again); ``simbad`` is an astroquery SimbadClass."""
    targets = _targets(uow, names, all_stars, star_ids)
    wanted = targets.names()
    keys = {normalize_identifier(n) for n in wanted}
    answers = _cached(uow, keys, refresh)
    missing = _missing(targets, answers)
    report = ResolveReport(asked=len(keys), from_cache=len(answers), queried=len(missing))
    new: list[SimbadObject] = []
    for start in range(0, len(missing), batch):
        fetched = _query(simbad, missing[start : start + batch])
        answers.update(fetched)
        new += fetched.values()
        report.batches += 1
    _store(uow, targets, answers, new, report)
    return report


def write_query(
    uow, path: str | Path, names: list[str] | None = None, *, all_stars: bool = False, refresh: bool = False
) -> tuple[Path, Path, int]:
    """Write the ADQL (``FILE``) and its upload table (``FILE`` with ``.upload.vot``) of the names not cached."""
    path = Path(path)
    targets = _targets(uow, names, all_stars, None)
    wanted = targets.names()
    missing = _missing(targets, _cached(uow, {normalize_identifier(n) for n in wanted}, refresh))
    if not missing:
        raise InputError("every name is already resolved (cached); give --refresh to ask SIMBAD again")
    from polstd.io.offline_queries import write_query_files

    path, upload = write_query_files(
        path,
        f"polstd SIMBAD resolution: upload {{upload}} as table {UPLOAD_TABLE} "
        "(SIMBAD TAP, https://simbad.cds.unistra.fr/simbad/sim-tap)",
        resolve_adql(),
        names_table(missing),
    )
    return path, upload, len(missing)


def import_result(uow, path: str | Path) -> ResolveReport:
    """Import the result (VOTable or CSV) of the query written by :func:`write_query`: cache the answers and
    apply them to the catalog stars that hold the names."""
    table, _ = read_any_table(path)
    answers = reduce_result(table, str(path))
    with uow:
        star_ids = {i for key in answers if (i := uow.stars.find_id(key)) is not None}
    targets = _Targets([], []) if not star_ids else _targets(uow, None, False, star_ids)
    targets.loose = [
        o.query
        for k, o in answers.items()
        if k not in {normalize_identifier(n) for s in targets.stars for n in (s.name, *s.identifiers)}
    ]
    report = ResolveReport(asked=len(answers), queried=len(answers), batches=1)
    _store(uow, targets, answers, list(answers.values()), report)
    return report
