"""Reading user tables (CSV or ECSV) row by row, keeping each row's line number for error messages."""

from __future__ import annotations

import csv
import hashlib
import sys
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import chain, islice
from pathlib import Path
from typing import Literal, NamedTuple, overload

from polstd.errors import InputError
from polstd.io.text_files import check_input_file, decoding_error, open_text


class TableRow(NamedTuple):
    """One data row: its 1-based line number in the file and its cells by lower-case column name (a named
    tuple: one is made per row of every file read)."""

    line: int
    values: dict[str, str | None]

    def get(self, column: str) -> str | None:
        value = self.values.get(column)
        return None if value is None or value.strip() == "" else value.strip()


class RowBlock(Sequence[TableRow]):
    """Rows of a table read together, kept as the reader gave them: their lines, and their cells as lists in
    the header's order.  :meth:`column` gives a column's cells at C speed (one transpose for the block);
    a :class:`TableRow` is made only when a row is asked for (the row-by-row reader, which reports the first
    problem).  A dict per row cost a tenth of reading a streamed file."""

    def __init__(self, columns: list[str], lines: list[int], cells: list[list[str | None]]):
        self.columns = columns
        self.lines = lines
        self._cells = cells
        self._by_column: dict[str, tuple] | None = None

    def __len__(self) -> int:
        return len(self.lines)

    @overload
    def __getitem__(self, index: int) -> TableRow: ...

    @overload
    def __getitem__(self, index: slice) -> list[TableRow]: ...

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[k] for k in range(*index.indices(len(self)))]
        return TableRow(self.lines[index], dict(zip(self.columns, self._cells[index], strict=True)))

    def column(self, name: str) -> tuple | None:
        """The cells of column ``name`` as read (None when the table has no such column)."""
        if self._by_column is None:
            transposed = zip(*self._cells, strict=True) if self._cells else ((),) * len(self.columns)
            self._by_column = dict(zip(self.columns, transposed, strict=True))
        return self._by_column.get(name)


@dataclass(frozen=True)
class RawTable:
    """A table read as text."""

    path: str
    columns: list[str]
    rows: list[TableRow]
    sha256: str


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes."""
    return file_digest(path)[0]


def file_digest(path: str | Path) -> tuple[str, int]:
    """SHA-256 of a file's bytes and its number of line ends (an upper bound on its rows, for progress)."""
    check_input_file(path, text=False)
    digest, lines = hashlib.sha256(), 0
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
            lines += block.count(b"\n")
    return digest.hexdigest(), lines


#: The largest cell read (bytes of text): anything bigger is not a measurement but a damaged file.
MAX_CELL = 128 * 1024


def read_cells(path: str | Path) -> tuple[list[str], list[tuple[int, list[str | None]]]]:
    """The header (as written) and each data row with the physical line it starts on.

    The file is decoded by :func:`polstd.io.text_files.open_text` (UTF-8, a byte-order mark dropped) and
    parsed as CSV proper: a quoted cell may hold commas, line breaks or U+2028.  ECSV is read by astropy.

    Raises
    ------
    InputError
        When the file cannot be read or parsed, naming the file and line; a file with no data row (empty,
        or a header only) is refused; so is a row whose number of cells is not the header's.
    """
    name = str(path)
    with open_text(path) as handle:
        try:
            first = _first_content(handle)
            if first.startswith("# %ECSV"):
                columns, numbered = _ecsv_rows(first + handle.read(), name)
            else:
                handle.seek(0)
                columns, numbered = _csv_rows(handle, name)
        except UnicodeDecodeError as exc:
            raise decoding_error(path, exc) from None
    _checked_columns(columns, name)
    for line, row in numbered:
        if len(row) != len(columns):
            raise InputError(f"expected {len(columns)} columns, found {len(row)}", file=name, line=line)
    if not numbered:
        raise _no_data_rows(name)
    return [c.strip() for c in columns], numbered


def read_table(path: str | Path) -> RawTable:
    """Read a CSV (``#`` comment lines allowed) or ECSV table (see :func:`read_cells`); column names are
    case-insensitive."""
    columns, numbered = read_cells(path)
    columns = [c.lower() for c in columns]
    rows = [TableRow(line, dict(zip(columns, row, strict=True))) for line, row in numbered]
    return RawTable(str(path), columns, rows, file_sha256(path))


def _first_content(handle) -> str:
    # Enough of the start to tell ECSV from CSV (ECSV's first line is "# %ECSV <version>").
    return handle.read(16)


class _PhysicalLines:
    """The file's lines without comment and blank lines between records, remembering where each one was:
    ``start_of(k)`` is the physical line of the k-th line given to the CSV reader."""

    def __init__(self, handle, name: str, first_line: int = 1):
        self.name = name
        self._lines = enumerate(handle, start=first_line)
        self._given = 0
        self._physical: dict[int, int] = {}
        self._inside_quotes = False

    @property
    def inside_quotes(self) -> bool:
        """Whether the lines given so far end inside a quoted cell."""
        return self._inside_quotes

    def __iter__(self):
        return self

    def __next__(self) -> str:
        while True:
            number, line = next(self._lines)
            if "\x00" in line:
                raise InputError(_NUL, file=self.name, line=number)
            if not self._inside_quotes and (not line.strip() or line.lstrip().startswith("#")):
                continue
            if line.count('"') % 2:
                self._inside_quotes = not self._inside_quotes
            self._given += 1
            self._physical[self._given] = number
            return line

    def start_of(self, given: int) -> int:
        """The physical line of given line ``given`` (forgetting the earlier ones: memory stays bounded)."""
        line = self._physical.get(given, given)
        for k in [k for k in self._physical if k <= given]:
            del self._physical[k]
        return line


def _csv_rows(handle, name: str) -> tuple[list[str], list[tuple[int, list[str | None]]]]:
    records = iter_csv_records(handle, name)
    columns = next(records, None)
    return (columns[1] if columns else []), list(records)  # type: ignore[return-value]


#: Lines read at a time by :func:`iter_csv_records` (a chunk with nothing for the line tracking to do is
#: parsed at C speed: a record per line).
PLAIN_CHUNK_LINES = 10_000


def iter_csv_records(handle, name: str) -> Iterator[tuple[int, list[str | None]]]:
    """Every CSV record of an open text file with the physical line it starts on, the header first
    (comment and blank lines between records skipped); memory bounded by :data:`PLAIN_CHUNK_LINES`.

    Chunks of plain lines (no quote, ``#`` or NUL, no blank line: one record per line) are parsed whole;
    from the first chunk that is not plain, the lines are followed one by one (quoted line breaks, the
    lines skipped), which gives every record the same line and the same cells."""
    done = 0  # physical lines given so far
    while chunk := list(islice(handle, PLAIN_CHUNK_LINES)):
        rows = _plain_records(chunk)
        if rows is None:
            yield from _records_line_by_line(chain(chunk, handle), name, done + 1, header=done == 0)
            return
        yield from zip(range(done + 1, done + 1 + len(rows)), rows, strict=True)
        done += len(chunk)


def _is_plain(chunk: list[str]) -> bool:
    """Whether every line is one record: no quote, ``#`` or NUL, no blank line."""
    text = "".join(chunk)
    return not ('"' in text or "#" in text or "\x00" in text or any(not line.strip() for line in chunk))


def _plain_records(chunk: list[str]) -> list[list[str | None]] | None:
    """The records of a chunk of plain lines, one per line; None when the chunk is not plain."""
    if not _is_plain(chunk):
        return None
    try:
        rows = list(csv.reader(chunk, skipinitialspace=True))
    except csv.Error:  # reported, with its line, by the line-by-line reader
        return None
    return rows if len(rows) == len(chunk) else None  # type: ignore[return-value]


def _records_line_by_line(
    handle, name: str, first_line: int, *, header: bool
) -> Iterator[tuple[int, list[str | None]]]:
    """The records of :func:`iter_csv_records` from ``handle``'s lines, the first of them physical line
    ``first_line`` (``header``: whether the first record is the header, given even when empty)."""
    lines = _PhysicalLines(handle, name, first_line)
    reader = csv.reader(lines, skipinitialspace=True)
    consumed, last_line, given = 0, None, 0 if header else 1
    while True:
        start = consumed + 1
        try:
            row = next(reader)
        except StopIteration:
            if lines.inside_quotes and last_line is not None:
                raise InputError(
                    "a quote opened on this line is never closed", file=name, line=last_line
                ) from None
            return
        except csv.Error as exc:
            raise InputError(_csv_problem(exc), file=name, line=lines.start_of(reader.line_num)) from None
        consumed = reader.line_num
        line = lines.start_of(start)
        if given == 0 or row:
            given += 1
            last_line = line if given > 1 else None
            yield line, list[str | None](row)


@dataclass(frozen=True)
class PlainLines:
    """Lines of a CSV table that are one record each (no quote, ``#``, NUL or blank line), not yet split
    into cells: :func:`plain_row_block` splits them, in whichever process has the time.  The first one is
    physical line ``first_line``."""

    first_line: int
    lines: list[str]


@contextmanager
def streamed_csv_table(
    path: str | Path, block_rows: int, *, keep_plain: bool = False
) -> Iterator[tuple[list[str], Iterator[RowBlock | PlainLines]]]:
    """A CSV table read ``block_rows`` rows at a time, with the checks of :func:`read_cells` (decoding,
    physical lines, column counts, an empty or header-only file refused): ``(columns, blocks)``, the
    columns in lower case.  Memory is bounded by one block, whatever the file's size.

    With ``keep_plain``, a file whose header is a plain line gives its blocks of plain lines as
    :class:`PlainLines` (to be split by :func:`plain_row_block`), and from its first block that is not
    plain, :class:`RowBlock` as above."""
    name = str(path)
    with open_text(path) as handle:
        try:
            first = list(islice(handle, 1)) if keep_plain else []
            if first and _is_plain(first):
                columns = _checked_columns(next(csv.reader(first, skipinitialspace=True), []), name)
                yield columns, _plain_blocks(handle, columns, name, block_rows)
                return
            records = iter_csv_records(chain(first, handle), name)
            header = next(records, None)
            columns = _checked_columns(header[1] if header else [], name)
            yield columns, _blocks(records, columns, name, block_rows)
        except UnicodeDecodeError as exc:
            raise decoding_error(path, exc) from None


def _checked_columns(header: list, name: str) -> list[str]:
    """The header's column names in lower case; an empty header, or one naming a column twice (in any case),
    is refused."""
    if not header:
        raise InputError("empty file: no header line and no data", file=name)
    columns = [str(c).strip().lower() for c in header]
    if len(set(columns)) != len(columns):
        raise InputError(f"duplicate column names in the header: {header}", file=name)
    return columns


def _no_data_rows(name: str) -> InputError:
    return InputError("has a header but no data rows", file=name)


def _plain_blocks(handle, columns: list[str], name: str, block_rows: int) -> Iterator[RowBlock | PlainLines]:
    """After a plain header line: blocks of plain lines left unsplit, then (from the first block that is not
    plain) the records of the line-by-line reader."""
    done, seen = 1, False  # physical lines read, and whether any data row was
    while chunk := list(islice(handle, block_rows)):
        if not _is_plain(chunk):
            records = _records_line_by_line(chain(chunk, handle), name, done + 1, header=False)
            yield from _blocks(records, columns, name, block_rows, seen=seen)
            return
        yield PlainLines(done + 1, chunk)
        done, seen = done + len(chunk), True
    if not seen:
        raise _no_data_rows(name)


def plain_row_block(block: PlainLines, columns: list[str], name: str) -> RowBlock | None:
    """The rows of a block of plain lines, as :func:`streamed_csv_table` would have given them (column counts
    checked); None when the CSV reader does not see one record per line (then read it line by line:
    :func:`line_by_line_block`)."""
    records = _plain_records(block.lines)
    if records is None:
        return None
    return _one_block(enumerate(records, start=block.first_line), columns, name)


def line_by_line_block(block: PlainLines, columns: list[str], name: str) -> RowBlock:
    """The rows of a block of lines read by the line-by-line reader (which reports any problem)."""
    records = _records_line_by_line(iter(block.lines), name, block.first_line, header=False)
    return _one_block(records, columns, name)


def _one_block(records, columns: list[str], name: str) -> RowBlock:
    """All of ``records`` (rows after others: a block of the file) as one block, column counts checked."""
    blocks = list(_blocks(records, columns, name, sys.maxsize, seen=True))
    return blocks[0] if blocks else RowBlock(columns, [], [])


def _blocks(
    records, columns: list[str], name: str, block_rows: int, *, seen: bool = False
) -> Iterator[RowBlock]:
    """``records`` (after the header) as blocks of ``block_rows`` rows (``seen``: whether data rows came
    before them)."""
    lines: list[int] = []
    cells: list[list[str | None]] = []
    width = len(columns)
    for line, row in records:
        if len(row) != width:
            raise InputError(f"expected {width} columns, found {len(row)}", file=name, line=line)
        lines.append(line)
        cells.append(row)
        seen = True
        if len(lines) >= block_rows:
            yield RowBlock(columns, lines, cells)
            lines, cells = [], []
    if not seen:
        raise _no_data_rows(name)
    if lines:
        yield RowBlock(columns, lines, cells)


_NUL = (
    "contains NUL bytes: a binary file, or UTF-16 without a byte-order mark (convert it, e.g. "
    "'iconv -f utf-16 -t utf-8')"
)


def _csv_problem(exc: csv.Error) -> str:
    text_ = str(exc)
    if "field larger than field limit" in text_:
        return f"a cell longer than {MAX_CELL // 1024} KiB (a damaged file, or an unclosed quote)"
    return f"not valid CSV: {text_}"


def _ecsv_rows(text: str, name: str) -> tuple[list[str], list[tuple[int, list[str | None]]]]:
    columns, cells = _ecsv_cells(text, name)
    names_line = ecsv_names_line(text.split("\n"))
    return columns, [(names_line + i, row) for i, row in enumerate(cells, start=1)]


def ecsv_names_line(lines: Iterable[str]) -> int:
    """The physical line of an ECSV file's column names (after the ``#`` header block): data row k is on
    the line that follows by k (ECSV writes one row per line)."""
    number = 0
    for number, line in enumerate(lines, start=1):  # noqa: B007 (counted)
        if line.strip() and not line.lstrip().startswith("#"):
            break
    return number


def ecsv_data_lines(path: str | Path, n_rows: int) -> list[int]:
    """The physical lines of an ECSV file's ``n_rows`` data rows, reading only its header."""
    with open_text(path) as handle:
        try:
            names_line = ecsv_names_line(handle)
        except UnicodeDecodeError as exc:
            raise decoding_error(path, exc) from None
    return [names_line + k for k in range(1, n_rows + 1)]


def _ecsv_cells(text: str, name: str) -> tuple[list[str], list[list[str | None]]]:
    from astropy.io import ascii as astropy_ascii

    try:
        table = astropy_ascii.read(text, format="ecsv")
    except Exception as exc:  # astropy raises many types for malformed ECSV
        raise InputError(f"not valid ECSV: {exc}", file=name) from None
    columns = list(table.colnames)
    cells = []
    for row in table:
        cells.append([None if getattr(row[c], "mask", False) is True else str(row[c]) for c in columns])
    return columns, cells


def require_columns(table: RawTable, required: list[str]) -> None:
    """InputError naming the missing columns."""
    missing = [c for c in required if c not in table.columns]
    if missing:
        raise InputError(
            f"missing column(s) {', '.join(missing)} (have: {', '.join(table.columns)})",
            file=table.path,
            line=1,
        )


@overload
def parse_float(
    row: TableRow,
    column: str,
    path: str,
    *,
    required: Literal[True],
    minimum: float | None = None,
    positive: bool = False,
) -> float: ...


@overload
def parse_float(
    row: TableRow,
    column: str,
    path: str,
    *,
    required: bool = False,
    minimum: float | None = None,
    positive: bool = False,
) -> float | None: ...


def parse_float(
    row: TableRow,
    column: str,
    path: str,
    *,
    required: bool = False,
    minimum: float | None = None,
    positive: bool = False,
) -> float | None:
    """A cell as a float, with ``FILE:LINE: column: reason`` errors (a float, never None, when required)."""
    text = row.get(column)
    if text is None:
        if required:
            raise InputError("missing value", file=path, line=row.line, field=column)
        return None
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"not a number: {text!r}", file=path, line=row.line, field=column) from None
    if value != value or value in (float("inf"), float("-inf")):
        raise InputError(f"not a finite number: {text!r}", file=path, line=row.line, field=column)
    if positive and not value > 0:
        raise InputError(f"must be positive, got {text}", file=path, line=row.line, field=column)
    if minimum is not None and value < minimum:
        raise InputError(f"must be ≥ {minimum:g}, got {text}", file=path, line=row.line, field=column)
    return value
