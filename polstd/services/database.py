"""Opening the catalog database for a use case."""

from __future__ import annotations

from polstd.db import UnitOfWork, ensure_ready, make_engine


def open_catalog(url: str | None = None, *, pool_size: int | None = None):
    """An engine on a ready database: a new one is migrated to head (with the built-in data); ``pool_size``:
    see :func:`polstd.db.make_engine`.

    Returns the engine and whether the database was created now.
    """
    engine = make_engine(url, pool_size=pool_size)
    created = ensure_ready(engine)
    return engine, created


def unit_of_work(engine) -> UnitOfWork:
    """A unit of work on ``engine`` (not yet entered)."""
    return UnitOfWork(engine)


def shipped_revision() -> str:
    """The newest migration this polstd ships: the revision of a current catalog."""
    from polstd.db.migrate import shipped_head

    return shipped_head()


def database_health(engine, head: str | None = None) -> dict:
    """``{"reachable", "revision", "head", "current", "error"}`` of the catalog (for ``GET /healthz``);
    ``head``: :func:`shipped_revision`, when the caller has read it once already (a server does)."""
    from polstd.db.migrate import current_revision
    from polstd.errors import PolstdError

    head = head if head is not None else shipped_revision()
    try:
        revision = current_revision(engine)
    except PolstdError as exc:
        return {"reachable": False, "revision": None, "head": head, "current": False, "error": str(exc)}
    return {"reachable": True, "revision": revision, "head": head, "current": revision == head, "error": None}
