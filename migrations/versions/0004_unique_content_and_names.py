"""One copy of each ingested content; names of sets and selections as long as star names.

* ``source_files.sha256`` becomes unique (no table refers to ``source_files``, so SQLite's batch mode may
  recreate it) (it was unique per source only): the same content under two file
  names, or the same file ingested twice at once, is one ingest — the database enforces it, so a race
  between two ingests is a conflict that polstd reports as "already ingested", never two copies.  A
  database that already holds one content twice is refused with the list of the files (remove one of the
  sources first): no data is deleted by a migration.
* ``calibrator_sets.name`` and ``selections.name`` grow from 64 to 128 characters, the length of every other
  name, so that one name rule holds everywhere and on both backends.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-13
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from alembic.util import CommandError

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

source_files = sa.table(
    "source_files",
    sa.column("id", sa.Integer),
    sa.column("source_id", sa.Integer),
    sa.column("file_name", sa.String),
    sa.column("sha256", sa.String),
)
sources = sa.table("sources", sa.column("id", sa.Integer), sa.column("name", sa.String))


def _refuse_duplicates(connection) -> None:
    repeated = (
        sa.select(source_files.c.sha256)
        .group_by(source_files.c.sha256)
        .having(sa.func.count() > 1)
        .scalar_subquery()
    )
    rows = connection.execute(
        sa.select(source_files.c.sha256, source_files.c.file_name, sources.c.name)
        .join(sources, sources.c.id == source_files.c.source_id)
        .where(source_files.c.sha256.in_(repeated))
        .order_by(source_files.c.sha256, source_files.c.id)
    ).all()
    if rows:
        listed = "; ".join(
            f"{file} (source {source!r}, sha256 {digest[:12]})" for digest, file, source in rows
        )
        raise CommandError(
            f"the database holds the same file content more than once: {listed}. Remove the extra "
            f"sources, then run 'polstd db upgrade' again"
        )


def upgrade() -> None:
    _refuse_duplicates(op.get_bind())
    with op.batch_alter_table("source_files", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_source_files_sha256"))
        batch_op.drop_constraint(batch_op.f("uq_source_files_source_id_sha256"), type_="unique")
        batch_op.create_unique_constraint(batch_op.f("uq_source_files_sha256"), ["sha256"])
    _name_length(64, 128)


def _name_length(old: int, new: int) -> None:
    # PostgreSQL only: SQLite ignores VARCHAR lengths, and batch mode would recreate calibrator_sets, whose
    # DROP cascades to its members (see env.py).
    if op.get_bind().dialect.name != "postgresql":
        return
    for table in ("calibrator_sets", "selections"):
        op.alter_column(
            table,
            "name",
            existing_type=sa.String(length=old),
            type_=sa.String(length=new),
            existing_nullable=False,
        )


def downgrade() -> None:
    _name_length(128, 64)
    with op.batch_alter_table("source_files", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("uq_source_files_sha256"), type_="unique")
        batch_op.create_unique_constraint(
            batch_op.f("uq_source_files_source_id_sha256"), ["source_id", "sha256"]
        )
        batch_op.create_index(batch_op.f("ix_source_files_sha256"), ["sha256"], unique=False)
