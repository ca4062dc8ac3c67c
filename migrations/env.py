"""Alembic environment for polstd.

polstd runs Alembic programmatically (``polstd db ...``): the engine arrives
in ``config.attributes["engine"]`` and the models' metadata (used only to
compare them with the migrations, ``alembic check``) in
``config.attributes["target_metadata"]``, so that no migration file imports
live polstd code.  ``render_as_batch`` lets the same revisions alter tables on
SQLite.  Foreign keys stay on during migrations (downgrades rely on their
cascades), so a revision must not make SQLite's batch mode *recreate* a table
that other tables refer to (dropping the old copy would cascade-delete the rows
that refer to it): add and drop columns with plain ``op.add_column`` and
``op.drop_column``, which SQLite ≥ 3.35 does in place.  With ``config.attributes["dry_run"]`` the
migration runs and is rolled back, leaving the tables it would have left in ``tables_after``.
"""

import sqlalchemy as sa
from alembic import context
from sqlalchemy import create_engine

config = context.config
target_metadata = config.attributes.get("target_metadata")
#: The PostgreSQL advisory lock that serializes migrations of one database ("polstd" in ASCII).
MIGRATION_LOCK_KEY = 0x706F6C737464


def compare_type(context, inspected_column, metadata_column, inspected_type, metadata_type):
    """Alembic's type comparison, except that SQLite's VARCHAR lengths are not compared (SQLite ignores them,
    and the revisions widen them on PostgreSQL only)."""
    if (
        context.dialect.name == "sqlite"
        and isinstance(inspected_type, sa.String)
        and isinstance(metadata_type, sa.String)
        and not isinstance(metadata_type, sa.Text)
    ):
        return False
    return None


def run_migrations_online() -> None:
    engine = config.attributes.get("engine")
    if engine is None:
        url = context.get_x_argument(as_dictionary=True).get("url") or config.get_main_option(
            "sqlalchemy.url"
        )
        engine = create_engine(url)
    # One transaction for the whole upgrade (all or nothing: a killed first migration leaves an empty
    # database), taken with the database's write lock so that concurrent first commands run one after the
    # other: the second finds the revision the first committed and has nothing to do.
    with engine.connect() as connection:
        if connection.dialect.name == "sqlite":
            connection.info["polstd_sqlite_begin"] = "BEGIN EXCLUSIVE"
        with connection.begin():
            if connection.dialect.name == "postgresql":
                connection.execute(sa.text("SELECT pg_advisory_xact_lock(:key)"), {"key": MIGRATION_LOCK_KEY})
            context.configure(
                connection=connection,
                target_metadata=target_metadata,
                render_as_batch=True,
                compare_type=compare_type,
                transactional_ddl=True,
            )
            with context.begin_transaction():
                context.run_migrations()
            if config.attributes.get("dry_run"):
                # What the migration would leave, then undone: ``polstd db downgrade`` says what it would drop.
                config.attributes["tables_after"] = set(sa.inspect(connection).get_table_names())
                connection.rollback()


if context.is_offline_mode():
    raise SystemExit("polstd migrations run online only")
run_migrations_online()
