"""The column-by-column reader of measurement rows gives exactly the row-by-row reader's values, and for a
block with a bad row exactly its first error (it hands such a block to the row-by-row reader)."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from polstd.catalog.measurement_files import _columnar_rows, _row, _RowByRow, parse_rows
from polstd.errors import InputError
from polstd.io.text_tables import RowBlock, TableRow
from polstd.polarimetry.passbands import FilterLibrary

#: Cells that are valid somewhere and invalid elsewhere (blank, not numbers, out of range, non-finite,
#: unknown filters, bad dates, control characters, huge Gaia ids).
ODD_CELLS = ["", " ", "abc", "nan", "inf", "1e400", "-1", "0", "400", "1_0", " 7 ", "FOO", "2026-13-01",
             "\x00x", "999999999999999999999999", "Gaia DR3 42"]  # fmt: skip


@pytest.fixture(scope="module")
def library():
    return FilterLibrary()


VALID = {
    "star": ["Star A", "HD 204827", "  Star  B ", "V* X"],
    "p": ["3.0", "0.01", "99.9", "0"],
    "p_err": ["0.05", "1", "0.001"],
    "pa": ["40", "-20", "179.999", "540.5"],
    "pa_err": ["", "0.7", "0"],
    "reference": ["", "survey"],
    "epoch": ["", "2026-01-02T00:00:00Z", "2026-01-02T09:00:00+09:00", "2026-01-02"],
    "gaia_source_id": ["", "123456", "Gaia DR3 42"],
    "bp_rp": ["", "0.5", "-0.1"],
    "v": ["", "8.1"],
}

POSITIONS = [("10.5", "-70.25"), ("359.99", "90"), ("0", "-90"), ("", "")]
BANDS = [("V", ""), ("R", ""), ("I", "550"), ("HONIR_V", ""), ("CGI1", ""), ("", "550"), ("", "0.5")]


@st.composite
def rows_of_cells(draw):
    """A valid row with at most two cells replaced by odd ones: a bad row then differs from a valid one by a
    cell or two, so that each check of the columnar reader is reached with the others passing."""
    cells = {column: draw(st.sampled_from(values)) for column, values in VALID.items()}
    cells["ra"], cells["dec"] = draw(st.sampled_from(POSITIONS))
    cells["filter"], cells["wavelength_nm"] = draw(st.sampled_from(BANDS))
    for column in draw(
        st.lists(st.sampled_from([*sorted(VALID), "ra", "dec", "filter", "wavelength_nm"]), max_size=2)
    ):
        cells[column] = draw(st.sampled_from(ODD_CELLS))
    return cells


def _row_by_row(rows, library, scale):
    try:
        return [_row(row, "f.csv", library, scale) for row in rows], None
    except InputError as exc:
        return None, str(exc)


def _parsed(rows, library, scale):
    try:
        return parse_rows(rows, "f.csv", library, scale), None
    except InputError as exc:
        return None, str(exc)


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cells=st.lists(rows_of_cells(), min_size=1, max_size=5), scale=st.sampled_from([1.0, 100.0]))
def test_columns_and_rows_agree(library, cells, scale):
    rows = [TableRow(line, values) for line, values in enumerate(cells, start=2)]
    assert _parsed(rows, library, scale) == _row_by_row(rows, library, scale)
    # the streamed reader's blocks (cells as lists, rows made only when asked) read the same
    columns = list(cells[0])
    block = RowBlock(columns, [r.line for r in rows], [[c[k] for k in columns] for c in cells])
    assert _parsed(block, library, scale) == _row_by_row(rows, library, scale)


def test_a_block_gives_its_rows_and_columns():
    block = RowBlock(["star", "p"], [5, 9], [["A", " 1 "], ["B", ""]])
    assert len(block) == 2 and block[1] == TableRow(9, {"star": "B", "p": ""})
    assert block[0:2] == [TableRow(5, {"star": "A", "p": " 1 "}), TableRow(9, {"star": "B", "p": ""})]
    assert list(block) == block[:]
    assert block.column("p") == (" 1 ", "") and block.column("pa") is None
    assert RowBlock(["star"], [], []).column("star") == ()


def test_a_valid_block_is_read_by_columns(library):
    rows = [
        TableRow(2, {"star": "A", "ra": "10", "dec": "-70", "filter": "V", "p": "3", "p_err": "0.05", "pa": "200"}),
        TableRow(3, {"star": "A", "ra": "", "dec": "", "filter": "R", "p": "2", "p_err": "0.1", "pa": "-10"}),
        TableRow(4, {"star": "B", "ra": "1", "dec": "2", "wavelength_nm": "550", "p": "1", "p_err": "0.1",
                     "pa": "5", "epoch": "2026-01-02T09:00:00+09:00"}),
    ]  # fmt: skip
    columnar = _columnar_rows(rows, "f.csv", library, 1.0)
    assert columnar == _row_by_row(rows, library, 1.0)[0]
    assert [r.pa for r in columnar] == [20.0, 170.0, 5.0]
    assert columnar[2].filter_name == "mono" and columnar[2].epoch.hour == 0


def test_a_bad_row_hands_the_block_to_the_row_reader(library):
    rows = [
        TableRow(
            2, {"star": "A", "ra": "10", "dec": "-70", "filter": "V", "p": "3", "p_err": "0.05", "pa": "2"}
        ),
        TableRow(
            3, {"star": "A", "ra": "10", "dec": "-70", "filter": "V", "p": "3", "p_err": "-1", "pa": "2"}
        ),
    ]
    with pytest.raises(_RowByRow):
        _columnar_rows(rows, "f.csv", library, 1.0)
    with pytest.raises(InputError, match=r"f\.csv:3: p_err: must be positive"):
        parse_rows(rows, "f.csv", library, 1.0)


@pytest.mark.parametrize("column", [*sorted(VALID), "ra", "dec", "filter", "wavelength_nm"])
def test_every_odd_cell_in_every_column(library, column):
    """Each odd cell in each column of a valid block, one at a time (the exhaustive counterpart of the random
    blocks above)."""
    base = {column: values[1] for column, values in VALID.items()}
    base.update(ra="10.5", dec="-70.25", filter="V", wavelength_nm="")
    for odd in ODD_CELLS:
        rows = [TableRow(2, dict(base)), TableRow(3, {**base, column: odd}), TableRow(4, dict(base))]
        assert _parsed(rows, library, 1.0) == _row_by_row(rows, library, 1.0), (column, odd)
