"""``polstd ingest catalog``."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from polstd.errors import InputError
from polstd_cli.fitting import JsonOption, KOption, SpectraOption, ingest_app
from polstd_cli.resolve import ResolveOption, finish_ingest
from polstd_cli.support import catalog_uow, stage_progress, stdout_console


@ingest_app.command("catalog")
def ingest_catalog_command(
    ctx: typer.Context,
    name: Annotated[
        str, typer.Argument(help="heiles2000 | whittet1992 | panopoulou2025 | blinov2023 | table")
    ],
    path: Annotated[str | None, typer.Argument(metavar="[FILE]", help="CSV/ECSV/FITS/VOTable")] = None,
    vizier: Annotated[bool, typer.Option(help="fetch the catalog from VizieR (all rows)")] = False,
    skip_bad: Annotated[
        bool, typer.Option(help="ingest the good rows; write the bad ones to --rejected")
    ] = False,
    rejected: Annotated[str | None, typer.Option(help="file for rejected rows [FILE.rejected.csv]")] = None,
    column_map: Annotated[list[str] | None, typer.Option("--map", help="FIELD=COLUMN (repeatable)")] = None,
    mapping_file: Annotated[str | None, typer.Option("--mapping", help="TOML column mapping")] = None,
    p_unit: Annotated[
        str | None, typer.Option(help="percent | fraction, for p columns without a unit")
    ] = None,
    source: Annotated[str | None, typer.Option(help="source name (for 'table')")] = None,
    reference: Annotated[str | None, typer.Option(help="reference of the source")] = None,
    k_mode: KOption = "1.15",
    spectra: SpectraOption = None,
    resolve: ResolveOption = False,
    as_json: JsonOption = False,
) -> None:
    """Ingest a literature polarimetry catalog, merge its stars, and refit them."""
    from polstd.polarimetry.star_fits import FitSettings
    from polstd.services.catalog_ingest import ingest_catalog

    if p_unit not in (None, "percent", "fraction"):
        raise InputError(f"--p-unit must be percent or fraction, got {p_unit!r}")
    if path is None and not vizier:
        raise InputError(f"give the catalog FILE or --vizier (catalog {name!r})")
    from polstd.catalog.readers import column_mapping

    mapping = column_mapping(column_map, mapping_file)
    with catalog_uow(ctx) as uow, stage_progress(not as_json) as progress:
        report = ingest_catalog(
            uow,
            name,
            path,
            vizier=vizier,
            skip_bad=skip_bad,
            rejected_file=rejected,
            source_name=source,
            reference=reference,
            mapping=mapping,
            p_unit=p_unit,
            settings=FitSettings(k_mode, spectra),
            progress=progress,
        )
    finish_ingest(ctx, report, resolve=resolve, as_json=as_json, render=_render_catalog_ingest)


#: The unreadable catalogue numbers an ingest lists on the terminal (all are in its --json).
LISTED_SUSPECTS = 20


def _render_catalog_ingest(report) -> None:
    statuses = report.refit_statuses
    console = stdout_console()
    if report.already_ingested:
        console.print(f"{report.file} was already ingested (source {report.source}); nothing changed")
        return
    refits = ", ".join(f"{n:,} {status}" for status, n in sorted(statuses.items())) or "none"
    console.print(
        f"{report.catalog}: {report.rows:,} rows → {report.measurements:,} measurements "
        f"({report.duplicates:,} duplicates of stored measurements merged); {report.new_stars:,} new "
        f"stars, {report.matched_stars:,} matched to the catalog; refits: {refits}."
    )
    if report.rejected:
        console.print(f"{len(report.rejected):,} rejected rows written to {report.rejected_file}")
    if report.suspect_identifiers:
        shown = report.suspect_identifiers[:LISTED_SUSPECTS]
        console.print(
            f"{len(report.suspect_identifiers):,} catalogue numbers could not be read without guessing "
            f"(not stored; their rows are flagged 'suspect_identifier')"
            + (
                f"; the first {len(shown)} (all with --json):"
                if len(shown) < len(report.suspect_identifiers)
                else ":"
            )
        )
        for s in shown:
            console.print(f"  {s['where']}: {s['column']} {s['value']}: {s['reason']}")
    if report.conflicts:
        table = Table(title=f"{len(report.conflicts)} conflicting listings (stored, flagged 'conflict')")
        for column in ("star", "band", "reference", "stored p, PA", "this catalog p, PA", "where"):
            table.add_column(column)
        for c in report.conflicts[:50]:
            table.add_row(
                c.star,
                c.band,
                c.reference,
                f"{c.existing[0]:.3f}, {c.existing[1]:.1f}",
                f"{c.incoming[0]:.3f}, {c.incoming[1]:.1f}",
                c.where,
            )
        console.print(table)
