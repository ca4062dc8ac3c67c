"""``polstd fit``, ``polstd star`` and ``polstd ingest measurements``."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table
from rich.text import Text

from polstd.formatting import KIND_NOTE
from polstd.json_text import strict_json
from polstd_cli.resolve import ResolveOption, finish_ingest
from polstd_cli.support import (
    PolstdGroup,
    SchedulerOption,
    WorkersOption,
    api_catalog,
    catalog_uow,
    execution,
    stage_progress,
    stdout_console,
)

KOption = Annotated[str, typer.Option("--k", help="K prescription: 1.15 | wilking | whittet | free")]
SpectraOption = Annotated[
    str | None,
    typer.Option(
        "--spectra",
        help="Kurucz grid directory [$POLSTD_SPECTRA, $PYSYN_CDBS/grid/ck04models, else blackbody]",
    ),
]
JsonOption = Annotated[bool, typer.Option("--json", help="print JSON only")]

ingest_app = typer.Typer(
    rich_markup_mode=None, cls=PolstdGroup, no_args_is_help=True, help="Ingest polarimetry into the catalog."
)


def fit_command(
    ctx: typer.Context,
    stars: Annotated[list[str] | None, typer.Argument(metavar="[STAR]...", help="stars to fit")] = None,
    all_stars: Annotated[bool, typer.Option("--all", help="fit every star")] = False,
    k_mode: KOption = "1.15",
    spectra: SpectraOption = None,
    as_json: JsonOption = False,
    workers: WorkersOption = None,
    scheduler: SchedulerOption = None,
) -> None:
    """Fit the Serkowski law to stars' measurements and store their CGI Band 1-4 predictions."""
    from polstd.polarimetry.star_fits import FitSettings
    from polstd.services.refits import refit_stars
    from polstd_cli.render import refit_json, render_refits

    settings = FitSettings(k_mode=k_mode, spectra_dir=spectra)
    with (
        catalog_uow(ctx) as uow,
        execution(workers, scheduler) as executor,
        stage_progress(not as_json) as progress,
    ):
        summaries = refit_stars(
            uow,
            stars or [],
            all_stars=all_stars,
            settings=settings,
            progress=progress,
            executor=None if workers is None and scheduler is None else executor,
        )
    if as_json:
        typer.echo(strict_json(refit_json(summaries)))
        return
    render_refits(summaries)


def _position_note(details) -> str:
    """Where the position comes from, its epoch, precision and proper motion."""
    parts = [details.get("position_source") or "source unknown"]
    if details.get("position_epoch") is not None:
        parts.append(f"epoch J{details['position_epoch']:.1f}")
    if details.get("position_precision_arcsec") is not None:
        parts.append(f"±{details['position_precision_arcsec']:.3g}″")
    if details.get("pmra_mas_yr") is not None and details.get("pmdec_mas_yr") is not None:
        parts.append(f"μ {details['pmra_mas_yr']:.1f}, {details['pmdec_mas_yr']:.1f} mas/yr")
    return "; " + ", ".join(parts)


def star_command(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(help="star name or identifier")],
    plot: Annotated[str | None, typer.Option(help="write the p, q, u versus λ figure (PNG)")] = None,
    spectra: SpectraOption = None,
    as_json: JsonOption = False,
) -> None:
    """Show a star: identifiers, coordinates, photometry, measurements, current fit and predictions."""
    with api_catalog(ctx) as catalog:
        star = catalog.star(name, spectra_dir=spectra)
    details = star.to_dict()
    if plot:
        from polstd.plots import save_figure

        plot = str(save_figure(star.plot(), plot))
    if as_json:
        typer.echo(strict_json(details))
        return
    console = stdout_console()
    console.print(Text.assemble((details["star"], "bold"), f"  ({', '.join(details['identifiers'])})"))
    console.print(
        f"RA {details['ra']:.5f}°, Dec {details['dec']:.5f}° (ICRS{_position_note(details)}), "
        f"β {details['ecl_lat']:.2f}°"
    )
    photometry = {
        k: details[k]
        for k in ("V", "G", "bp_rp", "ruwe", "distance_pc", "object_type", "spectral_type", "gaia_source_id")
        if details[k] is not None
    }
    console.print(", ".join(f"{k} {v}" for k, v in photometry.items()) or "no photometry")
    # no box: the values of eleven columns fit in 120 characters without wrapping
    table = Table(title="Measurements (percent, degrees)", caption=KIND_NOTE, box=None, header_style="bold")
    table.add_column("source", overflow="fold", min_width=14)  # the values never wrap: the source's name does
    for column in ("kind", "filter", "λ [nm]", "p", "PA", "q", "u", "model q", "model u", "epoch (UTC)"):
        table.add_column(column, no_wrap=True)
    for m in details["measurements"]:

        def fmt(x, d=3):
            return "—" if x is None else f"{x:.{d}f}"

        table.add_row(
            m["source"],
            m["kind_label"],
            m["filter"],
            fmt(m["wavelength_nm"], 0),
            f"{fmt(m['p'])}±{fmt(m['p_err'])}",
            f"{fmt(m['pa'], 1)}±{fmt(m['pa_err'], 1)}",
            fmt(m["q"]),
            fmt(m["u"]),
            fmt(m.get("model_q")),
            fmt(m.get("model_u")),
            (m["epoch"] or "").replace("T", " ")[:16],  # to the minute
        )
    console.print(table)
    fit = details["fit"]
    if fit is None:
        console.print("no fit")
    else:
        if fit["p_max"] is not None:
            console.print(
                f"current fit #{fit['fit_id']} ({fit['method']}, {fit['status']}): p_max "
                f"{fit['p_max']:.3f}±{fit['p_max_err']:.3f} %, λmax {fit['lambda_max_nm']:.0f}±"
                f"{fit['lambda_max_err_nm']:.0f} nm, K {fit['K']:.3f}±{fit['K_err']:.3f}, PA "
                f"{fit['pa']:.1f}±{fit['pa_err']:.1f}°, χ²ν "
                f"{'—' if fit['chi2_red'] is None else format(fit['chi2_red'], '.2f')}, inflation "
                f"{fit['inflation']:.2f}; spectrum {fit['spectrum']}"
            )
            if fit["flags"]:
                console.print(
                    f"  flags: {', '.join(fit['flags'])}"
                    + (
                        f" ({(fit['provenance']['variable'])})"
                        if (fit.get("provenance") or {}).get("variable")
                        else ""
                    )
                )
        else:
            console.print(f"current predictions: {fit['method']} ({fit['reason']})")
        for band, p in fit["predictions"].items():
            cov = "" if p["p_err_cov"] is None else f" (covariance: ±{p['p_err_cov']:.3f})"
            console.print(
                f"  Band {band}: p = {p['p']:.3f} ± {p['p_err']:.3f} %{cov}, EVPA {p['pa']:.1f} ± "
                f"{p['pa_err']:.1f}°"
            )
    if plot:
        console.print(f"plot written to {plot}")


@ingest_app.command("measurements")
def ingest_measurements_command(
    ctx: typer.Context,
    path: Annotated[str, typer.Argument(metavar="FILE", help="CSV or ECSV table")],
    source: Annotated[str | None, typer.Option(help="source name [file name]")] = None,
    reference: Annotated[str | None, typer.Option(help="reference or bibcode of the measurements")] = None,
    p_unit: Annotated[
        str | None, typer.Option(help="percent | fraction: the unit of p and p_err [percent]")
    ] = None,
    k_mode: KOption = "1.15",
    spectra: SpectraOption = None,
    resolve: ResolveOption = False,
    as_json: JsonOption = False,
) -> None:
    """Import polarimetry (one row per star and band) and refit the stars it touches."""
    from polstd.polarimetry.star_fits import FitSettings
    from polstd.services.measurement_ingest import ingest_measurements

    with catalog_uow(ctx) as uow, stage_progress(not as_json) as progress:
        report = ingest_measurements(
            uow, path, source, reference, FitSettings(k_mode, spectra), p_unit=p_unit, progress=progress
        )
    finish_ingest(ctx, report, resolve=resolve, as_json=as_json, render=_render_measurement_ingest)


def _render_measurement_ingest(report) -> None:
    from polstd_cli.render import render_refits

    console = stdout_console()
    if report.already_ingested:
        console.print(f"{report.file} was already ingested (source {report.source}); nothing changed")
        return
    console.print(
        f"{report.file}: {report.measurements} measurements into source {report.source}; "
        f"{len(report.new_stars)} new star(s)"
    )
    if report.ignored_columns:
        console.print(f"ignored columns: {', '.join(report.ignored_columns)}")
    render_refits(report.refits)
