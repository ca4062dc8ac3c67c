"""``polstd ingest honir``, ``polstd honir constants``, ``polstd nights`` and ``polstd night show``."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from polstd.json_text import strict_json
from polstd_cli.fitting import JsonOption, KOption, SpectraOption, ingest_app
from polstd_cli.resolve import ResolveOption, finish_ingest
from polstd_cli.support import (
    FormatOption,
    PolstdGroup,
    catalog_uow,
    listing_format,
    stage_progress,
    stdout_console,
    write_listing,
)

honir_app = typer.Typer(
    rich_markup_mode=None, cls=PolstdGroup, no_args_is_help=True, help="HONIR instrument constants."
)
constants_app = typer.Typer(
    rich_markup_mode=None,
    cls=PolstdGroup,
    no_args_is_help=True,
    help="Versioned HONIR calibration constants (efficiency, instrumental q/u, PA zero).",
)
honir_app.add_typer(constants_app, name="constants")
night_app = typer.Typer(
    rich_markup_mode=None, cls=PolstdGroup, no_args_is_help=True, help="Ingested observing nights."
)


@ingest_app.command("honir")
def ingest_honir_command(
    ctx: typer.Context,
    path: Annotated[str, typer.Argument(metavar="FILE|DIR", help="a night's photometry or reduced q/u")],
    create_unknown: Annotated[
        bool, typer.Option(help="create stars for unknown objects (needs ra/dec)")
    ] = False,
    replace: Annotated[bool, typer.Option(help="replace this night's measurements")] = False,
    constants: Annotated[str | None, typer.Option(help="constants version [newest]")] = None,
    k_mode: KOption = "1.15",
    spectra: SpectraOption = None,
    resolve: ResolveOption = False,
    as_json: JsonOption = False,
) -> None:
    """Ingest a HONIR night and refit its stars."""
    from polstd.polarimetry.star_fits import FitSettings
    from polstd.services.night_ingest import ingest_night

    with catalog_uow(ctx) as uow, stage_progress(not as_json) as progress:
        report = ingest_night(
            uow,
            path,
            create_unknown=create_unknown,
            replace=replace,
            constants_version=constants,
            settings=FitSettings(k_mode, spectra),
            progress=progress,
        )
    finish_ingest(ctx, report, resolve=resolve, as_json=as_json, render=_render_night_ingest)


def _render_night_ingest(report) -> None:
    from polstd_cli.render import render_refits

    console = stdout_console()
    if report.already_ingested:
        console.print(
            f"night {report.night} was already ingested from these files; nothing changed "
            f"(--replace to redo it)"
        )
        return
    console.print(
        f"{'replaced' if report.replaced else 'ingested'} {report.source}: {report.sets} sets from "
        f"{len(report.files)} file(s); {len(report.new_stars)} new star(s)"
    )
    console.print(report.constants_note)
    table = Table(
        title="Combined sets (percent, degrees)",
        caption="error: the larger of the propagated error and the standard error of the sets' scatter; "
        "p_MAS: debiased (Plaszczynski et al. 2014); outlier: > 3σ from the other sets (kept, "
        "flagged)",
    )
    for column in ("star", "band", "sets", "q", "u", "p", "p_MAS", "θ", "error", "outlier sets"):
        table.add_column(column)
    for c in report.combined:
        table.add_row(
            c.star,
            c.band,
            str(c.n_sets),
            f"{c.q:.3f}±{c.q_err:.3f}",
            f"{c.u:.3f}±{c.u_err:.3f}",
            f"{c.p:.3f}",
            f"{c.p_debiased:.3f}",
            f"{c.pa:.1f}±{c.pa_err:.1f}",
            c.error_from,
            ", ".join(map(str, c.outlier_sets)) or "—",
        )
    console.print(table)
    render_refits(report.refits)


@constants_app.command("show")
def constants_show(ctx: typer.Context, as_json: JsonOption = False) -> None:
    """Show every HONIR constants version."""
    from polstd.services.night_listing import list_constants

    with catalog_uow(ctx) as uow:
        rows = list_constants(uow)
    if as_json:
        typer.echo(strict_json(rows))
        return
    if not rows:
        stdout_console().print("no HONIR constants: ingests use the identity")
        return
    table = Table(title="HONIR constants")
    for column in (
        "version",
        "band",
        "efficiency",
        "q_inst [%]",
        "u_inst [%]",
        "PA zero [°]",
        "note",
        "entered",
    ):
        table.add_column(column)
    for r in rows:
        table.add_row(
            r["version"],
            r["band"],
            f"{r['efficiency']:.4f}",
            f"{r['q_inst']:.4f}",
            f"{r['u_inst']:.4f}",
            f"{r['pa_zero_deg']:.2f}",
            r["note"] or "",
            r["created_at"],
        )
    stdout_console().print(table)


@constants_app.command("set")
def constants_set(
    ctx: typer.Context,
    version: Annotated[str, typer.Option(help="version name")],
    band: Annotated[str, typer.Option(help="V, R or I")],
    efficiency: Annotated[float, typer.Option(help="polarization efficiency (fraction)")],
    q_inst: Annotated[float, typer.Option(help="instrumental q, %")] = 0.0,
    u_inst: Annotated[float, typer.Option(help="instrumental u, %")] = 0.0,
    pa_zero: Annotated[float, typer.Option(help="PA zero point, deg")] = 0.0,
    note: Annotated[str | None, typer.Option(help="free text")] = None,
) -> None:
    """Enter one band of a constants version."""
    from polstd.services.night_ingest import set_constants

    with catalog_uow(ctx) as uow:
        set_constants(
            uow,
            version,
            band,
            efficiency=efficiency,
            q_inst=q_inst,
            u_inst=u_inst,
            pa_zero_deg=pa_zero,
            note=note,
        )
    stdout_console().print(f"constants {version} band {band.upper()} stored")


@constants_app.command("import")
def constants_import(ctx: typer.Context, path: Annotated[str, typer.Argument(metavar="FILE")]) -> None:
    """Import constants from CSV/ECSV (version, band, efficiency, q_inst, u_inst, pa_zero_deg[, note])."""
    from polstd.services.night_ingest import import_constants

    with catalog_uow(ctx) as uow:
        count = import_constants(uow, path)
    stdout_console().print(f"{count} constants row(s) imported from {path}")


NIGHT_COLUMNS = {
    "night": ("text", None),
    "source": ("text", None),
    "stars": ("int", None),
    "sets": ("int", None),
    "constants_version": ("text", None),
    "ingested_at": ("time", None),
}


def nights_command(ctx: typer.Context, as_json: JsonOption = False, fmt: FormatOption = None) -> None:
    """List the ingested observing nights."""
    from polstd.services.night_listing import list_nights

    chosen = listing_format(fmt, as_json)
    with catalog_uow(ctx) as uow:
        rows = list_nights(uow)
    if chosen == "json":
        typer.echo(strict_json(rows))
        return
    if chosen in ("csv", "ecsv"):
        write_listing(rows, NIGHT_COLUMNS, chosen)
        return
    table = Table(title="Observing nights")
    for column in ("night", "source", "stars", "sets", "constants", "files", "ingested (UTC)"):
        table.add_column(column)
    for r in rows:
        table.add_row(
            r["night"],
            r["source"],
            str(r["stars"]),
            str(r["sets"]),
            r["constants_version"] or "",
            ", ".join(r["files"]),
            r["ingested_at"],
        )
    stdout_console().print(table)


@night_app.command("show")
def night_show(
    ctx: typer.Context,
    night: Annotated[str, typer.Argument(metavar="NIGHT", help="YYYY-MM-DD or id")],
    as_json: JsonOption = False,
) -> None:
    """Show one night: provenance and every set and combined value."""
    from polstd.services.night_listing import night_details

    with catalog_uow(ctx) as uow:
        details = night_details(uow, night)
    if as_json:
        typer.echo(strict_json(details))
        return
    console = stdout_console()
    console.print(
        f"{details['source']} — {details['instrument']} on the {details['telescope']}, {details['site']}; "
        f"constants {details['constants_version']}; ingested {details['ingested_at']}"
    )
    for f in details["files"]:
        console.print(f"  {f['name']}  sha256 {f['sha256']}")
    table = Table(title="Measurements (percent, degrees)")
    for column in ("star", "filter", "kind", "set", "q", "u", "p", "PA", "flags"):
        table.add_column(column)
    for m in details["measurements"]:
        table.add_row(
            m["star"],
            m["filter"],
            m["kind"],
            "" if m["set"] is None else str(m["set"]),
            f"{m['q']:.3f}±{m['q_err']:.3f}",
            f"{m['u']:.3f}±{m['u_err']:.3f}",
            f"{m['p']:.3f}",
            f"{m['pa']:.1f}±{m['pa_err']:.1f}",
            m["flags"],
        )
    console.print(table)
