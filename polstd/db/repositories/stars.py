"""Stars, their identifiers and their Gaia neighbours."""

from __future__ import annotations

from typing import Any, cast

from sqlalchemy import Table, bindparam, delete, func, insert, select, update

from polstd.catalog.gaia import GAIA_DR3_EPOCH, GaiaQueryStar
from polstd.catalog.identifiers import closest_identifiers, normalize_identifier
from polstd.catalog.simbad import StarIdentity
from polstd.db import tables
from polstd.db.models import GaiaNeighbour, Identifier, Star, utcnow
from polstd.db.records import MatcherSnapshot, NeighbourRecord, SelectionStar, StarRecord
from polstd.db.repositories.common import Repository, bulk_insert, chunks, columns_of
from polstd.errors import NotFoundError

STAR_COLUMNS = (
    "id",
    "name",
    "ra_deg",
    "dec_deg",
    "ecl_lat_deg",
    "gaia_source_id",
    "gaia_g",
    "bp_rp",
    "ruwe",
    "parallax_mas",
    "parallax_err_mas",
    "distance_pc",
    "v_mag",
    "object_type",
    "spectral_type",
    "position_epoch",
    "position_precision_arcsec",
    "pmra_mas_yr",
    "pmdec_mas_yr",
    "position_source",
    "flags",
)


#: A star's columns (Core: a star page reads them without the ORM).
_STARS = select(*(tables.stars.c[name] for name in STAR_COLUMNS))

#: A star found by one of its identifiers, one row per identifier of the star (in their order).
_STAR_BY_IDENTIFIER = (
    _STARS.add_columns(tables.identifiers.c.name.label("identifier"))
    .join(tables.identifiers, tables.identifiers.c.star_id == tables.stars.c.id)
    .where(
        tables.stars.c.id
        == select(tables.identifiers.c.star_id)
        .where(tables.identifiers.c.normalized == bindparam("normalized"))
        .scalar_subquery()
    )
    .order_by(tables.identifiers.c.id)
)


class StarRepository(Repository):
    """Stars and their identifiers."""

    def find_id(self, name: str) -> int | None:
        """The id of the star one of whose identifiers normalizes like ``name``."""
        identifiers = tables.identifiers
        return self.core.scalars(
            select(identifiers.c.star_id).where(identifiers.c.normalized == normalize_identifier(name))
        ).one_or_none()

    def find(self, name: str) -> StarRecord | None:
        """The star one of whose identifiers normalizes like ``name``, with its identifiers (one query: a star
        page asks for one on every request)."""
        rows = self.core.execute(_STAR_BY_IDENTIFIER, {"normalized": normalize_identifier(name)}).all()
        if not rows:
            return None
        return StarRecord(
            **columns_of(rows[0], STAR_COLUMNS), identifiers=tuple(row.identifier for row in rows)
        )

    def get(self, name: str) -> StarRecord:
        """Like :meth:`find`; NotFoundError when there is no such star."""
        star = self.find(name)
        if star is None:
            close = closest_identifiers(name, self.identifier_names())
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise NotFoundError(f"no star called {name!r} in the catalog{hint}")
        return star

    def identifier_names(self) -> list[str]:
        """Every identifier as written (for "did you mean")."""
        return list(self.session.scalars(select(Identifier.name)))

    def by_ids(self, star_ids) -> list[StarRecord]:
        """Stars with their identifiers, in id order."""
        out = []
        stars = tables.stars
        for chunk in chunks(sorted({int(i) for i in star_ids})):
            out += self._records(self.core.execute(_STARS.where(stars.c.id.in_(chunk)).order_by(stars.c.id)))
        return out

    def _records(self, rows) -> list[StarRecord]:
        """Star rows (of :data:`_STARS`; at most one chunk) as records with their identifiers, in one query."""
        rows = list(rows)
        if not rows:
            return []
        identifiers = tables.identifiers
        names: dict[int, list[str]] = {row.id: [] for row in rows}
        for star_id, name in self.core.execute(
            select(identifiers.c.star_id, identifiers.c.name)
            .where(identifiers.c.star_id.in_(list(names)))
            .order_by(identifiers.c.id)
        ):
            names[star_id].append(name)
        return [StarRecord(**columns_of(row, STAR_COLUMNS), identifiers=tuple(names[row.id])) for row in rows]

    def identities(self, star_ids) -> list[StarIdentity]:
        """What a SIMBAD resolution needs of each star (identifiers, position and its quality)."""
        return [
            StarIdentity(
                s.id,
                s.name,
                s.identifiers,
                s.ra_deg,
                s.dec_deg,
                s.position_precision_arcsec,
                s.position_source,
            )
            for s in self.by_ids(star_ids)
        ]

    def identifier_owners(self, keys) -> dict[str, int]:
        """Normalized identifier → the star that holds it, for the ``keys`` held by some star."""
        out = {}
        for chunk in chunks(sorted(set(keys))):
            out.update(
                dict(
                    self.session.execute(
                        select(Identifier.normalized, Identifier.star_id).where(
                            Identifier.normalized.in_(chunk)
                        )
                    ).all()
                )
            )
        return out

    def lock_for_refit(self, star_ids: list[int]) -> None:
        """On PostgreSQL, take the stars' rows (``FOR NO KEY UPDATE``, in id order: two refits never wait
        for each other in a circle) until the transaction ends, so that a concurrent refit of the same stars
        waits and then reads every measurement this one committed.  SQLite writers already take turns."""
        if self.session.get_bind().dialect.name != "postgresql":
            return
        for chunk in chunks(sorted(star_ids)):
            self.session.execute(
                select(Star.id)
                .where(Star.id.in_(chunk))
                .order_by(Star.id)
                .with_for_update(key_share=True)  # FOR NO KEY UPDATE
            ).all()

    def all_ids(self) -> list[int]:
        return list(self.session.scalars(select(Star.id).order_by(Star.id)))

    def names(self) -> list[str]:
        """Every canonical star name."""
        return list(self.core.execute(select(tables.stars.c.name)).scalars())

    def name_map(self, star_ids) -> dict[int, str]:
        """Star id → canonical name."""
        out = {}
        for chunk in chunks([int(i) for i in star_ids]):
            out.update(dict(self.session.execute(select(Star.id, Star.name).where(Star.id.in_(chunk))).all()))
        return out

    def matcher_snapshot(self) -> MatcherSnapshot:
        """Identifiers, Gaia ids and positions of every star (for :class:`polstd.catalog.matching.StarMatcher`)."""
        # Core columns: whole tables are read, without the ORM's row handling.
        stars, names = tables.stars, tables.identifiers
        identifiers = dict(self.core.execute(select(names.c.normalized, names.c.star_id)).all())
        gaia: dict[int, int] = {
            g: i
            for g, i in self.core.execute(
                select(stars.c.gaia_source_id, stars.c.id).where(stars.c.gaia_source_id.is_not(None))
            ).all()
            if g is not None
        }
        rows = self.core.execute(
            select(stars.c.id, stars.c.ra_deg, stars.c.dec_deg).order_by(stars.c.id)
        ).all()
        return MatcherSnapshot(
            identifiers, gaia, [r.id for r in rows], [r.ra_deg for r in rows], [r.dec_deg for r in rows]
        )

    def insert(self, rows: list[dict[str, Any]]) -> list[int]:
        """Bulk-insert stars (canonical names unique); returns their ids in order."""
        if not rows:
            return []
        now = utcnow()
        bulk_insert(self.core, tables.stars, [{"created_at": now, "updated_at": now, **r} for r in rows])
        names = [r["name"] for r in rows]
        by_name = {}
        for chunk in chunks(names):
            by_name.update(
                dict(self.session.execute(select(Star.name, Star.id).where(Star.name.in_(chunk))).all())
            )
        return [by_name[name] for name in names]

    def add_identifiers(self, rows: list[dict[str, Any]]) -> None:
        """Bulk-insert identifiers (star_id, name); the normalized form is computed here unless a row gives
        it (as :attr:`polstd.catalog.matching.MatchRecord.keys` has it)."""
        if rows:
            bulk_insert(
                self.core,
                tables.identifiers,
                [
                    {
                        "star_id": r["star_id"],
                        "name": r["name"],
                        "normalized": r.get("normalized") or normalize_identifier(r["name"]),
                    }
                    for r in rows
                ],
            )

    def fill_missing(self, updates: list[tuple[int, dict[str, Any]]]) -> None:
        """Set star attributes that are still NULL (never overwrite a value already there)."""
        wanted: dict[int, dict[str, Any]] = {}
        for star_id, values in updates:
            slot = wanted.setdefault(star_id, {})
            for key, value in values.items():
                if value is not None and key not in slot:
                    slot[key] = value
        ids = [i for i, v in wanted.items() if v]
        columns = sorted({k for v in wanted.values() for k in v})
        by_columns: dict[tuple[str, ...], list[dict[str, Any]]] = {}
        for chunk in chunks(ids):
            current = {
                row[0]: row._mapping
                for row in self.session.execute(
                    select(Star.id, *[getattr(Star, c) for c in columns]).where(Star.id.in_(chunk))
                )
            }
            for star_id in chunk:
                missing = {k: v for k, v in wanted[star_id].items() if current[star_id][k] is None}
                if missing:
                    by_columns.setdefault(tuple(sorted(missing)), []).append({"star_id_": star_id, **missing})
        for keys, rows in by_columns.items():
            table = cast(Table, Star.__table__)
            statement = (
                update(table)
                .where(table.c.id == bindparam("star_id_"))
                .values({k: bindparam(k) for k in keys})
            )
            self.session.connection().execute(statement, rows)

    def set_values(self, star_id: int, values: dict[str, Any]) -> None:
        """Overwrite some of a star's attributes."""
        self.session.execute(update(Star).where(Star.id == star_id).values(**values, updated_at=utcnow()))

    def without_gaia(self) -> list[GaiaQueryStar]:
        """The stars that have no Gaia DR3 id yet, with what the cross-match needs (position epoch and
        precision, proper motion, V, HIP and TYC numbers)."""
        stars = self.session.execute(
            select(
                Star.id,
                Star.ra_deg,
                Star.dec_deg,
                Star.position_epoch,
                Star.position_precision_arcsec,
                Star.pmra_mas_yr,
                Star.pmdec_mas_yr,
                Star.v_mag,
            )
            .where(Star.gaia_source_id.is_(None))
            .order_by(Star.id)
        ).all()
        catalogue_numbers: dict[int, dict[str, str]] = {}
        for chunk in chunks([s.id for s in stars]):
            for star_id, normalized in self.session.execute(
                select(Identifier.star_id, Identifier.normalized).where(
                    Identifier.star_id.in_(chunk),
                    Identifier.normalized.like("hip %")
                    | Identifier.normalized.like("tyc %")
                    | Identifier.normalized.like("gaia dr3 %"),
                )
            ):
                catalogue, number = normalized.rsplit(" ", 1)
                catalogue_numbers.setdefault(star_id, {}).setdefault(catalogue, number)
        out = []
        for star in stars:
            numbers = catalogue_numbers.get(star.id, {})
            hip, gaia = numbers.get("hip", ""), numbers.get("gaia dr3", "")
            out.append(
                GaiaQueryStar(
                    star.id,
                    star.ra_deg,
                    star.dec_deg,
                    star.position_epoch,
                    star.position_precision_arcsec,
                    star.pmra_mas_yr,
                    star.pmdec_mas_yr,
                    star.v_mag,
                    int(hip) if hip.isdigit() else None,
                    numbers.get("tyc"),
                    int(gaia) if gaia.isdigit() else None,
                )
            )
        return out

    def selection_stars(self) -> list[SelectionStar]:
        stars = tables.stars  # Core columns: the whole table is read, without the ORM's row handling
        columns = ("id", "name", "ra_deg", "dec_deg", "ecl_lat_deg", "gaia_g", "v_mag", "bp_rp", "ruwe")
        rows = self.core.execute(
            select(*(stars.c[c] for c in columns), stars.c.gaia_source_id, stars.c.object_type).order_by(
                stars.c.id
            )
        ).all()
        return [SelectionStar(*r) for r in rows]

    def catalog_version(self) -> tuple:
        """What changes whenever a listing of the catalog could: the stars (count, newest id, last update),
        their identifiers and fits (newest id and count: a refit adds a fit, a replaced night removes some).
        One query on indexes."""
        from polstd.db.models import SerkowskiFit

        row = self.session.execute(
            select(
                select(func.count(Star.id)).scalar_subquery(),
                select(func.max(Star.id)).scalar_subquery(),
                select(func.max(Star.updated_at)).scalar_subquery(),
                select(func.max(Identifier.id)).scalar_subquery(),
                select(func.max(SerkowskiFit.id)).scalar_subquery(),
                select(func.count(SerkowskiFit.id)).scalar_subquery(),
            )
        ).one()
        return tuple(row)

    def normalized_identifiers(self) -> list[tuple[int, str]]:
        """(star id, normalized identifier) of every identifier."""
        rows = self.session.execute(select(Identifier.star_id, Identifier.normalized))
        return [(int(star_id), str(normalized)) for star_id, normalized in rows]

    def neighbours(self) -> list[NeighbourRecord]:
        rows = self.session.execute(
            select(
                GaiaNeighbour.star_id,
                GaiaNeighbour.source_id,
                GaiaNeighbour.separation_arcsec,
                GaiaNeighbour.g_mag,
            )
        ).all()
        return [NeighbourRecord(*r) for r in rows]

    def store_gaia_matches(self, matches) -> tuple[list[int], list[str]]:
        """Write counterparts (Gaia id, G, BP−RP, RUWE, parallax; distance where missing), adopt their DR3
        position, proper motion and epoch, and replace neighbours.

        Returns the ids of the stars updated and the conflicts (a Gaia id that already belongs to another star).
        The stars' row locks (:meth:`lock_for_refit`), taken first, protect each star's delete-then-insert of
        its neighbours against a concurrent import of the same stars on PostgreSQL.
        """
        self.lock_for_refit([match.star_id for match in matches])
        taken = dict(
            self.session.execute(
                select(Star.gaia_source_id, Star.id).where(Star.gaia_source_id.is_not(None))
            ).all()
        )
        conflicts, updated = [], []
        for match in matches:
            star = self.session.get(Star, match.star_id)
            if star is None:
                conflicts.append(f"star id {match.star_id} is not in the catalog")
                continue
            self.session.execute(delete(GaiaNeighbour).where(GaiaNeighbour.star_id == match.star_id))
            if match.neighbours:
                self.session.execute(
                    insert(GaiaNeighbour),
                    [
                        {"star_id": match.star_id, "source_id": s, "separation_arcsec": sep, "g_mag": g}
                        for s, sep, g in match.neighbours
                    ],
                )
            if match.source_id is None:
                continue
            owner = taken.get(match.source_id)
            if owner is not None and owner != match.star_id:
                conflicts.append(
                    f"Gaia DR3 {match.source_id} matches {star.name} but already belongs to star id {owner}"
                )
                continue
            _adopt_gaia(star, match)
            taken[match.source_id] = match.star_id
            updated.append(star.id)
        self.session.flush()
        return updated, conflicts


def _adopt_gaia(star: Star, match) -> None:
    star.gaia_source_id, star.gaia_g, star.bp_rp, star.ruwe = (
        match.source_id,
        match.g,
        match.bp_rp,
        match.ruwe,
    )
    star.parallax_mas, star.parallax_err_mas = match.parallax, match.parallax_error
    if star.distance_pc is None and match.distance_pc is not None:
        star.distance_pc = match.distance_pc
    if match.ra_deg is not None and match.dec_deg is not None:
        star.ra_deg, star.dec_deg, star.ecl_lat_deg = match.ra_deg, match.dec_deg, match.ecl_lat_deg
        star.pmra_mas_yr, star.pmdec_mas_yr = match.pmra_mas_yr, match.pmdec_mas_yr
        star.position_epoch, star.position_precision_arcsec = GAIA_DR3_EPOCH, match.position_error_arcsec
        star.position_source = "Gaia DR3"
    star.updated_at = utcnow()
