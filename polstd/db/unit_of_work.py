"""The unit of work: one database transaction and the repositories that work in it (cosmicpython's pattern).

A use case is given a :class:`UnitOfWork` and decides its transactions::

    with uow:
        star = uow.stars.get("HD 204827")
        uow.measurements.insert(rows)
        uow.commit()

Leaving the block without :meth:`UnitOfWork.commit` rolls everything back, so a
failure part-way leaves the database as it was.  A ``with uow:`` inside an
open one joins the open transaction (its commit is the outer one's), so use
cases can call each other.

``UnitOfWork(engine, read_only=True)`` is for requests that only read (the service's pages): the database
refuses a write in it (SQLite's ``query_only``; on PostgreSQL a ``READ ONLY`` transaction), and each block
ends with ``COMMIT`` (the same as a rollback for a transaction that cannot write), because on PostgreSQL a
rollback makes the driver forget the statements it has prepared on the server, which a service asks for
again on every page.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from typing import TYPE_CHECKING

from sqlalchemy import Connection, Engine

from polstd.db.locking import as_conflict, begin_connection, translated_conflicts
from polstd.db.repositories.common import DatabaseAccess

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from polstd.db.repositories.accounts import AccountRepository
    from polstd.db.repositories.budget_runs import BudgetRunRepository
    from polstd.db.repositories.calibrator_sets import CalibratorSetRepository
    from polstd.db.repositories.fits import FitRepository
    from polstd.db.repositories.honir_constants import HonirConstantsRepository
    from polstd.db.repositories.jobs import AuditRepository, JobRepository
    from polstd.db.repositories.plans import PlanRepository
    from polstd.db.repositories.selections import SelectionRepository
    from polstd.db.repositories.simbad_cache import SimbadCacheRepository
    from polstd.db.repositories.sources import MeasurementRepository, SourceRepository
    from polstd.db.repositories.stars import StarRepository

#: Each repository attribute: its module and class (imported on first use, so a use case loads only the
#: repositories, and the core modules behind them, that it touches).
REPOSITORIES = {
    "stars": ("polstd.db.repositories.stars", "StarRepository"),
    "sources": ("polstd.db.repositories.sources", "SourceRepository"),
    "measurements": ("polstd.db.repositories.sources", "MeasurementRepository"),
    "fits": ("polstd.db.repositories.fits", "FitRepository"),
    "sets": ("polstd.db.repositories.calibrator_sets", "CalibratorSetRepository"),
    "selections": ("polstd.db.repositories.selections", "SelectionRepository"),
    "budget_runs": ("polstd.db.repositories.budget_runs", "BudgetRunRepository"),
    "plans": ("polstd.db.repositories.plans", "PlanRepository"),
    "honir_constants": ("polstd.db.repositories.honir_constants", "HonirConstantsRepository"),
    "simbad": ("polstd.db.repositories.simbad_cache", "SimbadCacheRepository"),
    "accounts": ("polstd.db.repositories.accounts", "AccountRepository"),
    "jobs": ("polstd.db.repositories.jobs", "JobRepository"),
    "audit": ("polstd.db.repositories.jobs", "AuditRepository"),
}


class UnitOfWork:
    """Repositories over one session and transaction of ``engine``."""

    stars: StarRepository
    sources: SourceRepository
    measurements: MeasurementRepository
    fits: FitRepository
    sets: CalibratorSetRepository
    selections: SelectionRepository
    budget_runs: BudgetRunRepository
    plans: PlanRepository
    honir_constants: HonirConstantsRepository
    simbad: SimbadCacheRepository
    accounts: AccountRepository
    jobs: JobRepository
    audit: AuditRepository

    def __init__(
        self,
        engine: Engine,
        *,
        lock_timeout_s: float | None = None,
        on_wait: Callable[[str], None] | None = None,
        read_only: bool = False,
    ):
        self.engine = engine
        self.read_only = read_only
        self._access: DatabaseAccess | None = None
        self._depth = 0
        self._committed = False
        self._repositories: dict[str, object] = {}
        self._write = False
        self.lock_timeout_s = lock_timeout_s
        self.on_wait = on_wait

    def writes(self) -> UnitOfWork:
        """Mark the next (outermost) ``with`` block as a writer: on SQLite it takes the write lock when it
        begins (``BEGIN IMMEDIATE``), so that what it read cannot be changed under it by another writer, and
        it waits for a writer that holds the lock — saying so through ``on_wait`` — up to ``lock_timeout_s``;
        on PostgreSQL it waits for the rows it locks up to the same timeout."""
        if self.read_only:
            raise ValueError("a read_only unit of work cannot write")
        if self._depth == 0:
            self._write = True
        return self

    @property
    def dialect(self) -> str:
        return self.engine.dialect.name

    def __enter__(self) -> UnitOfWork:
        self._depth += 1
        if self._depth > 1:
            return self
        write, self._write = self._write, False
        connection = begin_connection(
            self.engine,
            write=write,
            read_only=self.read_only,
            timeout_s=self.lock_timeout_s,
            on_wait=self.on_wait,
        )
        self._access = DatabaseAccess(connection, _orm_session)
        self._committed = False
        self._repositories = {}
        return self

    def __getattr__(self, name: str):
        # Only called for attributes not found normally: the repositories, built on first use in a session.
        if name not in REPOSITORIES:
            raise AttributeError(f"UnitOfWork has no attribute {name!r}")
        access = self.__dict__.get("_access")
        if access is None:
            raise RuntimeError(f"uow.{name} outside 'with uow:'")
        repositories = self.__dict__["_repositories"]
        if name not in repositories:
            module, cls = REPOSITORIES[name]
            repositories[name] = getattr(import_module(module), cls)(access)
        return repositories[name]

    @property
    def session(self) -> Session | None:
        """The ORM session of the open block (made on first use; None outside ``with uow:``)."""
        return None if self._access is None else self._access.session

    def __exit__(self, exc_type, exc, traceback) -> None:
        self._depth -= 1
        if self._depth > 0:
            return
        access, self._access = self._access, None
        if access is None:
            return
        connection, session = access.connection, access.session_if_open
        assert isinstance(connection, Connection)
        try:
            if exc_type is None and self._committed:
                with translated_conflicts():
                    if session is not None:
                        session.commit()
                    connection.commit()
            elif exc_type is None and self.read_only:
                if session is not None:
                    session.close()
                    session = None
                connection.commit()  # nothing to undo: a commit keeps the driver's prepared statements
            elif session is not None:
                session.rollback()
        finally:
            if session is not None:
                session.close()
            if connection.in_transaction():
                connection.rollback()
            connection.close()
        if exc is not None and (translated := as_conflict(exc)) is not None:
            # A write inside the block met a concurrent writer: rolled back above, said as a conflict.
            raise translated from None

    def commit(self) -> None:
        """Commit when the outermost block ends (an inner block's commit is the outer block's)."""
        if self._access is None:
            raise RuntimeError("commit() outside 'with uow:'")
        if self._depth == 1:
            self.flush()  # a conflict raised here is translated by __exit__
            self._committed = True
        # Inside a nested block: the outer block decides.

    def flush(self) -> None:
        session = None if self._access is None else self._access.session_if_open
        if session is not None:
            session.flush()


def _orm_session(connection: Connection) -> Session:
    # Imported here: a unit of work that only reads tables never loads the ORM.
    from sqlalchemy.orm import Session

    return Session(
        bind=connection, expire_on_commit=False, autoflush=True, join_transaction_mode="rollback_only"
    )
