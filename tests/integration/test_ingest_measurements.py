"""``polstd ingest measurements``, ``polstd fit`` and ``polstd star`` on SQLite and PostgreSQL."""

import json
import textwrap

import pytest
from helpers import table_contents
from sqlalchemy import func, select

from polstd.db import UnitOfWork, session_scope
from polstd.db.models import Identifier, Measurement, SerkowskiFit, Star
from polstd.errors import InputError
from polstd.services.measurement_ingest import ingest_measurements
from polstd.services.set_values import resolve_set

GOOD = textwrap.dedent("""\
    # polarimetry of two stars
    star,ra,dec,filter,p,p_err,pa,pa_err,bp_rp,reference,epoch
    New Star A,10.0,-70.0,U,2.60,0.05,40.0,0.6,0.8,Smith 2020,2020-01-02T03:04:05
    New Star A,10.0,-70.0,B,2.85,0.05,40.5,,,Smith 2020,
    NEW   star a,,,V,3.00,0.05,39.8,0.5,,Smith 2020,
    New Star A,,,R,2.95,0.05,40.1,0.5,,Smith 2020,
    Other name,10.0003,-70.0002,I,2.70,0.05,40.0,0.5,,Smith 2020,
    glass c,,,V,6.9,0.1,127.0,0.5,,Jones 2021,
    Glass C,,,R,6.8,0.1,126.5,0.5,,Jones 2021,
    Glass C,,,I,6.1,0.1,127.5,0.5,,Jones 2021,
    """)


def write(tmp_path, text, name="meas.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def count(session, model):
    return session.scalar(select(func.count()).select_from(model))


def test_ingest_matches_creates_refits_and_is_idempotent(ready_engine, tmp_path):
    path = write(tmp_path, GOOD)
    report = ingest_measurements(UnitOfWork(ready_engine), path)
    assert report.measurements == 8 and report.new_stars == ["New Star A"]
    with session_scope(ready_engine) as session:
        star = session.scalars(select(Star).where(Star.name == "New Star A")).one()
        assert {i.name for i in star.identifiers} == {"New Star A", "Other name"}  # matched within 2″
        assert star.bp_rp == 0.8 and star.ecl_lat_deg is not None
        assert count(session, Measurement) == 8
        pa_err = session.scalars(select(Measurement.pa_err).where(Measurement.filter_name == "B")).one()
        assert pa_err == pytest.approx(28.6479 * 0.05 / 2.85, rel=1e-3)  # σθ = 28.65° σp/p
        glass = session.scalars(select(Star).join(Identifier).where(Identifier.normalized == "glass c")).one()
        fits = session.scalars(select(SerkowskiFit).where(SerkowskiFit.star_id == glass.id)).all()
        assert {f.method for f in fits} == {"published", "serkowski"}
        assert [f.method for f in fits if f.is_current] == ["serkowski"]
        # The built-in set keeps the paper's values unless asked for the current ones.
        assert resolve_set(UnitOfWork(ready_engine), "fpm", 1).members[2].origin.startswith("published")
        values = resolve_set(UnitOfWork(ready_engine), "fpm", 1, "current")
        assert values.members[2].origin.startswith("serkowski fit")
        assert values.members[0].origin.startswith("published")
    changes = {s.star: s for s in report.refits}
    assert changes["Glass C"].changes[0].before.origin == "published"
    before = table_contents(ready_engine)
    again = ingest_measurements(UnitOfWork(ready_engine), path)
    assert again.already_ingested and table_contents(ready_engine) == before


def test_ecsv_input(ready_engine, tmp_path):
    ecsv = textwrap.dedent("""\
        # %ECSV 1.0
        # ---
        # datatype:
        # - {name: star, datatype: string}
        # - {name: ra, datatype: float64}
        # - {name: dec, datatype: float64}
        # - {name: filter, datatype: string}
        # - {name: p, datatype: float64}
        # - {name: p_err, datatype: float64}
        # - {name: pa, datatype: float64}
        # - {name: pa_err, datatype: float64}
        star ra dec filter p p_err pa pa_err
        "ECSV star" 200.0 -60.0 V 1.5 0.05 20.0 1.0
        "ECSV star" 200.0 -60.0 I 1.2 0.05 22.0 1.0
        """)
    path = write(tmp_path, ecsv, "table.ecsv")
    report = ingest_measurements(UnitOfWork(ready_engine), path, source_name="my source", reference="2020XYZ")
    assert report.new_stars == ["ECSV star"] and report.source == "my source"
    with session_scope(ready_engine) as session:
        refs = set(session.scalars(select(Measurement.original_reference)))
        assert refs == {"2020XYZ"}


BAD_ROWS = [
    ("Glass C,,,V,-1.0,0.1,127.0,0.5,,,", "p: must be ≥ 0, got -1.0"),
    ("Glass C,,,V,1.0,-0.1,127.0,0.5,,,", "p_err: must be positive, got -0.1"),
    ("Glass C,,,V,1.0,0.1,north,0.5,,,", "pa: not a number: 'north'"),
    ("Glass C,,,Z,1.0,0.1,12,0.5,,,", "filter: unknown filter 'Z'"),
    ("Nobody,,,V,1.0,0.1,12,0.5,,,", "ra: star 'Nobody' is not in the catalog"),
    ("Nobody,400,10,V,1.0,0.1,12,0.5,,,", "ra: must be in [0, 360)"),
    ("Glass C,,,V,1.0,0.1,12,0.5,,,yesterday", "epoch: not an ISO 8601 date/time"),
]


@pytest.mark.parametrize("bad_row, message", BAD_ROWS)
def test_a_bad_row_fails_the_whole_file_and_writes_nothing(ready_engine, tmp_path, bad_row, message):
    lines = GOOD.splitlines()
    lines.insert(4, bad_row)  # after two good rows: line 5 of the file
    path = write(tmp_path, "\n".join(lines) + "\n")
    before = table_contents(ready_engine)
    with pytest.raises(InputError) as info:
        ingest_measurements(UnitOfWork(ready_engine), path)
    assert str(info.value).startswith(f"{path}:5: {message}")
    assert table_contents(ready_engine) == before


def test_cli_ingest_fit_and_star(cli, tmp_path):
    path = write(tmp_path, GOOD)
    result = cli("ingest", "measurements", str(path), "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["measurements"] == 8 and report["new_stars"] == ["New Star A"]
    glass = next(r for r in report["refits"] if r["star"] == "Glass C")
    assert glass["changes"]["1"]["before"]["p"] == 6.734 and glass["changes"]["1"]["after"]["p"] != 6.734
    again = cli("ingest", "measurements", str(path))
    assert again.exit_code == 0 and "already ingested" in again.stdout

    fits = json.loads(cli("fit", "New Star A", "Glass C", "--k", "free", "--json").stdout)
    keys = {
        "star",
        "status",
        "p_max",
        "p_max_err",
        "lambda_max_nm",
        "lambda_max_err_nm",
        "K",
        "K_err",
        "pa",
        "pa_err",
        "chi2_red",
        "inflation",
        "n_meas",
        "spectrum",
        "predictions",
    }
    for fit in fits:
        assert keys <= fit.keys()
        assert set(fit["predictions"]) == {"1", "2", "3", "4"}
        assert {"p", "p_err", "p_err_cov", "pa", "pa_err"} <= fit["predictions"]["1"].keys()
    new = next(f for f in fits if f["star"] == "New Star A")
    assert new["status"] == "ok" and new["n_meas"] == 5

    all_fits = json.loads(cli("fit", "--all", "--json").stdout)
    statuses = {f["star"]: f["status"] for f in all_fits}
    assert statuses["HD 98143"] == "underdetermined" and statuses["New Star A"] == "ok"
    # An underdetermined refit is recorded but the published prediction stays in use.
    sets = {s["set"]: s for s in json.loads(cli("sets", "--json").stdout)}
    assert sets["nd"]["bands"]["1"][2]["p_pct"] == 8.083

    png = tmp_path / "star.png"
    detail = json.loads(cli("star", "other NAME", "--json", "--plot", str(png)).stdout)
    assert detail["star"] == "New Star A" and set(detail["identifiers"]) == {"New Star A", "Other name"}
    assert len(detail["measurements"]) == 5
    m = detail["measurements"][0]
    assert {"source", "filter", "q", "q_err", "u", "u_err", "p", "p_err", "pa", "pa_err", "epoch"} <= m.keys()
    assert m["epoch"].startswith("2020-01-02T03:04:05")
    assert detail["fit"]["status"] == "ok" and png.read_bytes()[:4] == b"\x89PNG"
    assert cli("star", "New Star A").exit_code == 0


def test_cli_errors_are_one_line(cli, tmp_path):
    bad = write(tmp_path, GOOD.replace("2.85,0.05", "2.85,-0.05"))
    result = cli("ingest", "measurements", str(bad))
    assert (
        result.exit_code == 1
        and result.stderr.strip() == f"error: {bad}:4: p_err: must be positive, got -0.05"
    )
    for args, message in [
        (("fit",), "name one or more stars"),
        (("fit", "nobody"), "no star called 'nobody'"),
        (("fit", "--all", "--k", "2"), "unknown K prescription"),
        (("star", "nobody"), "no star called"),
        (("ingest", "measurements", str(tmp_path / "none.csv")), "no such file"),
    ]:
        result = cli(*args)
        assert result.exit_code == 1 and message in result.stderr and len(result.stderr.splitlines()) == 1


def test_monochromatic_measurements(ready_engine, tmp_path):
    text = (
        "star,ra,dec,wavelength_nm,p,p_err,pa\nMono,30.0,-80.0,450,2.0,0.05,10\nMono,,,650,2.2,0.05,10\n"
        "Mono,,,900,1.8,0.05,11\n"
    )
    report = ingest_measurements(UnitOfWork(ready_engine), write(tmp_path, text))
    assert report.refits[0].status == "ok"
    with session_scope(ready_engine) as session:
        assert set(session.scalars(select(Measurement.filter_name))) == {"mono"}
        assert sorted(session.scalars(select(Measurement.wavelength_nm))) == [450.0, 650.0, 900.0]
