"""Large measurement files are read and stored in blocks: the same catalog as the whole-file path, one
transaction (a bad row in a late block leaves the database as it was), the guessed unit checked over the
whole file."""

import shutil

import pytest
from helpers import table_contents
from sqlalchemy import func, select

import polstd.services.measurement_ingest as measurement_ingest
from polstd.db import UnitOfWork, make_engine, session_scope
from polstd.db.models import Measurement, SerkowskiFit, Star
from polstd.errors import InputError
from polstd.polarimetry.star_fits import BackgroundFits
from polstd.services.measurement_ingest import ingest_measurements

HEADER = "star,ra,dec,filter,p,p_err,pa,pa_err,reference"


def _rows(n_stars: int, repeats: int):
    """Each star measured ``repeats`` times in V, R, I, its rows spread over the file (so over blocks)."""
    rows = []
    for r in range(repeats):
        for k in range(n_stars):
            band = ("V", "R", "I")[(k + r) % 3]
            ra = f"{10 + 0.1 * k:.4f},-50" if r == 0 else ","  # later rows name the star only
            rows.append(f"Big {k},{ra},{band},{2.0 + 0.01 * k:.3f},0.05,{30 + k % 90},0.7,stream")
    return rows


def _write(path, rows):
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    return path


def _catalog(engine):
    with session_scope(engine) as session:
        stars = session.scalar(select(func.count()).select_from(Star))
        measurements = session.scalar(select(func.count()).select_from(Measurement))
        fits = session.execute(
            select(
                Star.name,
                SerkowskiFit.status,
                SerkowskiFit.p_max,
                SerkowskiFit.lambda_max_nm,
                SerkowskiFit.pa,
            )
            .join(Star, Star.id == SerkowskiFit.star_id)
            .where(SerkowskiFit.is_current)
            .order_by(Star.name)
        ).all()
    return stars, measurements, [tuple(f) for f in fits]


@pytest.fixture
def small_blocks(monkeypatch):
    monkeypatch.setattr(measurement_ingest, "STREAM_MIN_BYTES", 0)
    monkeypatch.setattr(measurement_ingest, "STREAM_BLOCK_ROWS", 7)
    monkeypatch.setattr(measurement_ingest, "REFIT_BLOCK_STARS", 5)
    monkeypatch.setattr(measurement_ingest, "MAX_LISTED_REFITS", 4)


def test_streamed_ingest_gives_the_catalog_of_the_whole_file_path(sqlite_template, tmp_path, monkeypatch):
    path = _write(tmp_path / "big.csv", _rows(12, 3))
    engines = []
    for name in ("whole", "streamed"):
        shutil.copy(sqlite_template, tmp_path / f"{name}.sqlite")
        engines.append(make_engine(f"sqlite:///{tmp_path / name}.sqlite"))
    whole = ingest_measurements(UnitOfWork(engines[0]), path)
    monkeypatch.setattr(measurement_ingest, "STREAM_MIN_BYTES", 0)
    monkeypatch.setattr(measurement_ingest, "STREAM_BLOCK_ROWS", 7)
    monkeypatch.setattr(measurement_ingest, "REFIT_BLOCK_STARS", 5)
    monkeypatch.setattr(measurement_ingest, "MAX_LISTED_REFITS", 4)
    calls = []
    streamed = ingest_measurements(
        UnitOfWork(engines[1]), path, progress=lambda *a, calls=calls: calls.append(a)
    )
    assert streamed.streamed and not whole.streamed
    assert streamed.rows == whole.rows == 36 and streamed.measurements == whole.measurements == 36
    assert sorted(streamed.new_stars) == sorted(whole.new_stars) and len(streamed.new_stars) == 12
    assert _catalog(engines[1]) == _catalog(engines[0])
    report = streamed.to_dict()
    assert len(report["refits"]) == 4 and report["refits_omitted"] == 8
    assert sum(report["refit_counts"].values()) == 12
    assert ("reading", 36, 36) in calls and calls[-1] == ("fitting", 12, 12)
    again = ingest_measurements(UnitOfWork(engines[1]), path)
    assert again.already_ingested and _catalog(engines[1]) == _catalog(engines[0])


def test_a_bad_row_in_a_late_block_leaves_the_database_as_it_was(ready_url, tmp_path, small_blocks):
    rows = _rows(10, 2)
    rows[17] = "Big 7,,,V,abc,0.05,30,0.7,stream"
    path = _write(tmp_path / "bad.csv", rows)
    engine = make_engine(ready_url)
    before = table_contents(engine)
    with pytest.raises(InputError) as error:
        ingest_measurements(UnitOfWork(engine), path)
    assert str(error.value).startswith(f"{path}:19: p:")
    assert table_contents(engine) == before


def test_the_guessed_unit_is_checked_over_the_whole_file(ready_sqlite_url, tmp_path, small_blocks):
    rows = [f"Frac {k},{20 + k},-40,V,0.0{k % 9 + 1},0.002,30,0.7,x" for k in range(20)]
    engine = make_engine(ready_sqlite_url)
    before = table_contents(engine)
    with pytest.raises(InputError, match="look like fractions"):
        ingest_measurements(UnitOfWork(engine), _write(tmp_path / "frac.csv", rows))
    assert table_contents(engine) == before
    report = ingest_measurements(UnitOfWork(engine), tmp_path / "frac.csv", p_unit="fraction")
    assert report.streamed and report.measurements == 20


def test_a_watched_set_sees_a_refit_the_streamed_report_does_not_list(
    cli, ready_sqlite_url, tmp_path, small_blocks, monkeypatch
):
    """A streamed file lists its first MAX_LISTED_REFITS refits only: a watched set's member refitted beyond
    them still has its set's saved budgets queued again."""
    assert cli("budget", "fpm", "--band", "1", "-n", "2000", "--save").exit_code == 0
    assert cli("set", "watch", "fpm").exit_code == 0
    rows = _rows(6, 2) + ["Glass C,,,V,6.9,0.05,127,0.3,stream", "Glass C,,,R,6.7,0.05,127,0.3,stream"]
    path = _write(tmp_path / "with_a_member.csv", rows)
    monkeypatch.setattr(measurement_ingest, "MAX_LISTED_REFITS", 0)
    engine = make_engine(ready_sqlite_url)
    uow = UnitOfWork(engine)
    report = ingest_measurements(uow, path)
    assert report.streamed and report.refits == [] and "Glass C" in report.moved_stars()
    (job_id,) = report.watched_jobs
    with uow:
        job = uow.jobs.get(job_id)
    assert job.kind == "budget" and job.request["set"] == "fpm" and job.state == "queued"
    engine.dispose()


def _fits_and_predictions(engine) -> tuple[list, list]:
    """Every fit and prediction as stored, without the ids and times that the database gives."""
    from sqlalchemy import text

    with engine.connect() as connection:
        fits = connection.execute(text("SELECT * FROM fits ORDER BY star_id, id")).mappings().all()
        predictions = (
            connection.execute(
                text(
                    "SELECT f.star_id, p.* FROM band_predictions p JOIN fits f ON f.id = p.fit_id "
                    "ORDER BY f.star_id, p.band"
                )
            )
            .mappings()
            .all()
        )
    drop = {"id", "created_at", "fit_id"}
    return (
        [{k: v for k, v in row.items() if k not in drop} for row in fits],
        [{k: v for k, v in row.items() if k not in drop} for row in predictions],
    )


def test_fits_in_the_background_worker_are_the_fits_made_here(
    sqlite_template, tmp_path, small_blocks, monkeypatch
):
    """A streamed ingest that fits its blocks in a worker process (both cores) stores exactly the fits,
    predictions and provenance of one that fits them in its own process."""
    from polstd.polarimetry.star_fits import BackgroundFits

    path = _write(tmp_path / "big.csv", _rows(14, 3))  # 14 stars: three refit blocks of 5
    submitted = []
    original_submit = BackgroundFits.submit

    def counted_submit(self, stars):
        submitted.append(len(stars))
        return original_submit(self, stars)

    monkeypatch.setattr(BackgroundFits, "submit", counted_submit)
    catalogs = {}
    for background in (False, True):
        monkeypatch.setattr(BackgroundFits, "worthwhile", staticmethod(lambda stars, on=background: on))
        shutil.copy(sqlite_template, tmp_path / f"{background}.sqlite")
        engine = make_engine(f"sqlite:///{tmp_path / str(background)}.sqlite")
        calls = []
        report = ingest_measurements(
            UnitOfWork(engine), path, progress=lambda *a, calls=calls: calls.append(a)
        )
        assert sum(report.refit_counts.values()) == 14
        assert calls[-1] == ("fitting", 14, 14)  # the last blocks reported too
        catalogs[background] = (_catalog(engine), _fits_and_predictions(engine))
        engine.dispose()
    assert submitted == [5, 5, 4]  # every block went to the worker
    assert catalogs[True] == catalogs[False]


CALL_WITH_LIBRARY = BackgroundFits.call_with_library  # as defined (a test patches it, in turn)


def _validate_in_worker(monkeypatch, sent: list, *, there: bool) -> None:
    """A background worker for every streamed file; with ``there``, every plain block goes to it as soon as
    its process has started (a test file is read before its 3.5 s start-up is over), else none does.
    ``sent`` gets the first line of each block sent."""

    def counted(self, function, *args):
        sent.append(args[0].first_line)
        return CALL_WITH_LIBRARY(self, function, *args)

    monkeypatch.setattr(BackgroundFits, "worthwhile", staticmethod(lambda stars: True))
    monkeypatch.setattr(BackgroundFits, "ready", lambda self: there and self._started.result() is not None)
    monkeypatch.setattr(BackgroundFits, "call_with_library", counted)


def _measurements(engine) -> list:
    from sqlalchemy import text

    with engine.connect() as connection:
        return connection.execute(text("SELECT * FROM measurements ORDER BY id")).all()


def test_rows_validated_in_the_background_worker_are_the_rows_validated_here(
    sqlite_template, tmp_path, small_blocks, monkeypatch
):
    """The worker validates the blocks of plain lines; from the first block that is not plain (a quoted
    cell), the rows are read line by line here.  The catalog is the same as when every block is validated
    here."""
    rows = _rows(12, 3)
    rows[24] = '"Big 0",,,V,2.000,0.05,30,0.7,"quoted, reference"'  # line 26: block 4 (lines 23-29)
    rows.insert(30, "# a comment")
    path = _write(tmp_path / "mixed.csv", rows)
    catalogs, sent = {}, []
    for there in (False, True):
        _validate_in_worker(monkeypatch, sent, there=there)
        shutil.copy(sqlite_template, tmp_path / f"{there}.sqlite")
        engine = make_engine(f"sqlite:///{tmp_path / str(there)}.sqlite")
        assert ingest_measurements(UnitOfWork(engine), path).rows == 36
        catalogs[there] = (_catalog(engine), _measurements(engine), _fits_and_predictions(engine))
        engine.dispose()
    assert sent == [2, 9, 16]  # the three plain blocks before the quoted cell, all with `there`
    assert catalogs[True] == catalogs[False]


def test_a_bad_row_validated_in_the_worker_fails_the_file_as_here(
    ready_sqlite_url, tmp_path, small_blocks, monkeypatch
):
    """A bad row in a block the worker validates gives the one-line error of the row-by-row reader, and the
    database is left as it was."""
    rows = _rows(10, 2)
    rows[17] = "Big 7,,,V,abc,0.05,30,0.7,stream"
    path = _write(tmp_path / "bad.csv", rows)
    engine = make_engine(ready_sqlite_url)
    before = table_contents(engine)
    errors, sent = {}, []
    for there in (False, True):
        _validate_in_worker(monkeypatch, sent, there=there)
        with pytest.raises(InputError) as error:
            ingest_measurements(UnitOfWork(engine), path)
        errors[there] = str(error.value)
        assert table_contents(engine) == before
    engine.dispose()
    assert 16 in sent  # line 19's block went to the worker
    assert errors[True] == errors[False] and errors[True].startswith(f"{path}:19: p:")
