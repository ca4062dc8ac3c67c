"""Pausing Python's cyclic garbage collector while a batch builds many long-lived objects.

A catalog-wide read or an ingest allocates hundreds of thousands of rows, records and fits that stay alive
until the batch ends.  The cyclic collector runs after every few hundred allocations and, as the live heap
grows, scans all of it again and again: 10-30 % of an ingest's and a selection's time, for no garbage (those
objects hold no reference cycles; their memory is freed by reference counting as usual).  The collector is
paused only around such a batch, and set back as it was: a thread that pauses it while another already has
leaves it to the first to restore.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["cyclic_gc_paused"]


@contextmanager
def cyclic_gc_paused() -> Iterator[None]:
    """Run the body with the cyclic garbage collector off (reference counting still frees memory), and turn
    it back on afterwards if it was on."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()
