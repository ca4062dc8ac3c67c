"""Running the team service's jobs: claiming one, its heartbeat and progress, cancellation, its runner per
kind (budget, night, measurements, suggestion), the keep-alive of a silent step.  Queueing them is
:mod:`polstd.services.jobs`' (which knows nothing of the ingests, so that an ingest can queue a re-run)."""

from __future__ import annotations

import datetime as dt
import json
import tempfile
import time
from collections.abc import Callable
from typing import Any

from polstd.db.records import JobRecord
from polstd.errors import InputError, PolstdError, as_request_fields
from polstd.services.jobs import STALE_AFTER_S, budget_request, plan_request, suggestion_request

#: How often a running job writes its progress and heartbeat (and looks for a cancellation).
BEAT_EVERY_S = 0.5


#: How often a running job's keep-alive writes its heartbeat when the job itself reports nothing (a long
#: screening step, a big fit): well inside STALE_AFTER_S, so that a silent job is never taken for a dead one.
KEEP_ALIVE_EVERY_S = STALE_AFTER_S / 6


class JobCancelled(Exception):
    """Raised inside a running job when its owner or an admin cancelled it."""


class _Beat:
    """The progress callback of a running job: writes progress and heartbeat every BEAT_EVERY_S, and stops
    the job (JobCancelled) when a cancellation was asked for."""

    def __init__(self, uow, job_id: int, total: int = 1):
        self.uow, self.job_id, self.total, self.done, self.last = uow, job_id, max(total, 1), 0, 0.0

    @classmethod
    def start(cls, uow, job_id: int, total: int = 1) -> _Beat:
        """The callback of a job that starts now (its first heartbeat, at progress 0)."""
        beat = cls(uow, job_id, total)
        beat.beat(0.0)
        return beat

    def __call__(self, k: int) -> None:
        """A realizations callback (the budget's chunks): ``k`` more done."""
        self.done += k
        self._throttled(self.done / self.total)

    def stage(self, stage: str, done: int, total: int) -> None:
        """A :data:`polstd.progress.StageProgress`: an ingest's steps (progress within the current step)."""
        self._throttled(done / max(total, 1))

    def _throttled(self, fraction: float) -> None:
        now = time.monotonic()
        if now - self.last >= BEAT_EVERY_S:
            self.last = now
            self.beat(min(fraction, 0.999))

    def beat(self, progress: float | None) -> None:
        with self.uow.writes():
            cancelled = self.uow.jobs.beat(self.job_id, progress, dt.datetime.now(dt.UTC))
            self.uow.commit()
        if cancelled:
            raise JobCancelled()


def _run_budget_job(uow, job: JobRecord, executor) -> dict[str, Any]:
    from polstd.services.budget_runs import execute_budget, prepare_budget, runs_in, save_budget_report

    request, save = budget_request(job.request)
    prepared = prepare_budget(uow, request)
    report = execute_budget(prepared, _Beat.start(uow, job.id, runs_in(prepared)), executor)
    if save:
        report["id"] = save_budget_report(uow, report)
    return report


class _Spool:
    """The job's files in a private folder, under their (safe) names, for the ingest functions that read
    paths; the folder is left out of what the job reports, so messages name the files as uploaded."""

    def __init__(self, uow, job_id: int):
        self.uow, self.job_id = uow, job_id

    def __enter__(self):
        from pathlib import Path

        self._folder = tempfile.TemporaryDirectory(prefix="polstd-job-")
        self.path = Path(self._folder.name)
        with self.uow:
            self.names = []
            for name, content in self.uow.jobs.files(self.job_id):
                (self.path / name).write_bytes(content)
                self.names.append(name)
        return self

    def __exit__(self, exc_type, exc, traceback):
        self._folder.cleanup()
        if isinstance(exc, InputError) and exc.file and exc.file.startswith(str(self.path)):
            from pathlib import Path

            # a night's error about all its files names the folder: name the files as uploaded instead
            file = ", ".join(self.names) if Path(exc.file) == self.path else Path(exc.file).name
            raise InputError(exc.reason, file=file, line=exc.line, field=exc.field) from None
        if isinstance(exc, PolstdError) and not isinstance(exc, InputError) and str(self.path) in str(exc):
            raise type(exc)(self.unspooled(str(exc))) from None

    def unspooled(self, text: str) -> str:
        return text.replace(str(self.path) + "/", "").replace(str(self.path), "")

    def report(self, report) -> dict[str, Any]:
        return json.loads(self.unspooled(json.dumps(report.to_dict())))


def _run_night_job(uow, job: JobRecord, executor) -> dict[str, Any]:
    from polstd.services.night_ingest import ingest_night

    beat = _Beat.start(uow, job.id)
    with _Spool(uow, job.id) as spool:
        report = ingest_night(
            uow,
            spool.path,
            create_unknown=bool(job.request.get("create_unknown")),
            replace=bool(job.request.get("replace")),
            constants_version=job.request.get("constants"),
            progress=beat.stage,
            by=job.owner,
        )
        return spool.report(report)


def _run_measurements_job(uow, job: JobRecord, executor) -> dict[str, Any]:
    from polstd.services.measurement_ingest import ingest_measurements

    beat = _Beat.start(uow, job.id)
    with _Spool(uow, job.id) as spool:
        (path,) = sorted(spool.path.iterdir())
        request = job.request
        report = ingest_measurements(
            uow,
            str(path),
            request.get("source"),
            request.get("reference"),
            p_unit=request.get("p_unit"),
            progress=beat.stage,
            by=job.owner,
        )
        return spool.report(report)


def _run_suggest_job(uow, job: JobRecord, executor) -> dict[str, Any]:
    from polstd.services.set_suggestion import run_suggestion

    beat = _Beat.start(uow, job.id)
    return run_suggestion(uow, suggestion_request(job.request), beat.stage, executor)


def _run_plan_job(uow, job: JobRecord, executor) -> dict[str, Any]:
    from polstd.services.plans import plan_set

    beat = _Beat.start(uow, job.id)
    return plan_set(uow, plan_request(job.request), progress=beat, executor=executor).to_dict()


RUNNERS: dict[str, Callable[..., dict[str, Any]]] = {
    "plan": _run_plan_job,
    "suggest": _run_suggest_job,
    "budget": _run_budget_job,
    "night": _run_night_job,
    "measurements": _run_measurements_job,
}


def claim_next_job(uow, runner: str) -> int | None:
    """Claim the oldest queued job for ``runner`` (None when nothing is queued)."""
    with uow.writes():
        job_id = uow.jobs.claim(runner, dt.datetime.now(dt.UTC))
        uow.commit()
    return job_id


class _KeepAlive:
    """A thread that writes a running job's heartbeat every ``every_s`` until the job ends, whatever the job
    reports (progress, and the cancellation checks, still come from the job's own callbacks)."""

    def __init__(self, engine, job_id: int, every_s: float):
        import threading

        self.engine, self.job_id, self.every_s = engine, job_id, every_s
        self.stopped = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"polstd-job-{job_id}-alive", daemon=True)

    def __enter__(self) -> _KeepAlive:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stopped.set()
        self.thread.join()

    def _run(self) -> None:
        from polstd.db import UnitOfWork

        while not self.stopped.wait(self.every_s):
            try:
                _Beat(UnitOfWork(self.engine, lock_timeout_s=self.every_s), self.job_id).beat(None)
            except JobCancelled:
                continue  # the job's own callbacks stop it
            except PolstdError:
                continue  # a writer held the database for the whole period: the next beat tries again


def execute_job(uow, job_id: int, executor=None, *, keep_alive_s: float = KEEP_ALIVE_EVERY_S) -> None:
    """Run a claimed job to its end: done, failed with the message, or cancelled.  A bug in a job fails
    that job, not the runner.  Its heartbeat is kept every ``keep_alive_s`` while it runs."""
    with uow:
        job = uow.jobs.get(job_id)
    state, result, error = "done", None, None
    try:
        with _KeepAlive(uow.engine, job_id, keep_alive_s):
            result = RUNNERS[job.kind](uow, job, executor)
    except JobCancelled:
        state, error = "cancelled", "cancelled while running"
    except PolstdError as exc:  # read by a service client: the options it advises named as its fields
        state, error = "failed", as_request_fields(str(exc))
    except Exception as exc:  # a bug: the job says what it was, the runner goes on
        state, error = "failed", f"internal error: {type(exc).__name__}: {exc}"
    with uow.writes():
        uow.jobs.finish(job_id, state, result=result, error=error)
        uow.commit()


def execute_job_at(url: str, job_id: int, *, niceness: int = 0) -> None:
    """:func:`execute_job` on a Dask worker: its own engine on the catalog at ``url``, the budget's chunks in
    that worker (the server's process stays free for its pages), in a thread of ``niceness``
    (:func:`polstd.execution.lower_thread_priority`; 0: as it is)."""
    from polstd.db import UnitOfWork, make_engine
    from polstd.execution import lower_thread_priority

    if niceness:
        lower_thread_priority(niceness)

    engine = make_engine(url)
    try:
        execute_job(UnitOfWork(engine), job_id)
    finally:
        engine.dispose()
