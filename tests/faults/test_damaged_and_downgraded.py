"""Damaged SQLite files meet one line, never a traceback; ``db backup`` checks the copy it writes; ``db check``
finds damage that ordinary commands do not read; ``db downgrade`` names the tables it would drop and needs
``--yes``."""

import os
import shutil
import sqlite3

import pytest
from helpers import cli_on, table_contents

from polstd.db import make_engine


def _damaged_copy(template, tmp_path, how: str):
    path = tmp_path / f"{how}.sqlite"
    shutil.copy(template, path)
    size = path.stat().st_size
    with open(path, "r+b") as handle:
        if how == "truncated":
            handle.truncate(size // 3)
        elif how == "bad page size":
            handle.seek(16)
            handle.write(b"\x00\x03")
        else:  # an index no listing reads, overwritten with random bytes: `sets` still works
            connection = sqlite3.connect(template)
            page_size = connection.execute("PRAGMA page_size").fetchone()[0]
            root = connection.execute(
                "SELECT rootpage FROM sqlite_master WHERE name = 'ix_measurements_star_filter'"
            ).fetchone()[0]
            connection.close()
            handle.seek((root - 1) * page_size)
            handle.write(os.urandom(page_size))
    return path


@pytest.mark.parametrize("how", ["truncated", "bad page size", "random bytes in an index"])
def test_a_damaged_catalog_is_not_backed_up_and_db_check_says_so(sqlite_template, tmp_path, monkeypatch, how):
    path = _damaged_copy(sqlite_template, tmp_path, how)
    cli = cli_on(f"sqlite:///{path}", monkeypatch)
    backup = tmp_path / "backup.sqlite"
    result = cli("db", "backup", str(backup))
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.stderr.startswith(f"error: {path}: the catalog is damaged (")
    assert "no backup was written" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([path.name]) or not backup.exists()
    assert not any(p.name.startswith(".backup.sqlite") for p in tmp_path.iterdir())  # no partial, no journal
    check = cli("db", "check")
    assert check.exit_code == 1 and "Traceback" not in check.output and check.stderr.strip()
    if how == "random bytes in an index":
        assert cli("sets").exit_code == 0  # what ordinary commands do not read, only the check finds


def test_db_check_and_backup_of_a_whole_catalog(sqlite_template, tmp_path, monkeypatch):
    path = tmp_path / "whole.sqlite"
    shutil.copy(sqlite_template, path)
    cli = cli_on(f"sqlite:///{path}", monkeypatch)
    check = cli("db", "check")
    assert check.exit_code == 0 and "no damage found" in check.stdout
    result = cli("db", "backup", str(tmp_path / "copy.sqlite"))
    assert result.exit_code == 0
    copy = sqlite3.connect(tmp_path / "copy.sqlite")
    assert copy.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    copy.close()
    missing = cli("db", "backup", str(tmp_path / "no such folder" / "copy.sqlite"))
    assert missing.exit_code == 1 and "its folder does not exist" in missing.stderr
    assert not (tmp_path / "no such folder").exists()


@pytest.mark.parametrize("backend", ["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def test_db_check_on_each_backend(request, monkeypatch, backend):
    url = request.getfixturevalue("ready_sqlite_url" if backend == "sqlite" else "ready_postgres_url")
    result = cli_on(url, monkeypatch)("db", "check")
    assert result.exit_code == 0 and "no damage found" in result.stdout


def test_a_downgrade_that_drops_tables_needs_yes_and_names_them(ready_url, monkeypatch):
    cli = cli_on(ready_url, monkeypatch)
    assert cli("user", "add", "alice", "--role", "admin").exit_code == 0
    engine = make_engine(ready_url)
    before = table_contents(engine)
    refused = cli("db", "downgrade", "0005")
    assert refused.exit_code == 1
    assert (
        "drops api_tokens (0 rows), audit_log (1 row), job_files (0 rows), jobs (0 rows), users (1 row)"
        in (refused.stderr)
    )
    assert "--yes" in refused.stderr and "Traceback" not in refused.output
    assert table_contents(engine) == before  # the dry run left everything as it was
    done = cli("db", "downgrade", "0005", "--yes")
    assert done.exit_code == 0 and "0006 -> 0005" in done.stdout
    assert cli("db", "upgrade").exit_code == 0
    engine.dispose()
