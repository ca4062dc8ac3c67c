"""HONIR nights: reduction, sign convention, constants order, combination, idempotence, bad files."""

import datetime as dt
import json

import numpy as np
import pytest
from helpers import table_contents
from honir_generator import TrueStar, night_rows, random_stars, write_rows
from sqlalchemy import func, select

from polstd.db import UnitOfWork, make_engine, session_scope
from polstd.db.models import Measurement, Source
from polstd.errors import InputError
from polstd.honir.reduction import (
    InstrumentConstants,
    apply_constants,
    combine_sets,
    debiased_p,
    night_date,
    ratio_stokes,
)
from polstd.services.night_ingest import ingest_night, set_constants

START = dt.datetime(2026, 12, 1, 11, 0, 0)  # 20:00 JST


def test_sign_convention_polarized_along_zero_is_positive_q():
    # Ordinary beam brighter at HWP 0° (and fainter at 45°): q > 0.
    o = np.array([[110.0, 90.0, 100.0, 100.0]])
    e = np.array([[90.0, 110.0, 100.0, 100.0]])
    q, u, q_err, u_err = ratio_stokes(o, e, np.ones_like(o), np.ones_like(e))
    assert q[0] == pytest.approx(10.0) and u[0] == pytest.approx(0.0)
    r = 110 / 90
    assert q_err[0] == pytest.approx(100 * r / (r + 1) ** 2 * np.sqrt(2 / 110**2 + 2 / 90**2))


def test_constants_are_applied_in_the_documented_order():
    c = InstrumentConstants("v1", "V", efficiency=0.5, q_inst=0.2, u_inst=0.0, pa_zero_deg=45.0)
    # q/eff: (2, 0) → subtract instrumental (0.2, 0) rotated by 2ρ = 90°: (0, 0.2) → (2, -0.2) → rotate by 90°.
    q, u, _, _ = apply_constants(
        np.array([1.0]), np.array([0.0]), np.array([0.1]), np.array([0.1]), c, rotator_deg=np.array([45.0])
    )
    assert q[0] == pytest.approx(0.2) and u[0] == pytest.approx(2.0)
    identity = apply_constants(
        np.array([1.0]), np.array([2.0]), np.array([0.1]), np.array([0.1]), InstrumentConstants.identity("V")
    )
    assert np.allclose([x[0] for x in identity], [1.0, 2.0, 0.1, 0.1])


def test_combination_error_and_outliers():
    quiet = combine_sets([1.0, 1.01, 0.99], [0.5, 0.5, 0.5], [0.05] * 3, [0.05] * 3)
    assert quiet.error_from == "propagated" and quiet.q_err == pytest.approx(0.05 / np.sqrt(3))
    noisy = combine_sets([1.0, 1.5, 0.5], [0.5, 0.5, 0.5], [0.01] * 3, [0.01] * 3)
    assert noisy.error_from == "scatter" and noisy.q_err == pytest.approx(
        np.std([1, 1.5, 0.5], ddof=1) / np.sqrt(3)
    )
    outlier = combine_sets([1.0, 1.01, 0.99, 3.0], [0.5] * 4, [0.05] * 4, [0.05] * 4)
    assert outlier.outliers == (3,)
    assert outlier.n_sets == 4  # flagged, not dropped
    assert debiased_p(0.1, 1.0) < 0.1 and debiased_p(10.0, 0.1) == pytest.approx(10.0, abs=1e-3)


def test_night_date_is_the_local_date_at_the_start_of_the_night():
    assert night_date(dt.datetime(2026, 12, 1, 11, 0, tzinfo=dt.UTC)) == dt.date(2026, 12, 1)  # 20:00 JST
    assert night_date(dt.datetime(2026, 12, 1, 18, 0, tzinfo=dt.UTC)) == dt.date(
        2026, 12, 1
    )  # 03:00 JST next day


def _catalog_stars(engine, stars):
    with UnitOfWork(engine) as uow:
        ids = uow.stars.insert([{"name": s.name, "ra_deg": s.ra, "dec_deg": s.dec} for s in stars])
        uow.stars.add_identifiers([{"star_id": i, "name": s.name} for i, s in zip(ids, stars, strict=True)])
        uow.commit()


def test_generated_night_round_trips_with_constants(ready_engine, tmp_path):
    rng = np.random.default_rng(42)
    stars = random_stars(6, rng)
    constants = {b: InstrumentConstants("2026a", b, 0.93, 0.05, -0.03, 1.5) for b in ("V", "R", "I")}
    path = write_rows(
        tmp_path / "night.csv", night_rows(stars, START, rng, constants=constants, rotator_deg=30.0)
    )
    for band, c in constants.items():
        set_constants(
            UnitOfWork(ready_engine),
            "2026a",
            band,
            efficiency=c.efficiency,
            q_inst=c.q_inst,
            u_inst=c.u_inst,
            pa_zero_deg=c.pa_zero_deg,
        )
    _catalog_stars(ready_engine, stars)
    report = ingest_night(UnitOfWork(ready_engine), path)
    assert report.constants_version == "2026a" and report.sets == 6 * 3 * 3
    pulls = []
    truth = {s.name: s for s in stars}
    for c in report.combined:
        q_true, u_true = truth[c.star].qu[c.band]
        pulls += [(c.q - q_true) / c.q_err, (c.u - u_true) / c.u_err]
    pulls = np.array(pulls)
    assert np.mean(np.abs(pulls) < 3) > 0.95 and abs(np.mean(pulls)) < 0.5
    with session_scope(ready_engine) as session:
        kinds = {
            kind: n
            for kind, n in session.execute(select(Measurement.kind, func.count()).group_by(Measurement.kind))
        }
        assert kinds == {"set": 54, "combined": 18}
        versions = set(session.scalars(select(Measurement.constants_version)))
        assert versions == {"2026a"}
        night = session.scalars(select(Source).where(Source.kind == "night")).one()
        assert (
            night.night_date == dt.date(2026, 12, 1) and night.instrument == "HONIR" and len(night.files) == 1
        )
    assert {r.status for r in report.refits} <= {"ok", "lambda_max_fixed"}


def test_unknown_objects_fail_the_night_unless_created(ready_engine, tmp_path):
    rng = np.random.default_rng(1)
    stars = random_stars(2, rng, prefix="Unknown")
    path = write_rows(tmp_path / "n.csv", night_rows(stars, START, rng))
    before = table_contents(ready_engine)
    with pytest.raises(InputError, match="unknown object.*Unknown 1, Unknown 2.*--create-unknown"):
        ingest_night(UnitOfWork(ready_engine), path)
    assert table_contents(ready_engine) == before
    report = ingest_night(UnitOfWork(ready_engine), path, create_unknown=True)
    assert sorted(report.new_stars) == ["Unknown 1", "Unknown 2"]
    assert "identity was used" in report.constants_note


def test_matching_by_coordinates_within_five_arcsec(ready_engine, tmp_path):
    rng = np.random.default_rng(2)
    star = TrueStar(
        "HONIR alias",
        165.798 + 3.0 / 3600 / np.cos(np.deg2rad(77.351)),
        -77.351,
        {b: (1.0, 2.0) for b in "VRI"},
    )
    path = write_rows(tmp_path / "n.csv", night_rows([star], START, rng))
    report = ingest_night(UnitOfWork(ready_engine), path)
    assert [r.star for r in report.refits] == ["Glass C"]


def _offset(ra, dec, east_arcsec, north_arcsec=0.0):
    return ra + east_arcsec / 3600 / np.cos(np.deg2rad(dec)), dec + north_arcsec / 3600


def test_a_name_that_contradicts_the_star_at_its_position_is_never_attached(ready_engine, tmp_path):
    # TYC 3152-569-1 at (305.989, 39.095); a second star 3.5″ east of it, with no TYC
    # number: within HONIR's 5″ of a frame pointed at HD 229232, so it used to take the made-up name.
    from polstd.services.measurement_ingest import ingest_measurements

    ra, dec = _offset(305.989, 39.095, 3.5)
    neighbour = tmp_path / "neighbour.csv"
    neighbour.write_text(
        f"star,ra,dec,filter,p,p_err,pa,pa_err,reference\nNeighbour X,{ra},{dec},V,1,0.1,10,2,t\n"
    )
    ingest_measurements(UnitOfWork(ready_engine), neighbour)
    star = TrueStar("TYC 9999-1-1", *_offset(305.989, 39.095, 0.5), {b: (1.0, 2.0) for b in "VRI"})
    path = write_rows(tmp_path / "n.csv", night_rows([star], START, np.random.default_rng(4)))
    before = table_contents(ready_engine)
    with pytest.raises(InputError) as refused:
        ingest_night(UnitOfWork(ready_engine), path)
    message = str(refused.value)
    assert message.startswith(
        f"{path}:3: object: object 'TYC 9999-1-1' is 0.5″ from TYC 3152-569-1, whose"
    ), message
    assert "--create-unknown" in message
    assert table_contents(ready_engine) == before
    report = ingest_night(UnitOfWork(ready_engine), path, create_unknown=True)
    assert report.new_stars == ["TYC 9999-1-1"] and [r.star for r in report.refits] == ["TYC 9999-1-1"]
    with session_scope(ready_engine) as session:
        from polstd.db.repositories.stars import StarRepository

        stars = StarRepository(session)
        assert "TYC 9999-1-1" not in stars.find("TYC 3152-569-1").identifiers
        assert "TYC 9999-1-1" not in stars.find("Neighbour X").identifiers


def test_same_night_twice_replace_and_corrupted_copies(cli, tmp_path):
    rng = np.random.default_rng(3)
    stars = random_stars(3, rng)
    rows = night_rows(stars, START, rng)
    night_dir = tmp_path / "night"
    night_dir.mkdir()
    write_rows(night_dir / "part1.csv", rows[:36])
    write_rows(night_dir / "part2.csv", rows[36:])
    first = cli("ingest", "honir", str(night_dir), "--create-unknown", "--json")
    assert first.exit_code == 0, first.output
    report = json.loads(first.stdout)
    assert report["sets"] == 27 and len(report["files"]) == 2
    engine = make_engine(cli.url)
    with session_scope(engine) as session:
        count = session.scalar(select(func.count()).select_from(Measurement))
    again = cli("ingest", "honir", str(night_dir))
    assert again.exit_code == 0 and "already ingested" in again.stdout
    replaced = cli("ingest", "honir", str(night_dir), "--replace", "--json")
    assert replaced.exit_code == 0 and json.loads(replaced.stdout)["replaced"] is True
    with session_scope(engine) as session:
        assert session.scalar(select(func.count()).select_from(Measurement)) == count
    before = table_contents(engine)

    corrupted = tmp_path / "corrupted.csv"
    bad_rows = [dict(r) for r in rows]
    bad_rows[5]["flux_o"] = "-12.0"
    write_rows(corrupted, bad_rows)
    result = cli("ingest", "honir", str(corrupted), "--replace")
    assert result.exit_code == 1 and f"{corrupted}:8: flux_o: must be positive" in result.stderr
    missing = tmp_path / "missing.csv"
    write_rows(missing, rows[:3] + rows[4:])
    result = cli("ingest", "honir", str(missing), "--replace")
    assert (
        result.exit_code == 1
        and "lacks HWP angle(s) 67.5°" in result.stderr
        and f"{missing}:3:" in result.stderr
    )
    assert table_contents(engine) == before

    nights = json.loads(cli("nights", "--json").stdout)
    assert [n["night"] for n in nights] == ["2026-12-01"] and nights[0]["sets"] == 27
    shown = json.loads(cli("night", "show", "2026-12-01", "--json").stdout)
    assert {m["kind"] for m in shown["measurements"]} == {"set", "combined"}
    assert cli("night", "show", "2026-12-01").exit_code == 0 and cli("nights").exit_code == 0
    assert "no ingested night" in cli("night", "show", "1999-01-01").stderr
    engine.dispose()


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda r: r.update(hwp_deg="30"), "hwp_deg: HWP angle 30 is not one of"),
        (lambda r: r.update(band="K"), "band: unknown band 'K'"),
        (lambda r: r.update(date_obs="yesterday"), "date_obs: not an ISO 8601 date/time"),
        (lambda r: r.update(flux_e_err="0"), "flux_e_err: must be positive"),
    ],
)
def test_bad_frames_name_file_line_and_field(ready_engine, tmp_path, mutate, message):
    rng = np.random.default_rng(5)
    rows = night_rows(random_stars(1, rng), START, rng)
    mutate(rows[2])
    path = write_rows(tmp_path / "bad.csv", rows)
    with pytest.raises(InputError) as info:
        ingest_night(UnitOfWork(ready_engine), path, create_unknown=True)
    assert str(info.value).startswith(f"{path}:5: {message}")


def test_duplicated_frame(ready_engine, tmp_path):
    rng = np.random.default_rng(6)
    rows = night_rows(random_stars(1, rng), START, rng)
    path = write_rows(tmp_path / "dup.csv", rows[:4] + [rows[1]] + rows[4:])
    with pytest.raises(InputError, match=r"dup.csv:7: hwp_deg: duplicated frame.*already on line 4"):
        ingest_night(UnitOfWork(ready_engine), path, create_unknown=True)


def test_reduced_input_and_constants_commands(cli, tmp_path):
    reduced = tmp_path / "reduced.csv"
    reduced.write_text(
        "object,date_obs,band,set,q,q_err,u,u_err\n"
        + "".join(
            f"Glass C,2026-12-02T12:0{i}:00,{band},{i},{q},0.05,{u},0.05\n"
            for band, q, u in (("V", -1.9, -6.6), ("R", -1.85, -6.45), ("I", -1.7, -5.9))
            for i in (1, 2, 3)
        )
    )
    result = cli("ingest", "honir", str(reduced), "--json")
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["constants_version"] == "identity" and report["sets"] == 9
    assert report["refits"][0]["star"] == "Glass C" and report["refits"][0]["status"] == "ok"
    constants = tmp_path / "constants.csv"
    constants.write_text(
        "version,band,efficiency,q_inst,u_inst,pa_zero_deg,note\n2026b,V,0.95,0.01,0.02,0.5,lab\n"
        "2026b,R,0.96,0.01,0.02,0.4,\n"
    )
    assert cli("honir", "constants", "import", str(constants)).exit_code == 0
    duplicate = cli("honir", "constants", "set", "--version", "2026b", "--band", "V", "--efficiency", "0.9")
    assert duplicate.exit_code == 1 and "immutable" in duplicate.stderr
    assert (
        cli("honir", "constants", "set", "--version", "2026b", "--band", "I", "--efficiency", "0.9").exit_code
        == 0
    )
    rows = json.loads(cli("honir", "constants", "show", "--json").stdout)
    assert [(r["version"], r["band"]) for r in rows] == [("2026b", "V"), ("2026b", "R"), ("2026b", "I")]
    bad = cli("honir", "constants", "set", "--version", "x", "--band", "V", "--efficiency", "0")
    assert bad.exit_code == 1 and "efficiency" in bad.stderr


def test_a_stars_measurement_listing_says_which_rows_are_sets_and_which_combined(cli, tmp_path):
    from honir_generator import glass_c_night

    assert cli("ingest", "honir", str(glass_c_night(tmp_path))).exit_code == 0
    shown = json.loads(cli("star", "Glass C", "--json").stdout)["measurements"]
    labels = {m["kind_label"] for m in shown}
    assert {"combined", "set 1", "set 3"} <= labels
    assert all(m["set"] is not None for m in shown if m["kind"] == "set")
    table = cli("star", "Glass C").stdout
    assert "kind" in table and "combined" in table and "set 2" in table and "fit uses the combined" in table
