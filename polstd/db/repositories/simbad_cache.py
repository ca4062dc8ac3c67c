"""SIMBAD answers cached by the name asked (found or not), so a name is sent to SIMBAD once."""

from __future__ import annotations

from sqlalchemy import delete, insert, select, text

from polstd.catalog.simbad import SimbadObject
from polstd.db.models import SimbadObject as SimbadRow
from polstd.db.models import utcnow
from polstd.db.repositories.common import Repository, chunks

CACHED_FIELDS = (
    "main_id",
    "ra_deg",
    "dec_deg",
    "coo_err_arcsec",
    "pmra_mas_yr",
    "pmdec_mas_yr",
    "parallax_mas",
    "v_mag",
    "spectral_type",
    "object_type",
)


#: The PostgreSQL advisory lock of the SIMBAD cache's writers ("simbad" in ASCII; the migrations use "polstd").
CACHE_LOCK_KEY = 0x73696D626164


class SimbadCacheRepository(Repository):
    """The ``simbad_objects`` table."""

    def get(self, keys) -> dict[str, SimbadObject]:
        """Cached answers for the normalized names ``keys``."""
        out = {}
        for chunk in chunks(sorted(set(keys))):
            for row in self.session.scalars(select(SimbadRow).where(SimbadRow.query.in_(chunk))):
                out[row.query] = SimbadObject(
                    row.query,
                    row.found,
                    **{f: getattr(row, f) for f in CACHED_FIELDS},
                    identifiers=tuple(row.identifiers or ()),
                )
        return out

    def store(self, objects) -> None:
        """Store (replace) the answers, keyed by their normalized name.

        On PostgreSQL the cache's transaction-scoped advisory lock (:data:`CACHE_LOCK_KEY`) protects the
        delete-then-insert: two resolvers of the same names would each delete only the rows they saw and then
        both insert (a unique-key failure). SQLite writers already take turns."""
        if self.session.get_bind().dialect.name == "postgresql":
            self.session.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": CACHE_LOCK_KEY})
        objects = {o.key: o for o in objects}
        for chunk in chunks(sorted(objects)):
            self.session.execute(delete(SimbadRow).where(SimbadRow.query.in_(chunk)))
        if objects:
            now = utcnow()
            self.session.execute(
                insert(SimbadRow),
                [
                    {
                        "query": key,
                        "found": o.found,
                        **{f: getattr(o, f) for f in CACHED_FIELDS},
                        "identifiers": list(o.identifiers),
                        "fetched_at": now,
                    }
                    for key, o in objects.items()
                ],
            )
