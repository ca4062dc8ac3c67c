"""Watched sets: when an ingest moves the current fit of a member, the set's saved budgets run again.

Each watched set's newest saved run per band is queued again as a budget job, with the request it was
made with (``config["request"]``) and ``save``: the new run is stored beside the old one, which
:func:`polstd.services.set_values.run_staleness` already marks stale.  The jobs run when a ``polstd serve``
is up (they wait in the ``jobs`` table otherwise).  Runs saved before polstd recorded their request cannot be
repeated exactly and are left stale, not guessed.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable
from typing import Any


def watch_set(uow, name: str, watched: bool = True, *, by: str | None = None) -> bool:
    """Watch (or stop watching) a set; returns the new state."""
    with uow.writes():
        calibrator_set = uow.sets.get(name)
        uow.sets.set_watched(calibrator_set.id, watched)
        uow.audit.add(by, "watch" if watched else "unwatch", f"set {calibrator_set.name}")
        uow.commit()
    return watched


def _rerun_body(run) -> dict[str, Any] | None:
    request = (run.config or {}).get("request")
    if not request:
        return None
    body = {("set" if k == "set_name" else k): v for k, v in request.items()}
    body["save"] = True
    return body


def moved_stars(refits: Iterable) -> set[str]:
    """The canonical names of the stars whose current fit ``refits`` (RefitSummary) moved: a watched set's
    members are matched against them."""
    return {r.star for r in refits if r.became_current}


def queue_watched_budgets(uow, moved: Collection[str], *, by: str | None = None) -> list[int]:
    """Queue the budget jobs of the watched sets with a member among ``moved`` (the canonical names of the
    stars whose current fit an ingest moved); returns the job ids (none when no watched set is touched)."""
    from polstd.services.jobs import queue_budget_rerun

    if not moved:
        return []
    with uow:
        touched = [s for s in uow.sets.watched() if any(m.star_name in moved for m in s.members)]
        runs = {s.name: uow.budget_runs.list(s.name) for s in touched}
    jobs = []
    for calibrator_set in touched:
        newest: dict[str, Any] = {}
        for run in runs[calibrator_set.name]:  # newest first
            newest.setdefault(run.band, run)
        for run in newest.values():
            body = _rerun_body(run)
            if body is not None:
                jobs.append(queue_budget_rerun(uow, body, by))
    return jobs
