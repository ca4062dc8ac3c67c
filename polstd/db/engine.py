"""Engines and sessions.

No engine exists at import time: :func:`make_engine` builds one for a URL
when a command needs it.  Every SQLite connection gets foreign keys on, WAL
journaling (for file databases) and a busy timeout.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import platformdirs
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError

from polstd.db.connection_keys import READ_ONLY_UNIT, SQLITE_BEGIN, SQLITE_BUSY_TIMEOUT_MS
from polstd.db.locking import set_session_lock_timeout
from polstd.errors import DatabaseStateError, InputError, PolstdError

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

ENV_VAR = "POLSTD_DB"


def default_database_url() -> str:
    """``sqlite:///`` file in the user data directory (platformdirs)."""
    directory = Path(platformdirs.user_data_dir("polstd", appauthor=False))
    return f"sqlite:///{directory / 'polstd.sqlite'}"


def is_explicit(url: str | None = None) -> bool:
    """Whether the user named the database (``url`` or ``$POLSTD_DB``), rather than taking the default."""
    return bool(url or os.environ.get(ENV_VAR))


def resolve_database_url(url: str | None = None) -> str:
    """The URL to use: the explicit one, else ``$POLSTD_DB``, else the default SQLite file."""
    return url or os.environ.get(ENV_VAR) or default_database_url()


def _configure_sqlite(dbapi_connection, _record, *, writable: bool) -> None:
    # SQLAlchemy, not the driver, begins the transactions (see _begin_sqlite): pysqlite's own transaction
    # handling does not put DDL in a transaction, and the first migration must be all or nothing.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
    if writable and _is_new_or_polstd(cursor):
        # WAL only on polstd's own files: a foreign database is refused as it is, never converted.
        mode = cursor.execute("PRAGMA journal_mode").fetchone()[0]
        if mode not in ("memory", "wal"):
            cursor.execute("PRAGMA journal_mode=WAL")
    cursor.close()


def _is_new_or_polstd(cursor) -> bool:
    names = {row[0] for row in cursor.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    return not names or "alembic_version" in names


def _begin_sqlite(connection) -> None:
    if connection.get_execution_options().get("isolation_level") == "AUTOCOMMIT":
        return  # e.g. a checkpoint or a VACUUM: no transaction
    connection.exec_driver_sql(connection.info.pop(SQLITE_BEGIN, "BEGIN"))


def make_engine(url: str | None = None, *, pool_size: int | None = None) -> Engine:
    """An engine for ``url`` (see :func:`resolve_database_url`).

    A SQLite file is checked first (:func:`polstd.db.conditions.sqlite_target`: ``~`` expanded, in-memory
    and foreign files refused, read-only files opened read-only); every driver failure a user can fix (a
    full disk, an unreachable server...) is raised as one line naming the database.  ``pool_size``: the
    connections kept open (SQLAlchemy's default, 5, when None), for a caller with that many threads using
    the engine at once: a connection beyond it is opened for one unit of work and closed after it, which on
    PostgreSQL starts a server process and loses its prepared statements each time.
    """
    from polstd.db.conditions import sqlite_target

    resolved = resolve_database_url(url)
    try:
        parsed = make_url(resolved)
    except ArgumentError:
        raise InputError(
            f"not a database URL: {resolved!r} (e.g. sqlite:///path.db or postgresql+psycopg://user@host/db)",
            field="db_url",
        ) from None
    if parsed.get_backend_name() == "sqlite":
        target = sqlite_target(parsed, create_folder=not is_explicit(url))
        engine = create_engine(target.connect_url(), **_pool_options(pool_size))
        event.listen(engine, "connect", functools.partial(_configure_sqlite, writable=target.access == "rw"))
        event.listen(engine, "begin", _begin_sqlite)
        event.listen(engine, "checkin", functools.partial(_end_read_only_unit, sqlite=True))
    else:
        try:
            engine = create_engine(parsed, pool_pre_ping=True, **_pool_options(pool_size))
        except ModuleNotFoundError as exc:
            raise InputError(
                f"the database driver for {parsed.drivername!r} is not installed ({exc.name}); "
                f"for PostgreSQL: pip install 'polstd[postgres]'",
                field="db_url",
            ) from None
        if engine.dialect.name == "postgresql":
            event.listen(engine, "connect", set_session_lock_timeout)
        event.listen(engine, "checkin", functools.partial(_end_read_only_unit, sqlite=False))
    event.listen(engine, "handle_error", functools.partial(_user_failure, url=parsed))
    return engine


def _pool_options(pool_size: int | None) -> dict[str, int]:
    if pool_size is None:
        return {}
    if pool_size < 1:
        raise ValueError(f"pool_size must be 1 or more, got {pool_size}")
    return {"pool_size": pool_size}


def _end_read_only_unit(dbapi_connection, connection_record, *, sqlite: bool) -> None:
    """A connection back in the pool after a read-only unit of work can write again, however the unit ended
    (SQLite's ``query_only`` is the connection's until turned off; SQLAlchemy resets PostgreSQL's
    read-only setting itself)."""
    if connection_record.info.pop(READ_ONLY_UNIT, False) and sqlite and dbapi_connection is not None:
        dbapi_connection.execute("PRAGMA query_only = OFF")


def _user_failure(context, *, url):
    from polstd.db.conditions import database_failure

    if context.connection is not None and context.connection.info.get(READ_ONLY_UNIT):
        return None
    original = context.original_exception
    return database_failure(original, url) if original is not None else None


@contextmanager
def session_scope(engine: Engine) -> Iterator[Session]:
    """A session in one transaction: committed on success, rolled back on any error."""
    from sqlalchemy.orm import sessionmaker  # here: an engine that only reads tables never loads the ORM

    factory = sessionmaker(engine, expire_on_commit=False)
    with factory.begin() as session:
        yield session


def backup_sqlite(engine: Engine, destination: str | Path) -> Path:
    """Copy a SQLite database with SQLite's online backup API (safe while in use), then check the copy
    (``PRAGMA integrity_check``): a copy of a damaged catalog is refused, not written.

    Parameters
    ----------
    engine
        The SQLite catalog.
    destination
        The backup file (must not exist; its folder must).

    Returns
    -------
    Path
        The backup written.
    """
    import sqlite3

    if engine.dialect.name != "sqlite":
        raise InputError(
            f"db backup uses SQLite's online backup; for {engine.dialect.name} use the "
            f"server's tools (e.g. pg_dump)"
        )
    from polstd.io.atomic import atomic_path

    source, destination = str(engine.url.database), Path(destination).expanduser()
    # Written to a temporary file beside the destination and renamed when complete and checked: a full disk,
    # a crash or a damaged catalog leaves no partial backup, and the command can simply be run again.
    with atomic_path(destination, overwrite=False) as temporary:
        try:
            _copy_and_check(engine, temporary)
        except sqlite3.DatabaseError as exc:
            raise _backup_failure(exc, source, destination) from None
        finally:
            Path(f"{temporary}-journal").unlink(missing_ok=True)
    return destination


def _copy_and_check(engine: Engine, temporary: Path) -> None:
    import sqlite3

    from sqlalchemy.exc import DBAPIError

    try:
        raw = engine.raw_connection()
    except DBAPIError as exc:  # the catalog itself cannot be opened: damaged, or its disk
        from polstd.db.conditions import database_failure

        damaged = "malformed" in str(exc.orig) or "not a database" in str(exc.orig)
        translated = None if damaged or exc.orig is None else database_failure(exc.orig, engine.url)
        if translated is not None:
            raise translated from None
        raise exc.orig if isinstance(exc.orig, sqlite3.DatabaseError) else exc from None
    try:
        target = sqlite3.connect(temporary)
        try:
            driver = raw.driver_connection
            assert driver is not None  # an open SQLite connection
            driver.backup(target)
            problems = [row[0] for row in target.execute("PRAGMA integrity_check(5)")]
            if problems != ["ok"]:
                raise sqlite3.DatabaseError(f"the copy fails SQLite's integrity check: {problems[0]}")
        finally:
            target.close()
    finally:
        raw.close()


def _backup_failure(exc: Exception, source: str, destination: Path) -> PolstdError:
    from sqlalchemy.engine import make_url

    from polstd.db.conditions import database_failure

    text = str(exc)
    if "full" in text.lower() or "disk i/o" in text.lower():  # the copy's disk (the catalog's opened)
        return InputError(f"cannot write the backup ({text}): nothing was written", file=str(destination))
    if "integrity check" in text or "malformed" in text or "not a database" in text:
        return DatabaseStateError(
            f"{source}: the catalog is damaged ({text}); no backup was written. Restore your last "
            f"backup; 'polstd db check' lists what is damaged"
        )
    translated = database_failure(exc, make_url(f"sqlite:///{source}"))
    return translated if translated is not None else InputError(f"cannot write the backup: {text}")


def check_database(engine: Engine) -> list[str]:
    """The problems SQLite's ``integrity_check`` and ``foreign_key_check`` find (up to 20), or, on
    PostgreSQL, those met in scanning every table (a count of its rows reads its pages); an empty list when
    there are none.

    Parameters
    ----------
    engine
        The catalog.

    Returns
    -------
    list of str
        One line per problem.
    """
    from sqlalchemy import inspect, text
    from sqlalchemy.exc import DBAPIError

    problems: list[str] = []
    try:
        with engine.connect() as connection:
            if engine.dialect.name == "sqlite":
                rows = connection.exec_driver_sql("PRAGMA integrity_check(20)").scalars().all()
                problems += [str(r) for r in rows if r != "ok"]
                problems += [
                    f"foreign key: {row[0]} row {row[1]} refers to a missing {row[2]} row"
                    for row in connection.exec_driver_sql("PRAGMA foreign_key_check").all()[:20]
                ]
            else:
                for name in inspect(connection).get_table_names():  # a scan of each table reads its pages
                    connection.execute(text(f'SELECT count(*) FROM "{name}"')).scalar_one()
    except (DBAPIError, PolstdError) as exc:
        driver = getattr(exc, "orig", None) or exc.__cause__ or exc.__context__
        problems.append(f"cannot be read: {driver or exc}")
    return problems
