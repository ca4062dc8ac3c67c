"""Alembic migrations, found in the installed ``polstd_migrations`` package.

Alembic is imported only to migrate: checking that a database is current
reads its ``alembic_version`` row and the revision ids of the shipped
migration files (a test checks that this head is Alembic's), so a command on
a ready database does not pay for Alembic's start-up.
"""

from __future__ import annotations

import re
import sys
from importlib.resources import files

from sqlalchemy import Engine, inspect, text

from polstd.errors import DatabaseStateError, InputError

_REVISION = re.compile(r"""^revision(?:: str)? = ["']([^"']+)["']""", re.MULTILINE)
_DOWN_REVISION = re.compile(r"""^down_revision(?:: [^=]+)? = (?:["']([^"']+)["']|None)""", re.MULTILINE)


def alembic_config(engine: Engine):
    """An Alembic Config that runs on ``engine``'s connection, without alembic.ini."""
    from alembic.config import Config

    from polstd.db.models import Base

    # stdout at call time: Config's default is the sys.stdout of whenever alembic was first imported.
    config = Config(stdout=sys.stdout)
    config.set_main_option("script_location", str(files("polstd_migrations")))
    config.attributes["engine"] = engine
    config.attributes["target_metadata"] = Base.metadata
    return config


def shipped_revisions() -> tuple[set[str], set[str]]:
    """The revisions shipped with this polstd, and those another migration revises."""
    revisions, revised = set(), set()
    for path in files("polstd_migrations").joinpath("versions").iterdir():
        if not path.name.endswith(".py") or path.name.startswith("_"):
            continue
        source = path.read_text(encoding="utf-8")
        if (revision := _REVISION.search(source)) is not None:
            revisions.add(revision.group(1))
            down = _DOWN_REVISION.search(source)
            if down is not None and down.group(1):
                revised.add(down.group(1))
    return revisions, revised


def shipped_head() -> str:
    """The newest revision shipped with this polstd: the one no other migration revises."""
    revisions, revised = shipped_revisions()
    heads = revisions - revised
    if len(heads) != 1:
        raise DatabaseStateError(f"the shipped migrations have {len(heads)} heads: {sorted(heads)}")
    return heads.pop()


def head_revision(engine: Engine | None = None) -> str:
    """The newest revision shipped with this polstd (``engine`` is not needed; kept for callers)."""
    return shipped_head()


def current_revision(engine: Engine) -> str | None:
    """The database's revision, None for an empty (never migrated) database."""
    with engine.connect() as connection:
        if not inspect(connection).has_table("alembic_version"):
            return None
        return connection.execute(text("SELECT version_num FROM alembic_version")).scalar_one_or_none()


def refuse_newer(engine: Engine, current: str | None) -> None:
    """Refuse a database whose revision this polstd does not ship: a newer polstd made it."""
    if current is not None and current not in shipped_revisions()[0]:
        raise DatabaseStateError(
            f"the database was made by a newer polstd (revision {current}, this one knows up to "
            f"{shipped_head()}): upgrade polstd (pip install -U polstd), or use another --db"
        )


def _run(name: str, engine: Engine, *args) -> None:
    from alembic import command
    from alembic.util.exc import CommandError

    refuse_newer(engine, current_revision(engine))
    try:
        getattr(command, name)(alembic_config(engine), *args)
    except CommandError as exc:
        raise InputError(str(exc), field="revision") from None


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Migrate up to ``revision`` (default head)."""
    _run("upgrade", engine, revision)


def downgrade(engine: Engine, revision: str) -> None:
    """Migrate down to ``revision`` (``base`` removes every table)."""
    _run("downgrade", engine, revision)


def downgrade_losses(engine: Engine, revision: str) -> dict[str, int]:
    """The tables that migrating down to ``revision`` would drop, with their rows now: the downgrade is run
    in a transaction and rolled back (DDL is transactional on SQLite and PostgreSQL).

    Parameters
    ----------
    engine
        The database.
    revision
        The target revision, or ``base``.

    Returns
    -------
    dict of str to int
        Table name → its number of rows, for every table the downgrade drops.
    """
    from alembic import command
    from alembic.util.exc import CommandError

    refuse_newer(engine, current_revision(engine))
    with engine.connect() as connection:
        before = set(inspect(connection).get_table_names())
    config = alembic_config(engine)
    config.attributes["dry_run"] = True
    try:
        command.downgrade(config, revision)
    except CommandError as exc:
        raise InputError(str(exc), field="revision") from None
    dropped = sorted(before - config.attributes.get("tables_after", before) - {"alembic_version"})
    with engine.connect() as connection:
        return {
            name: int(connection.execute(text(f'SELECT count(*) FROM "{name}"')).scalar_one())
            for name in dropped
        }


def check(engine: Engine) -> None:
    """Raise when the models and the migrations differ (``alembic check``)."""
    from alembic import command

    command.check(alembic_config(engine))


def ensure_ready(engine: Engine) -> bool:
    """Make a database usable: migrate a new one to head; refuse an outdated one.

    Returns True when the database was new and has just been created.  The
    built-in data come with the migrations, so they are loaded exactly once.
    """
    current = current_revision(engine)
    head = shipped_head()
    if current == head:
        return False
    if current is None:
        tables = set(inspect(engine).get_table_names()) - {"alembic_version"}
        if tables:
            raise DatabaseStateError(
                f"the database has tables ({', '.join(sorted(tables)[:5])}...) but no polstd revision; "
                f"refusing to touch it"
            )
        upgrade(engine, "head")
        return True
    refuse_newer(engine, current)
    raise DatabaseStateError(
        f"the database is at revision {current}, this polstd needs {head}: "
        f"run 'polstd db upgrade' (after 'polstd db backup FILE')"
    )
