"""Fault injection on the database: concurrent first commands, kill -9 during the first migration.

Each case runs real ``polstd`` processes (no mocks) against SQLite and PostgreSQL and checks that the
database is before or after, never in between, and that the next command works.
"""

import os
import signal
import subprocess
import sys
import time

import pytest
from sqlalchemy import inspect, text

from polstd.db import current_revision, head_revision, make_engine

COMMAND = [sys.executable, "-m", "polstd_cli.main"]


def _polstd(url: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*COMMAND, "--db", url, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "POLSTD_DB": url},
    )


def _state(url: str) -> tuple[str | None, set[str], int]:
    engine = make_engine(url)
    try:
        tables = set(inspect(engine).get_table_names())
        revision = current_revision(engine)
        sets = 0
        if "calibrator_sets" in tables:
            with engine.connect() as connection:
                sets = connection.execute(text("SELECT count(*) FROM calibrator_sets")).scalar_one()
        return revision, tables, sets
    finally:
        engine.dispose()


def test_concurrent_first_commands_all_succeed(db_url):
    processes = [_polstd(db_url, "sets", "--json") for _ in range(6)]
    results = [(p.wait(timeout=240), p.stderr.read()) for p in processes]
    assert all(code == 0 for code, _ in results), [err for _, err in results]
    revision, _, sets = _state(db_url)
    assert revision == head_revision() and sets == 3  # the built-in sets, once


@pytest.mark.slow
def test_a_killed_first_migration_leaves_the_database_empty_or_complete(db_url):
    outcomes = set()
    for delay in (0.3, 0.6, 0.9, 1.2, 1.6, 2.2):
        process = _polstd(db_url, "db", "upgrade")
        time.sleep(delay)
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=60)
        revision, tables, sets = _state(db_url)
        if revision is None:
            assert tables - {"alembic_version"} == set(), f"half-built after {delay} s: {sorted(tables)}"
            outcomes.add("before")
        else:
            assert revision == head_revision() and sets == 3
            outcomes.add("after")
            break
    # Whatever the kill left, the next command works.
    follow = _polstd(db_url, "sets", "--json")
    assert follow.wait(timeout=240) == 0, follow.stderr.read()
    assert _state(db_url)[0] == head_revision()
    assert outcomes  # at least one kill landed
