"""Literature catalogs: Heiles and Whittet from ../shared/data, a Panopoulou-sized file, VizieR, merging, selection."""

import io
import json
import textwrap

import numpy as np
import pytest
from astropy.io.votable import from_table
from astropy.table import Table
from catalog_generator import N_HEILES_DUPLICATES, N_MEASUREMENTS, write_panopoulou_like
from helpers import shared_file, table_contents
from sqlalchemy import func, select

from polstd.catalog.readers import survey_identifier
from polstd.db import UnitOfWork, session_scope
from polstd.db.models import Identifier, Measurement, Star
from polstd.errors import InputError
from polstd.services.candidate_selection import run_selection
from polstd.services.catalog_ingest import ingest_catalog

CVZ_ONLY = '[[cut]]\nname = "ecliptic_latitude"\n'
BUILTIN_STANDARDS = 6


def count(session, model, *where):
    return session.scalar(select(func.count()).select_from(model).where(*where))


def funnel(engine, tmp_path, extra=""):
    path = tmp_path / "criteria.toml"
    path.write_text(CVZ_ONLY + extra)
    return [
        (s.cut, s.remaining, s.unknown)
        for s in run_selection(UnitOfWork(engine), criteria_file=str(path)).funnel
    ]


def test_bd_cd_cpd_numbers_survive_float_exports():
    # CD and CPD numbers have five digits after the point, BD four; a float export drops trailing zeros.
    assert survey_identifier("CPD", "-85.00183") == ("CPD-85 183", None)
    assert survey_identifier("CPD", "-59.0686") == ("CPD-59 6860", None)
    assert survey_identifier("BD", "58.2272") == ("BD+58 2272", None)
    assert survey_identifier("BD", "57.026") == ("BD+57 260", None)
    assert survey_identifier("BD", "75.0083") == ("BD+75 83", None)
    assert survey_identifier("HD", "79837") == ("HD 79837", None) and survey_identifier("HD", None) == (
        None,
        None,
    )
    # More digits than the survey has cannot be read without guessing (float noise of the community copy).
    for prefix, value in (("BD", "-18.491301"), ("CD", "-62.007881"), ("CPD", "-62.037251")):
        name, suspect = survey_identifier(prefix, value)
        assert name is None and suspect.column == prefix and suspect.value == value


@pytest.mark.slow
def test_heiles_funnel_matches_the_independent_counts(ready_engine, tmp_path):
    heiles = shared_file("literature/heiles2000.csv")
    report = ingest_catalog(UnitOfWork(ready_engine), "heiles2000", str(heiles))
    assert report.rows == 9286 and report.new_stars == 9283 and report.duplicates == 3
    with session_scope(ready_engine) as session:
        # 1,973 Heiles stars at |β| > 54°, plus the six built-in standards (all in the CVZ).
        assert funnel(ready_engine, tmp_path)[0] == ("ecliptic_latitude", 1973 + BUILTIN_STANDARDS, 0)
        measured = 'p_from = "measured"\n'
        assert funnel(ready_engine, tmp_path, '[[cut]]\nname = "class_polarized"\n' + measured)[1] == (
            "class_polarized",
            333,
            BUILTIN_STANDARDS,
        )
        assert funnel(ready_engine, tmp_path, '[[cut]]\nname = "class_weak"\n' + measured)[1] == (
            "class_weak",
            897,
            BUILTIN_STANDARDS,
        )
        heiles_stars = (
            select(Star.id).join(Measurement).where(Measurement.original_reference == "2000AJ....119..923H")
        )
        assert count(session, Star, Star.v_mag.is_(None), Star.id.in_(heiles_stars)) == 1060
        assert count(session, Measurement, Measurement.p_err.is_(None)) == 770 + 124  # σp missing or 0: NULL
        assert count(session, Identifier, Identifier.normalized == "cpd-59 6860") == 1
    before = table_contents(ready_engine)
    assert ingest_catalog(UnitOfWork(ready_engine), "heiles2000", str(heiles)).already_ingested
    assert table_contents(ready_engine) == before


@pytest.mark.slow
def test_whittet_merges_with_heiles_and_fits_multiband(sqlite_url, tmp_path):
    from polstd.db import ensure_ready, make_engine

    engine = make_engine(sqlite_url)
    ensure_ready(engine)
    ingest_catalog(UnitOfWork(engine), "heiles2000", str(shared_file("literature/heiles2000.csv")))
    report = ingest_catalog(UnitOfWork(engine), "whittet1992", str(shared_file("literature/whittet1992.csv")))
    assert report.rows == 105 and report.matched_stars > 0 and report.new_stars + report.matched_stars == 105
    assert sum(r.status == "ok" for r in report.refits) >= 100
    with session_scope(engine) as session:
        references = set(session.scalars(select(Measurement.original_reference).distinct()))
        assert "2000AJ....119..923H" in references and any(
            r.startswith("1992ApJ...386..562W:ref") for r in references
        )
    engine.dispose()


@pytest.mark.slow
def test_panopoulou_sized_file_merges_its_heiles_duplicates(sqlite_url, tmp_path):
    from polstd.db import ensure_ready, make_engine

    engine = make_engine(sqlite_url)
    ensure_ready(engine)
    heiles = shared_file("literature/heiles2000.csv")
    with session_scope(engine) as session:
        ingest_catalog(UnitOfWork(engine), "heiles2000", str(heiles))
        stars_before = count(session, Star)
    path = write_panopoulou_like(tmp_path / "pano.csv", str(heiles))
    report = ingest_catalog(UnitOfWork(engine), "panopoulou2025", str(path))
    assert report.rows == N_MEASUREMENTS
    # Each repeated Heiles listing (same star, band and original paper) is recognized; at most a few of them
    # fall on Heiles stars that are themselves double listings.
    assert report.duplicates >= N_HEILES_DUPLICATES - 10 and not report.conflicts
    assert report.measurements == N_MEASUREMENTS - report.duplicates
    with session_scope(engine) as session:
        new_stars = count(session, Star) - stars_before
        assert new_stars == 40_482  # the synthetic stars; the duplicates merged into Heiles stars
        assert count(session, Star, Star.gaia_source_id.is_not(None)) == 40_482
    engine.dispose()


CSV_HEADER = "Star,GaiaDR3,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref\n"


@pytest.mark.parametrize(
    "row, message",
    [
        ("Bad,,abc,10,0.01,0.001,10,1,V,2020X", "ra/dec: unparseable or missing coordinates"),
        ("Bad,,10,10,-0.01,0.001,10,1,V,2020X", "p: negative polarization"),
        ("Bad,,10,10,0.01,0.001,ten,1,V,2020X", "pa: missing or not a number"),
    ],
)
def test_bad_catalog_rows(ready_engine, tmp_path, row, message):
    path = tmp_path / "pano.csv"
    path.write_text(CSV_HEADER + "Good,123,20,30,0.02,0.001,40,1,V,2020X\n" + row + "\n")
    before = table_contents(ready_engine)
    with pytest.raises(InputError) as info:
        ingest_catalog(UnitOfWork(ready_engine), "panopoulou2025", str(path))
    field, reason = message.split(": ", 1)
    assert str(info.value) == f"{path}:3: {field}: {reason}"
    assert table_contents(ready_engine) == before
    rejected = tmp_path / "rejected.csv"
    report = ingest_catalog(
        UnitOfWork(ready_engine), "panopoulou2025", str(path), skip_bad=True, rejected_file=str(rejected)
    )
    assert report.measurements == 1 and [r.where for r in report.rejected] == [f"{path}:3"]
    assert message in rejected.read_text()


def test_merge_rules_conflicts_and_units(ready_engine, tmp_path):
    first = tmp_path / "a.csv"
    first.write_text(
        "Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref\n"
        "HD 1,10.0,-60.0,2.0,0.1,30,1,V,2001A\n"
        "HD 2,10.0002,-60.0,1.0,0.1,30,1,V,2001A\n"
    )  # 0.36″ away but another HD number
    report = ingest_catalog(UnitOfWork(ready_engine), "table", str(first), p_unit="percent")
    assert report.new_stars == 2
    second = tmp_path / "b.csv"
    second.write_text(
        "Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref\n"
        "TYC 1-2-3,10.00005,-60.0,2.02,0.1,30.5,1,V,2001A\n"  # same measurement: merged
        "hd   1,10.0,-60.0,3.5,0.1,80,1,V,2001A\n"  # same paper, different values
        "HD 1,10.0,-60.0,1.8,0.1,31,1,R,2002B\n"
    )  # new band
    report = ingest_catalog(
        UnitOfWork(ready_engine), "table", str(second), source_name="other", p_unit="percent"
    )
    assert report.new_stars == 0 and report.duplicates == 1 and report.measurements == 2
    assert [(c.star, c.band) for c in report.conflicts] == [("HD 1", "V")]
    with session_scope(ready_engine) as session:
        hd1 = session.scalars(select(Star).join(Identifier).where(Identifier.normalized == "tyc 1-2-3")).one()
        assert hd1.name == "HD 1"
        flags = set(session.scalars(select(Measurement.flags).where(Measurement.star_id == hd1.id)))
        assert "conflict" in flags


def test_table_loader_mapping_fits_and_fraction_units(ready_engine, tmp_path):
    table = Table(
        {
            "id": ["Mapped 1", "Mapped 2"],
            "alpha": [100.0, 101.0],
            "delta": [-70.0, -71.0],
            "frac": [0.031, 0.0021],
            "frac_err": [0.001, 0.0005],
            "angle": [12.0, 170.0],
        }
    )
    path = tmp_path / "user.fits"
    table.write(path)
    mapping = tmp_path / "map.toml"
    mapping.write_text(
        '[columns]\nname = "id"\nra = "alpha"\ndec = "delta"\np = "frac"\np_err = "frac_err"\n'
    )
    from polstd.catalog.readers import column_mapping

    columns = column_mapping(["pa=angle"], str(mapping))
    report = ingest_catalog(
        UnitOfWork(ready_engine), "table", str(path), mapping=columns, p_unit="fraction", source_name="mine"
    )
    assert report.new_stars == 2
    with session_scope(ready_engine) as session:
        assert sorted(session.scalars(select(Measurement.p))) == pytest.approx([0.21, 3.1])
    with pytest.raises(InputError, match="the mapping names column 'nope'"):
        ingest_catalog(
            UnitOfWork(ready_engine), "table", str(path), mapping={**columns, "pa": "nope"}, source_name="x"
        )


class FakeResponse:
    def __init__(self, content: bytes):
        self.content = content
        self.status_code = 200
        self.text = content.decode()

    def raise_for_status(self):
        return None


def test_vizier_path_with_a_constructed_response(ready_engine, monkeypatch):
    from astroquery.vizier.core import VizierClass

    table = Table(
        {
            "Star": ["RoboPol 1", "RoboPol 2"],
            "RAJ2000": [250.0, 251.0],
            "DEJ2000": [60.0, 61.0],
            "Pol": [4.1, 0.05],
            "e_Pol": [0.05, 0.02],
            "PA": [12.0, 100.0],
            "e_PA": [0.4, 9.0],
        }
    )
    table["Pol"].unit = "%"
    table["e_Pol"].unit = "%"
    votable = from_table(table)
    votable.resources[0].tables[0].name = "J/A+A/677/A144/table2"
    # The catalog's other, larger table (not the standards list) comes first: the named table must be taken.
    other = from_table(Table({"Seq": np.arange(5), "Note": ["x"] * 5})).resources[0].tables[0]
    other.name = "J/A+A/677/A144/table1"
    votable.resources[0].tables.insert(0, other)
    buffer = io.BytesIO()
    votable.to_xml(buffer)
    calls = []

    def fake_request(self, method, url, **kwargs):
        calls.append((method, url, kwargs.get("data")))
        return FakeResponse(buffer.getvalue())

    monkeypatch.setattr(VizierClass, "_request", fake_request)
    report = ingest_catalog(UnitOfWork(ready_engine), "blinov2023", vizier=True)
    assert report.new_stars == 2 and report.file == "vizier:J/A+A/677/A144/table2"
    assert "J/A+A/677/A144" in str(calls[0][2]) and "-out.max" in str(calls[0][2])
    with session_scope(ready_engine) as session:
        assert set(session.scalars(select(Measurement.filter_name))) == {"R"}  # RoboPol: R band


def test_select_cli_json_save_and_export(cli, tmp_path):
    assert cli("sets").exit_code == 0
    data = json.loads(cli("select", "--json").stdout)
    assert [f["cut"] for f in data["funnel"]] == [
        "ecliptic_latitude",
        "gaia_g_max",
        "no_bright_neighbour",
        "ruwe",
    ]
    assert data["funnel"][0] == {
        "cut": "ecliptic_latitude",
        "description": "|β| > 54.0° (CVZ)",
        "considered": 6,
        "remaining": 6,
        "unknown": 0,
    }
    assert data["funnel"][1]["unknown"] == 6  # no Gaia G yet
    criteria = tmp_path / "cvz.toml"
    criteria.write_text(CVZ_ONLY)
    result = cli(
        "select",
        "--criteria",
        str(criteria),
        "--class",
        "polarized",
        "--json",
        "--save",
        "pol",
        "--ecsv",
        str(tmp_path / "c.ecsv"),
        "--csv",
        str(tmp_path / "c.csv"),
    )
    data = json.loads(result.stdout)
    # Glass C is a T Tauri star: polarized, but not a standard (its polarization may vary).
    assert {c["star"] for c in data["candidates"]} == {"TYC 3152-569-1", "CD-75 527", "HD 98143"}
    assert data["funnel"][-1]["cut"] == "not_variable" and data["funnel"][-1]["considered"] == 4
    assert all(c["p_origin"] == "B1 prediction" for c in data["candidates"])
    assert Table.read(tmp_path / "c.ecsv")["p_pct"].unit == "%"
    bad = tmp_path / "bad.toml"
    bad.write_text('[[cut]]\nname = "nonsense"\n')
    result = cli("select", "--criteria", str(bad))
    assert result.exit_code == 1 and "unknown name 'nonsense'" in result.stderr
    assert "unknown sample" in cli("select", "--sample", "medium").stderr


def test_catalog_cli(cli, tmp_path):
    path = tmp_path / "t.csv"
    path.write_text(
        textwrap.dedent("""\
        Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,Filter
        CLI star,5.0,-80.0,0.02,0.001,10,V
        """)
    )
    result = cli("ingest", "catalog", "panopoulou2025", str(path), "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["new_stars"] == 1
    again = cli("ingest", "catalog", "panopoulou2025", str(path))
    assert again.exit_code == 0 and "already ingested" in again.stdout
    for args, message in [
        (("ingest", "catalog", "nosuch", str(path)), "unknown catalog 'nosuch'"),
        (("ingest", "catalog", "heiles2000"), "give the catalog FILE or --vizier"),
        (("ingest", "catalog", "table", str(path), "--map", "p"), "expected FIELD=COLUMN"),
        (("ingest", "catalog", "table", str(path), "--p-unit", "ppm"), "--p-unit"),
    ]:
        result = cli(*args)
        assert result.exit_code == 1 and message in result.stderr, result.stderr


def test_heiles_from_vizier_goes_through_the_heiles_reader(ready_engine, monkeypatch):
    """``--vizier`` for Heiles (2000) used to skip the Heiles reader (IndexError): its identifiers and
    double-star flag must come from Heiles' own columns, as for the file."""
    from astroquery.vizier.core import VizierClass

    table = Table(
        {
            "RAJ2000": [134.175, 24.367],
            "DEJ2000": [-85.6632, -84.7696],
            "HD": [79837, 11025],
            "HIP": [43908, 7568],
            "BD": [np.nan, np.nan],
            "CD": [np.nan, np.nan],
            "CPD": [-85.00183, -85.00017],
            "Pol": [0.04, 0.03],
            "e_Pol": [0.035, 0.035],
            "PA": [107.3, 48.0],
            "e_PA": [23.6, 30.3],
            "WDSC": ["No", "Yes"],
        }
    )
    table["Pol"].unit = table["e_Pol"].unit = "%"
    votable = from_table(table)
    votable.resources[0].tables[0].name = "II/226/catalog"
    buffer = io.BytesIO()
    votable.to_xml(buffer)
    monkeypatch.setattr(
        VizierClass, "_request", lambda self, method, url, **kw: FakeResponse(buffer.getvalue())
    )
    report = ingest_catalog(UnitOfWork(ready_engine), "heiles2000", vizier=True)
    assert report.new_stars == 2 and report.file == "vizier:II/226"
    with UnitOfWork(ready_engine) as uow:
        assert set(uow.stars.get("HD 79837").identifiers) == {"HD 79837", "HIP 43908", "CPD-85 183"}
        doubled = uow.measurements.of_stars([uow.stars.get("CPD-85 17").id])
        assert all("double" in m.flags for m in next(iter(doubled.values())))


def test_a_heiles_ingest_says_how_many_numbers_it_lists_of_those_it_could_not_read(cli, tmp_path):
    header = (
        "Dec (J2000),---,RA (J2000),HD,HIP,BD,CD,CPD,Pol,e_Pol,PA,e_PA,PAgal,GLON,GLAT,E(B-V),DPA,IdCat,Vmag,"
        "Dist,SpType,PolRefs,DistCat,WDSC"
    )
    rows = [  # six digits after the point (the last one odd: not a dropped zero): a CPD number has five
        f"-60:{k:02d}:00,.,10:{k:02d}:00,-999.9,-999.9,-999.9,-999.9,-60.{100001 + 2 * k},1.0,0.1,30,2,0,0,0,0,0,1,8.0,"
        f"100,G0V,1000000000,10,No"
        for k in range(25)
    ]
    path = tmp_path / "heiles_like.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    result = cli("ingest", "catalog", "heiles2000", str(path))
    assert result.exit_code == 0, result.output
    text = " ".join(result.stdout.split())  # as read, whatever the terminal's width
    assert "25 catalogue numbers could not be read without guessing" in text
    assert "the first 20 (all with --json):" in text
    assert text.count("digits after the point") == 20
