"""``polstd gaia crossmatch|query|import``."""

from __future__ import annotations

from typing import Annotated

import typer

from polstd.json_text import strict_json
from polstd_cli.support import PolstdGroup, catalog_uow, stage_progress, stdout_console

app = typer.Typer(
    rich_markup_mode=None,
    cls=PolstdGroup,
    no_args_is_help=True,
    help="Gaia DR3 counterparts (G, BP-RP, RUWE, parallax) and neighbours within 12″.",
)
RadiusOption = Annotated[
    str,
    typer.Option(
        help="match radius of precise positions, e.g. 2arcsec (imprecise ones: "
        "3× their precision, at most 60″)"
    ),
]


def _print(report, as_json: bool) -> None:
    if as_json:
        typer.echo(strict_json(report.to_dict()))
        return
    console = stdout_console()
    console.print(
        f"{report.queried:,} stars queried: {report.matched:,} matched, {report.with_neighbours:,} with "
        f"neighbours within 12″"
    )
    for method, count in sorted(report.methods.items()):
        console.print(f"  {count:,} by {method}")
    for note in report.notes:
        console.print(f"not matched: {(note)}")
    for conflict in report.conflicts:
        console.print(f"conflict: {(conflict)}")
    if report.refitted:
        console.print(
            f"refitted {len(report.refitted):,} star(s) whose Teff now comes from Gaia BP-RP: "
            f"{(', '.join(report.refitted[:10]))}{' ...' if len(report.refitted) > 10 else ''}"
        )


@app.command("crossmatch")
def crossmatch_command(
    ctx: typer.Context,
    radius: RadiusOption = "2arcsec",
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Query the Gaia archive (uploaded tables) for the stars without Gaia data."""
    from polstd.services.gaia_crossmatch import crossmatch_online, parse_radius

    with catalog_uow(ctx) as uow:
        with stage_progress(not as_json) as progress:
            report = crossmatch_online(uow, parse_radius(radius), progress=progress)
    _print(report, as_json)


@app.command("query")
def query_command(
    ctx: typer.Context,
    write: Annotated[str, typer.Option("--write", help="FILE.adql to write (and FILE.upload.vot)")],
    radius: RadiusOption = "2arcsec",
) -> None:
    """Write the cross-match ADQL and its upload table, to run on the Gaia archive yourself."""
    from polstd.services.gaia_crossmatch import parse_radius, write_query

    with catalog_uow(ctx) as uow:
        adql, upload, count = write_query(uow, write, parse_radius(radius))
    stdout_console().print(
        f"wrote {adql} and {upload} ({count:,} stars); run the query on the Gaia archive with "
        f"the upload table and import the result with 'polstd gaia import RESULT'"
    )


@app.command("import")
def import_command(
    ctx: typer.Context,
    path: Annotated[str, typer.Argument(metavar="RESULT")],
    radius: RadiusOption = "2arcsec",
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Import the result (VOTable/CSV) of the query written by 'polstd gaia query'."""
    from polstd.services.gaia_crossmatch import import_result, parse_radius

    with catalog_uow(ctx) as uow:
        report = import_result(uow, path, parse_radius(radius))
    _print(report, as_json)
