"""Jobs of the team service: what is queued, claimed, run and finished (never inside a web request).

A job's ``request`` is what the client sent, validated when it was submitted; its ``result`` is exactly the
JSON the command line prints for the same inputs (``polstd budget ... --json`` for a budget job).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import time
from collections.abc import Callable
from typing import Any

from polstd.budget.configuration import BudgetRequest
from polstd.db.records import JobRecord
from polstd.errors import InputError, PermissionDeniedError, PolstdError
from polstd.times import iso_utc

JOB_KINDS = ("budget",)
#: A running job whose runner gave no sign for this long is marked failed (its server stopped).
STALE_AFTER_S = 60.0
#: How often a running job writes its progress and heartbeat (and looks for a cancellation).
BEAT_EVERY_S = 0.5
#: The budget options a job accepts besides those of BudgetRequest: ``save`` (store it as a budget run).
_BUDGET_EXTRA = ("save",)
_TUPLE_FIELDS = ("roll_offsets_deg", "member_dates", "target_p_pct", "target_pa_deg", "member_rolls_deg")


class JobCancelled(Exception):
    """Raised inside a running job when its owner or an admin cancelled it."""


def _budget_fields() -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(BudgetRequest)}


def budget_request(body: dict[str, Any]) -> tuple[BudgetRequest, bool]:
    """A BudgetRequest from a JSON body whose keys are those of the budget JSON (``set``, ``band``,
    ``realizations``, ``seed`` and the names of its ``config``); InputError naming a key it cannot use."""
    if not isinstance(body, dict):
        raise InputError("the body must be a JSON object", field="body")
    fields = _budget_fields()
    values: dict[str, Any] = {}
    for key, value in body.items():
        name = "set_name" if key == "set" else key
        if name not in fields and key not in _BUDGET_EXTRA:
            known = ", ".join(["set", *sorted(f for f in fields if f != "set_name"), *_BUDGET_EXTRA])
            raise InputError(f"unknown budget option (known: {known})", field=key)
        if key in _BUDGET_EXTRA:
            continue
        if isinstance(value, list):
            value = tuple(tuple(v) if isinstance(v, list) else v for v in value)
        values[name] = value
    for key in ("set_name", "band"):
        if key not in values:
            raise InputError("is required", field="set" if key == "set_name" else key)
    for key in ("realizations", "seed"):
        if key in values and (isinstance(values[key], bool) or not isinstance(values[key], int)):
            raise InputError(f"must be an integer, got {values[key]!r}", field=key)
    save = body.get("save", False)
    if not isinstance(save, bool):
        raise InputError(f"must be true or false, got {save!r}", field="save")
    return BudgetRequest(**values), save


def job_dict(job: JobRecord) -> dict[str, Any]:
    """The job object of the HTTP API (``GET /api/v1/jobs/{id}``)."""
    return {
        "id": job.id,
        "kind": job.kind,
        "state": job.state,
        "progress": round(float(job.progress), 4),
        "owner": job.owner,
        "submitted": iso_utc(job.submitted_at),
        "started": iso_utc(job.started_at),
        "finished": iso_utc(job.finished_at),
        "error": job.error,
        "request": job.request,
        "result": job.result,
    }


def submit_budget(uow, body: dict[str, Any], owner: str | None) -> int:
    """Queue a budget job after checking its options (and that the set exists); returns the job id.  A job
    that saves its run needs an account (the caller checks the role)."""
    request, save = budget_request(body)
    with uow:
        uow.sets.get(request.set_name)  # NotFoundError now, not when the job runs
    stored = {("set" if k == "set_name" else k): v for k, v in dataclasses.asdict(request).items()}
    stored["save"] = save
    with uow.writes():
        job_id = uow.jobs.add("budget", stored, owner)
        uow.audit.add(owner, "run", f"budget job {job_id} of set {request.set_name}", {"save": save})
        uow.commit()
    return job_id


def get_job(uow, job_id: int) -> dict[str, Any]:
    with uow:
        return job_dict(uow.jobs.get(job_id))


def list_jobs(uow, owner: str | None = None) -> list[dict[str, Any]]:
    with uow:
        return [job_dict(j) for j in uow.jobs.list(owner)]


def cancel_job(uow, job_id: int, user) -> str:
    """Cancel a job (its owner or an admin); returns its state after."""
    with uow.writes():
        job = uow.jobs.get(job_id)
        if user is None or (user.role != "admin" and job.owner != user.name):
            raise PermissionDeniedError(
                "only the job's owner or an admin may cancel it", needs_account=user is None
            )
        state = uow.jobs.request_cancel(job_id)
        uow.audit.add(user.name, "cancel", f"job {job_id}")
        uow.commit()
    return state


def fail_stale_jobs(uow, stale_after_s: float = STALE_AFTER_S) -> list[int]:
    """Mark failed the running jobs whose server stopped (no heartbeat for ``stale_after_s``)."""
    before = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=stale_after_s)
    with uow.writes():
        failed = uow.jobs.fail_stale(
            before, f"interrupted: its server stopped (no sign for {stale_after_s:g} s)"
        )
        uow.commit()
    return failed


class _Beat:
    """The progress callback of a running job: writes progress and heartbeat every BEAT_EVERY_S, and stops
    the job (JobCancelled) when a cancellation was asked for."""

    def __init__(self, uow, job_id: int, total: int):
        self.uow, self.job_id, self.total, self.done, self.last = uow, job_id, max(total, 1), 0, 0.0

    def __call__(self, k: int) -> None:
        self.done += k
        now = time.monotonic()
        if now - self.last >= BEAT_EVERY_S:
            self.last = now
            self.beat(min(self.done / self.total, 0.999))

    def beat(self, progress: float | None) -> None:
        with self.uow.writes():
            cancelled = self.uow.jobs.beat(self.job_id, progress, dt.datetime.now(dt.UTC))
            self.uow.commit()
        if cancelled:
            raise JobCancelled()


def _run_budget_job(uow, job: JobRecord, executor) -> dict[str, Any]:
    from polstd.services.budget_runs import execute_budget, prepare_budget, runs_in, save_budget_report

    body = {k: v for k, v in job.request.items() if k != "save"}
    request, _ = budget_request(body)
    prepared = prepare_budget(uow, request)
    beat = _Beat(uow, job.id, runs_in(prepared))
    beat.beat(0.0)
    report = execute_budget(prepared, beat, executor)
    if job.request.get("save"):
        report["id"] = save_budget_report(uow, report)
    return report


RUNNERS: dict[str, Callable[..., dict[str, Any]]] = {"budget": _run_budget_job}


def run_next_job(uow, runner: str, executor=None) -> int | None:
    """Claim the oldest queued job and run it to its end (done, failed with the message, or cancelled);
    returns its id, or None when nothing was queued.  A bug in a job fails that job, not the runner."""
    with uow.writes():
        job_id = uow.jobs.claim(runner, dt.datetime.now(dt.UTC))
        uow.commit()
    if job_id is None:
        return None
    with uow:
        job = uow.jobs.get(job_id)
    state, result, error = "done", None, None
    try:
        result = RUNNERS[job.kind](uow, job, executor)
    except JobCancelled:
        state, error = "cancelled", "cancelled while running"
    except PolstdError as exc:
        state, error = "failed", str(exc)
    except Exception as exc:  # a bug: the job says what it was, the runner goes on
        state, error = "failed", f"internal error: {type(exc).__name__}: {exc}"
    with uow.writes():
        uow.jobs.finish(job_id, state, result=result, error=error)
        uow.commit()
    return job_id
