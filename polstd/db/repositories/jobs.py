"""The service's jobs and the audit log."""

from __future__ import annotations

import builtins
import datetime as dt
from typing import Any

from sqlalchemy import func, select, update

from polstd.db.models import AuditEntry, Job, JobFile, User, utcnow
from polstd.db.records import AuditRecord, JobRecord
from polstd.db.repositories.common import Repository, columns_of
from polstd.errors import NotFoundError

JOB_COLUMNS = tuple(JobRecord.__dataclass_fields__)
AUDIT_COLUMNS = tuple(AuditRecord.__dataclass_fields__)
#: A job in one of these states is over: nothing changes it again.
FINISHED_STATES = ("done", "failed", "cancelled")


class JobRepository(Repository):
    """Jobs by id; a runner claims the oldest queued job with one conditional UPDATE."""

    def add(
        self,
        kind: str,
        request: dict[str, Any],
        owner: str | None,
        files: tuple[tuple[str, bytes], ...] = (),
    ) -> int:
        job = Job(
            kind=kind, state="queued", progress=0.0, owner=owner, request=request, cancel_requested=False
        )
        self.session.add(job)
        self.session.flush()
        self.session.add_all(JobFile(job_id=job.id, name=name, content=content) for name, content in files)
        self.session.flush()
        return job.id

    def files(self, job_id: int) -> builtins.list[tuple[str, bytes]]:
        """The files uploaded with a job, in upload order."""
        rows = self.session.execute(
            select(JobFile.name, JobFile.content).where(JobFile.job_id == job_id).order_by(JobFile.id)
        )
        return [(name, bytes(content)) for name, content in rows]

    def get(self, job_id: int) -> JobRecord:
        job = self.session.get(Job, job_id)
        if job is None:
            raise NotFoundError(f"no job {job_id}")
        return JobRecord(**columns_of(job, JOB_COLUMNS))

    def list(self, owner: str | None = None, limit: int = 200, offset: int = 0) -> list[JobRecord]:
        """Jobs newest first, without their results (``result`` is None: a listing never carries them)."""
        columns = [getattr(Job, name) for name in JOB_COLUMNS if name != "result"]
        query = select(*columns).order_by(Job.id.desc()).limit(limit).offset(offset)
        if owner is not None:
            query = query.where(Job.owner == owner)
        return [JobRecord(**row._asdict(), result=None) for row in self.session.execute(query)]

    def count(self, owner: str | None = None) -> int:
        query = select(func.count()).select_from(Job)
        if owner is not None:
            query = query.where(Job.owner == owner)
        return int(self.session.scalar(query) or 0)

    def active(self, owner: str) -> int:
        """The owner's queued and running jobs. The owner's account row is locked first (``FOR UPDATE`` on
        PostgreSQL; SQLite writers take turns), so that two submissions of one user count one after the other
        and a queue limit cannot be passed by submitting at once."""
        self.session.execute(select(User.id).where(User.name == owner).with_for_update()).all()
        return int(
            self.session.scalar(
                select(func.count())
                .select_from(Job)
                .where(Job.owner == owner, Job.state.in_(("queued", "running")))
            )
            or 0
        )

    def claim(self, runner: str, now: dt.datetime) -> int | None:
        """Claim the oldest queued job for ``runner``: the UPDATE matches only while the job is still queued,
        so of two runners (two servers on one database) exactly one gets it."""
        for job_id in self.session.scalars(
            select(Job.id).where(Job.state == "queued").order_by(Job.id).limit(5)
        ):
            claimed = self.session.execute(
                update(Job)
                .where(Job.id == job_id, Job.state == "queued")
                .values(state="running", runner=runner, started_at=now, heartbeat_at=now)
            )
            if claimed.rowcount == 1:  # type: ignore[attr-defined]
                return job_id
        return None

    def beat(self, job_id: int, progress: float | None, now: dt.datetime) -> bool:
        """Record a running job's progress and heartbeat; True when it has been asked to stop."""
        values: dict[str, Any] = {"heartbeat_at": now}
        if progress is not None:
            values["progress"] = progress
        self.session.execute(update(Job).where(Job.id == job_id, Job.state == "running").values(**values))
        return bool(self.session.scalar(select(Job.cancel_requested).where(Job.id == job_id)))

    def finish(self, job_id: int, state: str, *, result=None, error: str | None = None) -> None:
        values: dict[str, Any] = {"state": state, "finished_at": utcnow(), "result": result, "error": error}
        if state == "done":
            values["progress"] = 1.0
        self.session.execute(update(Job).where(Job.id == job_id).values(**values))

    def request_cancel(self, job_id: int) -> str:
        """Cancel a queued job at once, ask a running one to stop; returns the job's state after."""
        job = self.session.get(Job, job_id)
        if job is None:
            raise NotFoundError(f"no job {job_id}")
        if job.state == "queued":
            job.state, job.finished_at = "cancelled", utcnow()
        elif job.state == "running":
            job.cancel_requested = True
        return job.state

    def fail_stale(self, before: dt.datetime, reason: str) -> builtins.list[int]:
        """Mark failed the running jobs whose runner has given no sign since ``before``."""
        stale = list(
            self.session.scalars(select(Job.id).where(Job.state == "running", Job.heartbeat_at < before))
        )
        if stale:
            self.session.execute(
                update(Job)
                .where(Job.id.in_(stale), Job.state == "running")
                .values(state="failed", finished_at=utcnow(), error=reason)
            )
        return stale


class AuditRepository(Repository):
    """The audit log, newest first."""

    def add(
        self, user_name: str | None, action: str, obj: str, details: dict[str, Any] | None = None
    ) -> None:
        self.session.add(AuditEntry(user_name=user_name, action=action, object=obj[:512], details=details))

    def list(self, limit: int = 500) -> list[AuditRecord]:
        query = select(AuditEntry).order_by(AuditEntry.id.desc()).limit(limit)
        return [AuditRecord(**columns_of(a, AUDIT_COLUMNS)) for a in self.session.scalars(query)]
