"""The one rule for every name polstd stores (stars, identifiers, sources, sets, selections).

Both backends get the same limits, checked before anything reaches the database: at most
:data:`MAX_NAME_LENGTH` characters, not blank, no control characters (NUL, newlines, tabs, escapes: they
break terminals, CSV files and PostgreSQL's text type).
"""

from __future__ import annotations

import re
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
    if value.isprintable():  # no character of the categories below (the common case, checked in C)
        return None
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


#: What an uploaded file's name may keep: letters, digits, dot, dash, underscore, plus and space.
_UPLOAD_UNSAFE = re.compile(r"[^A-Za-z0-9._+ -]")


def upload_name(value: str, *, field: str = "files") -> str:
    """A client's file name made safe to name a file in a folder the server owns: the last component only
    (no ``../``, no directories, either slash), unsafe characters replaced; InputError for a name with
    nothing left, or a hidden name."""
    base = re.split(r"[\\\\/]", value or "")[-1].strip()
    cleaned = _UPLOAD_UNSAFE.sub("_", base)[:MAX_NAME_LENGTH]
    if not cleaned or cleaned.startswith(".") or set(cleaned) <= {".", "_", " "}:
        raise InputError(f"not a usable file name: {value[:60]!r}", field=field)
    return cleaned
