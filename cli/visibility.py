"""``polstd visibility`` and ``polstd roll``."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from polstd.errors import InputError
from polstd.json_text import strict_json
from polstd_cli.support import (
    DefaultCommandGroup,
    FormatOption,
    SchedulerOption,
    WorkersOption,
    api_catalog,
    catalog_uow,
    execution,
    listing_format,
    stdout_console,
    write_listing,
)

StartOption = Annotated[str | None, typer.Option(help="first date, YYYY-MM-DD [2026-10-30]")]
EndOption = Annotated[str | None, typer.Option(help="last date [18 months later]")]


WINDOW_COLUMNS = {
    "star": ("text", None),
    "start": ("time", None),
    "end": ("time", None),
    "cvz": ("bool", None),
    "mean_hours": ("float", "h"),
    "fraction_visible": ("float", None),
}


def visibility_command(
    ctx: typer.Context,
    stars: Annotated[list[str] | None, typer.Argument(metavar="[STAR]...")] = None,
    set_name: Annotated[str | None, typer.Option("--set", help="a calibrator set")] = None,
    selection: Annotated[str | None, typer.Option("--select", help="a saved selection")] = None,
    observatory: Annotated[str, typer.Option(help="roman | honir | LAT,LON,ELEV_M")] = "roman",
    start: StartOption = None,
    end: EndOption = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
    fmt: FormatOption = None,
    plot: Annotated[str | None, typer.Option(help="figure (PNG)")] = None,
    workers: WorkersOption = None,
    scheduler: SchedulerOption = None,
) -> None:
    """When Roman (or a ground site) can observe stars: windows, fraction of days, CVZ."""
    chosen = listing_format(fmt, as_json)
    if sum(x is not None and x != [] for x in (stars, set_name, selection)) != 1:
        raise InputError("name stars, or give exactly one of --set or --select")
    with api_catalog(ctx) as catalog, execution(workers, scheduler) as executor:
        result = catalog.visibility(
            set_name if set_name is not None else list(stars or []),
            observatory,
            start,
            end,
            selection=selection,
            executor=None if workers is None and scheduler is None else executor,
        )
    public = result.to_dict()
    written = None
    if plot:
        from polstd.plots import save_figure

        written = save_figure(result.plot(), plot)
    if chosen == "json":
        typer.echo(strict_json(public))
        return
    if chosen in ("csv", "ecsv"):
        rows = [
            {
                "star": s["star"],
                "start": a,
                "end": b,
                "cvz": s.get("cvz"),
                "mean_hours": s.get("mean_hours"),
                "fraction_visible": s["fraction_visible"],
            }
            for s in public["stars"]
            for a, b in s["windows"]
        ]
        write_listing(rows, WINDOW_COLUMNS, chosen)
        return
    console = stdout_console()
    table = Table(title=f"Visibility from {public['observatory']}, {public['start']} to {public['end']}")
    for column in (
        "star",
        "CVZ" if public["observatory"] == "roman" else "hours/night (mean)",
        "fraction",
        "windows",
    ):
        table.add_column(column)
    for s in public["stars"]:
        windows = "; ".join(f"{a} → {b}" for a, b in s["windows"][:6]) + (
            " …" if len(s["windows"]) > 6 else ""
        )
        first = (
            ("yes" if s["cvz"] else "no") if public["observatory"] == "roman" else f"{s['mean_hours']:.1f}"
        )
        table.add_row(s["star"], first, f"{100 * s['fraction_visible']:.0f} %", windows or "never")
    console.print(table)
    if written:
        console.print(f"plot written to {written}")


def roll_command(
    ctx: typer.Context,
    set_name: Annotated[str, typer.Argument(metavar="SET")],
    start: StartOption = None,
    end: EndOption = None,
    band: Annotated[int, typer.Option(help="band of the calibrator values")] = 1,
    axis_offset: Annotated[float, typer.Option(help="CGI polarization axis offset, deg")] = 0.0,
    as_json: Annotated[bool, typer.Option("--json")] = False,
    every: Annotated[int, typer.Option(help="print every Nth date")] = 7,
    objective: Annotated[
        str,
        typer.Option(
            help="cond: the condition number of X, a diagnostic ('polstd plan' minimizes the budget)"
        ),
    ] = "cond",
) -> None:
    """Per date: allowed rolls of each member and cond(X) (a diagnostic of the geometry); the best dates by
    cond(X), one per member.  The budget-optimal dates are 'polstd plan SET'."""
    from polstd.services.visibility_queries import set_roll_table

    if every < 1:
        raise InputError("--every must be at least 1")
    if objective != "cond":
        raise InputError(
            f"polstd roll only knows cond (a diagnostic), got {objective!r}: 'polstd plan {set_name} --band "
            f"{band} --objective {objective}' minimizes the budget"
        )
    with catalog_uow(ctx) as uow:
        data = set_roll_table(
            uow, set_name, start=start, end=end, band=str(band), axis_offset_deg=axis_offset
        ).to_dict()
    if as_json:
        typer.echo(strict_json(data))
        return
    console = stdout_console()
    table = Table(
        title=f"Rolls for set {data['set']} (φ_nom = Sun PA at the star + {axis_offset:g}°; ±15°)",
        caption="cond(X): all three observed that day at φ_nom ∓ 15° (θ' = θ − φ) — a diagnostic of the geometry; "
        "'polstd plan' chooses dates by the budget",
    )
    table.add_column("date")
    for member in data["dates"][0]["members"]:
        table.add_column(f"{member['star']} φ range")
    table.add_column("cond(X)")
    for row in data["dates"][::every]:
        cells = [
            (
                f"{m['allowed_roll_deg'][0]:.1f}…{m['allowed_roll_deg'][1]:.1f}"
                if m["visible"]
                else "not visible"
            )
            for m in row["members"]
        ]
        table.add_row(
            row["date"], *cells, f"{row['condition_number_same_day']:.1f}" if row["all_visible"] else "—"
        )
    console.print(table)
    console.print(f"one shared roll (any date): cond(X) = {data['condition_number_shared_roll']:.1f}")
    if data["best_same_day"]:
        console.print(
            f"best single date: {data['best_same_day']['date']}, cond(X) = "
            f"{data['best_same_day']['condition_number']:.1f}"
        )
    if data["best_separate_days"]:
        best = data["best_separate_days"]
        console.print(
            f"best date per member: {', '.join(best['dates'])}, cond(X) = {best['condition_number']:.1f}"
            f" — run 'polstd budget {data['set']} --band {data['band']} --dates {','.join(best['dates'])}'"
        )


plan_app = typer.Typer(
    rich_markup_mode=None,
    cls=DefaultCommandGroup,
    no_args_is_help=True,
    help="Plans: 'polstd plan SET --band B' (budget-optimal dates and rolls of a calibrator set's Roman "
    "observations), 'polstd plan honir --night DATE' (a HONIR night).",
)


@plan_app.command("honir")
def plan_honir(
    ctx: typer.Context,
    night: Annotated[str, typer.Option(help="local date of the night start")],
    selection: Annotated[str | None, typer.Option("--select", help="a saved selection [all stars]")] = None,
    max_targets: Annotated[int, typer.Option(help="candidates given to the scheduler")] = 30,
    followup_set: Annotated[
        str | None,
        typer.Option(
            "--followup", help="a set: its members in the order of 'polstd plan followup SET --band B'"
        ),
    ] = None,
    band: Annotated[int, typer.Option(help="the CGI band of --followup")] = 1,
    save: Annotated[str | None, typer.Option(help="write the schedule (CSV or ECSV)")] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """A HONIR night: the neediest observable candidates (or a set's follow-up) scheduled by astroplan's
    PriorityScheduler."""
    from polstd.services.ground_planning import plan_night, save_plan

    followup_of = None if followup_set is None else (followup_set, band)
    with catalog_uow(ctx) as uow:
        plan = plan_night(uow, night, "honir", selection, max_targets, followup_of=followup_of)
    if save:
        save_plan(plan, save)
    if as_json:
        typer.echo(strict_json(plan))
        return
    console = stdout_console()
    table = Table(
        title=f"HONIR plan for the night of {plan['night']} (astronomical twilight {plan['dusk']} → "
        f"{plan['dawn']} UTC)",
        caption=f"priority 1 first: the order of {plan['ranked_by']}"
        if plan.get("ranked_by")
        else "priority 1 = neediest: fewest HONIR bands measured, then the largest Band 1 uncertainty",
    )
    for column in (
        "start (UTC)",
        "end",
        "min",
        "star",
        "bands",
        "frame [s]",
        "V",
        "priority",
        "bands measured",
    ):
        table.add_column(column)
    for row in plan["scheduled"]:
        table.add_row(
            row["start"],
            row["end"][11:],
            f"{row['minutes']:.0f}",
            row["star"],
            row["bands"],
            f"{row['frame_exposure_s']:.0f}",
            "—" if row["V"] is None else f"{row['V']:.1f}",
            str(row["priority"]),
            str(row["bands_measured"]),
        )
    console.print(table)
    console.print(
        f"{len(plan['scheduled'])} of {plan['considered']} observable candidates scheduled "
        f"({plan['candidates']} in the pool)"
    )
    if save:
        console.print(f"schedule written to {save}")
