"""``polstd sets``: the calibrator sets with their per-band values."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table
from rich.text import Text

from polstd.json_text import strict_json
from polstd_cli.support import (
    DETECTOR_RESPONSE_HELP,
    FormatOption,
    PolstdGroup,
    SchedulerOption,
    WorkersOption,
    catalog_uow,
    execution,
    listing_format,
    stage_progress,
    stderr_console,
    stdout_console,
    write_listing,
)

set_app = typer.Typer(
    rich_markup_mode=None,
    cls=PolstdGroup,
    no_args_is_help=True,
    help="Create, show and delete calibrator sets.",
)


ValuesOption = Annotated[
    str | None,
    typer.Option(
        "--values",
        help="published | current | fit:ID | fit:ID1,ID2,ID3 [built-in sets: published; others: current]",
    ),
]


SET_VALUE_COLUMNS = {
    "set": ("text", None),
    "band": ("text", None),
    "values": ("text", None),
    "star": ("text", None),
    "role": ("text", None),
    "p_pct": ("float", "%"),
    "p_err_pct": ("float", "%"),
    "pa_deg": ("float", "deg"),
    "pa_err_deg": ("float", "deg"),
    "origin": ("text", None),
}


def sets_command(
    ctx: typer.Context,
    values: ValuesOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
    fmt: FormatOption = None,
) -> None:
    """List the calibrator sets with their calibrator values in each CGI band."""
    from polstd.services.set_values import summarize_sets

    chosen = listing_format(fmt, as_json)
    with catalog_uow(ctx) as uow:
        summaries = summarize_sets(uow, values)
    if chosen in ("csv", "ecsv"):
        rows = [
            {"set": s.name, "band": band, "values": s.mode, **m.to_dict()}
            for s in summaries
            for band, members in s.values_by_band.items()
            if members
            for m in members
        ]
        write_listing(rows, SET_VALUE_COLUMNS, chosen)
        return
    render_sets(summaries, chosen == "json")


def _band_groups(s) -> list[list[str]]:
    """The bands with values, consecutive bands whose members' values are the same merged (a reference set's
    four identical bands are one pair of columns: eight did not fit the terminal)."""
    groups: list[list[str]] = []
    for band, members in s.values_by_band.items():
        if members is None:
            continue
        values = [m.calibrator for m in members]
        if (
            groups
            and [m.calibrator for m in s.values_by_band[groups[-1][0]]] == values
            and int(band) == int(groups[-1][-1]) + 1
        ):
            groups[-1].append(band)
        else:
            groups.append([band])
    return groups


def _set_table(s) -> Table:
    """A set's members and values per band: every value whole on one line (no box, no spaces inside a
    value; the flags and origin columns only when they say something per member, else in the caption)."""
    bands = _band_groups(s)
    origins = {v.origin for group in bands for v in s.values_by_band[group[0]]}
    flagged = any(s.flags.get(name) for name in s.member_names)
    caption = (
        "calibrator noise default "
        f"{s.calibrator_noise_pct if s.calibrator_noise_pct is not None else 0.33} %; "
        f"dither {'on' if s.dither else 'off'}"
    ) + (f"; values from {origins.pop()}" if len(origins) == 1 else "")
    table = Table(
        title=f"{s.name} ({s.scenario}{', built-in' if s.builtin else ''}; values: {s.mode}) — "
        f"{s.description or ''}",
        caption=caption,
        box=None,
        header_style="bold",
    )
    for column in ("role", "calibrator", *(("flags",) if flagged else ())):
        table.add_column(column, no_wrap=True)
    for group in bands:
        label = group[0] if len(group) == 1 else f"{group[0]}-{group[-1]}"  # the same values in these bands
        table.add_column(f"p B{label} [%]", justify="right", no_wrap=True)
        table.add_column(f"PA B{label} [°]", justify="right", no_wrap=True)
    if len(origins) > 1:
        table.add_column("from", overflow="fold")
    for i, (name, role) in enumerate(zip(s.member_names, s.roles, strict=True)):
        cells, origin = [], ""
        for group in bands:
            v = s.values_by_band[group[0]][i]
            cells += [
                f"{v.calibrator.p_pct:.3f}±{v.calibrator.p_err_pct:.3f}",
                f"{v.calibrator.pa_deg:.1f}±{v.calibrator.pa_err_deg:.1f}",
            ]
            origin = v.origin
        flags = [", ".join(s.flags.get(name, []))] if flagged else []
        table.add_row(role, name, *flags, *cells, *([origin] if len(origins) > 1 else []))
    return table


def render_sets(summaries, as_json: bool) -> None:
    """The sets as tables, or JSON."""
    if as_json:
        typer.echo(strict_json([s.to_dict() for s in summaries]))
        return
    console = stdout_console()
    for s in summaries:
        console.print(_set_table(s))
        change = s.changes_since_budget
        if change and change["changed"]:
            console.print(
                f"changed since budget run {change['run']} (Band {change['band']}): {(change['summary'])}"
            )


set_app.command("list")(sets_command)


@set_app.command("show")
def set_show(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(metavar="NAME")],
    values: ValuesOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """Show one calibrator set."""
    from polstd.services.set_management import show_set

    with catalog_uow(ctx) as uow:
        summary = show_set(uow, name, values)
    render_sets([summary], as_json)


@set_app.command("create")
def set_create(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(metavar="NAME")],
    scenario: Annotated[str, typer.Option(help="fpm | nd")],
    band: Annotated[int, typer.Option(help="CGI band the set is for")],
    weak: Annotated[str, typer.Option(help="the weakly polarized star")],
    polarized: Annotated[list[str], typer.Option(help="a polarized star (give it twice)")],
    force: Annotated[bool, typer.Option(help="keep members that fail the brightness criteria")] = False,
    description: Annotated[str | None, typer.Option(help="free text")] = None,
) -> None:
    """Create a calibrator set (one weak and two polarized stars)."""
    from polstd.services.set_management import create_set

    with catalog_uow(ctx) as uow:
        created = create_set(
            uow,
            name,
            scenario=scenario,
            band=band,
            weak=weak,
            polarized=polarized,
            force=force,
            description=description,
        )
    for warning in created.warnings:
        stderr_console().print(Text.assemble(("warning:", "yellow"), f" {warning}"))
    stdout_console().print(f"created set {created.name}")


@set_app.command("delete")
def set_delete(ctx: typer.Context, name: Annotated[str, typer.Argument(metavar="NAME")]) -> None:
    """Delete a user-defined calibrator set."""
    from polstd.services.set_management import delete_set

    with catalog_uow(ctx) as uow:
        delete_set(uow, name)
    stdout_console().print(f"deleted set {name}")


@set_app.command("suggest")
def set_suggest(
    ctx: typer.Context,
    scenario: Annotated[str, typer.Option(help="fpm | nd")],
    band: Annotated[int, typer.Option(help="CGI band")],
    selection: Annotated[
        str | None,
        typer.Option("--select", help="a saved selection, or the built-in cvz, faint, bright [all stars]"),
    ] = None,
    start: Annotated[str | None, typer.Option(help="first date [2026-10-30]")] = None,
    end: Annotated[str | None, typer.Option(help="last date [18 months later]")] = None,
    top: Annotated[int, typer.Option(help="suggestions to show")] = 10,
    confirm: Annotated[int, typer.Option(help="best screened triplets run through the Monte Carlo")] = 50,
    realizations: Annotated[int, typer.Option("-n", help="Monte Carlo realizations per run")] = 20_000,
    seed: Annotated[int, typer.Option(help="random seed")] = 2026,
    objective: Annotated[str, typer.Option(help="mean | worst | pa=DEG over the target PAs")] = "mean",
    sign: Annotated[
        str | None, typer.Option(help="robust | minus | plus [the catalog's instrument convention]")
    ] = None,
    target_p: Annotated[str, typer.Option(help="target LPF(s), %")] = "20",
    target_pa: Annotated[str, typer.Option(help="target PAs: all (12 over 0-165°) or A,B,...")] = "all",
    per_pair: Annotated[
        int,
        typer.Option(
            help="at most this many confirmed triplets share a pair of polarized stars (0: no limit)"
        ),
    ] = 5,
    detector_response: Annotated[str, typer.Option(help=DETECTOR_RESPONSE_HELP)] = "shared",
    common_date: Annotated[
        bool,
        typer.Option(
            "--common-date", help="rank by one common date and shared rolls (the model before plans)"
        ),
    ] = False,
    max_triplets: Annotated[
        int | None,
        typer.Option(help="refuse a pool with more triplets than this [none; 2×10⁷ with --common-date]"),
    ] = None,
    save: Annotated[str | None, typer.Option(help="store the best triplet as a set")] = None,
    workers: WorkersOption = None,
    scheduler: SchedulerOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """Rank every triplet of the candidate pool by the budget of its plan (each member on its own date;
    screening, refinement, then Monte Carlo), or with --common-date at one shared date."""
    from polstd.services.set_management import create_set
    from polstd.services.set_suggestion import suggest_sets

    options = {
        "selection": selection,
        "start": start,
        "end": end,
        "top": top,
        "confirm": confirm,
        "realizations": realizations,
        "seed": seed,
        "common_date": common_date,
        "max_triplets": max_triplets,
        "detector_response": detector_response,
    }
    if not common_date:
        options.update(objective=objective, sign=sign, target_p_pct=target_p, target_pa_deg=target_pa)
        if per_pair is not None:
            options["per_pair"] = per_pair
    with (
        catalog_uow(ctx) as uow,
        execution(workers, scheduler) as executor,
        stage_progress(not as_json) as progress,
    ):
        result = suggest_sets(uow, scenario, band, progress=progress, executor=executor, **options)
        if save:
            best = result["suggestions"][0]
            create_set(
                uow,
                save,
                scenario=scenario,
                band=band,
                weak=best["weak"],
                polarized=best["polarized"],
                description=f"suggested by polstd (total LPF rms {best['total_rmse_pp']:.2f} pp)",
            )
            result["saved"] = save
    if as_json:
        typer.echo(strict_json(result))
        return
    _print_suggestions(result, scenario, band)
    if save:
        stdout_console().print(f"saved the best as set {save}")


def _suggestion_header(result: dict) -> str:
    pool = f"pool: {result['pool']['weak']} weak × {result['pool']['polarized']} polarized → "
    if result["model"] == "plan":
        correlation = result["rank_correlation"]["screening_vs_monte_carlo"]
        return (
            pool
            + f"{result['triplets']:,} triplets ({result['pairs']:,} pairs; {result['pairs_pruned']:,} pruned "
            f"by the bound), each member on its own date; screened in {result['screening_seconds']:.1f} s, "
            f"{result['refined']:,} refined, best {result['confirmed']} confirmed with N = "
            f"{result['realizations']:,} ({result['objective']} over the target PAs, sign {result['sign']}; "
            f"screening vs Monte Carlo rank correlation "
            f"{'—' if correlation is None else f'{correlation:.2f}'})"
        )
    return pool + (
        f"{result['triplets']:,} triplets observable on a common date "
        f"(of {result['triplets_before_visibility']:,}); screened in {result['screening_seconds']:.1f} s, "
        f"best {result['confirmed']} confirmed with N = {result['realizations']:,}"
    )


def _member_sources(line: dict) -> str:
    """Where each member's values of a suggestion line come from."""
    from polstd.budget.calibrator_values import cited_origin

    return "; ".join(f"{member['star']}: {cited_origin(member)}" for member in line["members"])


def _print_suggestions(result: dict, scenario: str, band: int) -> None:
    console = stdout_console()
    console.print(_suggestion_header(result))
    plan = result["model"] == "plan"
    # no box, one line per member where a cell lists members: every name and date whole in 120 columns
    table = Table(
        title=f"Suggested {scenario} sets for Band {band} (LPF in pp)", box=None, header_style="bold"
    )
    dates = "dates" if plan else "common dates"
    for column in ("#", "weak", "polarized", "MC rms", "bias", "|Δp|>5pp"):
        table.add_column(column, no_wrap=True)
    table.add_column("dominant term", overflow="fold", min_width=13)
    table.add_column("cond(X)", no_wrap=True)
    table.add_column("flagged", overflow="fold", min_width=7)
    table.add_column(dates, no_wrap=True)
    rows = [
        ("1 (tied)" if line.get("tied") else str(line.get("rank", i)), line)
        for i, line in enumerate(result["suggestions"], start=1)
    ]
    if result["builtin"]:
        rows.append((f"built-in {result['builtin']['set']}", result["builtin"]))
    for label, line in rows:
        table.add_row(
            label,
            line["weak"],
            "\n".join(line["polarized"]),
            f"{line['total_rmse_pp']:.2f}±{line['total_rmse_se_pp']:.2f}",
            f"{line['bias_pp']:+.2f}",
            f"{100 * line['fraction_beyond_5pp']:.1f} %",
            f"{line['dominant_term']} {line['dominant_rmse_pp']:.2f}",
            f"{line['condition_number']:.0f}",
            ", ".join(line.get("flagged", [])) or "—",
            "\n".join(line.get("dates", [])) if plan else " → ".join(line["common_visibility"]) or "—",
            end_section=True,
        )
    console.print(table)
    if result["suggestions"] and result["suggestions"][0].get("members"):
        console.print(f"values of #1: {_member_sources(result['suggestions'][0])}")
    tied = [line for line in result["suggestions"] if line.get("tied")]
    if len(tied) > 1:
        console.print(
            f"{len(tied)} triplets are tied with the best (within 2 combined Monte Carlo standard errors); "
            f"among them the order is by fewest flagged members, then most bands measured."
        )


@set_app.command("watch")
def set_watch(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(metavar="NAME")],
    off: Annotated[bool, typer.Option("--off", help="stop watching")] = False,
) -> None:
    """Watch a set: when an ingest moves a member's current fit, its saved budgets run again (as jobs of
    'polstd serve')."""
    from polstd.services.watched_sets import watch_set

    with catalog_uow(ctx) as uow:
        watched = watch_set(uow, name, not off)
    stdout_console().print(f"set {name} {'watched' if watched else 'no longer watched'}")
