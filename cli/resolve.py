"""``polstd resolve NAME...`` and ``polstd resolve import RESULT``: names through SIMBAD."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from polstd.errors import PolstdError
from polstd.json_text import strict_json
from polstd_cli.support import DefaultCommandGroup, catalog_uow, stdout_console

app = typer.Typer(
    rich_markup_mode=None,
    cls=DefaultCommandGroup,
    no_args_is_help=True,
    help="Resolve names through SIMBAD (identifiers, position, proper motion, V, spectral and object "
    "type), cached in the catalog.\n\n"
    "polstd resolve [--all] [--refresh] [--write FILE.adql] [--json] NAME...\n\n"
    "'polstd resolve import RESULT' reads the result of a query written with --write.",
)
JsonOption = Annotated[bool, typer.Option("--json", help="print JSON only")]


def _fmt(value, digits: int = 2) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def render_resolution(report) -> None:
    """The names resolved, what changed in the catalog, and every problem."""
    console = stdout_console()
    table = Table(
        title=f"{report.asked:,} name(s): {report.from_cache:,} from the cache, {report.queried:,} asked "
        f"of SIMBAD"
    )
    for column in ("name", "star", "SIMBAD main id", "V", "sp. type", "object type", "identifiers"):
        table.add_column(column)
    for entry in report.names[:200]:
        obj = entry.simbad
        table.add_row(
            (entry.name),
            (entry.star or "(not in the catalog)"),
            (obj.main_id or "not found"),
            _fmt(obj.v_mag),
            (obj.spectral_type or ""),
            (obj.object_type or ""),
            str(len(obj.identifiers)) if obj.found else "",
        )
    console.print(table)
    if len(report.names) > 200:
        console.print(f"... and {len(report.names) - 200:,} more names (--json lists all)")
    console.print(
        f"{len(report.stars_updated):,} star(s) updated: {report.identifiers_added:,} identifier(s) added, "
        f"{report.positions_adopted:,} SIMBAD position(s) adopted"
    )
    if report.not_found:
        console.print(f"not found in SIMBAD: {(', '.join(report.not_found))}")
    for problem in report.problems:
        console.print(f"problem: {(problem)}")
    if report.refitted:
        console.print(
            f"refitted {len(report.refitted):,} star(s) whose Teff source or object type changed: "
            f"{(', '.join(report.refitted[:10]))}{' ...' if len(report.refitted) > 10 else ''}"
        )


@app.command("run", hidden=True)
def resolve_command(
    ctx: typer.Context,
    names: Annotated[
        list[str] | None,
        typer.Argument(metavar="NAME...", help="names to resolve (catalog stars: all their identifiers)"),
    ] = None,
    all_stars: Annotated[bool, typer.Option("--all", help="every star of the catalog")] = False,
    refresh: Annotated[bool, typer.Option("--refresh", help="ask SIMBAD again, ignoring the cache")] = False,
    write: Annotated[
        str | None,
        typer.Option(
            "--write", metavar="FILE.adql", help="write the query (and FILE.upload.vot) instead of running it"
        ),
    ] = None,
    as_json: JsonOption = False,
) -> None:
    """Resolve NAME... (or --all) through SIMBAD's TAP service, in batches, from the cache where possible."""
    from polstd.services.name_resolution import resolve_names, write_query

    with catalog_uow(ctx) as uow:
        if write is not None:
            adql, upload, count = write_query(uow, write, names or [], all_stars=all_stars, refresh=refresh)
            stdout_console().print(
                f"wrote {adql} and {upload} ({count:,} names); run the query on SIMBAD's TAP "
                f"service with the upload table and import the result with 'polstd resolve "
                f"import RESULT'"
            )
            return
        report = resolve_names(uow, names or [], all_stars=all_stars, refresh=refresh)
    if as_json:
        typer.echo(strict_json(report.to_dict()))
        return
    render_resolution(report)


@app.command("import")
def import_command(
    ctx: typer.Context, path: Annotated[str, typer.Argument(metavar="RESULT")], as_json: JsonOption = False
) -> None:
    """Import the result (VOTable/CSV) of the query written by 'polstd resolve --write'."""
    from polstd.services.name_resolution import import_result

    with catalog_uow(ctx) as uow:
        report = import_result(uow, path)
    if as_json:
        typer.echo(strict_json(report.to_dict()))
        return
    render_resolution(report)


def resolve_ingested(ctx: typer.Context, refits):
    """``--resolve`` on an ingest: resolve the stars it touched (the ingest itself is already committed)."""
    from polstd.services.name_resolution import resolve_names

    names = sorted({r.star for r in refits})
    if not names:
        return None
    try:
        with catalog_uow(ctx) as uow:
            return resolve_names(uow, names)
    except PolstdError as exc:
        raise type(exc)(
            f"{exc} (the ingest itself was committed; resolve its stars later with 'polstd resolve')"
        ) from None


ResolveOption = Annotated[
    bool,
    typer.Option("--resolve", help="then resolve the stars touched through SIMBAD (see 'polstd resolve')"),
]


def finish_ingest(ctx: typer.Context, report, *, resolve: bool, as_json: bool, render) -> None:
    """Print an ingest's report (``render`` for the terminal) and, with ``--resolve``, resolve its stars: in
    JSON the resolution is the report's ``"resolve"`` member, on the terminal it follows the report."""
    wanted = resolve and not report.already_ingested
    if as_json:
        out = report.to_dict()
        if wanted:
            resolution = resolve_ingested(ctx, report.refits)
            out["resolve"] = None if resolution is None else resolution.to_dict()
        typer.echo(strict_json(out))
        return
    render(report)
    if wanted and (resolution := resolve_ingested(ctx, report.refits)) is not None:
        render_resolution(resolution)
