"""What an ingest does when a concurrent writer got there first.

The writes of an ingest are one transaction.  On PostgreSQL two ingests run at once (SQLite writers take
turns: see :mod:`polstd.db.locking`), and the database refuses what would break a unique key:

* the same file (same SHA-256) stored meanwhile by the other ingest — the outcome of ingesting the file
  twice in a row, with the same report: "already ingested; nothing changed";
* anything else (a new star both files name, a current fit both refitted, a deadlock between their row
  locks): nothing was stored, so the ingest simply runs again on a fresh copy of its report, and now sees
  what the other committed (the new star is matched, the refit uses every committed measurement).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import TypeVar

from polstd.errors import ConflictError

Report = TypeVar("Report")

#: How many times an ingest runs before a conflict is reported (each retry follows a concurrent commit).
INGEST_ATTEMPTS = 5


def store_or_report_conflict(
    uow, store: Callable[[Report], Report], report: Report, sha256s: Callable[[Report], list[str]]
) -> Report:
    """``store(report)`` — retried on a fresh copy of ``report`` after a conflict with a concurrent writer —
    or the "already ingested" report when that writer stored the same file (``sha256s(report)`` says its
    hashes)."""
    for attempt in range(1, INGEST_ATTEMPTS + 1):
        fresh = copy.deepcopy(report)
        try:
            return store(fresh)
        except ConflictError as conflict:
            if _already_ingested(uow, sha256s(fresh), fresh):
                return fresh
            if attempt == INGEST_ATTEMPTS:
                raise ConflictError(
                    f"{conflict}; nothing was stored after {INGEST_ATTEMPTS} attempts: run the command again",
                    conflict.constraint,
                ) from None
    raise AssertionError("unreachable")  # the loop returns or raises


#: Report fields that describe what an ingest stored: emptied when it stored nothing.
STORED_FIELDS = ("refits", "new_stars", "conflicts", "combined", "suspect_identifiers")


def _already_ingested(uow, sha256s: list[str], report) -> bool:
    with uow:
        previous = next((s for s in (uow.sources.by_file_sha(h) for h in sha256s) if s is not None), None)
    if previous is None:
        return False
    report.already_ingested, report.source = True, previous.name
    for name in STORED_FIELDS:
        if isinstance(getattr(report, name, None), list):
            setattr(report, name, [])
    for name in ("measurements", "sets", "duplicates", "matched_stars", "new_stars"):
        if isinstance(getattr(report, name, None), int):
            setattr(report, name, 0)
    return True
