"""The ``polstd`` command."""

from __future__ import annotations

from typing import Annotated

import typer

from polstd_cli.support import LazyCommand, LazyCommandGroup, State

#: Every command and sub-app, in the order ``polstd --help`` lists them: the module that defines it is imported
#: only when the command runs (or when the whole list is shown), so ``polstd sets`` does not load the budget,
#: the catalogs or the web service.
COMMANDS = {
    "db": LazyCommand("polstd_cli.db", "app"),
    "budget": LazyCommand("polstd_cli.budget", "app"),
    # 'ingest catalog' and 'ingest honir' are registered on the ingest sub-app by their modules.
    "ingest": LazyCommand(
        "polstd_cli.fitting", "ingest_app", also=("polstd_cli.catalogs", "polstd_cli.honir")
    ),
    "sets": LazyCommand("polstd_cli.sets", "sets_command"),
    "set": LazyCommand("polstd_cli.sets", "set_app"),
    "export": LazyCommand("polstd_cli.export", "app"),
    "fit": LazyCommand("polstd_cli.fitting", "fit_command"),
    "star": LazyCommand("polstd_cli.fitting", "star_command"),
    "honir": LazyCommand("polstd_cli.honir", "honir_app"),
    "nights": LazyCommand("polstd_cli.honir", "nights_command"),
    "select": LazyCommand("polstd_cli.select", "select_command", command_class="CutsHelpCommand"),
    "gaia": LazyCommand("polstd_cli.gaia", "app"),
    "resolve": LazyCommand("polstd_cli.resolve", "app"),
    "visibility": LazyCommand("polstd_cli.visibility", "visibility_command"),
    "etc": LazyCommand("polstd_cli.exposure", "etc_command"),
    "roll": LazyCommand("polstd_cli.visibility", "roll_command"),
    # 'plan SET' is registered on the plan sub-app by polstd_cli.plans.
    "plan": LazyCommand("polstd_cli.visibility", "plan_app", also=("polstd_cli.plans",)),
    "night": LazyCommand("polstd_cli.honir", "night_app"),
    "serve": LazyCommand("polstd_cli.service", "serve_command"),
    "user": LazyCommand("polstd_cli.service", "user_app"),
    "token": LazyCommand("polstd_cli.service", "token_app"),
}


class RootGroup(LazyCommandGroup):
    lazy_commands = COMMANDS


app = typer.Typer(
    cls=RootGroup,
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


def main() -> None:
    """Console-script entry point."""
    from polstd.execution import keep_freed_memory

    keep_freed_memory()
    app(prog_name="polstd")


if __name__ == "__main__":
    main()
