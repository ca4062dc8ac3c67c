"""Opening the catalog database for a use case."""

from __future__ import annotations

from polstd.db import UnitOfWork, ensure_ready, make_engine


def open_catalog(url: str | None = None):
    """An engine on a ready database: a new one is migrated to head (with the built-in data).

    Returns the engine and whether the database was created now.
    """
    engine = make_engine(url)
    created = ensure_ready(engine)
    return engine, created


def unit_of_work(engine) -> UnitOfWork:
    """A unit of work on ``engine`` (not yet entered)."""
    return UnitOfWork(engine)


def database_health(engine) -> dict:
    """``{"reachable", "revision", "head", "current", "error"}`` of the catalog (for ``GET /healthz``)."""
    from polstd.db.migrate import current_revision, shipped_head
    from polstd.errors import PolstdError

    head = shipped_head()
    try:
        revision = current_revision(engine)
    except PolstdError as exc:
        return {"reachable": False, "revision": None, "head": head, "current": False, "error": str(exc)}
    return {"reachable": True, "revision": revision, "head": head, "current": revision == head, "error": None}
