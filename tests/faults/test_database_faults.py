"""Fault injection on the database: concurrent first commands, kill -9 during the first migration.

Each case runs real ``polstd`` processes (no mocks) against SQLite and PostgreSQL and checks that the
database is before or after, never in between, and that the next command works.
"""

import os
import random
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
        # a process killed while printing may have cut a character (UTF-8 box drawing) in two
        errors="replace",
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


@pytest.mark.slow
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


# ---- kill -9 at random points of the writing commands ----------------------------------------------------


def _row_counts(url: str) -> dict[str, int]:
    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            names = sorted(inspect(connection).get_table_names())
            return {t: connection.execute(text(f'SELECT count(*) FROM "{t}"')).scalar_one() for t in names}
    finally:
        engine.dispose()


def _integrity_ok(url: str) -> bool:
    if not url.startswith("sqlite"):
        return True  # PostgreSQL's own recovery; the before-or-after check below still applies
    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            return connection.execute(text("PRAGMA integrity_check")).scalar_one() == "ok"
    finally:
        engine.dispose()


def _measurements_file(tmp_path, n: int = 1500):
    path = tmp_path / "many.csv"
    rows = [
        f"Kill Star {i},{(i * 0.37) % 360:.4f},{-60 + (i % 1200) * 0.1:.2f},{band},{2 + (i % 50) * 0.05:.2f},0.05,"
        f"{(i * 7) % 180},0.5,kill test"
        for i in range(n)
        for band in ("V", "R", "I")
    ]
    path.write_text("star,ra,dec,filter,p,p_err,pa,pa_err,reference\n" + "\n".join(rows) + "\n")
    return path


def _copy_of(url: str, tmp_path) -> str:
    """A copy of the database (a SQLite backup; a PostgreSQL database made from it as a template)."""
    from sqlalchemy import create_engine
    from sqlalchemy.engine import make_url

    if url.startswith("sqlite"):
        import sqlite3

        copy = tmp_path / f"copy-{time.monotonic_ns()}.sqlite"
        source, target = sqlite3.connect(make_url(url).database), sqlite3.connect(copy)
        source.backup(target)
        source.close(), target.close()
        return f"sqlite:///{copy}"
    parsed = make_url(url)
    name = f"{parsed.database}_copy_{time.monotonic_ns() % 10**9}"
    admin = create_engine(parsed.set(database="postgres"), isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}" TEMPLATE "{parsed.database}"'))
    admin.dispose()
    return parsed.set(database=name).render_as_string(hide_password=False)


def _complete_run_counts(url: str, args: tuple[str, ...], tmp_path) -> dict[str, int]:
    """The row counts after one complete, uninterrupted run from the database's present state."""
    copy = _copy_of(url, tmp_path)
    try:
        process = _polstd(copy, *args)
        _, err = process.communicate(timeout=600)  # read the pipes: a long report would fill them
        assert process.returncode == 0, err
        return _row_counts(copy)
    finally:
        _drop_copy(copy)


def _drop_copy(url: str) -> None:
    from sqlalchemy import create_engine
    from sqlalchemy.engine import make_url

    if url.startswith("sqlite"):
        return  # in tmp_path
    parsed = make_url(url)
    admin = create_engine(parsed.set(database="postgres"), isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'DROP DATABASE IF EXISTS "{parsed.database}" WITH (FORCE)'))
    admin.dispose()


def _kill_loop(url: str, args: tuple[str, ...], seed: int, tmp_path, kills: int = 4) -> set[str]:
    """Kill the command at random points; after each kill the database is whole and either as before or
    as after one complete run.  Returns which of the two were seen."""
    rng = random.Random(seed)
    before = _row_counts(url)
    after = _complete_run_counts(url, args, tmp_path)
    seen = set()
    for _ in range(kills):
        process = _polstd(url, *args)
        time.sleep(rng.uniform(0.8, 4.0))
        process.send_signal(signal.SIGKILL)
        process.communicate(timeout=60)
        assert _integrity_ok(url)
        now = _row_counts(url)
        assert now in (before, after), "a killed run left a state that is neither before nor after"
        seen.add("before" if now == before else "after")
        if now == after:
            break
    return seen


@pytest.mark.slow
def test_kill_9_during_an_ingest_leaves_before_or_after(ready_url, tmp_path):
    assert _kill_loop(ready_url, ("ingest", "measurements", str(_measurements_file(tmp_path))), 1, tmp_path)


@pytest.mark.slow
def test_kill_9_during_a_night_replace_leaves_before_or_after(ready_url, tmp_path):
    import datetime as dt

    import numpy as np
    from honir_generator import night_rows, random_stars, write_rows

    rng = np.random.default_rng(3)
    stars = random_stars(40, rng)
    night = write_rows(tmp_path / "night.csv", night_rows(stars, dt.datetime(2026, 11, 3, 11), rng))
    first = _polstd(ready_url, "ingest", "honir", str(night), "--create-unknown")
    _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err
    redone = write_rows(tmp_path / "night.csv", night_rows(stars, dt.datetime(2026, 11, 3, 11), rng))
    assert _kill_loop(
        ready_url, ("ingest", "honir", str(redone), "--replace", "--create-unknown"), 2, tmp_path
    )


@pytest.mark.slow
def test_kill_9_during_budget_save_leaves_before_or_after(ready_url, tmp_path):
    assert _kill_loop(ready_url, ("budget", "fpm", "--band", "1", "-n", "400000", "--save"), 3, tmp_path)


@pytest.mark.slow
def test_kill_9_during_a_backup_leaves_no_backup_or_a_whole_one(ready_sqlite_url, tmp_path):
    import sqlite3

    rng = random.Random(4)
    target = tmp_path / "backup.sqlite"
    for _ in range(4):
        process = _polstd(ready_sqlite_url, "db", "backup", str(target))
        time.sleep(rng.uniform(0.3, 1.5))
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=60)
        if target.exists():  # renamed into place only when complete
            connection = sqlite3.connect(target)
            assert connection.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            connection.close()
            target.unlink()
    finished = _polstd(ready_sqlite_url, "db", "backup", str(target))
    _, err = finished.communicate(timeout=120)
    assert finished.returncode == 0, err
    assert target.stat().st_size > 0
    assert not list(tmp_path.glob(".backup.sqlite.*.partial"))  # the killed writers' files are gone too
