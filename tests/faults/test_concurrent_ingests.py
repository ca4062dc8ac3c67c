"""Concurrent writers on SQLite and PostgreSQL: real ``polstd`` processes started together.

* six measurement files sharing stars, ingested at once: all succeed, and every star's current fit uses every
  measurement committed (none is built from half of them);
* one content under two names, and one file twice, ingested at once: one copy, and the other command says
  "already ingested";
* a writer that must wait for another says so and waits, instead of failing.
"""

import os
import subprocess
import sys
import time

import pytest
from sqlalchemy import func, select

from polstd.db import make_engine, session_scope
from polstd.db.models import Measurement, SerkowskiFit, SourceFile, Star

# Real processes racing for seconds each: in the slow suite (.ci/run runs it).
pytestmark = pytest.mark.slow

COMMAND = [sys.executable, "-m", "polstd_cli.main"]
FILTERS = ("U", "B", "V", "R", "I", "J")
SHARED_STARS = 4


def _start(url: str, *args: str, **env: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*COMMAND, "--db", url, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, **env},
    )


def _finish(processes) -> list[tuple[int, str, str]]:
    outcomes = []
    for process in processes:
        out, err = process.communicate(timeout=600)
        outcomes.append((process.returncode, out, err))
    return outcomes


def _measurement_file(tmp_path, index: int):
    """Two filters per shared star, and one star of its own; a reference of its own (no merging)."""
    rows = ["star,ra,dec,filter,p,p_err,pa,pa_err,reference"]
    for star in range(SHARED_STARS):
        for filter_name in (FILTERS[index % 6], FILTERS[(index + 1) % 6]):
            p = 2.0 + 0.3 * star + 0.01 * index
            rows.append(
                f"Shared Star {star},{40 + star},-30,{filter_name},{p:.3f},0.05,{30 + star},0.5,file {index}"
            )
    rows.append(f"Own Star {index},{60 + index},-20,V,1.5,0.05,80,0.5,file {index}")
    path = tmp_path / f"night{index}.csv"
    path.write_text("\n".join(rows) + "\n")
    return path


def test_six_concurrent_ingests_sharing_stars_all_succeed_with_complete_fits(db_url, tmp_path):
    assert subprocess.run([*COMMAND, "--db", db_url, "sets", "--json"], capture_output=True).returncode == 0
    files = [_measurement_file(tmp_path, i) for i in range(6)]
    outcomes = _finish([_start(db_url, "ingest", "measurements", str(f), "--json") for f in files])
    assert [code for code, _, _ in outcomes] == [0] * 6, [err for _, _, err in outcomes]
    engine = make_engine(db_url)
    with session_scope(engine) as session:
        stars = session.execute(
            select(Star.name, func.count(Measurement.id)).join(Measurement).group_by(Star.name)
        ).all()
        current = dict(
            session.execute(
                select(Star.name, SerkowskiFit.n_meas).join(SerkowskiFit).where(SerkowskiFit.is_current)
            ).all()
        )
    engine.dispose()
    counts = dict(stars)
    assert all(counts[f"Shared Star {s}"] == 12 for s in range(SHARED_STARS))
    assert {name: current.get(name) for name in counts} == counts  # every current fit uses every measurement


def test_one_content_under_two_names_and_one_file_twice_at_once(db_url, tmp_path):
    assert subprocess.run([*COMMAND, "--db", db_url, "sets", "--json"], capture_output=True).returncode == 0
    original = _measurement_file(tmp_path, 0)
    copy = tmp_path / "copy of night0.csv"
    copy.write_bytes(original.read_bytes())
    outcomes = _finish(
        [_start(db_url, "ingest", "measurements", str(path)) for path in (original, copy, original, copy)]
    )
    assert [code for code, _, _ in outcomes] == [0] * 4, [err for _, _, err in outcomes]
    assert sum("already ingested" in out for _, out, _ in outcomes) == 3
    assert not any("Traceback" in err for _, _, err in outcomes)
    engine = make_engine(db_url)
    with session_scope(engine) as session:
        files = session.scalar(select(func.count()).select_from(SourceFile))
        measurements = session.scalar(
            select(func.count()).select_from(Measurement).where(Measurement.original_reference == "file 0")
        )
    engine.dispose()
    assert files == 1 and measurements == 2 * SHARED_STARS + 1


def test_a_waiting_writer_says_so_and_succeeds(sqlite_url, tmp_path):
    import sqlite3

    assert (
        subprocess.run([*COMMAND, "--db", sqlite_url, "sets", "--json"], capture_output=True).returncode == 0
    )
    holder = sqlite3.connect(sqlite_url.removeprefix("sqlite:///"), isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")  # another writer holds the catalog
    waiting = _start(
        sqlite_url, "ingest", "measurements", str(_measurement_file(tmp_path, 1)), POLSTD_LOCK_TIMEOUT="120"
    )
    first_line = waiting.stderr.readline()  # it says that it waits (after its read-only steps)...
    time.sleep(1)
    assert waiting.poll() is None  # ... and waits
    holder.execute("COMMIT")
    holder.close()
    code, out, err = _finish([waiting])[0]
    assert code == 0, first_line + err
    assert "another polstd is writing to the catalog: waiting" in first_line and "Traceback" not in err


def test_a_writer_that_waits_too_long_fails_in_one_line(sqlite_url, tmp_path):
    import sqlite3

    assert (
        subprocess.run([*COMMAND, "--db", sqlite_url, "sets", "--json"], capture_output=True).returncode == 0
    )
    holder = sqlite3.connect(sqlite_url.removeprefix("sqlite:///"), isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    try:
        process = _start(
            sqlite_url, "ingest", "measurements", str(_measurement_file(tmp_path, 2)), POLSTD_LOCK_TIMEOUT="1"
        )
        code, _, err = _finish([process])[0]
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert code == 1 and "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("error: another polstd held the catalog for more than 1 s")
