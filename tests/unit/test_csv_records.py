"""The CSV reader's plain-chunk path gives every record the line and cells of the line-by-line reader, and
the same first error, whatever falls on a chunk boundary."""

import io
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polstd.errors import InputError
from polstd.io import text_tables
from polstd.io.text_tables import (
    PlainLines,
    _records_line_by_line,
    iter_csv_records,
    line_by_line_block,
    plain_row_block,
)

#: Lines that are plain and lines that are not (quotes, quoted line breaks, comments, blank and
#: whitespace-only lines, U+2028, NUL, short rows, CR line ends).
LINES = ["a,b,c\n", "1, 2,3\n", "x,,z\r\n", '"q,1",2,3\n', '"open\n', 'close",2,3\n', "# note\n", "\n",
         "  \t\n", "a\u2028b,2,3\n", "1,2\n", "\x00,1,2\n", "4,5,6\r", "7,8,9", ' 1, "two" ,3\n']  # fmt: skip


def _read(reader, text: str):
    try:
        return list(reader(io.StringIO(text, newline="")))
    except InputError as exc:
        return str(exc)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(LINES), max_size=25), st.integers(1, 6))
def test_plain_chunks_and_line_by_line_agree(lines, chunk_lines):
    text = "a,b,c\n" + "".join(lines)
    expected = _read(lambda handle: _records_line_by_line(handle, "f.csv", 1, header=True), text)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(text_tables, "PLAIN_CHUNK_LINES", chunk_lines)
        assert _read(lambda handle: iter_csv_records(handle, "f.csv"), text) == expected


def test_a_plain_file_is_read_by_chunks_with_its_lines(monkeypatch):
    """A plain file never reaches the line-by-line reader, and its records keep their physical lines."""
    monkeypatch.setattr(text_tables, "PLAIN_CHUNK_LINES", 2)
    monkeypatch.setattr(text_tables, "_records_line_by_line", None)  # calling it would fail
    records = list(iter_csv_records(io.StringIO("a,b\n1,2\n3, 4\n5,6\n", newline=""), "f.csv"))
    assert records == [(1, ["a", "b"]), (2, ["1", "2"]), (3, ["3", "4"]), (4, ["5", "6"])]


def _streamed(text: str, block_rows: int, *, keep_plain: bool):
    """Every row of a streamed read as (line, cells), blocks of plain lines split as a worker splits them;
    or the first error."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "f.csv"
        path.write_text(text, newline="")
        try:
            with text_tables.streamed_csv_table(path, block_rows, keep_plain=keep_plain) as (columns, blocks):
                rows = []
                for block in blocks:
                    if isinstance(block, PlainLines):
                        block = plain_row_block(block, columns, "f.csv") or line_by_line_block(
                            block, columns, "f.csv"
                        )
                    rows += [(row.line, list(row.values.values())) for row in block]
                return columns, rows
        except InputError as exc:
            return str(exc).replace(str(path), "f.csv")


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(LINES), st.lists(st.sampled_from(LINES), max_size=25), st.integers(1, 6))
def test_blocks_of_plain_lines_are_the_rows_of_the_reader(header, lines, block_rows):
    """Blocks kept as plain lines (for a worker to split) give the rows, lines and first error of the
    streamed reader, whatever the header and wherever a line that is not plain falls."""
    text = header + "".join(lines)
    assert _streamed(text, block_rows, keep_plain=True) == _streamed(text, block_rows, keep_plain=False)
