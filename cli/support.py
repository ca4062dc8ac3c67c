"""Command-line plumbing: one-line user errors, the shared state, consoles, sessions."""

from __future__ import annotations

import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Annotated, Any, ClassVar

import typer
from rich.console import Console
from typer.core import TyperGroup

from polstd.errors import InputError, PolstdError

if TYPE_CHECKING:
    from polstd.db import UnitOfWork

USER_ERROR_EXIT = 1

#: Library parameter names (as in polstd's errors) and the flags that set them.
#: The help of --detector-response (budget, plan, suggest).
DETECTOR_RESPONSE_HELP = (
    "the calibrators' detector response (flat field, CTI): shared at each roll (the paper's common region) | "
    "per-visit (drawn for each calibrator's visit) | window:DAYS (shared by visits within DAYS of each other; "
    "budgets and plans)"
)

PARAMETER_FLAGS = {
    "n": "-n",
    "flat_pct": "--flat",
    "cti_pct": "--cti",
    "noise_target_pct": "--noise-target",
    "noise_cal_pct": "--noise-cal",
    "target_p_pct": "--target-p",
    "target_pa_deg": "--target-pa",
    "rolls_deg": "--roll-offsets",
    "roll_offsets_deg": "--roll-offsets",
    "member_rolls_deg": "--member-rolls",
    "member_dates": "--dates",
    "mueller": "--mueller",
    "band": "--band",
    "f_enc": "--f-enc",
    "noise_pct": "--noise",
    "exposure_s": "--exposure-s",
    "vmag": "--vmag",
    "nd": "--nd",
    "frames": "--frames",
    "frame_time_s": "--frame-time",
    "em_gain": "--em-gain",
    "throughput_scale": "--throughput-scale",
    "snr": "--snr",
    "goal_pp": "--goal-pp",
    "days": "--days",
    "time_budget_h": "--time-budget-h",
    "visit_s": "--visit-overhead-s",
    "roll_change_s": "--roll-change-s",
    "snr_cal": "--snr-cal",
    "snr_target": "--snr-target",
    "nominal_roll_deg": "--nominal-roll",
    "axis_offset_deg": "--axis-offset",
    "k_mode": "--k",
    "start": "--start",
    "end": "--end",
    "scenario": "--scenario",
    "radius_arcsec": "--radius",
    "realizations": "-n",
    "objective": "--objective",
    "set_name": "SET",
    "reconstruction": "--reconstruction",
    "workers": "--workers",
    "scheduler": "--scheduler",
    "processes": "--processes",
    "max_realizations": "--max-realizations",
    "detector_response": "--detector-response",
    "weak_draw": "--weak-draw",
    "geometry": "--geometry",
    "max_target_points": "--max-target-points",
    "max_queued_jobs": "--max-queued-jobs",
    "port": "--port",
    "host": "--host",
    "request_threads": "--request-threads",
    "job_niceness": "--job-niceness",
    "plan": "--plan",
    "sign": "--sign",
    "screen_realizations": "--screen-n",
    "seed": "--seed",
    "top": "--top",
    "confirm": "--confirm",
    "observatory": "--observatory",
    "night": "--night",
    "constants_version": "--constants",
    "p_unit": "--p-unit",
    "sample": "--sample",
    "pol_class": "--class",
    "fmt": "--format",
    "polarized": "--polarized",
    "weak": "--weak",
    "force": "--force",
    "save": "--save",
    "db_url": "--db",
    "map": "--map",
    "max_triplets": "--max-triplets",
    "per_pair": "--per-pair",
    "selection": "--select",
    "values": "--values",
    "allow_uncalibrated": "--allow-uncalibrated",
    "set_names": "--set",
    "run_ids": "RUN",
}


def user_error_message(exc: PolstdError) -> str:
    """The one line shown for a user error, with library parameters named by their flags."""
    if isinstance(exc, InputError):
        return exc.render(PARAMETER_FLAGS)
    return str(exc)


def _is_usage_error(exc: BaseException) -> bool:
    # Typer's bundled Click exceptions, recognized by their interface.
    return hasattr(exc, "format_message") and hasattr(exc, "exit_code")


class PolstdGroup(TyperGroup):
    """A Typer group whose errors are one line on stderr with a non-zero exit, never a traceback.

    :class:`~polstd.errors.PolstdError` (user errors raised by polstd) exit
    with status 1; command-line usage errors with Click's status 2.
    """

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        try:
            code = super().main(
                args=args,
                prog_name=prog_name,
                complete_var=complete_var,
                standalone_mode=False,
                windows_expand_args=windows_expand_args,
                **extra,
            )
            code = code if isinstance(code, int) else 0
        except PolstdError as exc:
            typer.echo(f"error: {user_error_message(exc)}", err=True)
            code = USER_ERROR_EXIT
        except Exception as exc:
            if not _is_usage_error(exc):
                raise
            usage: Any = exc  # a Click usage error (Typer bundles Click: its classes are not imported here)
            if type(exc).__name__ == "NoArgsIsHelpError":
                usage.show()
            else:
                typer.echo(f"error: {usage.format_message()}", err=True)
            code = usage.exit_code
        if standalone_mode:
            sys.exit(code)
        return code


@dataclass(frozen=True)
class LazyCommand:
    """A command or sub-app of the root group, by module and attribute (imported when first needed).

    ``also``: modules that register commands on the sub-app when imported; ``command_class``: the name, in the
    same module, of the command's Click class."""

    module: str
    attribute: str
    also: tuple[str, ...] = ()
    command_class: str | None = None

    def build(self, name: str) -> Any:
        """The Click command Typer makes of it, named ``name``."""
        from importlib import import_module

        module = import_module(self.module)
        for other in self.also:
            import_module(other)
        target = getattr(module, self.attribute)
        # Converted through a one-command Typer app with the root's settings (public API only); the callback
        # keeps it a group, so that the command is found under its name.
        holder = typer.Typer(rich_markup_mode=None, add_completion=False, pretty_exceptions_enable=False)
        holder.callback()(lambda: None)
        if isinstance(target, typer.Typer):
            holder.add_typer(target, name=name)
        else:
            cls = getattr(module, self.command_class) if self.command_class else None
            holder.command(name, cls=cls)(target)
        return typer.main.get_command(holder).commands[name]  # type: ignore[attr-defined]


class LazyCommandGroup(PolstdGroup):
    """The root group: its commands are :class:`LazyCommand` entries, built when one is run or listed."""

    lazy_commands: ClassVar[Mapping[str, LazyCommand]] = MappingProxyType({})

    def list_commands(self, ctx) -> list[str]:
        return [
            *self.lazy_commands,
            *(name for name in super().list_commands(ctx) if name not in self.lazy_commands),
        ]

    def get_command(self, ctx, cmd_name: str):
        if cmd_name not in self.commands and cmd_name in self.lazy_commands:
            self.commands[cmd_name] = self.lazy_commands[cmd_name].build(cmd_name)
        return super().get_command(ctx, cmd_name)


class DefaultCommandGroup(PolstdGroup):
    """A group that runs its ``run`` command when the first word is not a sub-command.

    ``polstd budget fpm --band 1`` is ``polstd budget run fpm --band 1`` (and so is
    ``polstd resolve --all``: the group itself has no option but ``--help``),
    while ``polstd budget list`` and ``polstd budget show 3`` stay commands.
    """

    default_command = "run"

    def format_help(self, ctx, formatter) -> None:
        """The group's help, then its main command's options (``polstd budget --help`` showed none)."""
        super().format_help(ctx, formatter)
        command = self.commands.get(self.default_command)
        if command is None:
            return
        formatter.write_paragraph()
        formatter.write_text(
            f"{ctx.command_path} ARGS... is '{ctx.command_path} {self.default_command} ARGS...', whose options are:"
        )
        command.format_options(type(ctx)(command, info_name=self.default_command, parent=ctx), formatter)

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] != "--help":
            args = [self.default_command, *args]
        return super().parse_args(ctx, args)


@dataclass
class State:
    """Options of the root command, shared with every sub-command through ``ctx.obj``."""

    db_url: str | None = None


def state(ctx: typer.Context) -> State:
    """The root command's state (a default one when a sub-app runs on its own in tests)."""
    root = ctx.find_root()
    if not isinstance(root.obj, State):
        root.obj = State()
    return root.obj


def say_waiting(message: str) -> None:
    """Tell the user (stderr) that the command waits for another writer."""
    stderr_console().print(message)


def say_created(url: str | None) -> None:
    """Tell the user (stderr) that a database they named did not exist and was created, empty but for the
    built-in data (a mistyped path would otherwise go unnoticed)."""
    from polstd.db.engine import is_explicit, resolve_database_url

    if is_explicit(url):
        shown = resolve_database_url(url).removeprefix("sqlite:///").split("@")[-1]
        typer.echo(f"created a new catalog at {shown} (the built-in standards only)", err=True)


@contextmanager
def api_catalog(ctx: typer.Context):
    """The Python API's :class:`~polstd.api.catalog.Catalog` on the command's database (closed afterwards)."""
    from polstd.api.catalog import Catalog

    catalog = Catalog(state(ctx).db_url, on_wait=say_waiting)
    if catalog.created:
        say_created(state(ctx).db_url)
    try:
        yield catalog
    finally:
        catalog.close()


@contextmanager
def catalog_uow(ctx: typer.Context) -> Iterator[UnitOfWork]:
    """A unit of work on the ready catalog database (the use case opens its transactions)."""
    from polstd.db import UnitOfWork
    from polstd.services.database import open_catalog

    engine, created = open_catalog(state(ctx).db_url)
    if created:
        say_created(state(ctx).db_url)
    try:
        yield UnitOfWork(engine, on_wait=say_waiting)
    finally:
        engine.dispose()


def stdout_console() -> Console:
    """Console for results (stdout); 120 columns when stdout is not a terminal (files, pipes)."""
    # markup=False: names, files and messages are data — a star called "Evil[/bold]" or "[link=...]" is printed
    # as typed, never interpreted.  Styles are given as rich Text, not as markup in strings.
    return Console(highlight=False, markup=False, emoji=False, width=None if sys.stdout.isatty() else 120)


#: The formats of every listing: a rich table on the terminal, CSV or ECSV on stdout (typed, with units), or the
#: command's JSON object.
LISTING_FORMATS = ("table", "csv", "ecsv", "json")
FormatOption = Annotated[
    str | None, typer.Option("--format", help="table | csv | ecsv | json [table; --json is --format json]")
]


def listing_format(fmt: str | None, as_json: bool = False) -> str:
    """The listing format from ``--format`` and ``--json`` (which is ``--format json``)."""
    chosen = "json" if as_json and fmt is None else (fmt or "table").lower()
    if chosen not in LISTING_FORMATS:
        raise InputError(f"--format must be one of {', '.join(LISTING_FORMATS)}, got {fmt!r}")
    if as_json and chosen != "json":
        raise InputError(f"--json and --format {chosen} disagree: give one")
    return chosen


def write_listing(rows: list[dict[str, Any]], columns: dict[str, tuple[str, Any]], fmt: str) -> None:
    """Rows as CSV or ECSV on stdout: typed columns with units (:func:`polstd.io.tables.typed_table`)."""
    from astropy.time import Time

    from polstd.io.tables import typed_table

    table = typed_table(rows, columns, qtable=False)
    if fmt == "csv":  # CSV has no column metadata: times are written as ISO UTC with the "Z" that says so
        for name in table.colnames:
            if isinstance(table[name], Time):
                table[name] = [t.utc.isot + "Z" for t in table[name]]
    table.write(sys.stdout, format="ascii.csv" if fmt == "csv" else "ascii.ecsv")


@contextmanager
def stage_progress(enabled: bool = True):
    """A progress callback ``(stage, done, total)`` drawing a bar per stage on stderr when stderr is a terminal
    (None otherwise, or when ``enabled`` is False: no bar in files, pipes or JSON runs)."""
    if not (enabled and sys.stderr.isatty()):
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    tasks: dict[str, Any] = {}
    with Progress(
        TextColumn("{task.description}", markup=False),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=stderr_console(),
        transient=True,
    ) as bar:

        def advance(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done, total=total)

        yield advance


def stderr_console() -> Console:
    """Console for progress and warnings (stderr)."""
    return Console(stderr=True, highlight=False, markup=False, emoji=False)


WorkersOption = Annotated[
    int | None,
    typer.Option(help="run on a local Dask cluster of N worker processes (the same numbers as in process)"),
]
SchedulerOption = Annotated[
    str | None, typer.Option(help="run on an existing Dask cluster: its scheduler address (tcp://HOST:PORT)")
]


@contextmanager
def execution(workers: int | None, scheduler: str | None):
    """The executor of ``--workers`` / ``--scheduler`` (in process without them), closed afterwards; says
    on stderr where the work runs when it is a cluster."""
    from polstd.execution import executor_for

    with executor_for(workers, scheduler) as executor:
        if workers is not None or scheduler is not None:
            stderr_console().print(f"running on {executor.describe()}")
        yield executor
