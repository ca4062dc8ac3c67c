"""JSON documents kept as their text, serialized once, where they were made."""

from __future__ import annotations

import json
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
