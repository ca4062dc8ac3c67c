"""JSON documents kept as their text, serialized once, where they were made."""

from __future__ import annotations

import json
import math
from typing import Any


class JSONText(str):
    """A JSON document as its text: ``json.dumps`` of the value, which is what the database layer writes for
    it.  The fits made in the background worker cross to the ingesting process with their provenance and
    covariance in this form, and are stored as they are: decoding them there and encoding them again for the
    insert cost a tenth of a large ingest.  :func:`decoded` gives the value where one is read."""

    __slots__ = ()


def decoded(value: Any) -> Any:
    """The value of a :class:`JSONText`; any other value as it is."""
    return json.loads(value) if isinstance(value, JSONText) else value


def strict_json(value: Any) -> str:
    """``value`` as strict JSON (RFC 8259): a non-finite number (NaN, ±inf, which JSON cannot spell) becomes
    ``null``, so that every ``--json`` output and API body parses anywhere. numpy scalars and arrays are
    written as their Python values.

    Parameters
    ----------
    value
        A JSON-able value (dicts, lists, tuples, str, int, float, bool, None, numpy scalars or arrays).

    Returns
    -------
    str
        The JSON text.
    """
    return json.dumps(_finite(value), allow_nan=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item) for item in value]
    if hasattr(value, "tolist") and not isinstance(value, str):  # numpy scalars and arrays
        return _finite(value.tolist())
    return value
