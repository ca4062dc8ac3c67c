"""Gaia DR3 cross-match: the reduction, offline import, and astroquery.gaia with recorded responses."""

import io
import json
import warnings
from importlib.resources import files

import numpy as np
import pytest
from astropy import units as u
from astropy.coordinates import SkyCoord
from astropy.table import Table
from astropy.time import Time
from gaia_results import COLUMNS, offset, result_for, rows_for
from sqlalchemy import select

from polstd.catalog.gaia import (
    RESULT_COLUMNS,
    GaiaQueryStar,
    crossmatch_adql,
    reduce_crossmatch,
    upload_table,
)
from polstd.db import UnitOfWork, session_scope
from polstd.db.models import GaiaNeighbour, Star
from polstd.db.repositories.stars import StarRepository
from polstd.errors import InputError
from polstd.services.candidate_selection import run_selection
from polstd.services.gaia_crossmatch import crossmatch_online, import_result, parse_radius, write_query
from polstd.services.measurement_ingest import ingest_measurements
from polstd.sky import angular_separation_arcsec, ecliptic_latitude


def test_reduction_takes_the_nearest_within_the_radius():
    table = result_for([1])
    for row in rows_for(2, (0.0, 0.0), [(7, 3.0, 0.0, 12.0, 1.0)]):  # nothing within 2″: neighbours only
        table.add_row(row)
    matches = reduce_crossmatch(table)
    assert matches[1].source_id == 5_000_000_000 and matches[1].method == "position (≤ 2″)"
    [(neighbour, separation, g)] = matches[1].neighbours
    assert neighbour == 6_000_000_000 and separation == pytest.approx(8.0, abs=1e-3) and g == 13.5
    assert matches[1].distance_pc == pytest.approx(1000 / 3.0)
    # The Gaia astrometry is adopted: J2016 position, proper motion, errors (mas → arcsec), ecliptic latitude.
    ra, dec = offset(10.0, -70.0, 0.3, 0.0)
    assert (matches[1].ra_deg, matches[1].dec_deg) == (pytest.approx(ra), pytest.approx(dec))
    assert (matches[1].pmra_mas_yr, matches[1].pmdec_mas_yr, matches[1].position_error_arcsec) == (
        5.0,
        -12.0,
        pytest.approx(3e-5),
    )
    assert matches[1].ecl_lat_deg == pytest.approx(float(ecliptic_latitude(ra, dec)))
    assert matches[2].source_id is None and len(matches[2].neighbours) == 1
    assert "tap_upload.polstd_stars" in crossmatch_adql() and "gaiadr3.gaia_source" in crossmatch_adql()
    assert parse_radius("2arcsec") == 2.0 and parse_radius('1.5"') == 1.5
    with pytest.raises(InputError):
        parse_radius("13arcsec")


def test_results_of_the_first_query_version_still_import():
    old = result_for([1])
    old.keep_columns(list(RESULT_COLUMNS))
    match = reduce_crossmatch(old)[1]
    assert match.source_id == 5_000_000_000 and match.pmra_mas_yr is None and len(match.neighbours) == 1


def test_an_imprecise_position_takes_the_brightest_star_like_source():
    centre = (150.0, 60.0)
    # A Heiles-like position good to 15″: searched within 45″; the nearest source is a faint field star.
    sources = [(1, 3.0, 1.0, 17.9, 1.2), (2, -20.0, 25.0, 8.4, 0.7), (3, 30.0, -20.0, 14.2, 1.0)]
    match = reduce_crossmatch(
        Table(rows=rows_for(9, centre, sources, radius=45.0, v_mag=8.6), names=COLUMNS)
    )[9]
    assert match.source_id == 2 and match.method == "brightest within 45″ (position precision)"
    # Neighbours are counted around the counterpart's Gaia position, not the catalog position.
    assert [n[0] for n in match.neighbours] == []
    # Two sources of about the star's brightness: ambiguous, nothing adopted, the reason given.
    twin = sources + [(4, 10.0, -10.0, 8.9, 0.6)]
    match = reduce_crossmatch(Table(rows=rows_for(9, centre, twin, radius=45.0, v_mag=8.6), names=COLUMNS))[9]
    assert match.source_id is None and "ambiguous" in match.note
    # A source far too bright or too faint for the star's V is not its counterpart.
    wrong = [(1, 3.0, 1.0, 12.9, 1.2)]
    match = reduce_crossmatch(Table(rows=rows_for(9, centre, wrong, radius=45.0, v_mag=8.6), names=COLUMNS))[
        9
    ]
    assert match.source_id is None and "G of a star" in match.note


def test_the_archive_best_neighbours_come_first():
    centre = (80.0, -80.0)
    sources = [(11, 0.5, 0.0, 12.0, 0.5), (12, 6.0, 3.0, 9.0, 0.4)]
    table = Table(rows=rows_for(3, centre, sources, hip_source=12), names=COLUMNS)
    match = reduce_crossmatch(table)[3]
    assert match.source_id == 12 and match.method == "Hipparcos-2 best neighbour"
    assert [n[0] for n in match.neighbours] == [11]
    table = Table(rows=rows_for(3, centre, sources, tyc_source=12), names=COLUMNS)
    assert reduce_crossmatch(table)[3].method == "Tycho-2 best neighbour"
    # A best neighbour outside the search radius is reported and the position decides.
    table = Table(rows=rows_for(3, centre, sources, hip_source=99), names=COLUMNS)
    match = reduce_crossmatch(table)[3]
    assert match.source_id == 11 and "outside the search radius" in match.note


def test_upload_positions_are_moved_to_the_gaia_epoch():
    stars = [
        GaiaQueryStar(1, 10.0, -70.0, 2000.0, 15.0, 0.0, 1000.0, 8.6, 12345, "3963-164-1"),
        GaiaQueryStar(2, 200.0, 89.99, 1991.25, None, 500.0, -300.0),
        GaiaQueryStar(3, 30.0, 10.0),
    ]
    table = upload_table(stars)
    assert table["dec"][0] == pytest.approx(-70.0 + 16.0 / 3600.0, abs=1e-9)  # 1″/yr north for 16 yr
    assert list(table["match_radius_arcsec"]) == [45.0, 2.0, 2.0]
    assert table["search_radius_deg"][0] == pytest.approx(57.0 / 3600.0)
    assert list(table["hip"]) == [12345, 0, 0] and list(table["tyc"]) == ["3963-164-1", "", ""]
    assert (table["ra"][2], table["dec"][2]) == (30.0, 10.0)  # no proper motion, no epoch: as it is
    # Near the pole too, the propagation agrees with astropy's space motion.
    coord = SkyCoord(
        200.0 * u.deg,
        89.99 * u.deg,
        pm_ra_cosdec=500.0 * u.mas / u.yr,
        pm_dec=-300.0 * u.mas / u.yr,
        obstime=Time(1991.25, format="jyear"),
        frame="icrs",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ERFA warns that no distance was given
        moved = coord.apply_space_motion(new_obstime=Time(2016.0, format="jyear"))
    assert (
        float(angular_separation_arcsec(table["ra"][1], table["dec"][1], moved.ra.deg, moved.dec.deg)) < 1e-3
    )


def test_offline_query_and_import(ready_engine, tmp_path):
    adql, upload, n = write_query(UnitOfWork(ready_engine), tmp_path / "xmatch.adql")
    assert n == 6 and "CONTAINS" in adql.read_text()
    uploaded = Table.read(upload)
    result = tmp_path / "result.vot"
    result_for(list(uploaded["star_id"])).write(result, format="votable")
    report = import_result(UnitOfWork(ready_engine), result)
    assert report.matched == 6 and report.with_neighbours == 6
    with session_scope(ready_engine) as session:
        star = StarRepository(session).find("Glass C")
        assert (
            star.gaia_g == 11.5 and star.ruwe == 1.05 and star.distance_pc == 280.8
        )  # published distance kept
        assert len(session.scalars(select(GaiaNeighbour)).all()) == 6
        funnel = {s.cut: (s.remaining, s.unknown) for s in run_selection(UnitOfWork(ready_engine)).funnel}
    # G 11.5 ≤ 14; the neighbour is 2 mag fainter (ΔG < 3): every star fails the neighbour cut.
    assert funnel["gaia_g_max"] == (6, 0) and funnel["no_bright_neighbour"] == (0, 0)
    with pytest.raises(InputError, match="every star already has Gaia"):
        write_query(UnitOfWork(ready_engine), tmp_path / "again.adql")


def test_astroquery_response_files_are_refused_clearly(ready_engine):
    shipped = files("astroquery.gaia.tests").joinpath("data", "job_1.vot")
    with pytest.raises(InputError, match="missing column"):
        import_result(UnitOfWork(ready_engine), str(shipped))


def test_online_crossmatch_through_astroquery_with_recorded_responses(ready_engine):
    from astroquery.gaia.core import GaiaClass
    from astroquery.utils.tap.conn.tests.DummyConnHandler import DummyConnHandler
    from astroquery.utils.tap.conn.tests.DummyResponse import DummyResponse
    from astroquery.utils.tap.core import TapPlus

    with session_scope(ready_engine) as session:
        ids = [s.id for s in session.scalars(select(Star).order_by(Star.id))]
    buffer = io.BytesIO()
    result_for(ids).write(buffer, format="votable")

    class UploadingConnHandler(DummyConnHandler):
        """astroquery's recorded-response handler, also taking the multipart body of a table upload."""

        def execute_tappost(self, subcontext=None, data=None, content_type=None, verbose=False):
            if isinstance(data, bytes):
                self.uploads.append(data)
                return self.get_default_response()
            return super().execute_tappost(subcontext, data, content_type, verbose)

    handler = UploadingConnHandler()
    handler.uploads = []
    launch = DummyResponse(303)
    launch.set_data(method="POST", headers=[["location", "http://test:1111/tap/async/42"]])
    handler.set_default_response(launch)
    phase = DummyResponse(200)
    phase.set_data(method="GET", body="COMPLETED")
    handler.set_response("async/42/phase", phase)
    results = DummyResponse(200)
    results.set_data(method="GET", body=buffer.getvalue().decode())
    handler.set_response("async/42/results/result", results)
    gaia = GaiaClass(
        tap_plus_conn_handler=handler,
        datalink_handler=TapPlus(url="http://test:1111/tap", connhandler=handler),
        show_server_messages=False,
    )
    report = crossmatch_online(UnitOfWork(ready_engine), gaia=gaia)
    assert report.queried == 6 and report.matched == 6 and report.batches == 1
    body = handler.uploads[0]
    assert b"tap_upload.polstd_stars" in body and b"polstd_stars" in body and b"<VOTABLE" in body
    with session_scope(ready_engine) as session:
        assert np.all(np.array(session.scalars(select(Star.gaia_g)).all()) == 11.5)


def test_gaia_cli(cli, tmp_path):
    assert cli("sets").exit_code == 0
    assert cli("gaia", "query", "--write", str(tmp_path / "q.adql")).exit_code == 0
    uploaded = Table.read(tmp_path / "q.upload.vot")
    result = tmp_path / "r.csv"
    result_for(list(uploaded["star_id"])).write(result, format="ascii.csv")
    report = json.loads(cli("gaia", "import", str(result), "--json").stdout)
    assert report["matched"] == 6
    bad = cli("gaia", "import", str(tmp_path / "absent.vot"))
    assert bad.exit_code == 1 and "no such file" in bad.stderr


def test_import_adopts_gaia_astrometry_uses_hip_tyc_and_refits_on_a_new_teff(ready_engine, tmp_path):
    measurements = tmp_path / "m.csv"
    measurements.write_text(
        "star,ra,dec,filter,p,p_err,pa,pa_err,reference\n"
        "HIP 4711,40.0,-60.0,B,2.1,0.05,10.0,0.7,Smith 2020\n"
        "HIP 4711,,,V,2.3,0.05,10.5,0.6,Smith 2020\n"
        "HIP 4711,,,R,2.2,0.05,10.2,0.6,Smith 2020\n"
    )
    ingest_measurements(UnitOfWork(ready_engine), measurements)
    with UnitOfWork(ready_engine) as uow:
        queried = {q.star_id: q for q in uow.stars.without_gaia()}
        hip_star = uow.stars.get("HIP 4711")
        assert queried[hip_star.id].hip == 4711 and queried[hip_star.id].tyc is None
        tyc_star = uow.stars.get("TYC 3963-164-1")
        assert queried[tyc_star.id].tyc == "3963-164-1"
        old_fit = uow.fits.current([hip_star.id])[hip_star.id]
    assert "default 5800 K" in old_fit.spectrum
    rows = rows_for(
        hip_star.id, (40.0, -60.0), [(77, 4.0, 1.0, 8.1, 1.3), (78, 0.2, 0.1, 16.0, 1.0)], hip_source=77
    )
    rows += rows_for(
        tyc_star.id, (tyc_star.ra_deg, tyc_star.dec_deg), [(79, 1.0, 0.5, 10.9, 0.8)], tyc_source=79
    )
    result = tmp_path / "result.vot"
    Table(rows=rows, names=COLUMNS).write(result, format="votable")
    report = import_result(UnitOfWork(ready_engine), result)
    assert report.matched == 2
    assert report.methods == {"Hipparcos-2 best neighbour": 1, "Tycho-2 best neighbour": 1}
    assert report.refitted == ["HIP 4711"]  # TYC 3963-164-1 had BP−RP already and no measurements
    with UnitOfWork(ready_engine) as uow:
        star = uow.stars.get("HIP 4711")
        ra, dec = offset(40.0, -60.0, 4.0, 1.0)
        assert (star.gaia_source_id, star.position_source, star.position_epoch) == (77, "Gaia DR3", 2016.0)
        assert (star.ra_deg, star.dec_deg) == (pytest.approx(ra), pytest.approx(dec))
        assert (star.pmra_mas_yr, star.pmdec_mas_yr, star.bp_rp) == (5.0, -12.0, 1.3)
        assert star.ecl_lat_deg == pytest.approx(float(ecliptic_latitude(ra, dec)))
        new_fit = uow.fits.current([star.id])[star.id]
        assert new_fit.id != old_fit.id and "BP-RP 1.30" in new_fit.spectrum
        assert [n.source_id for n in uow.stars.neighbours() if n.star_id == star.id] == [78]


def test_gaia_cli_sources_beyond_the_radius_are_only_neighbours(cli, tmp_path):
    assert cli("sets").exit_code == 0
    assert cli("gaia", "query", "--write", str(tmp_path / "q.adql")).exit_code == 0
    uploaded = Table.read(tmp_path / "q.upload.vot")
    rows = []
    for star_id, ra, dec in zip(uploaded["star_id"], uploaded["ra"], uploaded["dec"], strict=True):
        rows += rows_for(int(star_id), (float(ra), float(dec)), [(int(star_id) + 100, 4.0, 0.0, 11.0, 0.8)])
    result = tmp_path / "r.csv"
    Table(rows=rows, names=COLUMNS).write(result, format="ascii.csv")
    out = cli("gaia", "import", str(result))
    assert out.exit_code == 0 and "0 matched" in out.stdout and out.stdout.count("not matched") == 0
    assert "with neighbours" in out.stdout
