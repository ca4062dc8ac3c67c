"""What an ingest does when a concurrent ingest committed the same file first.

The writes of an ingest are one transaction; if another process stored the same file (same SHA-256) or the
same source meanwhile, the database refuses the second copy with a unique-key conflict
(:class:`~polstd.errors.ConflictError`).  This is the same outcome as ingesting the file twice in a row, and
gets the same report: "already ingested; nothing changed".
"""

from __future__ import annotations

from typing import TypeVar

from polstd.errors import ConflictError

Report = TypeVar("Report")

#: Report fields that describe what an ingest stored: emptied when it stored nothing.
STORED_FIELDS = ("refits", "new_stars", "conflicts", "combined", "suspect_identifiers")


def already_ingested_after_conflict(
    uow, sha256s: list[str], report: Report, conflict: ConflictError
) -> Report:
    """The report of an ingest whose file a concurrent ingest stored first; re-raises ``conflict`` when the
    conflict was something else."""
    with uow:
        previous = next((s for s in (uow.sources.by_file_sha(h) for h in sha256s) if s is not None), None)
    if previous is None:
        raise ConflictError(
            f"{conflict}; nothing was stored: run the command again", conflict.constraint
        ) from None
    report.already_ingested, report.source = True, previous.name  # type: ignore[attr-defined]
    for name in STORED_FIELDS:
        if isinstance(getattr(report, name, None), list):
            setattr(report, name, [])
    for name in ("measurements", "sets", "duplicates", "matched_stars", "new_stars"):
        if isinstance(getattr(report, name, None), int):
            setattr(report, name, 0)
    return report
