"""Jobs of the team service: what is queued, claimed, run and finished (never inside a web request).

A job's ``request`` is what the client sent, validated when it was submitted; its ``result`` is exactly the
JSON the command line prints for the same inputs (``polstd budget ... --json`` for a budget job).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from dataclasses import dataclass
from typing import Any

from polstd.budget.configuration import BudgetRequest, check_budget_size
from polstd.budget.inputs import BudgetLimits
from polstd.budget.triplets import DEFAULT_MAX_TRIPLETS
from polstd.db.records import JobRecord
from polstd.errors import InputError, NotFoundError, PermissionDeniedError
from polstd.honir.night_files import TABLE_SUFFIXES
from polstd.names import upload_name
from polstd.times import iso_utc

#: At most this many files in one upload (only tables the readers know: TABLE_SUFFIXES).
MAX_UPLOAD_FILES = 100
#: A running job whose runner gave no sign for this long is marked failed (its server stopped).
STALE_AFTER_S = 60.0
#: The budget options a job accepts besides those of BudgetRequest: ``save`` (store it as a budget run).
_BUDGET_EXTRA = ("save",)


def _json_object(body) -> dict[str, Any]:
    if not isinstance(body, dict):
        raise InputError("the body must be a JSON object", field="body")
    return body


def _check_body(values: dict[str, Any], required: dict[str, str], integers: tuple[str, ...]) -> None:
    """InputError for a missing required key (``required``: key → the name the client knows it by) or a
    count that is not an integer."""
    for key, label in required.items():
        if key not in values:
            raise InputError("is required", field=label)
    for key in integers:
        if key in values and (isinstance(values[key], bool) or not isinstance(values[key], int)):
            raise InputError(f"must be an integer, got {values[key]!r}", field=key)


def budget_request(body: dict[str, Any]) -> tuple[BudgetRequest, bool]:
    """A BudgetRequest from a JSON body whose keys are those of the budget JSON (``set``, ``band``,
    ``realizations``, ``seed`` and the names of its ``config``), and ``save``; InputError naming a key it
    cannot use."""
    body = _json_object(body)
    fields = {f.name for f in dataclasses.fields(BudgetRequest)}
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
    _check_body(values, {"set_name": "set", "band": "band"}, ("realizations", "seed"))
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


@dataclass(frozen=True)
class ServiceLimits:
    """What one user may ask the service for (``polstd serve --max-*``), checked when a job is submitted.

    ``budget``: the realizations, target points and their product of a budget or a suggestion's runs;
    ``queued_jobs``: a user's queued and running jobs at once; ``triplets``: the largest suggestion pool;
    ``confirmed``: a suggestion's triplets run through the Monte Carlo.
    """

    budget: BudgetLimits = BudgetLimits(realizations=1_000_000, target_points=36, draws=10_000_000)
    queued_jobs: int = 5
    triplets: int = DEFAULT_MAX_TRIPLETS
    confirmed: int = 200


def _queue(
    uow,
    kind: str,
    request: dict[str, Any],
    owner: str | None,
    limits: ServiceLimits | None,
    *,
    what: str,
    action: str = "run",
    files: tuple[tuple[str, bytes], ...] = (),
    details: dict[str, Any] | None = None,
) -> int:
    """Add a job for ``owner`` (an account: no anonymous work) unless they already have
    ``limits.queued_jobs`` queued or running; returns its id. The owner's account row lock (taken by
    ``uow.jobs.active``) makes the count and the insert one step against a concurrent submission.
    ``limits`` None: a job the service queues itself (a watched set's budget after an ingest), owned by
    whoever ingested (None from the command line), to which neither rule applies."""
    if limits is not None and owner is None:
        raise PermissionDeniedError("a job needs an account: sign in or send a token", needs_account=True)
    with uow.writes():
        active = 0 if limits is None or owner is None else uow.jobs.active(owner)
        if limits is not None and active >= limits.queued_jobs:
            raise InputError(
                f"{owner} has {active} jobs queued or running, the most this service allows "
                f"(--max-queued-jobs {limits.queued_jobs}): wait for one to finish, or cancel one",
                field="job",
            )
        job_id = uow.jobs.add(kind, request, owner, files)
        uow.audit.add(owner, action, f"{what} (job {job_id})", details)
        uow.commit()
    return job_id


def submit_budget(
    uow, body: dict[str, Any], owner: str | None, limits: ServiceLimits = ServiceLimits()
) -> int:
    """Queue a budget job after validating it as the job will (the set, the band's values, every option,
    and ``limits``): a request that would fail is refused now (InputError naming the field), never queued.
    Returns the job id. Every job needs an account (``owner``)."""
    from polstd.services.budget_runs import prepare_budget

    request, save = budget_request(body)
    try:  # prepare_budget checks the request's size first, before it reads the catalog
        prepare_budget(uow, request, limits.budget)
    except NotFoundError as exc:  # a body's set that does not exist is a bad field, not a missing page
        raise InputError(str(exc), field="set") from None
    what = f"budget of set {request.set_name}"
    return _queue(uow, "budget", _stored(request, save), owner, limits, what=what, details={"save": save})


def _stored(request: BudgetRequest, save: bool) -> dict[str, Any]:
    """A budget job's request as stored (the body's names)."""
    stored = {("set" if k == "set_name" else k): v for k, v in dataclasses.asdict(request).items()}
    stored["save"] = save
    return stored


def queue_budget_rerun(uow, body: dict[str, Any], by: str | None) -> int:
    """Queue a watched set's saved budget again (an ingest moved a member's fit): the service's own job,
    owned by who ingested (``by``; None from the command line); returns its id."""
    request, save = budget_request(body)
    return _queue(uow, "budget", _stored(request, save), by, None, what=f"rerun of set {request.set_name}")


def get_job(uow, job_id: int) -> dict[str, Any]:
    with uow:
        return job_dict(uow.jobs.get(job_id))


#: The most jobs one page of ``GET /api/v1/jobs`` lists.
MAX_JOBS_PAGE = 200


def list_jobs(uow, owner: str | None = None, *, limit: int = 50, offset: int = 0) -> dict[str, Any]:
    """One page of the jobs, newest first, without their results (``GET /api/v1/jobs/{id}`` has them):
    ``{"total", "limit", "offset", "jobs"}``."""
    if not 1 <= limit <= MAX_JOBS_PAGE:
        raise InputError(f"must be from 1 to {MAX_JOBS_PAGE}, got {limit}", field="limit")
    if offset < 0:
        raise InputError(f"must be 0 or more, got {offset}", field="offset")
    with uow:
        total = uow.jobs.count(owner)
        jobs = [job_dict(j) for j in uow.jobs.list(owner, limit=limit, offset=offset)]
    for job in jobs:
        del job["result"]
    return {"total": total, "limit": limit, "offset": offset, "jobs": jobs}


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


def _checked_files(files: list[tuple[str, bytes]]) -> tuple[tuple[str, bytes], ...]:
    """The uploaded files with safe names: at least one, at most MAX_UPLOAD_FILES, distinct, tables."""
    if not files:
        raise InputError("no file uploaded", field="files")
    if len(files) > MAX_UPLOAD_FILES:
        raise InputError(f"at most {MAX_UPLOAD_FILES} files, got {len(files)}", field="files")
    named = tuple((upload_name(name), content) for name, content in files)
    seen: set[str] = set()
    for name, _ in named:
        if not name.lower().endswith(TABLE_SUFFIXES):
            raise InputError(f"{name}: not a CSV or ECSV table", field="files")
        if name.casefold() in seen:
            raise InputError(f"{name}: uploaded twice", field="files")
        seen.add(name.casefold())
    return named


def _submit_upload(
    uow, kind: str, request: dict[str, Any], files, owner: str, *, limits: ServiceLimits = ServiceLimits()
) -> int:
    named = _checked_files(files)
    what = f"{kind} job: {', '.join(n for n, _ in named)[:400]}"
    return _queue(uow, kind, request, owner, limits, files=named, action="ingest", what=what, details=request)


def submit_night(
    uow,
    files: list[tuple[str, bytes]],
    *,
    owner: str,
    replace: bool = False,
    create_unknown: bool = False,
    constants: str | None = None,
    limits: ServiceLimits = ServiceLimits(),
) -> int:
    """Queue the ingest of a HONIR night (its files: the night's photometry or reduced q/u tables) with the
    options of ``polstd ingest honir``; returns the job id."""
    request = {"replace": replace, "create_unknown": create_unknown, "constants": constants or None}
    return _submit_upload(uow, "night", request, files, owner, limits=limits)


def submit_measurements(
    uow,
    files: list[tuple[str, bytes]],
    *,
    owner: str,
    source: str | None = None,
    reference: str | None = None,
    p_unit: str | None = None,
    limits: ServiceLimits = ServiceLimits(),
) -> int:
    """Queue the ingest of one measurement table (``polstd ingest measurements``); returns the job id."""
    if len(files) > 1:
        raise InputError(f"one table at a time, got {len(files)}", field="file")
    request = {"source": source or None, "reference": reference or None, "p_unit": p_unit or None}
    return _submit_upload(uow, "measurements", request, files, owner, limits=limits)


def suggestion_request(body: dict[str, Any]):
    """A SuggestionRequest from a JSON body with the names of ``polstd set suggest``'s options (``scenario``,
    ``band``, ``selection``, ``start``, ``end``, ``top``, ``confirm``, ``realizations``, ``seed``,
    ``max_triplets``); InputError naming a key it cannot use."""
    from polstd.services.set_suggestion import SuggestionRequest

    body = _json_object(body)
    # null is "the default" for the options whose default is None (a stored request has them all).
    defaults = {f.name for f in dataclasses.fields(SuggestionRequest) if f.default is None}
    body = {key: value for key, value in body.items() if not (value is None and key in defaults)}
    known = [f.name for f in dataclasses.fields(SuggestionRequest)]
    for key in body:
        if key not in known:
            raise InputError(f"unknown suggestion option (known: {', '.join(known)})", field=key)
    _check_body(
        body,
        {"scenario": "scenario", "band": "band"},
        ("top", "confirm", "realizations", "seed", "max_triplets", "per_pair"),
    )
    if "common_date" in body and not isinstance(body["common_date"], bool):
        raise InputError(f"must be true or false, got {body['common_date']!r}", field="common_date")
    return SuggestionRequest(**body)


def submit_suggestion(
    uow, body: dict[str, Any], owner: str | None, limits: ServiceLimits = ServiceLimits()
) -> int:
    """Queue ``polstd set suggest`` as a job (the options and ``limits`` checked now: the pool is capped at
    ``limits.triplets``); returns the job id."""
    from polstd.services.set_suggestion import check_suggestion

    request = suggestion_request(body)
    if request.max_triplets is not None and request.max_triplets > limits.triplets:
        raise InputError(f"at most {limits.triplets:,} on this service", field="max_triplets")
    if request.confirm > limits.confirmed:
        raise InputError(f"at most {limits.confirmed:,} on this service", field="confirm")
    request = dataclasses.replace(request, max_triplets=request.max_triplets or limits.triplets)
    check_suggestion(request, limits.budget)
    what = f"suggest job: {request.scenario} Band {request.band}"
    return _queue(uow, "suggest", dataclasses.asdict(request), owner, limits, what=what)


#: The PlanRequest fields a plan job takes (the rest keep the command's defaults).
PLAN_FIELDS = (
    "set_name",
    "band",
    "objective",
    "sign",
    "realizations",
    "screen_realizations",
    "seed",
    "target_pa_deg",
    "detector_response",
    "goal_pp",
    "time_budget_h",
    "visit_overhead_s",
    "roll_change_s",
    "throughput_scale",
)


def plan_request(body: dict[str, Any]):
    """A PlanRequest from a JSON body with ``polstd plan``'s option names (``set_name``, ``band``, ``goal_pp``,
    ``time_budget_h``, ...); InputError naming a key it cannot use."""
    from polstd.services.plans import PlanRequest

    body = {k: v for k, v in _json_object(body).items() if v is not None}
    for key in body:
        if key not in PLAN_FIELDS:
            raise InputError(f"unknown plan option (known: {', '.join(PLAN_FIELDS)})", field=key)
    _check_body(body, {"set_name": "set", "band": "band"}, ("realizations", "screen_realizations", "seed"))
    return PlanRequest(**body)


def submit_plan(uow, body: dict[str, Any], owner: str | None, limits: ServiceLimits = ServiceLimits()) -> int:
    """Queue ``polstd plan SET --band B`` (in time with ``goal_pp`` or ``time_budget_h``) as a job: the options,
    the set and ``limits`` checked now; returns the job id."""
    from polstd.budget.observing_time import Overheads, TimeGoal
    from polstd.services.plans import MAX_SCREEN_REALIZATIONS

    request = plan_request(body)
    TimeGoal(request.goal_pp, request.time_budget_h)
    Overheads(request.visit_overhead_s, request.roll_change_s)
    if not 1 <= request.screen_realizations <= MAX_SCREEN_REALIZATIONS:
        raise InputError(f"must be from 1 to {MAX_SCREEN_REALIZATIONS:,}", field="screen_realizations")
    check_budget_size(request.realizations, request.target_p_pct, request.target_pa_deg, limits.budget)
    with uow:
        uow.sets.get(request.set_name)
    what = f"plan job: set {request.set_name} Band {request.band}"
    stored = {k: v for k, v in dataclasses.asdict(request).items() if k in PLAN_FIELDS}
    return _queue(uow, "plan", stored, owner, limits, what=what)
