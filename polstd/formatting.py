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
