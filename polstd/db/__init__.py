"""The database layer: the only part of polstd that imports SQLAlchemy.

Names are imported when first used (a command that only lists sets does not load the repositories it
does not touch, nor Alembic).
"""

from polstd.lazy_names import lazy_names

_EXPORTS = {
    "UnitOfWork": "polstd.db.unit_of_work",
    "backup_sqlite": "polstd.db.engine",
    "check_database": "polstd.db.engine",
    "make_engine": "polstd.db.engine",
    "resolve_database_url": "polstd.db.engine",
    "session_scope": "polstd.db.engine",
    "current_revision": "polstd.db.migrate",
    "downgrade": "polstd.db.migrate",
    "ensure_ready": "polstd.db.migrate",
    "head_revision": "polstd.db.migrate",
    "upgrade": "polstd.db.migrate",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_names(__name__, globals(), _EXPORTS)
