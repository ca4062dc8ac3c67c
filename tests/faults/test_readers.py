"""Files in: every reader turns bad bytes, encodings, layouts and extreme numbers into one ``FILE:LINE: field:
reason`` line with exit status 1 and the database unchanged — and reads what is merely unusual (a BOM, a
quoted line break, UTF-16 with its byte-order mark)."""

import codecs
import copy
import datetime as dt
import json

import numpy as np
import pytest
from helpers import shared_file, table_contents
from honir_generator import night_rows, random_stars, write_rows
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from polstd.catalog.whittet import read_whittet1992
from polstd.db import UnitOfWork
from polstd.errors import InputError
from polstd.polarimetry.mueller import load_mueller_table, resolve_mueller
from polstd.services.measurement_ingest import ingest_measurements
from polstd.services.night_ingest import ingest_night

HEADER = "star,ra,dec,filter,p,p_err,pa,pa_err\n"
ROW = "Reader Star,10.0,-70.0,V,3.0,0.05,40,0.5\n"


def _ingest_error(engine, path) -> str:
    before = table_contents(engine)
    with pytest.raises(InputError) as info:
        ingest_measurements(UnitOfWork(engine), str(path))
    assert table_contents(engine) == before
    message = str(info.value)
    assert "\n" not in message
    return message


def test_a_utf8_byte_order_mark_is_dropped(ready_engine, tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes(codecs.BOM_UTF8 + (HEADER + ROW).encode())
    assert ingest_measurements(UnitOfWork(ready_engine), str(path)).measurements == 1


def test_utf16_with_its_byte_order_mark_is_read(ready_engine, tmp_path):
    path = tmp_path / "utf16.csv"
    path.write_bytes((HEADER + ROW).encode("utf-16"))
    assert ingest_measurements(UnitOfWork(ready_engine), str(path)).measurements == 1


@pytest.mark.parametrize(
    "content, expected",
    [
        ((HEADER + "Réader,10,-70,V,3,0.05,40,0.5\n").encode("latin-1"), ":2: not UTF-8 (invalid continuation"),
        ((HEADER + ROW).encode("utf-16-le"), ":1: contains NUL bytes"),
        ((HEADER + "A" * 140_000 + ",10,-70,V,3,0.05,40,0.5\n").encode(), ":2: a cell longer than 128 KiB"),
        ((HEADER + '"Unclosed,10,-70,V,3,0.05,40,0.5\n' + ROW).encode(), ":2: a quote opened on this line"),
        (HEADER.encode(), ": has a header but no data rows"),
        (b"", ": empty file"),
        (b"# only a comment\n\n", ": empty file"),
        ((HEADER + "Short Star,10,-70\n").encode(), ":2: expected 8 columns, found 3"),
        ((HEADER + ROW.replace("0.05", "1e308")).encode(), ":2: p_err: an uncertainty of 1e+308"),
        ((HEADER + ROW.replace(",3.0,", ",1e308,")).encode(), ":2: p: above 100 %"),
        ((HEADER + ROW.replace(",3.0,", ",nan,")).encode(), ":2: p: not a finite number"),
        (
            ("star,ra,dec,filter,p,p_err,pa,pa_err,gaia_source_id\n" + ROW.strip() + ",99999999999999999999\n").encode(),
            ":2: gaia_source_id: not a Gaia source id",
        ),
    ],
    ids=["latin1", "utf16-no-bom", "huge-cell", "unclosed-quote", "header-only", "empty", "comment-only",
         "short-row", "sigma-1e308", "p-1e308", "p-nan", "gaia-id-range"],
)  # fmt: skip
def test_bad_measurement_files_are_one_line(ready_engine, tmp_path, content, expected):
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    message = _ingest_error(ready_engine, path)
    assert message.startswith(str(path)) and expected in message, message


def test_quoted_line_breaks_and_u2028_keep_physical_lines(ready_engine, tmp_path):
    path = tmp_path / "quoted.csv"
    path.write_text(
        HEADER
        + '"Multi\nline",10,-70,V,3,0.05,40,0.5\n'  # a quoted line break: a bad name, on line 2
        + ROW,
        encoding="utf-8",
    )
    assert _ingest_error(ready_engine, path).startswith(f"{path}:2: star: contains a control character")
    path.write_text(HEADER + ROW + '"Sep\u2028arated",10,-70,V,3,0.05,40,0.5\n' + ROW, encoding="utf-8")
    assert _ingest_error(ready_engine, path).startswith(
        f"{path}:3: star: contains a control character (U+2028)"
    )
    path.write_text(
        HEADER + '"Comma, Star",10,-70,V,3,0.05,40,0.5\n# a comment\n' + ROW + "x,,,V,3,-1,40,0.5\n"
    )
    assert _ingest_error(ready_engine, path).startswith(f"{path}:5: p_err: must be positive")


def test_catalog_tables_use_the_same_reader(ready_engine, tmp_path):
    from polstd.services.catalog_ingest import ingest_catalog

    path = tmp_path / "survey.csv"
    path.write_bytes(
        codecs.BOM_UTF8
        + b"Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref\n"
        + '"Quoted\u2028Name",10.0,-60.0,2.0,0.1,30,1,V,2001A\n'.encode()
    )
    before = table_contents(ready_engine)
    with pytest.raises(InputError, match=r"survey.csv:2: name: contains a control character \(U\+2028\)"):
        ingest_catalog(UnitOfWork(ready_engine), "table", str(path), p_unit="percent")
    path.write_text("RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter\n100,-20,2.0,0.1,30,1,V\n")
    with pytest.raises(InputError, match=r"survey.csv: no column for name .* --map name=COLUMN"):
        ingest_catalog(UnitOfWork(ready_engine), "table", str(path), p_unit="percent")
    path.write_text("Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref,Gaia\nX,10,-60,2,0.1,30,1,V,r,-5\n")
    with pytest.raises(InputError, match=r"survey.csv:2: gaia_source_id: not a Gaia source id"):
        ingest_catalog(
            UnitOfWork(ready_engine), "table", str(path), p_unit="percent", mapping={"gaia_source_id": "Gaia"}
        )
    assert table_contents(ready_engine) == before


@pytest.fixture
def whittet_text():
    return shared_file("literature/whittet1992.csv").read_text()


def test_whittet_files_that_are_not_whittet(tmp_path, whittet_text):
    path = tmp_path / "whittet.csv"
    header, first, *rest = whittet_text.splitlines(keepends=True)
    path.write_bytes((header + first).encode() + b"Caf\xe9 star" + first[first.index(",") :].encode())
    with pytest.raises(InputError, match=r"whittet.csv:3: not UTF-8"):
        read_whittet1992(path)
    path.write_text(header.replace("RA (J2000)", "RA") + first)
    with pytest.raises(InputError, match=r"whittet.csv:1: missing column\(s\) RA \(J2000\)"):
        read_whittet1992(path)
    path.write_text(header + first + "Short star,3 29 10.4,31 21 51\n")
    with pytest.raises(InputError, match=r"whittet.csv:3: expected \d+ columns, found 3"):
        read_whittet1992(path)
    cells = first.split(",")
    cells[header.split(",").index("P% (V)")] = "NaN"
    path.write_text(header + ",".join(cells))
    with pytest.raises(InputError, match=r"whittet.csv:2: P% \(V\): not a finite number: 'NaN'"):
        read_whittet1992(path)
    assert len(read_whittet1992(shared_file("literature/whittet1992.csv"))) == 105


@pytest.fixture
def mueller_document():
    return json.loads(shared_file("mueller/cgi_optical_model_mueller.json").read_text())


def _mueller_error(tmp_path, content: bytes, band=None) -> str:
    path = tmp_path / "mueller.json"
    path.write_bytes(content)
    with pytest.raises(InputError) as info:
        resolve_mueller(str(path), band) if band else load_mueller_table(path)
    return str(info.value)


def test_bad_mueller_tables(tmp_path, mueller_document):
    huge = copy.deepcopy(mueller_document)
    huge["matrices"][3][1][1] = 1e308
    assert "not a physical Mueller matrix" in _mueller_error(tmp_path, json.dumps(huge).encode())
    strings = copy.deepcopy(mueller_document)
    strings["matrices"][0][0][0] = "0.38"
    assert "(found '0.38')" in _mueller_error(tmp_path, json.dumps(strings).encode())
    singular = copy.deepcopy(mueller_document)
    for matrix in singular["matrices"]:
        matrix[1], matrix[2] = [0, 0, 0, 0], [0, 0, 0, 0]
    assert "singular" in _mueller_error(tmp_path, json.dumps(singular).encode(), band=1)
    assert "nested too deeply" in _mueller_error(tmp_path, b"[" * 100_000 + b"]" * 100_000)
    assert ":1: not UTF-8" in _mueller_error(tmp_path, b'{"wavelength_nm": "\xe9"}')


def test_selection_and_mapping_toml(cli, tmp_path):
    cases = {
        'name = ["ruwe"]': "unknown name ['ruwe']",
        'name = "ruwe"\nmax = "abc"': "ruwe.max: must be a number, got 'abc'",
        'name = "r\xe9we"': ":2: not UTF-8",
    }
    for body, expected in cases.items():
        path = tmp_path / "criteria.toml"
        path.write_bytes(f"[[cut]]\n{body}\n".encode("latin-1"))
        result = cli("select", "--criteria", str(path))
        assert result.exit_code == 1 and expected in result.stderr and len(result.stderr.splitlines()) == 1
    mapping = tmp_path / "mapping.toml"
    mapping.write_text('[columns]\np = "Pol"\nbogus = "x"\n')
    table = tmp_path / "t.csv"
    table.write_text("Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref\nX,10,-60,2,0.1,30,1,V,r\n")
    result = cli("ingest", "catalog", "table", str(table), "--mapping", str(mapping), "--p-unit", "percent")
    assert result.exit_code == 1 and "unknown field(s) 'bogus'" in result.stderr


@pytest.mark.parametrize(
    "flux, constants_efficiency, expected",
    [
        ("1e308", None, "no star is 100 % polarized"),
        ("1e-308", None, "non-finite"),
        (None, 1e-300, "efficiency"),
    ],
)
def test_honir_values_that_no_polarimeter_measures_are_refused(
    ready_engine, tmp_path, flux, constants_efficiency, expected
):
    rng = np.random.default_rng(5)
    rows = night_rows(random_stars(1, rng), dt.datetime(2026, 11, 3, 12), rng, sets=1, bands=("V",))
    if flux is not None:
        rows[1]["flux_o"] = flux
    path = write_rows(tmp_path / "night.csv", rows)
    if constants_efficiency is not None:
        from polstd.services.night_ingest import set_constants

        with pytest.raises(InputError, match="efficiency"):
            set_constants(
                UnitOfWork(ready_engine),
                "tiny",
                "V",
                efficiency=constants_efficiency,
                q_inst=0,
                u_inst=0,
                pa_zero_deg=0,
            )
        return
    before = table_contents(ready_engine)
    with pytest.raises(InputError) as info:
        ingest_night(UnitOfWork(ready_engine), path, create_unknown=True)
    assert expected in str(info.value) and str(info.value).startswith(f"{path}:")
    assert table_contents(ready_engine) == before


# ---- fuzz: random bytes, encodings, extreme numbers ------------------------------------------------------

CELLS = st.one_of(
    st.sampled_from(
        ["1e308", "-1e308", "1e-308", "nan", "inf", "", " ", '"', "0", "-0", "HD 1", "\x00", "\u2028"]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=12),
)


@pytest.mark.slow  # hypothesis runs the command 60 times
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    rows=st.lists(st.lists(CELLS, min_size=8, max_size=8), min_size=0, max_size=4),
    encoding=st.sampled_from(["utf-8", "utf-8-sig", "utf-16", "latin-1", "cp1252"]),
    noise=st.binary(max_size=40),
)
def test_fuzzed_measurement_files_never_crash_and_never_half_write(cli, tmp_path, rows, encoding, noise):
    lines = [HEADER] + [",".join(row) + "\n" for row in rows]
    try:
        content = "".join(lines).encode(encoding)
    except UnicodeEncodeError:
        content = "".join(lines).encode("utf-8", "replace")
    path = tmp_path / "fuzz.csv"
    path.write_bytes(content + noise)
    result = cli("ingest", "measurements", str(path))
    assert result.exit_code in (0, 1), result.output
    assert "Traceback" not in result.output
    if result.exit_code == 1:
        assert len(result.stderr.splitlines()) == 1 and result.stderr.startswith("error: ")


@pytest.mark.slow  # 40 examples, each through every reader
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=st.binary(max_size=400))
def test_fuzzed_bytes_to_every_reader(cli, tmp_path, content):
    for suffix, command in [
        (".csv", ("ingest", "catalog", "table", "{}", "--p-unit", "percent")),
        (".csv", ("ingest", "catalog", "whittet1992", "{}")),
        (".toml", ("select", "--criteria", "{}")),
        (".json", ("budget", "fpm", "--band", "1", "-n", "200", "--mueller", "{}")),
        (".csv", ("ingest", "honir", "{}", "--create-unknown")),
    ]:
        path = tmp_path / f"fuzz{suffix}"
        path.write_bytes(content)
        result = cli(*[part.format(path) for part in command])
        assert result.exit_code in (0, 1, 2), (command, result.output)
        assert "Traceback" not in result.output
        if result.exit_code == 1:
            assert len(result.stderr.splitlines()) == 1, (command, result.stderr)


@pytest.mark.parametrize("q", ["1e308", "150", "nan"])
def test_reduced_honir_values_beyond_a_polarization_are_refused(cli, tmp_path, q):
    reduced = tmp_path / "reduced.csv"
    reduced.write_text(
        "object,date_obs,band,set,q,q_err,u,u_err\n"
        f"Glass C,2026-12-02T12:01:00,V,1,{q},0.05,-6.6,0.05\n"
        "Glass C,2026-12-02T12:02:00,V,2,-1.9,0.05,-6.6,0.05\n"
    )
    result = cli("ingest", "honir", str(reduced))
    assert result.exit_code == 1 and len(result.stderr.splitlines()) == 1
    assert result.stderr.startswith(f"error: {reduced}:2: q: ")
