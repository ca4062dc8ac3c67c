"""The job thread of a server: claims queued jobs from the database and runs them on the executor."""

from __future__ import annotations

import logging
import threading
import time
import uuid

from polstd.db import UnitOfWork
from polstd.errors import PolstdError
from polstd.execution import dask_installed, lower_thread_priority
from polstd.services.job_execution import claim_next_job, execute_job, execute_job_at
from polstd.services.jobs import fail_stale_jobs

log = logging.getLogger("polstd.web.jobs")


class JobWorker:
    """One thread per server.  Its executor (a Dask LocalCluster of ``settings.workers``, the cluster at
    ``settings.scheduler``, or in-thread) is started by the thread itself, so the server answers at once."""

    def __init__(self, engine, settings):
        self.engine, self.settings = engine, settings
        self.runner = f"polstd-serve-{uuid.uuid4().hex[:12]}"
        self.stop_event = threading.Event()
        self.ready = threading.Event()
        self.executor = None
        self.error: str | None = None
        self.note: str | None = None
        self.thread = threading.Thread(target=self._run, name="polstd-jobs", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        self.stop_event.set()
        self.thread.join(timeout_s)

    def status(self) -> dict:
        """For ``/healthz``: whether jobs can run, where, and with how many Dask workers."""
        workers = None
        if self.executor is not None and hasattr(self.executor, "client"):
            workers = len(self.executor.client.scheduler_info().get("workers", {}))
        return {
            "running": self.thread.is_alive() and self.ready.is_set(),
            "runner": self.runner,
            "backend": "in-process" if workers is None else "dask",
            "dask_workers": workers,
            "error": self.error,
            "note": self.note,
        }

    def _open_executor(self):
        from polstd.execution import executor_for

        s = self.settings
        if s.scheduler is not None:
            return executor_for(None, s.scheduler)
        if s.workers > 0 and not dask_installed():
            # `pip install .` alone must give a working service: its jobs then run in this thread.
            self.note = "Dask is not installed (pip install 'polstd[distributed]'): jobs run in the server's job thread"
            log.warning("%s", self.note)
            return executor_for(None, None)
        return executor_for(s.workers if s.workers > 0 else None, None)

    def _run_one(self) -> int | None:
        """Claim a job and run it: on a Dask worker when there is a cluster (the whole job, so that the
        server's own process keeps answering), else in this thread."""
        job_id = claim_next_job(UnitOfWork(self.engine), self.runner)
        if job_id is None:
            return None
        client = getattr(self.executor, "client", None)
        if client is None:
            execute_job(UnitOfWork(self.engine), job_id, self.executor)
        else:
            # the LocalCluster's workers are the server's: their jobs run below the pages, as in this thread
            niceness = 0 if self.settings.scheduler is not None else self.settings.job_niceness
            client.submit(execute_job_at, self.settings.url, job_id, niceness=niceness, pure=False).result()
        return job_id

    def _sweep(self) -> None:
        try:
            for job_id in fail_stale_jobs(UnitOfWork(self.engine), self.settings.stale_after_s):
                log.warning("job %s failed: its server stopped", job_id)
        except PolstdError as exc:
            log.warning("job thread: %s", exc)

    def _run(self) -> None:
        # this thread runs the jobs when there is no cluster
        lower_thread_priority(self.settings.job_niceness)
        try:
            self.executor = self._open_executor()
        except Exception as exc:  # the server still answers; /healthz says why jobs cannot run
            self.error = str(exc)
            log.error("jobs cannot run: %s", exc)
            return
        self.ready.set()
        last_sweep = 0.0
        try:
            while not self.stop_event.is_set():
                if time.monotonic() - last_sweep > self.settings.stale_after_s / 4:
                    self._sweep()
                    last_sweep = time.monotonic()
                try:
                    ran = self._run_one()
                except PolstdError as exc:  # the database is busy or gone: say so, try again
                    log.warning("job thread: %s", exc)
                    ran = None
                if ran is None:
                    self.stop_event.wait(self.settings.job_poll_s)
        finally:
            close = getattr(self.executor, "close", None)
            if close is not None:
                close()
