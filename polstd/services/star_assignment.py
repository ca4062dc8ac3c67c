"""Assigning the records of an ingest to catalog stars, creating the new ones (one path for every ingest).

The matching rules are :mod:`polstd.catalog.matching`'s; here the catalog is
read once, every record is matched, the unmatched ones that are one star are
grouped, and new stars, new identifiers and missing photometry are written in
bulk.
"""

from __future__ import annotations

from collections import ChainMap
from collections.abc import Container, MutableMapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from polstd.catalog.matching import MatchRecord, StarMatcher, group_records
from polstd.sky import ecliptic_latitude

#: Star attributes a record may bring (filled only where the catalog has none).
STAR_ATTRIBUTES = ("v_mag", "gaia_g", "distance_pc", "spectral_type", "object_type", "bp_rp")
#: What goes with a new star's position (never filled into a star positioned by another source).
POSITION_ATTRIBUTES = ("position_epoch", "position_precision_arcsec", "position_source")


@dataclass
class Assignment:
    """The star of every record, and what was created."""

    star_ids: list[int | None]
    created: list[str] = field(default_factory=list)
    matched_stars: int = 0

    @property
    def unknown(self) -> list[int]:
        return [i for i, s in enumerate(self.star_ids) if s is None]

    def assigned(self) -> list[int]:
        """The star ids once every record has one (the caller has refused or created the unknown ones)."""
        ids = [s for s in self.star_ids if s is not None]
        if len(ids) != len(self.star_ids):
            raise RuntimeError(f"records {self.unknown} have no star")
        return ids


def new_matcher(uow, radius_arcsec: float | None = None, *, nearest_only: bool = False) -> StarMatcher:
    """The star matcher over the catalog as it is in this unit of work (``nearest_only``: see
    :class:`~polstd.catalog.matching.StarMatcher`)."""
    snapshot = uow.stars.matcher_snapshot()
    matcher = StarMatcher(
        snapshot.identifiers,
        snapshot.gaia,
        snapshot.star_ids,
        snapshot.ra,
        snapshot.dec,
        nearest_only=nearest_only,
    )
    if radius_arcsec is not None:
        matcher.radius_arcsec = radius_arcsec
    return matcher


def _taken_names(uow, matcher: StarMatcher) -> set[str]:
    """The catalog's canonical star names, case-folded: read once per matcher (a file streamed in blocks
    keeps one matcher), then kept by :func:`assign_stars` as it creates stars."""
    if matcher.taken_names is None:
        matcher.taken_names = {n.casefold() for n in uow.stars.names()}
    return matcher.taken_names


def _new_star_rows(
    uow,
    records: list[MatchRecord],
    clusters: list[list[int]],
    attributes: list[dict[str, Any]],
    matcher: StarMatcher,
) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    taken, batch = _taken_names(uow, matcher), set()
    for cluster in clusters:
        positioned = next(i for i in cluster if records[i].ra is not None)
        first = records[positioned]
        gaia_ids = [records[i].gaia_source_id for i in cluster if records[i].gaia_source_id]
        name = " ".join(first.names[0].split())
        if name.casefold() in taken or name.casefold() in batch:  # canonical names are unique: a clash
            name = f"{name} ({first.ra:.4f}{first.dec:+.4f})"  # gets the position appended
        batch.add(name.casefold())
        row: dict[str, Any] = {
            "name": name,
            "ra_deg": first.ra,
            "dec_deg": first.dec,
            "gaia_source_id": gaia_ids[0] if gaia_ids and gaia_ids[0] not in matcher.gaia else None,
        }
        row.update(_first_attributes([attributes[i] for i in cluster]))
        row.update({key: attributes[positioned].get(key) for key in POSITION_ATTRIBUTES})
        rows.append(row)
    betas = np.atleast_1d(ecliptic_latitude([r["ra_deg"] for r in rows], [r["dec_deg"] for r in rows]))
    for row, beta in zip(rows, betas, strict=True):
        row["ecl_lat_deg"] = float(beta)
    return rows


def _first_attributes(attributes: list[dict[str, Any]]) -> dict[str, Any]:
    """Each star attribute's first value among a cluster's records (None when none has it)."""
    if len(attributes) == 1:  # most new stars come from one record
        only = attributes[0]
        return {key: only.get(key) for key in STAR_ATTRIBUTES}
    return {
        key: next((a[key] for a in attributes if a.get(key) is not None), None) for key in STAR_ATTRIBUTES
    }


def _new_identifiers(
    records: list[MatchRecord], star_of: list[int | None], stored: Container[str]
) -> list[dict[str, Any]]:
    """Names not yet in the catalog, each for the first star it came with."""
    new_names: dict[str, dict[str, Any]] = {}
    for record, star_id in zip(records, star_of, strict=True):
        if star_id is None:
            continue
        for name, key in zip(record.names, record.keys, strict=True):
            if key not in stored and key not in new_names:
                new_names[key] = {"star_id": star_id, "name": name, "normalized": key}
    return list(new_names.values())


def _photometry_updates(
    records, star_of, attributes, matched: list[int], gaia_owner: MutableMapping[int, int]
):
    """Missing star attributes brought by matched records (a Gaia id only when no other star holds it)."""
    updates = []
    for i in matched:
        # the values a record brings (None fills nothing: a record with none adds no update)
        values = {k: v for k in STAR_ATTRIBUTES if (v := attributes[i].get(k)) is not None}
        gaia = records[i].gaia_source_id
        if gaia is not None and gaia_owner.setdefault(gaia, star_of[i]) == star_of[i]:
            values["gaia_source_id"] = gaia
        if values:
            updates.append((star_of[i], values))
    return updates


@dataclass
class AssignmentPlan:
    """Where every record of an ingest goes, decided from a read of the catalog before anything is written:
    an existing star, or a new star (a cluster of records, with the row it will be created from)."""

    records: list[MatchRecord]
    attributes: list[dict[str, Any]]
    matcher: StarMatcher
    star_of: list[int | None]
    clusters: list[list[int]] = field(default_factory=list)
    new_rows: list[dict[str, Any]] = field(default_factory=list)

    def targets(self) -> list[int | None]:
        """Per record: its existing star's id, ``-(k + 1)`` for the k-th new star, or None (no star)."""
        out = list(self.star_of)
        for k, cluster in enumerate(self.clusters):
            for i in cluster:
                out[i] = -(k + 1)
        return out

    def filled_attributes(self) -> dict[int, dict[str, Any]]:
        """Per existing star: the attributes its matched records bring (the first value of each), which the
        ingest stores where the star has none."""
        out: dict[int, dict[str, Any]] = {}
        for i, star_id in enumerate(self.star_of):
            if star_id is None:
                continue
            slot = out.setdefault(star_id, {})
            for key in STAR_ATTRIBUTES:
                value = self.attributes[i].get(key)
                if value is not None and key not in slot:
                    slot[key] = value
        return out


def plan_assignment(
    uow,
    records: list[MatchRecord],
    *,
    attributes: list[dict[str, Any]] | None = None,
    create: bool = True,
    radius_arcsec: float | None = None,
    matcher: StarMatcher | None = None,
) -> AssignmentPlan:
    """Match every record (Gaia id, identifier, position) and, with ``create``, group the unmatched ones
    into the new stars they make (a cluster that no record places on the sky makes none).  Reads only.
    ``matcher``: the catalog as a caller keeps it across blocks of one file (else read now)."""
    attributes = attributes or [{} for _ in records]
    matcher = matcher if matcher is not None else new_matcher(uow, radius_arcsec)
    star_of = matcher.match_all(records)
    plan = AssignmentPlan(records, attributes, matcher, star_of)
    pending = [i for i, s in enumerate(star_of) if s is None] if create else []
    if pending:
        # A cluster can be created when one of its records has a position (the others may name it only).
        clusters = [
            [pending[k] for k in cluster]
            for cluster in group_records([records[i] for i in pending], matcher.radius_arcsec)
        ]
        plan.clusters = [c for c in clusters if any(records[i].ra is not None for i in c)]
        plan.new_rows = _new_star_rows(uow, records, plan.clusters, attributes, matcher)
    return plan


def _still_valid(
    uow, planned: AssignmentPlan, records: list[MatchRecord], attributes, radius_arcsec: float | None
) -> bool:
    """Whether ``planned`` (made from these records before this transaction) still holds: the same records
    and attributes, and the catalog, read again now, as it was then (the plan is a function of those)."""
    if len(planned.records) != len(records) or any(
        a is not b for a, b in zip(planned.records, records, strict=True)
    ):
        return False
    if attributes is not None and planned.attributes != attributes:
        return False
    fresh = new_matcher(uow, radius_arcsec)
    if not planned.matcher.same_catalog(fresh):
        return False
    return planned.matcher.taken_names is None or _taken_names(uow, fresh) == planned.matcher.taken_names


def assign_stars(
    uow,
    records: list[MatchRecord],
    *,
    attributes: list[dict[str, Any]] | None = None,
    create: bool = True,
    radius_arcsec: float | None = None,
    matcher: StarMatcher | None = None,
    planned: AssignmentPlan | None = None,
) -> Assignment:
    """Match every record (Gaia id, identifier, position) and, with ``create``, create the unmatched stars
    (a star that no record of it places on the sky stays unassigned: None).  New identifiers and missing
    photometry are stored.  With ``matcher`` (kept by the caller across the blocks of one file) the stars
    created and the names learned are added to it, so that the next block matches them.  ``planned``: the
    :func:`plan_assignment` of the same records and options made before this transaction, used when the
    catalog has not changed since (else the records are matched again)."""
    if (
        planned is not None
        and matcher is None
        and _still_valid(uow, planned, records, attributes, radius_arcsec)
    ):
        plan = planned
    else:
        plan = plan_assignment(
            uow, records, attributes=attributes, create=create, radius_arcsec=radius_arcsec, matcher=matcher
        )
    matcher, attributes = plan.matcher, plan.attributes
    # the matcher's maps as they were before this batch (read, not copied: a whole catalog's worth per block)
    stored, gaia_owner = matcher.identifiers, ChainMap({}, matcher.gaia)
    star_of = list(plan.star_of)
    assignment = Assignment(star_of, matched_stars=len({s for s in star_of if s is not None}))
    matched = [i for i, s in enumerate(star_of) if s is not None]
    for star_id, cluster, row in zip(
        uow.stars.insert(plan.new_rows), plan.clusters, plan.new_rows, strict=True
    ):
        assignment.created.append(row["name"])
        if row["gaia_source_id"] is not None:
            gaia_owner[row["gaia_source_id"]] = star_id
        for i in cluster:
            star_of[i] = star_id
    if matcher.taken_names is not None:
        matcher.taken_names.update(row["name"].casefold() for row in plan.new_rows)
    uow.stars.add_identifiers(_new_identifiers(records, star_of, stored))
    uow.stars.fill_missing(_photometry_updates(records, star_of, attributes, matched, gaia_owner))
    for record, star_id in zip(records, star_of, strict=True):  # the matcher (the caller's, or the plan's)
        if star_id is not None:  # learns what was created and named, for the next batch
            matcher.add(star_id, record)
    return assignment
