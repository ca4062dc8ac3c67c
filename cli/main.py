"""The ``polstd`` command."""

from __future__ import annotations

from typing import Annotated

import typer

from polstd.execution import keep_freed_memory
from polstd_cli import (
    budget,
    catalogs,
    db,
    export,
    fitting,
    gaia,
    honir,
    plans,
    resolve,
    select,
    service,
    sets,
    visibility,
)
from polstd_cli.support import PolstdGroup, State

app = typer.Typer(
    cls=PolstdGroup,
    rich_markup_mode=None,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    help="polstd: polarimetric standard stars and the Mueller-matrix calibration budget of the Roman CGI.",
)


def _print_version(value: bool) -> None:
    if value:
        from polstd import __version__

        typer.echo(f"polstd {__version__}")
        raise typer.Exit()


@app.callback()
def root(
    ctx: typer.Context,
    db_url: Annotated[
        str | None,
        typer.Option(
            "--db",
            envvar="POLSTD_DB",
            show_envvar=True,
            help="SQLAlchemy database URL [default: a SQLite file in the user data directory]",
        ),
    ] = None,
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_print_version,
            is_eager=True,
            help="print polstd's version (with the git commit) and exit",
        ),
    ] = False,
) -> None:
    """Options shared by every command."""
    ctx.obj = State(db_url=db_url)


app.add_typer(db.app, name="db")
app.add_typer(budget.app, name="budget")
del catalogs  # registers 'ingest catalog' on the ingest sub-app
app.add_typer(fitting.ingest_app, name="ingest")
app.command("sets")(sets.sets_command)
app.add_typer(sets.set_app, name="set")
app.add_typer(export.app, name="export")
app.command("fit")(fitting.fit_command)
app.command("star")(fitting.star_command)
app.add_typer(honir.honir_app, name="honir")
app.command("nights")(honir.nights_command)
app.command("select", cls=select.CutsHelpCommand)(select.select_command)
app.add_typer(gaia.app, name="gaia")
app.add_typer(resolve.app, name="resolve")
app.command("visibility")(visibility.visibility_command)
app.command("roll")(visibility.roll_command)
del plans  # registers 'plan SET' on the plan sub-app
app.add_typer(visibility.plan_app, name="plan")
app.add_typer(honir.night_app, name="night")
app.command("serve")(service.serve_command)
app.add_typer(service.user_app, name="user")
app.add_typer(service.token_app, name="token")


def main() -> None:
    """Console-script entry point."""
    keep_freed_memory()
    app(prog_name="polstd")


if __name__ == "__main__":
    main()
