"""``polstd db``: migrations and backups."""

from __future__ import annotations

from typing import Annotated

import typer

from polstd.errors import InputError
from polstd_cli.support import PolstdGroup, state

app = typer.Typer(
    rich_markup_mode=None,
    cls=PolstdGroup,
    no_args_is_help=True,
    help="Create, migrate and back up the catalog database.",
)


@app.command("upgrade")
def upgrade_command(
    ctx: typer.Context, revision: Annotated[str, typer.Argument(help="target revision")] = "head"
) -> None:
    """Migrate the database up to REVISION (default: head, which includes the built-in data)."""
    from polstd.db import current_revision, make_engine, upgrade

    engine = make_engine(state(ctx).db_url)
    try:
        before = current_revision(engine)
        upgrade(engine, revision)
        typer.echo(
            f"database {engine.url.render_as_string(hide_password=True)}: "
            f"{before or 'empty'} -> {current_revision(engine)}"
        )
    finally:
        engine.dispose()


@app.command("downgrade")
def downgrade_command(
    ctx: typer.Context,
    revision: Annotated[str, typer.Argument(help="target revision, or 'base'")],
    yes: Annotated[bool, typer.Option("--yes", help="drop the tables named, with their rows")] = False,
) -> None:
    """Migrate the database down to REVISION ('base' removes every polstd table). A downgrade that drops
    tables holding rows says which, with their rows, and needs --yes."""
    from polstd.db import current_revision, downgrade, make_engine
    from polstd.db.migrate import downgrade_losses

    engine = make_engine(state(ctx).db_url)
    try:
        before = current_revision(engine)
        losses = downgrade_losses(engine, revision)
        if any(losses.values()) and not yes:
            lost = ", ".join(
                f"{name} ({rows} row{'s' if rows != 1 else ''})" for name, rows in losses.items()
            )
            raise InputError(
                f"downgrading to {revision} drops {lost}; back up first ('polstd db backup') and give --yes",
                field="--yes",
            )
        downgrade(engine, revision)
        typer.echo(
            f"database {engine.url.render_as_string(hide_password=True)}: "
            f"{before or 'empty'} -> {current_revision(engine) or 'base'}"
        )
    finally:
        engine.dispose()


@app.command("current")
def current_command(ctx: typer.Context) -> None:
    """Show the database URL, its revision and the newest revision of this polstd."""
    from polstd.db import current_revision, head_revision, make_engine

    engine = make_engine(state(ctx).db_url)
    try:
        current = current_revision(engine)
        head = head_revision(engine)
        note = "up to date" if current == head else ("empty" if current is None else "upgrade available")
        typer.echo(
            f"{engine.url.render_as_string(hide_password=True)}\nrevision {current or '(none)'} "
            f"(head {head}, {note})"
        )
    finally:
        engine.dispose()


@app.command("backup")
def backup_command(
    ctx: typer.Context, path: Annotated[str, typer.Argument(help="file to write (must not exist)")]
) -> None:
    """Copy a SQLite database to PATH with SQLite's online backup (safe while in use)."""
    from polstd.db import backup_sqlite, make_engine

    engine = make_engine(state(ctx).db_url)
    try:
        written = backup_sqlite(engine, path)
        typer.echo(f"backed up to {written}")
    finally:
        engine.dispose()


@app.command("check")
def check_command(ctx: typer.Context) -> None:
    """Check the whole database for damage (SQLite: integrity_check and foreign_key_check; PostgreSQL: a
    read of every table). Exit 0 when it is whole, 1 with the problems found otherwise."""
    from polstd.db import check_database, make_engine

    engine = make_engine(state(ctx).db_url)
    try:
        problems = check_database(engine)
    finally:
        engine.dispose()
    where = engine.url.render_as_string(hide_password=True)
    if not problems:
        typer.echo(f"{where}: no damage found")
        return
    for problem in problems:
        typer.echo(f"{where}: {problem}", err=True)
    raise typer.Exit(1)
