"""``polstd select``."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table
from typer.core import TyperCommand

from polstd.json_text import strict_json
from polstd_cli.support import catalog_uow, stdout_console

#: The cuts as the candidate table's "unknown at" column names them (short: the column never truncates).
CUT_LABELS = {
    "ecliptic_latitude": "β",
    "gaia_g_max": "G",
    "no_bright_neighbour": "neighbours",
    "ruwe": "RUWE",
    "sample_faint": "faint",
    "sample_bright": "bright",
    "class_polarized": "p",
    "class_weak": "p",
    "not_variable": "variability",
}


def cuts_epilog() -> str:
    """The help's epilog: the criteria file's syntax and every cut with its options and defaults."""
    from polstd.catalog.selection import describe_cuts

    return (
        "A criteria file (--criteria FILE.toml) lists [[cut]] tables, applied in order, each with a name and "
        'the cut\'s options, for example:\n\n\b\n  [[cut]]\n  name = "ruwe"\n  max = 1.2\n\n'
        "The cuts, their options and defaults:\n\n\b\n"
        + "\n".join(f"  {line}" for line in describe_cuts().splitlines())
        + "\n\n--class polarized adds not_variable unless the file names it."
    )


class CutsHelpCommand(TyperCommand):
    """``polstd select``, whose help lists the cuts: computed when the help is shown, not at start-up."""

    def format_epilog(self, ctx, formatter) -> None:
        self.epilog = cuts_epilog()
        super().format_epilog(ctx, formatter)


def select_command(
    ctx: typer.Context,
    sample: Annotated[str, typer.Option(help="faint | bright | all")] = "all",
    pol_class: Annotated[str, typer.Option("--class", help="polarized | weak | all")] = "all",
    criteria_file: Annotated[
        str | None, typer.Option("--criteria", help="TOML list of [[cut]] tables")
    ] = None,
    csv_path: Annotated[str | None, typer.Option("--csv", help="write the candidates as CSV")] = None,
    ecsv_path: Annotated[str | None, typer.Option("--ecsv", help="write the candidates as ECSV")] = None,
    save: Annotated[str | None, typer.Option(help="store the candidates as a named selection")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print JSON only")] = False,
    limit: Annotated[int, typer.Option(help="rows of the candidate table to print")] = 50,
    unknown: Annotated[
        str,
        typer.Option(
            help="keep | drop the stars a cut cannot decide (a value it needs is missing: without Gaia data, "
            "every Gaia cut); kept ones name those cuts"
        ),
    ] = "drop",
) -> None:
    """Apply the selection cuts: the funnel, then the candidates."""
    from polstd.services.candidate_selection import (
        export_candidates,
        run_selection,
        save_selection,
        selection_json,
    )

    with catalog_uow(ctx) as uow:
        result = run_selection(uow, sample, pol_class, criteria_file, unknown)
        saved = save_selection(uow, save, result) if save else None
    if csv_path:
        export_candidates(result, csv_path, "csv")
    if ecsv_path:
        export_candidates(result, ecsv_path, "ecsv")
    if as_json:
        typer.echo(strict_json(selection_json(result)))
        return
    console = stdout_console()
    kept = result.unknown == "keep"
    funnel = Table(
        title="Selection funnel",
        caption="unknown: a value the cut needs is missing ("
        + (
            "kept, and named in the candidates' 'unknown at'"
            if kept
            else "not kept; --unknown keep keeps them"
        )
        + "; counted here)",
    )
    for column in ("cut", "criterion", "considered", "remaining", "unknown"):
        funnel.add_column(column)
    for step in result.funnel:
        funnel.add_row(
            step.cut, step.description, f"{step.considered:,}", f"{step.remaining:,}", f"{step.unknown:,}"
        )
    console.print(funnel)
    table = Table(  # no box: twelve columns of values in 120 characters, none truncated
        title=f"{len(result.candidates):,} candidates"
        + (f" (first {limit})" if len(result.candidates) > limit else ""),
        box=None,
        header_style="bold",
    )
    columns = ["star", "RA", "Dec", "β", "G", "V", "RUWE", "p [%]", "p from", "class", "sample"]
    for column in columns + (["unknown at"] if kept else []):
        table.add_column(column, no_wrap=column != "star")

    def fmt(x, d=2):
        return "—" if x is None else f"{x:.{d}f}"

    for c in result.candidates[:limit]:
        table.add_row(
            c["star"],
            fmt(c["ra"], 4),
            fmt(c["dec"], 4),
            fmt(c["ecl_lat"], 1),
            fmt(c["G"]),
            fmt(c["V"]),
            fmt(c["ruwe"]),
            fmt(c["p_pct"], 3),
            c["p_origin"],
            c["class"] or "—",
            c["sample"] or "—",
            *([", ".join(CUT_LABELS.get(cut, cut) for cut in c["unknown_at"]) or "—"] if kept else []),
        )
    console.print(table)
    if saved is not None:
        console.print(f"saved as selection {save!r}")
    if not result.candidates and any(step.unknown for step in result.funnel) and not kept:
        console.print(
            "no candidate: some cuts could not decide (see 'unknown'); --unknown keep keeps those stars, "
            "'polstd gaia crossmatch' (or 'gaia query' and 'gaia import' offline) fills the Gaia values"
        )
