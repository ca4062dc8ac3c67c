"""Transactions that wait for other writers instead of failing, and conflicts named instead of tracebacks.

* A *writing* unit of work on SQLite begins with ``BEGIN IMMEDIATE``: it takes the write lock before it
  reads, so what it read cannot change before it writes (a deferred transaction that read and then finds
  another writer committed fails at once with "database is locked", however long the busy timeout).  When
  another writer holds the lock it first says so (``on_wait``), then waits up to the lock timeout.
* On PostgreSQL the same timeout bounds the wait for row locks (``lock_timeout``).
* A unique key that a concurrent writer committed first becomes a :class:`~polstd.errors.ConflictError`
  naming the constraint, which the use cases turn into their ordinary message ("already ingested").
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from sqlalchemy import Connection, Engine, text
from sqlalchemy.exc import IntegrityError, OperationalError

from polstd.db.connection_keys import READ_ONLY_UNIT, SQLITE_BEGIN, SQLITE_BUSY_TIMEOUT_MS
from polstd.errors import ConflictError, DatabaseStateError, LockTimeoutError

#: How long a writer waits for another (seconds) unless ``POLSTD_LOCK_TIMEOUT`` says otherwise.
DEFAULT_LOCK_TIMEOUT_S = 600.0


def lock_timeout_s() -> float:
    """The writer's wait: ``POLSTD_LOCK_TIMEOUT`` (seconds) when set, else :data:`DEFAULT_LOCK_TIMEOUT_S`."""
    value = os.environ.get("POLSTD_LOCK_TIMEOUT")
    if not value:
        return DEFAULT_LOCK_TIMEOUT_S
    try:
        seconds = float(value)
    except ValueError:
        raise ValueError(f"POLSTD_LOCK_TIMEOUT={value!r}: not a number of seconds") from None
    if not seconds >= 0 or seconds == float("inf"):
        raise ValueError(f"POLSTD_LOCK_TIMEOUT={value!r}: must be a finite number of seconds >= 0")
    return seconds


def _locked(exc: OperationalError) -> bool:
    text_ = str(exc.orig).lower() if exc.orig is not None else str(exc).lower()
    return (
        "database is locked" in text_
        or "database table is locked" in text_
        or "lock timeout" in text_  # PostgreSQL: "canceling statement due to lock timeout"
    )


def _busy_timeout(connection: Connection, milliseconds: int) -> None:
    # On the driver's connection: through SQLAlchemy the PRAGMA would begin the transaction it prepares.
    driver = connection.connection.driver_connection
    assert driver is not None
    driver.execute(f"PRAGMA busy_timeout={milliseconds}")


def _begin_sqlite_writer(
    connection: Connection, timeout_s: float, on_wait: Callable[[str], None] | None
) -> None:
    connection.info[SQLITE_BEGIN] = "BEGIN IMMEDIATE"
    _busy_timeout(connection, 0)
    try:
        connection.begin()
        return
    except OperationalError as exc:
        if not _locked(exc):
            raise
    if on_wait is not None:
        on_wait(
            f"another polstd is writing to the catalog: waiting (up to {timeout_s:g} s; POLSTD_LOCK_TIMEOUT)"
        )
    _busy_timeout(connection, int(timeout_s * 1000))
    connection.info[SQLITE_BEGIN] = "BEGIN IMMEDIATE"  # the failed attempt used it up
    try:
        connection.begin()
    except OperationalError as exc:
        if _locked(exc):
            raise LockTimeoutError(
                f"another polstd held the catalog for more than {timeout_s:g} s; try again "
                f"later, or raise POLSTD_LOCK_TIMEOUT"
            ) from None
        raise
    finally:
        _busy_timeout(connection, SQLITE_BUSY_TIMEOUT_MS)


#: ``connection.info`` key: the ``lock_timeout`` (ms) a PostgreSQL connection was opened with.
PG_LOCK_TIMEOUT_MS = "polstd_lock_timeout_ms"


def set_session_lock_timeout(dbapi_connection, connection_record) -> None:
    """A new PostgreSQL connection's ``lock_timeout`` (:func:`lock_timeout_s`), set once for the session, so
    that a transaction sets it again (``SET LOCAL``, one more round trip) only when it waits otherwise."""
    milliseconds = int(lock_timeout_s() * 1000)
    autocommit = dbapi_connection.autocommit
    dbapi_connection.autocommit = True  # a session setting outside any transaction: no rollback undoes it
    try:
        dbapi_connection.execute(f"SET lock_timeout = '{milliseconds}ms'")
    finally:
        dbapi_connection.autocommit = autocommit
    connection_record.info[PG_LOCK_TIMEOUT_MS] = milliseconds


def _sqlite_query_only(connection: Connection) -> None:
    # until the pool takes the connection back (polstd.db.engine turns it off there)
    connection.info[READ_ONLY_UNIT] = True
    driver = connection.connection.driver_connection
    assert driver is not None
    driver.execute("PRAGMA query_only = ON")


def _begin_postgresql(connection: Connection, timeout_s: float, *, read_only: bool) -> None:
    if read_only:
        connection.execution_options(postgresql_readonly=True)  # reset when the connection is returned
        connection.info[READ_ONLY_UNIT] = True
    connection.begin()
    milliseconds = int(timeout_s * 1000)
    if connection.info.get(PG_LOCK_TIMEOUT_MS) != milliseconds:
        connection.execute(text(f"SET LOCAL lock_timeout = '{milliseconds}ms'"))


def begin_connection(
    engine: Engine,
    *,
    write: bool,
    read_only: bool = False,
    timeout_s: float | None = None,
    on_wait: Callable[[str], None] | None = None,
) -> Connection:
    """A connection in a transaction, begun as a writer (see the module docstring) when ``write``, as a
    ``READ ONLY`` transaction on PostgreSQL when ``read_only``."""
    timeout_s = lock_timeout_s() if timeout_s is None else timeout_s
    connection = engine.connect()
    try:
        if connection.dialect.name == "sqlite" and write:
            _begin_sqlite_writer(connection, timeout_s, on_wait)
        elif connection.dialect.name == "postgresql":
            _begin_postgresql(connection, timeout_s, read_only=read_only)
        else:
            if read_only:
                _sqlite_query_only(connection)
            connection.begin()
    except BaseException:
        connection.close()
        raise
    return connection


def constraint_of(exc: IntegrityError) -> str | None:
    """The name of the violated constraint, when the driver says it."""
    diag = getattr(exc.orig, "diag", None)
    name = getattr(diag, "constraint_name", None)
    if name:
        return name
    message = str(exc.orig)
    if "UNIQUE constraint failed:" in message:  # SQLite names the columns
        return message.split("UNIQUE constraint failed:", 1)[1].strip()
    return None


#: PostgreSQL's "try again" states: a deadlock between two writers' row locks, a serialization failure.
RETRYABLE_SQLSTATES = {"40P01": "a deadlock with a concurrent writer", "40001": "a serialization conflict"}


def as_conflict(exc: BaseException) -> DatabaseStateError | None:
    """The ConflictError (a concurrent writer's unique key, deadlock or serialization failure) or
    LockTimeoutError that a driver error means, or None for any other error."""
    if isinstance(exc, IntegrityError):
        text_ = str(exc.orig).lower()
        if "unique" not in text_ and "duplicate key" not in text_:
            return None
        constraint = constraint_of(exc)
        return ConflictError(f"a concurrent writer stored the same thing first ({constraint})", constraint)
    if isinstance(exc, OperationalError):
        state = getattr(exc.orig, "sqlstate", None)
        if state in RETRYABLE_SQLSTATES:
            return ConflictError(RETRYABLE_SQLSTATES[state], state)
        if _locked(exc):
            return LockTimeoutError(
                "another polstd held the rows this command writes for longer than the lock "
                "timeout; try again later, or raise POLSTD_LOCK_TIMEOUT"
            )
    return None


@contextmanager
def translated_conflicts() -> Iterator[None]:
    """Raise :func:`as_conflict`'s error in place of the driver's, when there is one."""
    try:
        yield
    except (IntegrityError, OperationalError) as exc:
        translated = as_conflict(exc)
        if translated is None:
            raise
        raise translated from None
