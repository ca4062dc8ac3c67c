"""``polstd budget``: the Monte Carlo LPF error budget of a calibrator set."""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table
from rich.text import Text

from polstd.errors import InputError
from polstd.formatting import format_pp
from polstd.json_text import strict_json
from polstd_cli.support import (
    DETECTOR_RESPONSE_HELP,
    DefaultCommandGroup,
    FormatOption,
    SchedulerOption,
    WorkersOption,
    api_catalog,
    catalog_uow,
    execution,
    listing_format,
    stderr_console,
    stdout_console,
    write_listing,
)

app = typer.Typer(
    rich_markup_mode=None,
    cls=DefaultCommandGroup,
    no_args_is_help=True,
    help="Monte Carlo LPF error budget of a calibrator set: 'polstd budget SET --band 1'.",
)


def render_report(report: dict[str, Any]) -> None:
    """The paper-style budget table with the inputs used, on stdout."""
    from polstd.budget.report import budget_headline, term_label

    console = stdout_console()
    config = report["config"]
    for line in budget_headline(report):
        console.print(line, soft_wrap=True)  # never hard-wrapped: it names a command to copy
    table = Table(
        title=f"LPF error budget — set {report['set']}, CGI Band {report['band']}",
        caption="LPF in percentage points (pp); each term run alone, all other errors off",
    )
    table.add_column("Error term")
    table.add_column("CBE", justify="right")
    table.add_column("LPF rms [pp]", justify="right")
    table.add_column("bias [pp]", justify="right")
    for term in report["terms"]:
        table.add_row(
            term_label(term),
            term.get("input", ""),
            f"{format_pp(term['rmse_pp'])} ± {format_pp(term.get('rmse_se_pp'), 3)}",
            format_pp(term["bias_pp"]),
        )
    total = report["total"]
    table.add_section()
    table.add_row(
        "Total LPF rms (joint run)",
        "",
        f"{format_pp(total['rmse_pp'])} ± {format_pp(total['rmse_se_pp'], 3)}",
        "",
    )
    table.add_row(
        "Total LPF offset (bias)", "", f"{total['bias_pp']:+.2f} ± {format_pp(total['bias_se_pp'], 3)}", ""
    )
    table.add_row(
        "Scatter", "", f"{format_pp(total['scatter_pp'])} ± {format_pp(total['scatter_se_pp'], 3)}", ""
    )
    table.add_row(
        "Median [16 %, 84 %]",
        "",
        f"{total['median_pp']:+.2f} [{total['p16_pp']:+.2f}, {total['p84_pp']:+.2f}]",
        "",
    )
    table.add_row("Fraction with |Δp| > 5 pp", "", f"{100 * total['fraction_beyond_5pp']:.2f} %", "")
    if report.get("quadrature_sum_pp") is not None:
        table.add_row("Quadrature sum of the terms", "", format_pp(report["quadrature_sum_pp"]), "")
    console.print(table)
    _print_inputs(
        report,
        f"target: p = {config['target_p_pct']:g} %, PA = {config['target_pa_deg']:g}° (the paper does not "
        f"state its target)",
    )


def _reconstruction_text(report: dict[str, Any]) -> str:
    """How M was estimated, and what corgidrp's six-element model costs against the full solve."""
    config, error = report["config"], report.get("reconstruction_error")
    text = "M estimated " + (
        "with corgidrp's six-element model (M01 = M02 = 0)"
        if config.get("reconstruction") == "corgidrp"
        else "by the full 3x3 solve"
    )
    if error:
        text += (
            f"; the six-element model differs from the full solve by ≤ {max(error['qu_rows_max_abs']):.1e} in "
            f"its Q, U rows and adds {error['lpf_offset_pp']:+.4f} pp to the LPF"
        )
    return text


def _print_inputs(report: dict[str, Any], target_line: str) -> None:
    """The inputs a run used, one line each, then its warnings on stderr."""
    console = stdout_console()
    config = report["config"]
    cal_lines = (
        ", ".join(
            f"{c['role']} {c['star']} {c['p_pct']:.3f}±{c['p_err_pct']:.3f} % at {c['pa_deg']:.1f}±{c['pa_err_deg']:.1f}°"
            f" [{c['origin']}]"
            for c in config["calibrators"]
        )
        + f" (values: {config.get('values', 'current')})"
    )
    diagnostics = report["diagnostics"]
    snr = ", ".join(
        f"{c['star']}: {format_pp(s_cat, 1)} (catalog p/σp), {format_pp(s_phot, 1)} (photometric)"
        for c, s_cat, s_phot in zip(
            config["calibrators"],
            diagnostics["polarized_snr_catalog"],
            diagnostics["polarized_snr_photometric"],
            strict=True,
        )
    )
    rolls = ", ".join(f"{r:.2f}°" for r in config["rolls_deg"])
    if config.get("member_rolls_deg"):
        rolls = "; ".join(
            f"{c['star']}: " + ", ".join(f"{r:.1f}°" for r in rr)
            for c, rr in zip(config["calibrators"], config["member_rolls_deg"], strict=False)
        )
        rolls += "; target: " + ", ".join(f"{r:.1f}°" for r in config["member_rolls_deg"][3])
    lines = [
        f"calibrators: {cal_lines}",
        target_line,
        (
            f"rolls: nominal φ0 = {config['nominal_roll_deg']:.2f}°, observed at {rolls} — {config['roll_criterion']}"
            if config.get("nominal_roll_deg") is not None
            else f"rolls: {rolls} — {config['roll_criterion']}"
        ),
        f"detector: flat {config['flat_pct']:g} %, CTI {config['cti_pct']:g} %; target detector response "
        f"{'redrawn at each roll' if config['target_detector_per_roll'] else 'the same at both rolls'}",
        f"photometric noise per channel: target {config['noise_target_pct']:.4g} % "
        f"({config['noise_origin']['target']}), calibrators {_noise_text(config['noise_cal_pct'])} "
        f"({config['noise_origin']['calibrators']})",
        f"dither: {'on' if config['dither'] else 'off'}; f_enc = {config['f_enc']:.3f} ({config['f_enc_source']}); "
        f"λ/D = {config['lambda_over_d_arcsec']:.4f}″",
        f"Mueller matrix: {config['mueller_description']}; weak star reconstructed "
        f"{'with its measured p' if config['weak_as_measured'] else 'as unpolarized'}; "
        f"{_reconstruction_text(report)}",
        f"cond(X) = {', '.join(format_pp(c, 1) for c in diagnostics['condition_number_x'])} per roll; "
        f"cond(M·X) = {', '.join(format_pp(c, 1) for c in diagnostics['condition_number_mx'])}",
        f"polarized S/N: {snr}",
        f"N = {report['realizations']:,} realizations per run, seed {report['seed']}, polstd {report['code_version']}",
    ]
    for line in lines:
        console.print(line)
    for warning in report.get("warnings", []):
        stderr_console().print(Text.assemble(("warning:", "yellow"), f" {warning}"))


def render_any(report: dict[str, Any]) -> None:
    """A single-target report as the paper's table, a grid of targets as its summary."""
    if "targets" in report:
        render_grid_report(report)
    else:
        render_report(report)


def render_grid_report(report: dict[str, Any]) -> None:
    """The budget over a grid of targets: each line's mean and worst RMSE, the total's, and the total at
    every target; then the inputs (as for one target, from the worst target's run)."""
    from polstd.budget.report import term_label

    console = stdout_console()
    config, summary = report["config"], report["summary"]
    table = Table(
        title=f"LPF error budget over {len(report['targets'])} targets — set {report['set']}, CGI Band "
        f"{report['band']}",
        caption="RMSE in percentage points (pp) over the target grid (the same random numbers at every "
        "target); each term run alone",
    )
    for column, justify in (("Error term", "left"), ("CBE", "right"), ("mean rms [pp]", "right")):
        table.add_column(column, justify=justify)  # type: ignore[arg-type]
    table.add_column("worst rms [pp]", justify="right")
    table.add_column("worst at", justify="right")

    def worst_at(line: dict[str, Any]) -> str:
        return f"PA {line['worst_target_pa_deg']:g}°, p {line['worst_target_p_pct']:g} %"

    for line in report["terms_summary"]:
        table.add_row(
            term_label(line),
            line.get("input", ""),
            format_pp(line["mean_rmse_pp"]),
            format_pp(line["worst_rmse_pp"]),
            worst_at(line),
        )
    table.add_section()
    table.add_row(
        "Total LPF rms (joint run)",
        "",
        format_pp(summary["mean_rmse_pp"]),
        format_pp(summary["worst_rmse_pp"]),
        worst_at(summary),
    )
    console.print(table)
    per_target = Table(title="Total at each target", caption="± the Monte Carlo standard error")
    for column in ("target p [%]", "target PA [°]", "total rms [pp]", "bias [pp]"):
        per_target.add_column(column, justify="right")
    for point in report["targets"]:
        total = point["total"]
        per_target.add_row(
            f"{point['config']['target_p_pct']:g}",
            f"{point['config']['target_pa_deg']:g}",
            f"{format_pp(total['rmse_pp'])} ± {format_pp(total.get('rmse_se_pp'), 3)}",
            f"{total['bias_pp']:+.2f}" if total.get("bias_pp") is not None else "—",
        )
    console.print(per_target)
    worst = next(
        p
        for p in report["targets"]
        if (p["config"]["target_pa_deg"], p["config"]["target_p_pct"])
        == (summary["worst_target_pa_deg"], summary["worst_target_p_pct"])
    )
    targets = (
        f"target grid: p = {', '.join(f'{p:g}' for p in config['target_p_pct'])} %, PA = "
        f"{', '.join(f'{a:g}' for a in config['target_pa_deg'])}°"
    )
    _print_inputs(worst, targets)


def write_csv(report: dict[str, Any], path: str) -> None:
    """The budget lines and the total as CSV."""
    fields = [
        "term",
        "star",
        "input",
        "bias_pp",
        "bias_se_pp",
        "scatter_pp",
        "scatter_se_pp",
        "rmse_pp",
        "rmse_se_pp",
        "median_pp",
        "p16_pp",
        "p84_pp",
        "fraction_beyond_5pp",
    ]
    from polstd.io.atomic import write_text

    grid = "targets" in report
    points = report["targets"] if grid else [report]
    buffer = io.StringIO()
    writer = csv.DictWriter(
        buffer, fieldnames=(["target_p_pct", "target_pa_deg"] if grid else []) + fields, extrasaction="ignore"
    )
    writer.writeheader()
    for point in points:
        target = {k: point["config"][k] for k in ("target_p_pct", "target_pa_deg")} if grid else {}
        for term in point["terms"]:
            writer.writerow({**target, **term})
        writer.writerow({**target, "term": "total", **point["total"]})
    write_text(path, buffer.getvalue(), overwrite=True)


def _member_dates(date: str | None, dates: str | None) -> tuple[str, ...] | None:
    if date and dates:
        raise InputError("give --date or --dates, not both")
    if date:
        return (date,)
    return tuple(d.strip() for d in dates.split(",")) if dates else None


@app.command("run")
def run_command(
    ctx: typer.Context,
    set_name: Annotated[str, typer.Argument(metavar="SET", help="calibrator set (see 'polstd sets')")],
    band: Annotated[int, typer.Option("--band", help="CGI band: 1 or 4 (2, 3 with --mueller FILE)")],
    realizations: Annotated[
        int, typer.Option("-n", "--realizations", help="Monte Carlo realizations per run")
    ] = 100_000,
    seed: Annotated[
        int | None, typer.Option(help="random seed [polstd's default seed, printed with the result]")
    ] = None,
    target_p: Annotated[
        str, typer.Option(help="target LPF, %; several P1,P2,... for a grid of targets")
    ] = "20",
    target_pa: Annotated[
        str,
        typer.Option(
            help="target PA, deg east of north; 'all' for 12 PAs over 0-165° (mean and worst reported), or "
            "A1,A2,..."
        ),
    ] = "30",
    flat: Annotated[float, typer.Option(help="flat-field error per channel, %")] = 0.5,
    cti: Annotated[float, typer.Option(help="CTI error per channel, %")] = 1.0,
    noise_target: Annotated[
        float | None, typer.Option(help="target photometric noise per channel, % [1.0]")
    ] = None,
    noise_cal: Annotated[
        str | None,
        typer.Option(
            help="calibrator photometric noise per channel, %: one value or one per member (a,b,c, weak first) "
            "[0.33; zellem22: 0.10]"
        ),
    ] = None,
    snr_cal: Annotated[float | None, typer.Option(help="calibrator SNR of a channel's total flux")] = None,
    exposure_s: Annotated[
        str | None,
        typer.Option(
            "--exposure-s",
            help="the calibrators' noise from the exposure model: seconds of frames per prism and roll, one "
            "value or one per member (a,b,c, weak first)",
        ),
    ] = None,
    snr_target: Annotated[float | None, typer.Option(help="target SNR of a channel's total flux")] = None,
    dither: Annotated[
        bool | None, typer.Option("--dither/--no-dither", help="3x3 dithered observations [set default]")
    ] = None,
    f_enc: Annotated[
        float | None, typer.Option(help="enclosed-flux fraction instead of the Airy model")
    ] = None,
    nominal_roll: Annotated[float | None, typer.Option(help="nominal roll φ0, deg [chosen]")] = None,
    geometry: Annotated[
        str,
        typer.Option(
            help="auto | common (one nominal roll for every member) | member (each on the date whose roll puts it "
            "on its axis); auto: common when that roll meets the paper's rule, else member"
        ),
    ] = "auto",
    roll_offsets: Annotated[str, typer.Option(help="roll offsets about φ0, deg")] = "-15,15",
    mueller: Annotated[str, typer.Option(help="model | identity | FILE.json")] = "model",
    weak_as_measured: Annotated[
        bool, typer.Option(help="reconstruct the weak star with its measured p")
    ] = False,
    detector_response: Annotated[str, typer.Option(help=DETECTOR_RESPONSE_HELP)] = "shared",
    weak_draw: Annotated[
        str,
        typer.Option(
            help="the weak star's catalog errors: qu (isotropic σp in q, u) | paper (p ~ N(p, σp), θ ~ N(θ, σθ))"
        ),
    ] = "qu",
    target_detector_per_roll: Annotated[
        bool,
        typer.Option(
            "--target-detector-per-roll/--target-detector-fixed",
            help="redraw the target's detector response at each roll",
        ),
    ] = True,
    date: Annotated[
        str | None, typer.Option(help="observe every member on this date at its achievable roll")
    ] = None,
    dates: Annotated[str | None, typer.Option(help="one date per member: D1,D2,D3")] = None,
    member_rolls: Annotated[
        str | None, typer.Option(help="roll pairs 'a,b;c,d;e,f;g,h' (members, target)")
    ] = None,
    axis_offset: Annotated[
        float, typer.Option(help="CGI polarization axis offset from the roll axis, deg")
    ] = 0.0,
    values: Annotated[
        str | None,
        typer.Option(
            help="calibrator values: published | current | fit:ID | fit:ID1,ID2,ID3 [built-in sets: published; "
            "others: current]"
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object and nothing else")] = False,
    csv_path: Annotated[str | None, typer.Option("--csv", help="also write the lines as CSV")] = None,
    plot: Annotated[str | None, typer.Option(help="also write a bar chart (PNG)")] = None,
    plan: Annotated[
        str | None,
        typer.Option(help="use a saved plan's member rolls: NAME, or latest (of this set and band)"),
    ] = None,
    sign: Annotated[
        str,
        typer.Option(help="roll sign in θ' = θ ∓ PA_APER: minus (polstd) | plus (corgidrp's calibration)"),
    ] = "minus",
    reconstruction: Annotated[
        str, typer.Option(help="how M is estimated: full (3x3) | corgidrp (six elements, M01 = M02 = 0)")
    ] = "full",
    save: Annotated[bool, typer.Option(help="store the run in the database")] = False,
    workers: WorkersOption = None,
    scheduler: SchedulerOption = None,
) -> None:
    """Run the LPF error budget of calibrator set SET in one band."""
    from polstd.budget.configuration import (
        parse_exposures,
        parse_member_rolls,
        parse_noise_cal,
        parse_roll_offsets,
    )

    options = dict(
        target_p_pct=target_p,
        target_pa_deg=target_pa,
        flat_pct=flat,
        cti_pct=cti,
        noise_target_pct=noise_target,
        noise_cal_pct=parse_noise_cal(noise_cal),
        exposure_s=parse_exposures(exposure_s),
        snr_cal=snr_cal,
        snr_target=snr_target,
        dither=dither,
        f_enc=f_enc,
        nominal_roll_deg=nominal_roll,
        geometry=geometry,
        roll_offsets_deg=parse_roll_offsets(roll_offsets),
        mueller=mueller,
        weak_as_measured=weak_as_measured,
        weak_draw=weak_draw,
        detector_response=detector_response,
        target_detector_per_roll=target_detector_per_roll,
        member_dates=_member_dates(date, dates),
        axis_offset_deg=axis_offset,
        member_rolls_deg=parse_member_rolls(member_rolls) if member_rolls else None,
        values=values,
        plan=plan,
        sign=sign,
        reconstruction=reconstruction,
    )
    with api_catalog(ctx) as catalog, execution(workers, scheduler) as executor:
        options["executor"] = executor
        if sys.stderr.isatty() and not as_json:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            from polstd.budget.engine import total_realizations
            from polstd.budget.targets import parse_target_p, parse_target_pa

            with Progress(
                TextColumn("Monte Carlo"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeRemainingColumn(),
                console=stderr_console(),
                transient=True,
            ) as progress:
                targets = len(parse_target_p(target_p)) * len(parse_target_pa(target_pa))
                task = progress.add_task("budget", total=total_realizations(realizations, targets))
                result = catalog.budget(
                    set_name,
                    band,
                    realizations,
                    seed,
                    progress=lambda k: progress.advance(task, k),
                    **options,
                )
        else:
            result = catalog.budget(set_name, band, realizations, seed, **options)
        report = result.to_dict()
        if save:
            report["id"] = catalog.save_budget(result)
    if csv_path:
        write_csv(report, csv_path)
    if plot:
        from polstd.plots import budget_figure, budget_grid_figure, save_figure

        figure = budget_grid_figure(report) if "targets" in report else budget_figure(report)
        plot = str(save_figure(figure, plot))
    if as_json:
        typer.echo(strict_json(report))
        return
    render_any(report)
    if save:
        stdout_console().print(f"saved as budget run {report['id']}")
    for label, path in (("CSV", csv_path), ("plot", plot)):
        if path:
            stdout_console().print(f"{label} written to {Path(path)}")


SAVED_RUN_COLUMNS = {
    "id": ("int", None),
    "created_at": ("time", None),
    "set_name": ("text", None),
    "band": ("text", None),
    "values": ("text", None),
    "realizations": ("int", None),
    "seed": ("int", None),
    "total_rmse_pp": ("float", "%"),
    "total_bias_pp": ("float", "%"),
    "stale": ("bool", None),
}


@app.command("list")
def list_command(
    ctx: typer.Context,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
    fmt: FormatOption = None,
) -> None:
    """List the saved budget runs."""
    from polstd.services.budget_listing import list_saved_runs

    chosen = listing_format(fmt, as_json)
    with catalog_uow(ctx) as uow:
        runs = list_saved_runs(uow)
    if chosen == "json":
        typer.echo(strict_json([r.to_dict() for r in runs]))
        return
    if chosen in ("csv", "ecsv"):
        write_listing([r.to_dict() for r in runs], SAVED_RUN_COLUMNS, chosen)
        return
    table = Table(
        title="Saved budget runs",
        caption="stale: a member's value has moved by more than 1σ since the run was saved",
    )
    for column in (
        "id",
        "saved (UTC)",
        "set",
        "band",
        "values",
        "N",
        "seed",
        "total rms [pp]",
        "offset [pp]",
        "stale",
    ):
        table.add_column(column)
    for r in runs:
        table.add_row(
            str(r.id),
            r.created_at,
            r.set_name,
            r.band,
            r.values or "current",
            f"{r.realizations:,}",
            str(r.seed),
            format_pp(r.total_rmse_pp),
            format_pp(r.total_bias_pp),
            "STALE" if r.stale else "",
        )
    stdout_console().print(table)


@app.command("show")
def show_command(
    ctx: typer.Context,
    run_id: Annotated[int, typer.Argument(metavar="ID")],
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """Show a saved budget run."""
    with api_catalog(ctx) as catalog:
        report = catalog.saved_budget(run_id).to_dict()
    if as_json:
        typer.echo(strict_json(report))
        return
    stdout_console().print(f"budget run {report['id']} saved {report['created_at']}")
    render_any(report)
    if report.get("stale"):
        stdout_console().print(
            "STALE: the set's values have moved since this run: "
            + "; ".join(m["summary"] for m in report["stale_members"])
        )


def _noise_text(noise: list[float]) -> str:
    """One value when the three calibrators share it, else each (weak star first)."""
    if len(set(noise)) == 1:
        return f"{noise[0]:.4g} %"
    return "/".join(f"{x:.4g}" for x in noise) + " %"
