"""How values are written in tables and messages (the CLI's, the pages', the budget's headline)."""

from __future__ import annotations


def format_pp(x: float | None, digits: int = 2) -> str:
    """A value with ``digits`` decimals, or an em dash when there is none.

    Parameters
    ----------
    x
        The value, or None.
    digits
        Decimals written.

    Returns
    -------
    str
        The text.
    """
    return "—" if x is None else f"{x:.{digits}f}"


#: How a star's measurement listings name each kind of row (a HONIR night stores its sets and their combined
#: value: only the combined value enters the fit, so the listing says which row is which).
KIND_LABELS = {"single": "single", "combined": "combined", "set": "set {n}"}
#: The listings' note on the kinds.
KIND_NOTE = "a HONIR night's sets are combined per band: the fit uses the combined and single rows"


def kind_label(kind: str, set_number: int | None) -> str:
    """The kind of a measurement row as the listings show it (``set 2``, ``combined``, ``single``).

    Parameters
    ----------
    kind
        The row's kind (``single``, ``set``, ``combined``).
    set_number
        The HONIR set number of a ``set`` row.

    Returns
    -------
    str
        The label.
    """
    return KIND_LABELS.get(kind, kind).format(n=set_number if set_number is not None else "?")
