"""Helpers shared by the repositories."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from sqlalchemy import insert

#: IN-list size that stays below every backend's bound-parameter limit.
CHUNK = 900


def chunks(values: list, size: int = CHUNK) -> Iterator[list]:
    """Slices small enough for the bound-parameter limits of every backend."""
    for start in range(0, len(values), size):
        yield values[start : start + size]


def columns_of(row, names: tuple[str, ...]) -> dict[str, Any]:
    """The named attributes of an ORM object."""
    return {name: getattr(row, name) for name in names}


def bulk_insert(session, model, rows: list[dict[str, Any]]) -> None:
    """Insert ``rows`` into ``model``'s table as one executemany.

    The ORM groups a bulk insert by which values are None (it leaves those columns out, so that their
    defaults apply), and a batch whose rows differ runs as thousands of statements.  Here every row gets
    the same keys, a missing or None value takes the column's default as the ORM would give it, and the
    NULLs that remain are sent as NULLs (``render_nulls``)."""
    if not rows:
        return
    keys: dict[str, None] = {}
    for row in rows:
        keys.update(dict.fromkeys(row))
    columns = model.__table__.columns
    defaults = {
        key: _default_value(columns[key].default)
        for key in keys
        if key in columns and columns[key].default is not None
    }
    uniform = [{k: (row.get(k) if row.get(k) is not None else defaults.get(k)) for k in keys} for row in rows]
    session.execute(insert(model).execution_options(render_nulls=True), uniform)


def _default_value(default) -> Any:
    """A column's Python-side default, evaluated once for a batch (a callable, e.g. the current time)."""
    if default.is_callable:
        return default.arg(None)
    return default.arg if default.is_scalar else None
