"""Read-only units of work (the service's GET requests) and the lock timeout a PostgreSQL connection starts with."""

from __future__ import annotations

import pytest
from sqlalchemy import event, insert, select, text
from sqlalchemy.exc import DBAPIError

from polstd.db import UnitOfWork, make_engine, tables


def _star_names(uow: UnitOfWork) -> list[str]:
    with uow:
        return list(uow.stars.core.scalars(select(tables.stars.c.name).order_by(tables.stars.c.id).limit(3)))


def test_a_read_only_unit_of_work_reads_and_the_database_refuses_its_writes(ready_url):
    engine = make_engine(ready_url)
    try:
        assert _star_names(UnitOfWork(engine, read_only=True)) == _star_names(UnitOfWork(engine))
        with pytest.raises(ValueError, match="read_only"):
            UnitOfWork(engine, read_only=True).writes()
        uow = UnitOfWork(engine, read_only=True)
        with pytest.raises(DBAPIError, match="(?i)read-only|readonly"), uow:
            uow.stars.core.execute(insert(tables.sources).values(kind="user", name="written by a read"))
            uow.commit()
        # the connection it used goes back to the pool able to write, and the refused write left nothing
        with engine.begin() as connection:
            connection.execute(insert(tables.sources).values(kind="user", name="an ordinary write"))
        with engine.connect() as connection:
            names = set(connection.scalars(select(tables.sources.c.name)))
        assert "an ordinary write" in names and "written by a read" not in names
    finally:
        engine.dispose()


def _prepared_after(engine, *, read_only: bool, repeats: int = 8) -> int:
    """The statements the server holds prepared for the connection after ``repeats`` identical reads, each in
    its own unit of work (one thread: the pool hands back the same connection every time)."""
    for _ in range(repeats):
        _star_names(UnitOfWork(engine, read_only=read_only))
    with engine.connect() as connection:
        return connection.scalar(text("SELECT count(*) FROM pg_prepared_statements"))


@pytest.mark.postgres
def test_read_only_transactions_keep_the_statements_prepared_on_the_server(ready_postgres_url):
    # psycopg prepares a query it has run 5 times, and forgets them all at a rollback: a reader that ended
    # with a rollback had the server plan every statement again on every page.
    engine = make_engine(ready_postgres_url)
    try:
        assert _prepared_after(engine, read_only=False) == 0
        assert _prepared_after(engine, read_only=True) >= 1
    finally:
        engine.dispose()


@pytest.mark.postgres
def test_a_connection_starts_with_the_lock_timeout_and_a_unit_of_work_sets_only_another(
    ready_postgres_url, monkeypatch
):
    monkeypatch.setenv("POLSTD_LOCK_TIMEOUT", "7")
    engine = make_engine(ready_postgres_url)
    statements: list[str] = []
    event.listen(engine, "before_cursor_execute", lambda *args: statements.append(args[2]))

    def shown(**options) -> str:
        uow = UnitOfWork(engine, **options)
        with uow:
            return uow.stars.core.scalar(text("SHOW lock_timeout"))

    try:
        assert shown() == "7s"
        assert not any("lock_timeout =" in s for s in statements)  # the session's: no SET per transaction
        assert shown(lock_timeout_s=2.5) == "2500ms"
        assert shown(read_only=True) == "7s"  # SET LOCAL ended with its transaction
    finally:
        engine.dispose()
