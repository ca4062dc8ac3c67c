"""The team service: accounts, API tokens, browser sessions, jobs and the audit log.

* ``users``: a name, a role (``observer``: ingest, run, create sets; ``admin``: also constants, deletions
  and accounts), an optional scrypt password hash (a user without one signs in with tokens only), and a
  ``disabled`` flag (accounts are disabled, never deleted, so the audit log keeps its names).
* ``api_tokens``: the SHA-256 of each bearer token (the token itself is shown once), revocable.
* ``web_sessions``: the SHA-256 of each browser session cookie, its CSRF token and its expiry.
* ``jobs``: budgets, suggestions and ingests queued by the service and run by its workers; a worker claims
  a queued job with one conditional UPDATE (so two servers on one database never run it twice) and keeps a
  heartbeat; a running job whose heartbeat stops is marked failed.
* ``job_files``: the files uploaded with a job (a HONIR night, a measurement table), in the database so
  that whichever server claims the job reads them.
* ``audit_log``: who ingested, created, deleted or ran what, and when.
* an index on ``stars.updated_at``: the service checks the newest update before each catalog page.
* ``calibrator_sets.watched``: a watched set's saved budgets are run again (as jobs) when an ingest moves
  the current fit of one of its members.

Downgrading drops the six tables and the column (accounts, jobs and the log are lost: say so before running it).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-13
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _time(name: str, nullable: bool = False, **kw) -> sa.Column:
    return sa.Column(name, sa.DateTime(timezone=True), nullable=nullable, **kw)


def upgrade() -> None:
    op.create_index(op.f("ix_stars_updated_at"), "stars", ["updated_at"], unique=False)
    # A plain ADD COLUMN, not batch mode: on SQLite batch mode copies and drops the table, and dropping
    # calibrator_sets would delete every member row (ON DELETE CASCADE, foreign keys on).
    op.add_column(
        "calibrator_sets",
        sa.Column(
            "watched",
            sa.Boolean(),
            server_default=sa.text("false"),
            nullable=False,
            comment="re-run its saved budgets when a fit moves",
        ),
    )
    op.create_table(
        "audit_log",
        sa.Column("id", sa.Integer(), nullable=False),
        _time("at"),
        sa.Column("user_name", sa.String(length=128), nullable=True),
        sa.Column("action", sa.String(length=32), nullable=False),
        sa.Column("object", sa.String(length=512), nullable=False),
        sa.Column("details", sa.JSON(), nullable=True),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_audit_log")),
    )
    with op.batch_alter_table("audit_log", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_audit_log_at"), ["at"], unique=False)
    op.create_table(
        "jobs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=32), nullable=False),
        sa.Column("state", sa.String(length=16), nullable=False),
        sa.Column("progress", sa.Float(), nullable=False, comment="0-1"),
        sa.Column("owner", sa.String(length=128), nullable=True, comment="user name; None: anonymous"),
        _time("submitted_at"),
        _time("started_at", True),
        _time("finished_at", True),
        _time("heartbeat_at", True, comment="the runner's last sign"),
        sa.Column(
            "runner", sa.String(length=64), nullable=True, comment="the server process that claimed it"
        ),
        sa.Column("cancel_requested", sa.Boolean(), nullable=False),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("request", sa.JSON(), nullable=False),
        sa.Column("result", sa.JSON(), nullable=True),
        sa.CheckConstraint(
            "state IN ('queued', 'running', 'done', 'failed', 'cancelled')", name=op.f("ck_jobs_state")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_jobs")),
    )
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_jobs_state"), ["state"], unique=False)
    op.create_table(
        "job_files",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("job_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=128), nullable=False),
        sa.Column("content", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(
            ["job_id"], ["jobs.id"], name=op.f("fk_job_files_job_id_jobs"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_job_files")),
    )
    with op.batch_alter_table("job_files", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_job_files_job_id"), ["job_id"], unique=False)
    op.create_table(
        "users",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=128), nullable=False),
        sa.Column("role", sa.String(length=16), nullable=False),
        sa.Column("password_hash", sa.Text(), nullable=True, comment="scrypt; None: tokens only"),
        sa.Column("disabled", sa.Boolean(), nullable=False),
        _time("created_at"),
        sa.CheckConstraint("role IN ('observer', 'admin')", name=op.f("ck_users_role")),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_users")),
        sa.UniqueConstraint("name", name=op.f("uq_users_name")),
    )
    for table in ("api_tokens", "web_sessions"):
        extra = (
            [sa.Column("label", sa.String(length=128), nullable=True)]
            if table == "api_tokens"
            else [sa.Column("csrf_token", sa.String(length=64), nullable=False)]
        )
        ends = [_time("revoked_at", True)] if table == "api_tokens" else [_time("expires_at")]
        op.create_table(
            table,
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("user_id", sa.Integer(), nullable=False),
            sa.Column("token_hash", sa.String(length=64), nullable=False),
            *extra,
            _time("created_at"),
            *ends,
            sa.ForeignKeyConstraint(
                ["user_id"], ["users.id"], name=op.f(f"fk_{table}_user_id_users"), ondelete="CASCADE"
            ),
            sa.PrimaryKeyConstraint("id", name=op.f(f"pk_{table}")),
            sa.UniqueConstraint("token_hash", name=op.f(f"uq_{table}_token_hash")),
        )
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.create_index(batch_op.f(f"ix_{table}_user_id"), ["user_id"], unique=False)


def downgrade() -> None:
    op.drop_index(op.f("ix_stars_updated_at"), table_name="stars")
    # SQLite ≥ 3.35 drops a column in place (no copy of the table, so no cascade to the members).
    op.execute(sa.text("ALTER TABLE calibrator_sets DROP COLUMN watched"))
    for table in ("web_sessions", "api_tokens"):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.drop_index(batch_op.f(f"ix_{table}_user_id"))
        op.drop_table(table)
    op.drop_table("users")
    with op.batch_alter_table("job_files", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_job_files_job_id"))
    op.drop_table("job_files")
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_jobs_state"))
    op.drop_table("jobs")
    with op.batch_alter_table("audit_log", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_audit_log_at"))
    op.drop_table("audit_log")
