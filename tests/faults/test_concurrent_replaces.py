"""Concurrent delete-then-insert writers, as real ``polstd`` processes, on SQLite and PostgreSQL.

Each path that replaces what it stored before (a HONIR night's ``--replace``, a saved selection's ``--save``)
and a Gaia result's import, which replaces
the stars' neighbours) is run three times at once on the same thing: afterwards the thing is stored exactly once, and every
current fit counts each measurement once. On PostgreSQL (READ COMMITTED) a replacer that did not lock
what it replaces deleted only the rows it saw, and the night kept two or three files' measurements.
"""

import datetime as dt
import json
import subprocess

import numpy as np
import pytest
from gaia_results import result_for
from honir_generator import night_rows, random_stars, write_rows
from sqlalchemy import func, select
from test_concurrent_ingests import COMMAND, _finish, _start

from polstd.db import make_engine, session_scope
from polstd.db.models import (
    GaiaNeighbour,
    Measurement,
    SelectionMember,
    SerkowskiFit,
    SimbadObject,
    Source,
    Star,
)

pytestmark = pytest.mark.slow

STARS, SETS, BANDS = 30, 3, ("V", "R", "I")
REPLACERS = 3


def _counts(url: str) -> tuple[dict[str, int], set[int]]:
    engine = make_engine(url)
    with session_scope(engine) as session:
        kinds = dict(
            session.execute(
                select(Measurement.kind, func.count())
                .join(Source, Source.id == Measurement.source_id)
                .where(Source.kind == "night")
                .group_by(Measurement.kind)
            ).all()
        )
        n_meas = set(
            session.scalars(
                select(SerkowskiFit.n_meas)
                .join(Measurement, Measurement.star_id == SerkowskiFit.star_id)
                .join(Source, Source.id == Measurement.source_id)
                .where(Source.kind == "night", SerkowskiFit.is_current)
            )
        )
    engine.dispose()
    return kinds, n_meas


def test_concurrent_replaces_of_one_night_leave_it_stored_once(ready_url, tmp_path):
    rng = np.random.default_rng(31)
    stars = random_stars(STARS, rng, prefix="Replace test star")
    path = write_rows(tmp_path / "night.csv", night_rows(stars, dt.datetime(2026, 12, 1, 11), rng))
    first = subprocess.run(
        [*COMMAND, "--db", ready_url, "ingest", "honir", str(path), "--create-unknown"],
        capture_output=True,
        text=True,
    )
    assert first.returncode == 0, first.stderr
    expected = {"set": STARS * len(BANDS) * SETS, "combined": STARS * len(BANDS)}
    assert _counts(ready_url) == (expected, {len(BANDS)})

    outcomes = _finish(
        [_start(ready_url, "ingest", "honir", str(path), "--replace", "--json") for _ in range(REPLACERS)]
    )
    assert [code for code, _, _ in outcomes] == [0] * REPLACERS, [err for _, _, err in outcomes]
    assert all(json.loads(out)["replaced"] for _, out, _ in outcomes)
    assert _counts(ready_url) == (expected, {len(BANDS)})  # one night's rows, each counted once


def _two_thousand_stars(url: str, tmp_path) -> None:
    """Two thousand more stars in the catalog, so that a replacer's write lasts long enough to overlap another's."""
    rows = ["star,ra,dec,filter,p,p_err,pa,pa_err,reference"]
    rows += [
        f"Race star {k},{(k * 0.173) % 360:.4f},{-60 + (k % 100) * 0.5:.3f},V,1.0,0.1,10,2,race"
        for k in range(2000)
    ]
    many = tmp_path / "many.csv"
    many.write_text("\n".join(rows) + "\n")
    ingested = subprocess.run(
        [*COMMAND, "--db", url, "ingest", "measurements", str(many)], capture_output=True
    )
    assert ingested.returncode == 0, ingested.stderr


def test_concurrent_saves_of_one_selection_store_it_once(ready_url, tmp_path):
    _two_thousand_stars(ready_url, tmp_path)
    assert (
        subprocess.run(  # the name exists: every save below replaces it
            [*COMMAND, "--db", ready_url, "select", "--unknown", "keep", "--save", "mine"],
            capture_output=True,
        ).returncode
        == 0
    )
    outcomes = _finish(
        [_start(ready_url, "select", "--sample", "faint", "--save", "mine") for _ in range(REPLACERS)]
    )
    assert [code for code, _, _ in outcomes] == [0] * REPLACERS, [err for _, _, err in outcomes]
    engine = make_engine(ready_url)
    with session_scope(engine) as session:
        members = session.scalars(select(SelectionMember.star_id)).all()
    engine.dispose()
    assert len(members) == len(set(members))


def test_concurrent_imports_of_one_gaia_result_store_each_neighbour_once(ready_url, tmp_path):
    _two_thousand_stars(
        ready_url, tmp_path
    )  # each import's write then takes long enough that the three overlap
    engine = make_engine(ready_url)
    with session_scope(engine) as session:
        star_ids = session.scalars(select(Star.id).order_by(Star.id)).all()
    engine.dispose()
    result = tmp_path / "result.vot"
    result_for(star_ids).write(result, format="votable")
    outcomes = _finish([_start(ready_url, "gaia", "import", str(result)) for _ in range(REPLACERS)])
    assert [code for code, _, _ in outcomes] == [0] * REPLACERS, [err for _, _, err in outcomes]
    engine = make_engine(ready_url)
    with session_scope(engine) as session:
        neighbours = session.execute(select(GaiaNeighbour.star_id, GaiaNeighbour.source_id)).all()
    engine.dispose()
    assert len(neighbours) == len(star_ids) == len(set(neighbours))  # one neighbour per star, once


#: One process's many stores of the same SIMBAD answers, each in its own write transaction.
_SIMBAD_WRITER = """
import sys
from polstd.catalog.simbad import SimbadObject
from polstd.db import UnitOfWork, make_engine

engine = make_engine(sys.argv[1])
answers = [SimbadObject(f"hd {k}", True, f"HD {k}", 10.0 + k, -70.0, 0.01) for k in range(50)]
for _ in range(20):
    uow = UnitOfWork(engine)
    with uow.writes():
        uow.simbad.store(answers)
        uow.commit()
"""


def test_concurrent_stores_of_the_simbad_cache_keep_each_answer_once(ready_url):
    import sys

    writers = [
        subprocess.Popen([sys.executable, "-c", _SIMBAD_WRITER, ready_url], stderr=subprocess.PIPE, text=True)
        for _ in range(REPLACERS)
    ]
    errors = [w.communicate(timeout=600)[1] for w in writers]
    assert [w.returncode for w in writers] == [0] * REPLACERS, errors
    engine = make_engine(ready_url)
    with session_scope(engine) as session:
        queries = session.scalars(select(SimbadObject.query)).all()
    engine.dispose()
    assert len(queries) == 50 == len(set(queries))
