"""What ``polstd serve`` was asked for."""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass

from polstd.budget.inputs import BudgetLimits
from polstd.budget.triplets import DEFAULT_MAX_TRIPLETS
from polstd.errors import InputError
from polstd.execution import DEFAULT_JOB_NICENESS, DEFAULT_REQUEST_THREADS, MAX_NICENESS
from polstd.services.jobs import STALE_AFTER_S, ServiceLimits

#: Connections a server process's pool keeps beside its request threads': the job thread's and a health
#: check's.
SERVICE_CONNECTIONS = 2

#: How ``polstd serve --processes N`` hands its settings to the server processes uvicorn starts.
SETTINGS_ENV = "POLSTD_SERVE_SETTINGS"


@dataclass(frozen=True)
class ServiceSettings:
    """The service's options (``polstd serve --help``).

    ``workers``: the Dask LocalCluster started with the server for the jobs (0: jobs run in the server's
    own job thread); ``scheduler``: an existing Dask cluster instead.  ``run_jobs=False`` serves without
    running jobs (another server on the same database runs them, or ``jobs_in_supervisor``: the process
    that started this one, under ``polstd serve --processes N``).  ``job_niceness``: the priority the jobs run
    at, below the pages' (on its own workers and job thread; the workers of an existing ``scheduler`` are
    not the server's to change).  ``request_threads``: the requests a server process works on at once (the
    others wait for a thread); its database pool keeps that many connections open, and
    :data:`SERVICE_CONNECTIONS` more.
    """

    url: str
    private: bool = False
    max_upload_mb: float = 50.0
    workers: int = 1
    scheduler: str | None = None
    run_jobs: bool = True
    job_poll_s: float = 0.5
    stale_after_s: float = STALE_AFTER_S
    login_attempts: int = 5
    login_window_s: float = 300.0
    jobs_in_supervisor: bool = False
    job_niceness: int = DEFAULT_JOB_NICENESS
    request_threads: int = DEFAULT_REQUEST_THREADS
    #: What one request or user may ask for (ServiceLimits' defaults; ``polstd serve --max-*``).
    max_realizations: int = 1_000_000
    max_target_points: int = 36
    max_queued_jobs: int = 5
    max_triplets: int = DEFAULT_MAX_TRIPLETS

    @property
    def limits(self) -> ServiceLimits:
        """The limits every submitted job is checked against."""
        return ServiceLimits(
            budget=BudgetLimits(
                realizations=self.max_realizations,
                target_points=self.max_target_points,
                draws=self.max_realizations * self.max_target_points,
            ),
            queued_jobs=self.max_queued_jobs,
            triplets=self.max_triplets,
        )

    def __post_init__(self):
        if self.workers < 0:
            raise InputError(f"must be 0 or more, got {self.workers}", field="workers")
        if self.scheduler is not None and self.workers not in (0, 1):
            raise InputError("give a number of workers or a scheduler address, not both", field="workers")
        if not 0 <= self.job_niceness <= MAX_NICENESS:
            raise InputError(f"must be 0 to {MAX_NICENESS}, got {self.job_niceness}", field="job_niceness")
        if self.request_threads < 1:
            raise InputError(f"must be 1 or more, got {self.request_threads}", field="request_threads")
        if not self.max_upload_mb > 0:
            raise InputError(f"must be positive, got {self.max_upload_mb}", field="max_upload_mb")
        absolute = BudgetLimits()
        for name, value, most in (
            ("max_realizations", self.max_realizations, absolute.realizations),
            ("max_target_points", self.max_target_points, absolute.target_points),
            ("max_queued_jobs", self.max_queued_jobs, 10_000),
            ("max_triplets", self.max_triplets, 10**12),
        ):
            if not 1 <= value <= most:
                raise InputError(f"must be from 1 to {most:,}, got {value}", field=name)

    def to_environment(self) -> dict[str, str]:
        """The environment variable that gives these settings to a server process (:meth:`from_environment`)."""
        return {SETTINGS_ENV: json.dumps(dataclasses.asdict(self))}

    @classmethod
    def from_environment(cls) -> ServiceSettings:
        """The settings a ``polstd serve --processes N`` gave this server process."""
        if SETTINGS_ENV not in os.environ:
            raise InputError(
                f"${SETTINGS_ENV} is not set: start the server with 'polstd serve'", field="processes"
            )
        return cls(**json.loads(os.environ[SETTINGS_ENV]))
