"""The one rule for every name polstd stores (stars, identifiers, sources, sets, selections).

Both backends get the same limits, checked before anything reaches the database: at most
:data:`MAX_NAME_LENGTH` characters, not blank, no control characters (NUL, newlines, tabs, escapes: they
break terminals, CSV files and PostgreSQL's text type).
"""

from __future__ import annotations

import unicodedata

from polstd.errors import InputError

#: The longest name stored (characters); the database columns have this length.
MAX_NAME_LENGTH = 128


def name_problem(value: str) -> str | None:
    """Why ``value`` cannot be a name, or None when it can."""
    if not value.strip():
        return "empty"
    if len(value) > MAX_NAME_LENGTH:
        return f"longer than {MAX_NAME_LENGTH} characters ({len(value):,}: {value[:40]!r}...)"
    for character in value:
        if unicodedata.category(character) in ("Cc", "Cf", "Zl", "Zp") and character != "\u200d":
            return f"contains a control character (U+{ord(character):04X}): {value[:60]!r}"
    return None


def check_name(value: str, *, field: str = "name", file: str | None = None, line: int | None = None) -> str:
    """``value`` when it can be a name; InputError (naming the field, file and line) otherwise."""
    problem = name_problem(value)
    if problem is not None:
        raise InputError(problem, file=file, line=line, field=field)
    return value
