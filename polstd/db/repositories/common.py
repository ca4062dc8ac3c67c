"""Helpers shared by the repositories."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from itertools import repeat
from operator import is_
from typing import TYPE_CHECKING, Any, cast

from sqlalchemy import JSON, DateTime, insert

from polstd.json_text import JSONText, decoded

if TYPE_CHECKING:
    from sqlalchemy import Connection
    from sqlalchemy.orm import Session

#: IN-list size that stays below every backend's bound-parameter limit.
CHUNK = 900


def chunks(values: list, size: int = CHUNK) -> Iterator[list]:
    """Slices small enough for the bound-parameter limits of every backend."""
    for start in range(0, len(values), size):
        yield values[start : start + size]


def columns_of(row, names: tuple[str, ...]) -> dict[str, Any]:
    """The named attributes of an ORM object or a Core row."""
    return {name: getattr(row, name) for name in names}


class DatabaseAccess:
    """A unit of work's connection, and its ORM session, made when a repository first needs it.

    Reads written against :mod:`polstd.db.tables` run on :attr:`core`: the connection while there is no
    session (a listing never loads the ORM), the session once there is one, flushed first so that they see its
    pending changes."""

    def __init__(self, connection, session_factory: Callable[[Any], Any]):
        self.connection = connection
        self._session_factory = session_factory
        self._session = None

    @property
    def session(self):
        if self._session is None:
            self._session = self._session_factory(self.connection)
        return self._session

    @property
    def session_if_open(self):
        return self._session

    @property
    def core(self):
        if self._session is None:
            return self.connection
        self._session.flush()  # a Core statement on a session is not autoflushed; nothing to do when clean
        return self._session


class Repository:
    """Base of the repositories: built on a unit of work's :class:`DatabaseAccess`, or on an ORM session (a
    script or a test that holds one)."""

    def __init__(self, access):
        self._access = access

    @property
    def session(self) -> Session:
        """The ORM session (made on first use)."""
        access = self._access
        return access.session if isinstance(access, DatabaseAccess) else access

    @property
    def core(self) -> Connection | Session:
        """Where Core statements run: the connection, or the session once the unit of work has one."""
        access = self._access
        if isinstance(access, DatabaseAccess):
            return access.core
        access.flush()
        return access


def insert_one(executor, table, **values: Any) -> int:
    """Insert one row into ``table`` (a :mod:`polstd.db.tables` table); returns its id (RETURNING, on every
    backend)."""
    return int(executor.execute(insert(table).values(**values).returning(table.c.id)).scalar_one())


def bulk_insert(executor, table, rows: list[dict[str, Any]]) -> None:
    """Insert ``rows`` into ``table`` (a :mod:`polstd.db.tables` table) as one executemany of the driver
    (``executor``: a repository's :attr:`Repository.core`, which has flushed a session's pending rows).

    Every row gets the same keys, and a missing or None value the column's default (evaluated once for the
    batch), so that the batch is one statement: the ORM's bulk insert grouped rows by which values were None
    (leaving those columns out for their defaults) and ran a varied batch as thousands of statements, and
    its per-row bookkeeping cost more than the insert itself."""
    if not rows:
        return
    keys: dict[str, None] = {}
    for row in rows:
        keys.update(dict.fromkeys(row))
    insert_columns(executor, table, _raw_columns(rows, list(keys)), len(rows))


def insert_columns(executor, table, columns: dict[str, list[Any]], count: int) -> None:
    """Insert ``count`` rows given column by column (column key → its ``count`` values; a column left out, or
    a None value, gets the column's default) as one executemany of the driver, like :func:`bulk_insert`.

    The statement is compiled once and each column's bind processor (the same one SQLAlchemy would apply:
    UTC times, JSON) is applied column by column: Core's executemany builds every row's parameters through
    the compiler, which cost several times the driver's own insert."""
    if not count:
        return
    table_columns = table.columns
    connection = _connection_of(executor)
    dialect = connection.dialect
    compiled = insert(table).compile(
        dialect=dialect, column_keys=[key for key in columns if key in table_columns], for_executemany=True
    )
    # the compiled statement also binds the columns that have Python-side defaults
    values = {
        name: _bound_column(columns.get(bind.key) or [None] * count, table_columns[bind.key], dialect)
        for name, bind in compiled.binds.items()
    }
    order = list(compiled.positiontup or []) if dialect.positional else list(values)
    tuples = zip(*(values[name] for name in order), strict=True)
    parameters = (
        list(tuples) if dialect.positional else [dict(zip(order, row, strict=True)) for row in tuples]
    )
    connection.exec_driver_sql(str(compiled), parameters)


def _raw_columns(rows: list[dict[str, Any]], keys: list[str]) -> dict[str, list[Any]]:
    """The batch's values column by column (None where a row lacks the key).  Rows with the same keys in the
    same order (what one caller builds) are transposed at C speed; a key lookup per row and column cost
    more than the driver's insert."""
    first = tuple(rows[0])
    if all(tuple(row) == first for row in rows):
        columns = dict(
            zip(first, (list(c) for c in zip(*(row.values() for row in rows), strict=True)), strict=True)
        )
        return {key: columns[key] if key in columns else [None] * len(rows) for key in keys}
    return {key: [row.get(key) for row in rows] for key in keys}


def _bound_column(raw: list[Any], column, dialect) -> list[Any]:
    """One column of a batch as the driver receives it: None replaced by the column's default, then the
    column type's bind processor (once for a column of one object, such as a batch's creation time)."""
    default = _default_value(column.default) if column.default is not None else None
    if default is not None:
        raw = [default if value is None else value for value in raw]
    process = column.type.dialect_impl(dialect).bind_processor(dialect)
    if process is None:
        return raw
    if isinstance(column.type, JSON):
        return _bound_json(raw, process, dialect)
    if all(map(is_, raw, repeat(raw[0]))):  # one object throughout (equal values may bind differently: 1,
        return [process(raw[0])] * len(raw)  # True); stops at the first other object
    if _is_time(column.type):  # a file's epochs repeat across its stars: each distinct time bound once
        return _per_distinct(raw, process)
    return list(map(process, raw))


def _bound_json(raw: list[Any], process: Callable[[Any], Any], dialect) -> list[Any]:
    """A JSON column: a document already serialized (:class:`~polstd.json_text.JSONText`, the same text the
    processor would make) is written as it is where the driver takes JSON as text (SQLite), and decoded then
    bound as usual elsewhere (psycopg binds a JSON value through its own adapter)."""
    as_text = dialect.name == "sqlite"

    def bound(value: Any) -> Any:
        if type(value) is not JSONText:
            return process(value)
        return str(value) if as_text else process(decoded(value))

    return list(map(bound, raw))


def _per_distinct(values: list[Any], process: Callable[[Any], Any]) -> list[Any]:
    """``process`` of each value, computed once per distinct value (times repeat down a column)."""
    done: dict[Any, Any] = {}
    return [done[v] if v in done else done.setdefault(v, process(v)) for v in values]


def _connection_of(executor) -> Connection:
    """Where driver SQL runs: a Connection itself, a Session through its connection (in its transaction)."""
    return executor if hasattr(executor, "exec_driver_sql") else executor.connection()


def plain_rows(executor, statement) -> list[tuple]:
    """The rows of a Core ``SELECT`` as plain tuples, fetched from the driver's cursor (``executor``: a
    repository's :attr:`Repository.core`).  Each column's result processor (the one SQLAlchemy applies:
    aware UTC times, JSON) is applied here, a time column's once per distinct value: a refit reads back
    every measurement of its stars, and building a ``Row`` per measurement cost more than the query."""
    connection = _connection_of(executor)
    dialect = connection.dialect
    compiled = statement.compile(dialect=dialect, compile_kwargs={"render_postcompile": True})
    parameters = compiled.construct_params()
    binds = compiled._bind_processors  # noqa: SLF001 - the binds' processors, as Core would apply them
    values = {key: binds[key](v) if key in binds else v for key, v in parameters.items()}
    bound = tuple(values[key] for key in compiled.positiontup or []) if dialect.positional else values
    result = connection.exec_driver_sql(str(compiled), bound)
    rows, description = cast(list[tuple], result.cursor.fetchall()), result.cursor.description
    result.close()
    processors = [  # (column, processor) where the type has one for the driver's column type
        (k, column.type, column.type.dialect_impl(dialect).result_processor(dialect, described[1]))
        for k, (column, described) in enumerate(zip(statement.selected_columns, description, strict=True))
    ]
    processors = [entry for entry in processors if entry[2] is not None]
    if not processors or not rows:
        return rows
    converted = [list(column) for column in zip(*rows, strict=True)]
    for k, column_type, process in processors:
        converted[k] = (
            _per_distinct(converted[k], process)
            if _is_time(column_type)
            else [process(v) for v in converted[k]]
        )
    return list(zip(*converted, strict=True))


def _is_time(column_type) -> bool:
    """A date-time column (equal times bind to equal values: an aware time is bound as its UTC instant)."""
    return isinstance(column_type, DateTime) or isinstance(getattr(column_type, "impl", None), DateTime)


def _default_value(default) -> Any:
    """A column's Python-side default, evaluated once for a batch (a callable, e.g. the current time)."""
    if default.is_callable:
        return default.arg(None)
    return default.arg if default.is_scalar else None
