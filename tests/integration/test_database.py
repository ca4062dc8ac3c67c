"""The catalog database on SQLite and PostgreSQL: migrations, built-in data, constraints, backups."""

import json
import sqlite3

import pytest
from helpers import table_contents
from sqlalchemy import func, inspect, select, text
from sqlalchemy.exc import IntegrityError

from polstd.db import (
    UnitOfWork,
    backup_sqlite,
    current_revision,
    downgrade,
    ensure_ready,
    head_revision,
    make_engine,
    session_scope,
    upgrade,
)
from polstd.db.migrate import check
from polstd.db.models import CalibratorSet, CalibratorSetMember, Identifier, SerkowskiFit, Source, Star
from polstd.errors import DatabaseStateError, InputError, NotFoundError

BUILTIN_STARS = {"TYC 3963-164-1", "TYC 3152-569-1", "Glass C", "HD 175634", "CD-75 527", "HD 98143"}


def count(session, model):
    return session.scalar(select(func.count()).select_from(model))


def test_new_database_gets_schema_and_builtin_data_once(db_url):
    engine = make_engine(db_url)
    assert ensure_ready(engine) is True
    assert current_revision(engine) == head_revision(engine)
    assert ensure_ready(engine) is False  # second command: nothing to do, nothing duplicated
    upgrade(engine, "head")
    with session_scope(engine) as session:
        assert {s.name for s in session.scalars(select(Star))} == BUILTIN_STARS
        assert count(session, CalibratorSet) == 3
        assert count(session, SerkowskiFit) == 6
    with UnitOfWork(engine) as uow:
        nd = uow.sets.get("ND")
        assert [m.role for m in nd.members] == ["weak", "polarized", "polarized"]
        assert [m.star_name for m in nd.members] == ["HD 175634", "CD-75 527", "HD 98143"]
        star = uow.stars.find("cd-75     527")
        value = uow.fits.band_values([star.id], ("4", "2"))[star.id]
        assert (value["4"].p, value["4"].p_err, value["4"].pa, value["4"].pa_err) == (
            2.295,
            0.074,
            116.8,
            0.6,
        )
        fit = uow.fits.current([star.id])[star.id]
        assert fit.method == "published" and fit.is_current and value["4"].fit_id == fit.id
        assert "2" not in value
        assert star.ecl_lat_deg == pytest.approx(-65.44, abs=0.01)
    engine.dispose()


def test_migrations_down_to_base_and_up_again_preserving_user_data(db_url):
    engine = make_engine(db_url)
    upgrade(engine, "head")
    with session_scope(engine) as session:
        user = Star(name="HD 1", ra_deg=1.0, dec_deg=2.0)
        user.identifiers.append(Identifier(name="HD 1", normalized="hd 1"))
        session.add(user)
    # Down past the built-in data: they go, the user's star stays.
    downgrade(engine, "0001")
    with session_scope(engine) as session:  # (the models are at head: only read columns 0001 has)
        assert list(session.scalars(select(Star.name))) == ["HD 1"]
        assert count(session, CalibratorSet) == 0 and count(session, Source) == 0
    upgrade(engine, "head")
    with session_scope(engine) as session:
        assert {s.name for s in session.scalars(select(Star))} == BUILTIN_STARS | {"HD 1"}
        assert count(session, CalibratorSet) == 3
        assert count(session, CalibratorSetMember) == 9  # no migration may copy-and-drop a parent table
    downgrade(engine, "base")
    assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
    upgrade(engine, "head")
    with session_scope(engine) as session:
        assert count(session, Star) == 6
    check(engine)  # no drift between the models and the migrations
    engine.dispose()


def test_one_current_fit_per_star_and_foreign_keys_are_enforced(ready_engine):
    with UnitOfWork(ready_engine) as uow:
        star_id = uow.stars.find("Glass C").id
    with pytest.raises(IntegrityError), session_scope(ready_engine) as session:
        session.add(SerkowskiFit(star_id=star_id, method="serkowski", is_current=True, status="ok"))
    with pytest.raises(IntegrityError), session_scope(ready_engine) as session:
        session.add(Identifier(star_id=10_000, name="ghost", normalized="ghost"))
    with pytest.raises(IntegrityError), session_scope(ready_engine) as session:
        session.add(Identifier(star_id=star_id, name="GLASS   c", normalized="glass c"))
    # Failed transactions left nothing behind.
    with session_scope(ready_engine) as session:
        assert count(session, SerkowskiFit) == 6 and count(session, Identifier) == 6


def test_sqlite_connections_have_foreign_keys_wal_and_busy_timeout(sqlite_url):
    engine = make_engine(sqlite_url)
    with engine.connect() as connection:
        assert connection.execute(text("PRAGMA foreign_keys")).scalar() == 1
        assert connection.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert connection.execute(text("PRAGMA busy_timeout")).scalar() >= 5000
    engine.dispose()


def test_sqlite_online_backup_copies_everything(ready_engine, tmp_path):
    if ready_engine.dialect.name != "sqlite":
        with pytest.raises(InputError, match="pg_dump"):
            backup_sqlite(ready_engine, tmp_path / "copy.sqlite")
        return
    target = backup_sqlite(ready_engine, tmp_path / "copy.sqlite")
    copy = make_engine(f"sqlite:///{target}")
    assert table_contents(copy) == table_contents(ready_engine)
    copy.dispose()
    with sqlite3.connect(target) as connection:
        assert connection.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    with pytest.raises(InputError, match="already exists"):
        backup_sqlite(ready_engine, target)


def test_unknown_set_and_star(ready_engine):
    with UnitOfWork(ready_engine) as uow, pytest.raises(NotFoundError, match="known sets: fpm, nd"):
        uow.sets.get("nope")


def test_a_star_found_by_any_of_its_names_is_the_star_read_by_id(ready_engine):
    uow = UnitOfWork(ready_engine)
    with uow:
        for name in ("HD 98143", "hd098143", "CD-75 527", "cd -75 00527", "TYC 3963-164-1"):
            star_id = uow.stars.find_id(name)
            assert star_id is not None and uow.stars.find(name) == uow.stars.by_ids([star_id])[0], name
        assert uow.stars.find("HD 1234567") is None and uow.stars.find_id("HD 1234567") is None


def test_foreign_tables_and_outdated_revisions_are_refused(sqlite_url):
    engine = make_engine(sqlite_url)
    with engine.begin() as connection:
        connection.execute(text("CREATE TABLE other (x INTEGER)"))
    with pytest.raises(DatabaseStateError, match="no polstd revision"):
        ensure_ready(engine)
    engine.dispose()


def test_outdated_database_asks_for_upgrade(tmp_path):
    engine = make_engine(f"sqlite:///{tmp_path / 'old.sqlite'}")
    upgrade(engine, "0001")
    with pytest.raises(DatabaseStateError, match="polstd db upgrade"):
        ensure_ready(engine)
    engine.dispose()


def test_bad_urls_and_revisions(tmp_path):
    with pytest.raises(InputError, match="not a database URL"):
        make_engine("definitely not a url")
    engine = make_engine(f"sqlite:///{tmp_path / 'x.sqlite'}")
    with pytest.raises(InputError):
        upgrade(engine, "no-such-revision")
    engine.dispose()


def test_the_quick_head_check_agrees_with_alembic(tmp_path):
    """ensure_ready reads the shipped migrations' revision ids without Alembic; they must name Alembic's head."""
    from alembic.script import ScriptDirectory

    from polstd.db.migrate import alembic_config, shipped_head

    engine = make_engine(f"sqlite:///{tmp_path / 'h.sqlite'}")
    assert shipped_head() == ScriptDirectory.from_config(alembic_config(engine)).get_current_head()
    engine.dispose()


def test_plain_rows_are_the_rows_core_reads(ready_engine):
    """The driver-cursor read of the refits gives what Core gives: aware UTC times (one instant however it
    was written), JSON decoded, an IN list expanded, NULLs kept, on both backends."""
    import datetime as dt

    from polstd.db import tables
    from polstd.db.repositories.common import plain_rows

    jst = dt.timezone(dt.timedelta(hours=9))
    with UnitOfWork(ready_engine) as uow, uow.writes():
        source = uow.sources.create(kind="user", name="plain rows", reference=None, meta={"night": [1, 2]})
        star = uow.stars.get("HD 175634").id
        rows = [
            {
                "star_id": star,
                "source_id": source,
                "filter_name": "V",
                "q": 1.0,
                "u": -0.5,
                "p_err": 0.1,
                "epoch": epoch,
                "kind": "single",
                "flags": "",
            }
            for epoch in (dt.datetime(2026, 1, 2, 9, 0, tzinfo=jst), dt.datetime(2026, 1, 2), None)
        ]
        uow.measurements.insert(rows)
        table = tables.measurements
        statement = (
            select(table.c.id, table.c.epoch, table.c.q, table.c.wavelength_nm, tables.sources.c.meta)
            .join(tables.sources, tables.sources.c.id == table.c.source_id)
            .where(table.c.star_id.in_([star, -1]), table.c.kind.in_(["single", "combined"]))
            .order_by(table.c.id)
        )
        core = [tuple(row) for row in uow.measurements.core.execute(statement)]
        plain = plain_rows(uow.measurements.core, statement)
    assert plain == core
    epochs = [row[1] for row in plain[-3:]]  # the rows inserted here (ids in order)
    assert epochs[0] == epochs[1] == dt.datetime(2026, 1, 2, tzinfo=dt.UTC) and epochs[2] is None
    assert epochs[0].tzinfo is not None
    assert plain[-1][4] == {"night": [1, 2]}


def test_fit_inputs_are_read_through_the_star_index(tmp_path):
    """A refit reads its stars' measurements through the star_id index: a plan that scans the measurements
    table for every chunk of stars made a streamed ingest's refits quadratic in the catalog's size."""
    from polstd.db.repositories.sources import fit_inputs_query

    engine = make_engine(f"sqlite:///{tmp_path / 'plan.sqlite'}")
    ensure_ready(engine)
    query = fit_inputs_query(list(range(1, 5001))).compile(
        dialect=engine.dialect, compile_kwargs={"literal_binds": True}
    )
    with engine.connect() as connection:
        plan = [row[-1] for row in connection.exec_driver_sql(f"EXPLAIN QUERY PLAN {query}")]
    engine.dispose()
    measurements = [step for step in plan if "measurements" in step]
    assert measurements and all(step.startswith("SEARCH measurements USING INDEX") for step in measurements)


def test_json_made_in_the_fit_worker_is_stored_as_its_value(ready_engine):
    """A fit's provenance and covariance that arrive as JSON text (from the background worker) are stored as
    the same documents as the values themselves, on both backends: as the text on SQLite, decoded and bound
    through the driver's JSON adapter on PostgreSQL."""
    import dataclasses
    import datetime as dt

    from polstd.db import tables
    from polstd.json_text import JSONText
    from polstd.polarimetry.fit_inputs import FitInput, FitMeasurement
    from polstd.polarimetry.star_fits import fit_values_many, make_design_factory

    with UnitOfWork(ready_engine) as uow, uow.writes():
        star = uow.stars.get("HD 175634").id
        epoch = dt.datetime(2026, 1, 2, tzinfo=dt.UTC)
        measurements = tuple(
            FitMeasurement(band, None, None, None, None, None, p, 0.05, 30.0, k, epoch, "ref", "survey", None)
            for k, (band, p) in enumerate([("V", 1.0), ("R", 1.2), ("I", 1.1)])
        )
        (fit,) = fit_values_many([FitInput(star, "HD 175634", 0.5, None, measurements)], "1.15",
                                 make_design_factory(None), "test")  # fmt: skip
        assert {"provenance", "covariance"} <= fit.values.keys()
        as_text = dataclasses.replace(
            fit,
            values={
                k: JSONText(json.dumps(v)) if k in ("provenance", "covariance") else v
                for k, v in fit.values.items()
            },
        )
        ids = uow.fits.insert([as_text.values], [[]]) + uow.fits.insert(
            [fit.values | {"is_current": False}], [[]]
        )
        stored = [
            uow.fits.core.execute(
                select(tables.fits.c.provenance, tables.fits.c.covariance).where(tables.fits.c.id == i)
            ).one()
            for i in ids
        ]
    assert stored[0] == stored[1] == (fit.values["provenance"], fit.values["covariance"])
