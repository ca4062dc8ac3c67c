"""Database conditions, each one line naming the database and the remedy; names and times the same on both
backends; the content hash unique; a migration round trip that keeps the published predictions."""

import datetime as dt
import socket
import subprocess
import textwrap
from pathlib import Path

import pytest
from helpers import table_contents, tmpfs
from sqlalchemy import select, text

from polstd.db import UnitOfWork, downgrade, make_engine, session_scope, upgrade
from polstd.db.models import BandPrediction, Measurement, SerkowskiFit, Star
from polstd.errors import InputError
from polstd.services.measurement_ingest import ingest_measurements

MEASUREMENTS = textwrap.dedent("""\
    star,ra,dec,filter,p,p_err,pa,pa_err,reference,epoch
    Condition Star,10.0,-70.0,V,3.00,0.05,39.8,0.5,Smith 2020,2020-01-02T21:04:05+09:00
    Condition Star,,,R,2.95,0.05,40.1,0.5,Smith 2020,
    """)


def _one_line_error(result) -> str:
    assert result.exit_code == 1, result.output
    assert "Traceback" not in result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    return lines[0]


def test_a_file_that_is_not_a_database_is_refused_untouched(new_cli, tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("observing notes, not a catalog\n")
    message = _one_line_error(new_cli("--db", f"sqlite:///{notes}", "sets"))
    assert "is not a SQLite database" in message and str(notes) in message
    assert notes.read_text() == "observing notes, not a catalog\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]  # no -wal, no -shm


def test_a_foreign_sqlite_database_is_refused_and_never_switched_to_wal(new_cli, tmp_path):
    import sqlite3

    foreign = tmp_path / "other.sqlite"
    connection = sqlite3.connect(foreign)
    connection.execute("CREATE TABLE things (x)")
    connection.commit()
    connection.close()
    message = _one_line_error(new_cli("--db", f"sqlite:///{foreign}", "sets"))
    assert "no polstd revision" in message
    connection = sqlite3.connect(foreign)
    assert connection.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    connection.close()


def test_in_memory_databases_are_refused(new_cli):
    for url in ("sqlite://", "sqlite:///:memory:"):
        message = _one_line_error(new_cli("--db", url, "sets"))
        assert "vanishes when the command ends" in message and "--db" in message


def test_a_tilde_in_a_sqlite_path_is_the_home_folder(new_cli, tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "catalogs").mkdir()  # an explicit path's folder must exist (it is never made silently)
    assert new_cli("--db", "sqlite:///~/catalogs/team.sqlite", "sets", "--json").exit_code == 0
    assert (tmp_path / "catalogs" / "team.sqlite").is_file() and not Path("~").exists()


def test_a_database_from_a_newer_polstd_says_so(cli):
    engine = make_engine(cli.url)
    with engine.begin() as connection:
        connection.execute(text("UPDATE alembic_version SET version_num = '0099'"))
    engine.dispose()
    for command in (("sets",), ("db", "upgrade")):
        message = _one_line_error(cli(*command))
        assert "made by a newer polstd" in message and "run 'polstd db upgrade'" not in message


def test_an_unreachable_postgresql_server_is_one_line(new_cli):
    with socket.socket() as probe:  # a local port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    message = _one_line_error(
        new_cli("--db", f"postgresql+psycopg://polstd:secret@127.0.0.1:{port}/x", "sets")
    )
    assert "cannot reach the PostgreSQL server" in message and "secret" not in message


def test_a_read_only_file_system_reads_and_refuses_writes_in_one_line(new_cli, tmp_path):
    with tmpfs(tmp_path / "ro") as folder:
        url = f"sqlite:///{folder / 'catalog.sqlite'}"
        assert new_cli("--db", url, "sets", "--json").exit_code == 0
        subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
        listed = new_cli("--db", url, "sets", "--json")
        assert listed.exit_code == 0 and '"fpm"' in listed.output
        assert new_cli("--db", url, "star", "HD 98143").exit_code == 0
        refused = new_cli(
            "--db", url, "set", "create", "x", "--band", "1", "--scenario", "nd", "--force",
            "--weak", "HD 175634", "--polarized", "HD 98143", "--polarized", "CD-75 527",
        )  # fmt: skip
        assert "read-only" in _one_line_error(refused)
        created = new_cli("--db", f"sqlite:///{folder / 'new.sqlite'}", "sets")
        assert "folder is read-only" in _one_line_error(created)


def test_a_full_disk_fails_the_ingest_in_one_line_and_loses_nothing(new_cli, tmp_path):
    with tmpfs(tmp_path / "small", size="3m") as folder:
        url = f"sqlite:///{folder / 'catalog.sqlite'}"
        assert new_cli("--db", url, "sets", "--json").exit_code == 0
        big = tmp_path / "many.csv"
        rows = [f"Disk Star {i},{i * 0.01:.3f},-70.0,V,3.00,0.05,39.8,0.5,Smith 2020,\n" for i in range(3000)]
        big.write_text("star,ra,dec,filter,p,p_err,pa,pa_err,reference,epoch\n" + "".join(rows))
        engine = make_engine(url)
        before = table_contents(engine)
        with open(folder / "filler", "wb", buffering=0) as filler:  # unbuffered: nothing left at close
            try:
                while True:
                    filler.write(b"x" * 4096)
            except OSError:
                pass
        message = _one_line_error(new_cli("--db", url, "ingest", "measurements", str(big)))
        assert "disk is full" in message
        assert table_contents(engine) == before
        engine.dispose()


@pytest.mark.parametrize("name", ["x" * 10_000, "Evil\x00star", "tab\tstar", "line\u2028star", "   "])
def test_names_follow_one_rule_on_both_backends(ready_engine, tmp_path, name):
    path = tmp_path / "names.csv"
    path.write_text("star,ra,dec,filter,p,p_err,pa,pa_err\n" + f'"{name}",10.0,-70.0,V,3.0,0.05,40,0.5\n')
    before = table_contents(ready_engine)
    with pytest.raises(InputError) as info:
        ingest_measurements(UnitOfWork(ready_engine), str(path))
    # A NUL byte is refused by the reader (not a text file), the others by the name rule.
    assert str(info.value).startswith(f"{path}:2: " + ("" if "\x00" in name else "star: "))
    assert table_contents(ready_engine) == before


ND_MEMBERS = dict(scenario="nd", band=1, weak="HD 175634", polarized=["HD 98143", "CD-75 527"], force=True)


def test_a_long_set_name_is_refused_the_same_on_both_backends(ready_engine):
    from polstd.services.set_management import create_set

    with pytest.raises(InputError, match="set name: longer than 128 characters"):
        create_set(UnitOfWork(ready_engine), "s" * 129, **ND_MEMBERS)
    with pytest.raises(InputError, match="set name: contains a control character"):
        create_set(UnitOfWork(ready_engine), "nul\x00set", **ND_MEMBERS)
    assert create_set(UnitOfWork(ready_engine), "s" * 128, **ND_MEMBERS)


def test_one_instant_in_several_zones_is_stored_as_one_utc_time(ready_engine, tmp_path):
    # A batch binds each distinct time once: equal instants written in different zones, and a naive time
    # (UTC by convention) beside them, must each be stored as their own UTC instant.
    path = tmp_path / "zones.csv"
    path.write_text(
        "star,ra,dec,filter,p,p_err,pa,pa_err,reference,epoch\n"
        "Zone Star,10.0,-70.0,V,3.00,0.05,39.8,0.5,X,2020-01-02T21:04:05+09:00\n"
        "Zone Star,,,R,2.95,0.05,40.1,0.5,X,2020-01-02T12:04:05Z\n"
        "Zone Star,,,I,2.90,0.05,40.3,0.5,X,2020-01-02T07:04:05-05:00\n"
        "Zone Star,,,B,2.80,0.05,40.0,0.5,X,2020-01-02T21:04:05\n"
    )
    ingest_measurements(UnitOfWork(ready_engine), str(path))
    with session_scope(ready_engine) as session:
        epochs = session.execute(
            select(Measurement.filter_name, Measurement.epoch).join(Star).where(Star.name == "Zone Star")
        ).all()
    noon = dt.datetime(2020, 1, 2, 12, 4, 5, tzinfo=dt.UTC)
    assert dict(epochs) == {"V": noon, "R": noon, "I": noon, "B": noon.replace(hour=21)}


def test_times_with_an_offset_are_stored_in_utc_on_both_backends(ready_engine, tmp_path):
    path = tmp_path / "epochs.csv"
    path.write_text(MEASUREMENTS)
    ingest_measurements(UnitOfWork(ready_engine), str(path))
    with session_scope(ready_engine) as session:
        epochs = session.scalars(
            select(Measurement.epoch)
            .join(Star)
            .where(Star.name == "Condition Star", Measurement.epoch.is_not(None))
        ).all()
        # An aware time in another zone, through the ORM directly.
        star = session.scalars(select(Star).where(Star.name == "Condition Star")).one()
        star.updated_at = dt.datetime(2026, 12, 1, 21, 0, tzinfo=dt.timezone(dt.timedelta(hours=9)))
    assert epochs == [dt.datetime(2020, 1, 2, 12, 4, 5, tzinfo=dt.UTC)]
    with session_scope(ready_engine) as session:
        stored = session.scalars(select(Star.updated_at).where(Star.name == "Condition Star")).one()
    assert stored == dt.datetime(2026, 12, 1, 12, 0, tzinfo=dt.UTC) and stored.tzinfo is not None


def test_one_content_under_two_names_is_one_ingest(ready_engine, tmp_path):
    first, second = tmp_path / "a.csv", tmp_path / "copy of a.csv"
    first.write_text(MEASUREMENTS)
    second.write_text(MEASUREMENTS)
    ingest_measurements(UnitOfWork(ready_engine), str(first))
    after_first = table_contents(ready_engine)
    report = ingest_measurements(UnitOfWork(ready_engine), str(second))
    assert report.already_ingested and table_contents(ready_engine) == after_first
    engine = ready_engine
    with pytest.raises(Exception) as info:  # the database itself refuses a second copy
        with engine.begin() as connection:
            source_id = connection.execute(text("SELECT min(id) FROM sources")).scalar_one()
            digest = connection.execute(text("SELECT sha256 FROM source_files LIMIT 1")).scalar_one()
            connection.execute(
                text("INSERT INTO source_files (source_id, file_name, sha256) VALUES (:s, 'dup.csv', :d)"),
                {"s": source_id, "d": digest},
            )
    assert "unique" in str(info.value).lower() or "duplicate key" in str(info.value).lower()


def _published_predictions(engine) -> list[tuple]:
    with session_scope(engine) as session:
        rows = session.execute(
            select(Star.name, BandPrediction.band, BandPrediction.p, BandPrediction.p_err, BandPrediction.pa)
            .join(SerkowskiFit, SerkowskiFit.star_id == Star.id)
            .join(BandPrediction, BandPrediction.fit_id == SerkowskiFit.id)
            .where(SerkowskiFit.status == "published")
        ).all()
    return sorted(tuple(r) for r in rows)


def _current_fit_methods(engine) -> dict[str, str]:
    with session_scope(engine) as session:
        rows = session.execute(
            select(Star.name, SerkowskiFit.status).join(SerkowskiFit).where(SerkowskiFit.is_current)
        ).all()
    return dict(rows)


def test_a_downgrade_upgrade_round_trip_keeps_the_published_predictions(ready_engine, tmp_path):
    path = tmp_path / "observed.csv"
    path.write_text(
        "star,filter,p,p_err,pa,pa_err,reference\n"
        "HD 98143,V,8.10,0.05,131.0,0.5,night 1\n"
        "HD 98143,R,7.90,0.05,131.2,0.5,night 1\n"
        "HD 98143,I,7.00,0.05,131.1,0.5,night 1\n"
    )
    ingest_measurements(UnitOfWork(ready_engine), str(path))  # an observed built-in star: refitted
    published, current = _published_predictions(ready_engine), _current_fit_methods(ready_engine)
    assert current["HD 98143"] != "published" and any(r[0] == "HD 98143" for r in published)
    downgrade(ready_engine, "0001")
    upgrade(ready_engine, "head")
    assert _published_predictions(ready_engine) == published
    assert _current_fit_methods(ready_engine) == current
