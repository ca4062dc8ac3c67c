"""``polstd plan SET``: the budget-optimal dates and rolls of a calibrator set's observations."""

from __future__ import annotations

from typing import Annotated, Any

import typer
from rich.table import Table

from polstd.formatting import format_pp
from polstd.json_text import strict_json
from polstd_cli.support import (
    DETECTOR_RESPONSE_HELP,
    SchedulerOption,
    WorkersOption,
    catalog_uow,
    execution,
    stdout_console,
)
from polstd_cli.visibility import EndOption, StartOption, plan_app


@plan_app.command("run")
def plan_command(
    ctx: typer.Context,
    set_name: Annotated[str, typer.Argument(metavar="SET", help="calibrator set (see 'polstd sets')")],
    band: Annotated[int, typer.Option("--band", help="CGI band: 1 or 4")],
    start: StartOption = None,
    end: EndOption = None,
    objective: Annotated[
        str, typer.Option(help="what the plan minimizes over the target PAs: mean | worst | pa=DEG")
    ] = "mean",
    sign: Annotated[
        str | None,
        typer.Option(
            help="roll sign convention: robust (the worse of θ' = θ ∓ PA_APER) | minus (polstd) | plus "
            "(corgidrp's generate_mueller_matrix_cal) [the catalog's convention: robust]"
        ),
    ] = None,
    realizations: Annotated[
        int, typer.Option("-n", "--realizations", help="realizations per run of the confirmation")
    ] = 20_000,
    screen_n: Annotated[int, typer.Option(help="realizations of the screening (joint run)")] = 2_000,
    seed: Annotated[int | None, typer.Option(help="random seed [polstd's default seed]")] = None,
    target_p: Annotated[str, typer.Option(help="target LPF(s), %")] = "20",
    target_pa: Annotated[str, typer.Option(help="target PAs: all (12 over 0-165°) or A,B,...")] = "all",
    axis_offset: Annotated[
        float | None,
        typer.Option(help="CGI polarization axis offset from the roll axis, deg [the catalog's convention]"),
    ] = None,
    values: Annotated[
        str | None, typer.Option(help="calibrator values: published | current | fit:ID | fit:ID1,ID2,ID3")
    ] = None,
    reconstruction: Annotated[
        str, typer.Option(help="how M is estimated: full (3x3) | corgidrp (six elements, M01 = M02 = 0)")
    ] = "full",
    detector_response: Annotated[str, typer.Option(help=DETECTOR_RESPONSE_HELP)] = "shared",
    save: Annotated[str | None, typer.Option(help="store the plan under this name")] = None,
    workers: WorkersOption = None,
    scheduler: SchedulerOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object and nothing else")] = False,
) -> None:
    """Choose each member's date and rolls to minimize the budget over the target PAs, then confirm it."""
    from polstd.budget.configuration import DEFAULT_SEED
    from polstd.services.plans import PlanRequest, check_plan_name, plan_set, save_plan

    request = PlanRequest(
        set_name=set_name,
        band=band,
        start=start,
        end=end,
        objective=objective,
        sign=sign,
        realizations=realizations,
        screen_realizations=screen_n,
        seed=DEFAULT_SEED if seed is None else seed,
        target_p_pct=target_p,
        target_pa_deg=target_pa,
        axis_offset_deg=axis_offset,
        values=values,
        reconstruction=reconstruction,
        detector_response=detector_response,
    )
    with catalog_uow(ctx) as uow, execution(workers, scheduler) as executor:
        if save:
            check_plan_name(uow, save)
        plan = plan_set(uow, request, executor=executor).to_dict()
        if save:
            plan["id"] = save_plan(uow, plan, save)
            plan["name"] = save
    if as_json:
        typer.echo(strict_json(plan))
        return
    render_plan(plan)
    if save:
        stdout_console().print(
            f"saved as plan {save!r} (#{plan['id']}): run 'polstd budget {plan['set']} --band {plan['band']} "
            f"--plan {save} --target-pa all'"
        )


@plan_app.command("list")
def list_command(
    ctx: typer.Context,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """List the saved plans."""
    from polstd.services.plan_listing import list_plans

    with catalog_uow(ctx) as uow:
        plans = list_plans(uow)
    if as_json:
        typer.echo(strict_json(plans))
        return
    table = Table(title="Saved plans")
    for column in (
        "name",
        "saved (UTC)",
        "set",
        "band",
        "objective",
        "mean rms [pp]",
        "convention",
        "polstd",
    ):
        table.add_column(column)
    for p in plans:
        table.add_row(
            p["name"],
            p["created_at"],
            p["set"],
            p["band"],
            p["objective"],
            format_pp(p["objective_pp"]),
            p["convention_version"],
            p["code_version"],
        )
    stdout_console().print(table)


@plan_app.command("show")
def show_command(
    ctx: typer.Context,
    name: Annotated[str, typer.Argument(metavar="NAME")],
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """Show a saved plan."""
    from polstd.services.plan_listing import saved_plan

    with catalog_uow(ctx) as uow:
        plan = saved_plan(uow, name)
    if as_json:
        typer.echo(strict_json(plan))
        return
    stdout_console().print(f"plan {plan['name']!r} (#{plan['id']}) saved {plan['created_at']}")
    render_plan(plan)


@plan_app.command("conventions")
def conventions_command(
    ctx: typer.Context,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False,
) -> None:
    """The instrument (roll) convention versions of the catalog; the first is current."""
    from polstd.services.plan_listing import conventions

    with catalog_uow(ctx) as uow:
        rows = conventions(uow)
    if as_json:
        typer.echo(strict_json(rows))
        return
    console = stdout_console()
    for k, row in enumerate(rows):
        console.print(
            f"{row['version']}{' (current)' if k == 0 else ''}: sign {row['sign']}, axis offset "
            f"{row['axis_offset_deg']:g}° — {row['description']}"
        )
        for key, source in row["sources"].items():
            console.print(f"  {key}: {source}")


def render_plan(plan: dict[str, Any]) -> None:
    """The members' dates and rolls, then the budget before → after, per sign, beside the floor."""
    console = stdout_console()
    table = Table(
        title=f"Plan for set {plan['set']}, CGI Band {plan['band']} — objective {plan['objective']} over the "
        f"target PAs, sign {plan['sign']}",
        caption="PA_APER: position angle of the instrument reference axis (Sun PA at the star + axis offset) "
        "at each roll",
    )
    for column in ("member", "role", "date", "rolls / PA_APER [°]", "also on"):
        table.add_column(column)
    for member in plan["members"]:
        others = [f"{a}…{b}" if a != b else a for a, b in member["windows"]]
        table.add_row(
            member["star"],
            member["role"],
            member["date"],
            ", ".join(f"{r:.1f}" for r in member["pa_aper_deg"]),
            "; ".join(others[:4]) + (" …" if len(others) > 4 else ""),
        )
    console.print(table)
    budgets = Table(
        title=f"LPF error budget, {plan['objective']} over the targets [pp] (N = {plan['realizations']:,}, "
        f"seed {plan['seed']})",
        caption="floor: the plan's geometry with perfect calibrators (detector and target noise only)",
    )
    for column in ("convention", "default geometry", "plan", "change", "floor", "plan / floor"):
        budgets.add_column(column, justify="right" if column != "convention" else "left")
    for sign in ("minus", "plus"):
        before, after = plan["before"][sign]["objective_pp"], plan["after"][sign]["objective_pp"]
        change = f"{100 * (after - before) / before:+.0f} %" if before else "—"
        budgets.add_row(
            f"{sign}: {plan['convention'][sign]}",
            format_pp(before),
            format_pp(after),
            change,
            format_pp(plan["after"][sign]["floor_pp"]),
            format_pp(plan["after"][sign]["ratio_to_floor"]),
        )
    console.print(budgets)
    summary = plan["summary"]
    console.print(
        f"convention {plan['convention'].get('version')}; plan ({plan['summary_sign']}): mean {summary['mean_rmse_pp']:.2f} pp, worst "
        f"{summary['worst_rmse_pp']:.2f} pp at target PA {summary['worst_target_pa_deg']:g}°"
    )
    console.print(  # a command to copy: never wrapped
        f"run it: polstd budget {plan['set']} --band {plan['band']} --member-rolls '{plan['member_rolls']}' "
        "--target-pa all",
        soft_wrap=True,
    )
