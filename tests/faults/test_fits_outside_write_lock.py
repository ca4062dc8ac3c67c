"""Fits are computed before an ingest's write transaction, so that other writers do not wait for them.

Each test writes from inside the ingest's fitting step (its progress callback), through a second unit of work
with a one-second lock timeout: on SQLite that write would wait for the ingest's write lock, and fail, if
the fits were computed inside the write transaction.  What the other writer stored while the fits were being
computed must still be in the fits that are kept (the write transaction re-reads every fit's inputs and
refits the stars whose inputs changed).
"""

from sqlalchemy import select

from polstd.db import UnitOfWork, make_engine, session_scope
from polstd.db.models import Measurement, SerkowskiFit, Star
from polstd.services.catalog_ingest import ingest_catalog
from polstd.services.measurement_ingest import ingest_measurements
from polstd.services.refits import refit_stars

HEADER = "star,ra,dec,filter,p,p_err,pa,pa_err,reference"


def _file(path, rows):
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    return path


def _stars_file(tmp_path, name="big.csv", n=12):
    rows = []
    for k in range(n):
        for band, p in (("B", 2.9), ("V", 3.0), ("R", 2.95)):
            rows.append(f"Lock Star {k},{30 + k},-40,{band},{p + 0.01 * k:.3f},0.05,{40 + k},0.5,big")
    return _file(tmp_path / name, rows)


class _WriterDuringFits:
    """A progress callback that, once, ingests another file through its own unit of work."""

    def __init__(self, engine, path):
        self.engine, self.path, self.report = engine, path, None

    def __call__(self, stage, done, total):
        if stage == "fitting" and self.report is None:
            self.report = ingest_measurements(UnitOfWork(self.engine, lock_timeout_s=1.0), self.path)


def _current_fit_measurements(engine, star_name):
    with session_scope(engine) as session:
        star = session.scalars(select(Star).where(Star.name == star_name)).one()
        stored = sorted(session.scalars(select(Measurement.id).where(Measurement.star_id == star.id)))
        fit = session.scalars(
            select(SerkowskiFit).where(SerkowskiFit.star_id == star.id, SerkowskiFit.is_current)
        ).one()
        return stored, sorted(fit.provenance["measurements"])


def test_measurement_ingest_lets_another_writer_in_while_it_fits(ready_url, tmp_path):
    engine = make_engine(ready_url)
    other = _file(tmp_path / "other.csv", ["Lock Star 3,33,-40,I,2.7,0.05,43,0.5,other"])
    writer = _WriterDuringFits(engine, other)
    report = ingest_measurements(UnitOfWork(engine), _stars_file(tmp_path), progress=writer)
    assert writer.report is not None and writer.report.measurements == 1  # it did not wait for the ingest
    assert report.measurements == 36 and len(report.refits) == 12
    # The star the other writer measured meanwhile was refitted with its measurement too.
    stored, used = _current_fit_measurements(engine, "Lock Star 3")
    assert len(stored) == 4 and used == stored
    for k in (0, 11):
        stored, used = _current_fit_measurements(engine, f"Lock Star {k}")
        assert len(stored) == 3 and used == stored


def test_catalog_ingest_lets_another_writer_in_while_it_fits(ready_url, tmp_path):
    engine = make_engine(ready_url)
    other = _file(tmp_path / "other.csv", ["Another Star,200,-60,V,1.0,0.05,10,1,other"])
    writer = _WriterDuringFits(engine, other)
    report = ingest_catalog(UnitOfWork(engine), "table", str(_stars_file(tmp_path)), progress=writer)
    assert writer.report is not None and writer.report.new_stars == ["Another Star"]
    assert report.new_stars == 12 and report.measurements == 36


def test_refit_all_lets_another_writer_in_and_keeps_its_measurement(ready_url, tmp_path):
    engine = make_engine(ready_url)
    ingest_measurements(UnitOfWork(engine), _stars_file(tmp_path))
    other = _file(tmp_path / "other.csv", ["Lock Star 5,35,-40,I,2.7,0.05,45,0.5,other"])
    writer = _WriterDuringFits(engine, other)
    refit_stars(UnitOfWork(engine), all_stars=True, progress=writer)
    assert writer.report is not None
    stored, used = _current_fit_measurements(engine, "Lock Star 5")
    assert len(stored) == 4 and used == stored


def _stored_fits(engine):
    with session_scope(engine) as session:
        fits = session.scalars(select(SerkowskiFit).order_by(SerkowskiFit.star_id)).all()
        return [
            (f.star_id, f.status, f.p_max, f.p_max_err, f.lambda_max_nm, f.k, f.pa, f.chi2_red, f.provenance)
            for f in fits
        ]


def test_fits_taken_from_ahead_equal_fits_computed_in_the_transaction(sqlite_template, tmp_path, monkeypatch):
    """The same file ingested with and without the fits computed ahead stores the same fits."""
    import shutil

    import polstd.services.measurement_ingest as measurement_ingest

    path = _stars_file(tmp_path)
    engines = []
    for name in ("ahead", "inside"):
        shutil.copy(sqlite_template, tmp_path / f"{name}.sqlite")
        engines.append(make_engine(f"sqlite:///{tmp_path / name}.sqlite"))
    ingest_measurements(UnitOfWork(engines[0]), path)
    monkeypatch.setattr(measurement_ingest, "_fits_ahead", lambda *args, **kwargs: None)
    ingest_measurements(UnitOfWork(engines[1]), path)
    ahead, inside = (_stored_fits(engine) for engine in engines)
    assert len(ahead) >= 12 and any(v[1] == "ok" for v in ahead)
    assert ahead == inside


def test_honir_night_lets_another_writer_in_and_replace_keeps_fits_complete(ready_url, tmp_path):
    """A night (its unknown objects created) fits before its write transaction; a writer that measures
    one of its stars meanwhile is in that star's fit; a --replace of the night refits from the new sets
    only (the replaced ones are not in any fit)."""
    import datetime as dt

    import numpy as np
    from honir_generator import night_rows, random_stars, write_rows

    from polstd.services.night_ingest import ingest_night

    engine = make_engine(ready_url)
    rng = np.random.default_rng(3)
    stars = random_stars(3, rng, prefix="Night")
    start = dt.datetime(2026, 12, 1, 11, 0, 0)
    night = write_rows(tmp_path / "night.csv", night_rows(stars, start, rng))
    other = _file(
        tmp_path / "other.csv", [f"{stars[0].name},{stars[0].ra},{stars[0].dec},V,2.0,0.05,40,0.5,other"]
    )

    class WriterDuringNight(_WriterDuringFits):
        def __call__(self, stage, done, total):
            if stage == "fitting" and self.report is None:
                # The night's stars do not exist yet: create the first one with the other file.
                self.report = ingest_measurements(UnitOfWork(self.engine, lock_timeout_s=1.0), self.path)

    writer = WriterDuringNight(engine, other)
    report = ingest_night(UnitOfWork(engine), night, create_unknown=True, progress=writer)
    assert writer.report is not None  # it did not wait for the night
    assert report.sets > 0
    _assert_fits_use_every_measurement(engine, [star.name for star in stars])
    stored, used = _current_fit_measurements(engine, stars[0].name)
    assert len(used) >= 2  # the night's combinations and the other writer's measurement
    # --replace with other sets of the same night: the fits use the new combinations only.
    replaced = write_rows(tmp_path / "night2.csv", night_rows(stars, start, np.random.default_rng(4)))
    ingest_night(UnitOfWork(engine), replaced, replace=True)
    _assert_fits_use_every_measurement(engine, [star.name for star in stars])


def _assert_fits_use_every_measurement(engine, names):
    """Each star's current fit uses exactly its measurements that fits use (single and combined)."""
    with session_scope(engine) as session:
        for name in names:
            star_id = session.scalars(select(Star.id).where(Star.name == name)).one()
            fit = session.scalars(
                select(SerkowskiFit).where(SerkowskiFit.star_id == star_id, SerkowskiFit.is_current)
            ).one()
            current = set(
                session.scalars(
                    select(Measurement.id).where(
                        Measurement.star_id == star_id, Measurement.kind.in_(("single", "combined"))
                    )
                )
            )
            assert set(fit.provenance["measurements"]) == current, name
