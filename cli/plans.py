"""``polstd plan SET``: the budget-optimal dates and rolls of a calibrator set's observations."""

from __future__ import annotations

from dataclasses import replace
from typing import Annotated, Any

import typer
from rich.table import Table

from polstd.formatting import format_pp
from polstd.json_text import strict_json
from polstd_cli.support import (
    DETECTOR_RESPONSE_HELP,
    SchedulerOption,
    WorkersOption,
    api_catalog,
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
    goal_pp: Annotated[
        float | None,
        typer.Option("--goal-pp", help="the least calibration time whose budget is at most this, pp"),
    ] = None,
    time_budget_h: Annotated[
        float | None, typer.Option("--time-budget-h", help="the lowest budget within this many hours")
    ] = None,
    visit_overhead_s: Annotated[
        float | None,
        typer.Option(help="slew, settle and acquisition per member visit, s [1800, a placeholder]"),
    ] = None,
    roll_change_s: Annotated[
        float | None, typer.Option(help="each roll change within a visit, s [600, a placeholder]")
    ] = None,
    throughput_scale: Annotated[
        float, typer.Option(help="multiplies cgi-eetc's throughput in the exposure model (0.1-2)")
    ] = 1.0,
    time_plot: Annotated[
        str | None, typer.Option(help="also write the budget-versus-time figure (PNG)")
    ] = None,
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
        goal_pp=goal_pp,
        time_budget_h=time_budget_h,
        throughput_scale=throughput_scale,
    )
    if visit_overhead_s is not None or roll_change_s is not None:  # the placeholders stay the library's
        request = replace(
            request,
            visit_overhead_s=request.visit_overhead_s if visit_overhead_s is None else visit_overhead_s,
            roll_change_s=request.roll_change_s if roll_change_s is None else roll_change_s,
        )
    with catalog_uow(ctx) as uow, execution(workers, scheduler) as executor:
        if save:
            check_plan_name(uow, save)
        plan = plan_set(uow, request, executor=executor).to_dict()
        if save:
            plan["id"] = save_plan(uow, plan, save)
            plan["name"] = save
    if time_plot:
        from polstd.plots import save_figure, time_curve_figure

        time_plot = str(save_figure(time_curve_figure(plan), time_plot))
    if as_json:
        typer.echo(strict_json(plan))
        return
    render_plan(plan)
    if time_plot:
        stdout_console().print(f"budget-versus-time figure: {time_plot}")
    if save:
        stdout_console().print(
            f"saved as plan {save!r} (#{plan['id']}): run 'polstd budget {plan['set']} --band {plan['band']} "
            f"--plan {save} --target-pa all'"
        )


@plan_app.command("followup")
def followup_command(
    ctx: typer.Context,
    set_name: Annotated[str, typer.Argument(metavar="SET", help="calibrator set (see 'polstd sets')")],
    band: Annotated[int, typer.Option("--band", help="CGI band: 1 or 4")],
    goal_pp: Annotated[
        float | None, typer.Option("--goal-pp", help="rank first what reaches this budget, pp")
    ] = None,
    start: Annotated[
        str | None, typer.Option(help="first night of the HONIR period, YYYY-MM-DD [today, UTC]")
    ] = None,
    days: Annotated[int, typer.Option(help="length of the HONIR period, days (1-730)")] = 365,
    realizations: Annotated[
        int, typer.Option("-n", "--realizations", help="realizations of each budget")
    ] = 20_000,
    seed: Annotated[int | None, typer.Option(help="random seed [polstd's default seed]")] = None,
    plan: Annotated[
        str | None, typer.Option(help="a saved plan's geometry instead of the set's default")
    ] = None,
    values: Annotated[
        str | None, typer.Option(help="calibrator values: published | current | fit:ID | fit:ID1,ID2,ID3")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object and nothing else")] = False,
) -> None:
    """Which HONIR sets would lower the set's budget most: each member's share of the budget, the budget after
    1, 3, 6 and 12 more sets, and when HONIR can observe it."""
    with api_catalog(ctx) as catalog:
        data = catalog.followup(
            set_name,
            band,
            goal_pp=goal_pp,
            start=start,
            days=days,
            n=realizations,
            seed=seed,
            plan=plan,
            values=values,
        )
    if as_json:
        typer.echo(strict_json(data))
        return
    render_followup(data)


def render_followup(data: dict[str, Any]) -> None:
    """The members' sensitivities, then the first recommendations."""
    console = stdout_console()
    precision = data["precision"]
    members = Table(
        title=f"Set {data['set']}, Band {data['band']}: budget {data['budget_pp']:.2f} pp ({data['objective']})",
        caption=f"HONIR per set: σ² = {precision['systematic_pct']:.3g}² + {precision['photon_pct_at_v10']:.3g}² "
        f"10^(0.4 (V − 10)) % ({precision['source']}); sets in {', '.join(data['bands'])}",
    )
    for column in (
        "member",
        "V",
        "σp / σPA",
        "without σp",
        "without σPA",
        "after 1 / 3 / 6 / 12 sets",
        "HONIR",
    ):
        members.add_column(column)
    for m in data["members"]:
        after = " / ".join(f"{o['budget_after_pp']:.2f}" for o in m["options"])
        seen = m["observable"]
        members.add_row(
            m["star"],
            "—" if m["v_mag"] is None else f"{m['v_mag']:.2f}",
            f"{m['p_err_pct']:.3g} % / {m['pa_err_deg']:.3g}°",
            f"{m['budget_without_p_error_pp']:.2f}",
            f"{m['budget_without_pa_error_pp']:.2f}",
            after,
            ", ".join(seen["months"][:3]) + (" …" if len(seen["months"]) > 3 else "")
            if seen and seen["months"]
            else "not observable",
        )
    console.print(members)
    goal = data["goal_pp"]
    for r in data["recommendations"][:5]:
        reach = (
            "" if goal is None else (" — reaches the goal" if r["reaches_goal"] else " — short of the goal")
        )
        console.print(
            f"{r['star']}: {r['sets']} set(s) in {', '.join(r['bands'])} ({r['honir_time_s'] / 60:.0f} min) → "
            f"{r['budget_after_pp']:.2f} pp{reach}"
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
    time = plan.get("time") or {}
    if "unavailable" in time:
        console.print(f"observing time: not computed ({time['unavailable']})")
    elif time:
        render_time(time)
    noise = plan["calibrator_noise_pct"]
    own_noise = not time.get("goal") or "default" in time["goal"]  # what polstd budget takes by default
    noise_option = "" if own_noise else f" --noise-cal {','.join(repr(float(x)) for x in noise)}"
    console.print(  # a command to copy: never wrapped
        f"run it: polstd budget {plan['set']} --band {plan['band']} --member-rolls '{plan['member_rolls']}' "
        f"--target-pa all{noise_option}",
        soft_wrap=True,
    )


def render_time(time: dict[str, Any]) -> None:
    """Each member's visit (noise, ND, cost), the total, and the curve's marks."""
    console = stdout_console()
    table = Table(
        title=f"Observing time ({time['noise_source']})",
        caption=f"a visit: both rolls, both prisms, {time['overheads']['per_frame_s']:g} s per frame, "
        f"{time['overheads']['visit_s']:g} s per visit and {time['overheads']['roll_change_s']:g} s per roll "
        "change (placeholders)",
    )
    for column in ("member", "noise per channel", "ND", "visit [s]"):
        table.add_column(column)
    for member in time["members"]:
        table.add_row(
            member["star"], f"{member['noise_pct']:.3g} %", member["nd"] or "—", f"{member['visit_s']:.0f}"
        )
    console.print(table)
    goal = time["goal"]
    met = "" if time["goal_met"] else " — NOT MET"
    aim = (
        f"goal {goal['goal_pp']:g} pp"
        if goal.get("goal_pp") is not None
        else f"within {goal['time_budget_h']:g} h"
        if goal.get("time_budget_h") is not None
        else "the set's own noise"
    )
    console.print(
        f"{aim}{met}: {time['budget_pp']:.2f} pp in {time['total_h']:.2f} h "
        f"(floor {time['floor_pp']:.2f} pp; with every calibrator at the ladder's tightest noise {time['limit_pp']:.2f} pp)"
    )
    marks = ", ".join(
        f"{k}: {v / 3600:.2f} h" if v is not None else f"{k}: not reached" for k, v in time["marks_s"].items()
    )
    console.print(f"time to: {marks}")
