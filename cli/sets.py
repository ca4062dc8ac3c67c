"""``polstd sets``: the calibrator sets with their per-band values."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from rich.table import Table

from polstd.services.sets import summarize_sets
from polstd_cli.support import catalog_session, stdout_console


def sets_command(ctx: typer.Context,
                 as_json: Annotated[bool, typer.Option("--json", help="print JSON")] = False) -> None:
    """List the calibrator sets with their calibrator values in each CGI band."""
    with catalog_session(ctx) as session:
        summaries = summarize_sets(session)
    if as_json:
        typer.echo(json.dumps([
            {"set": s.name, "scenario": s.scenario, "builtin": s.builtin, "description": s.description,
             "calibrator_noise_pct": s.calibrator_noise_pct, "dither": s.dither,
             "members": [{"name": n, "role": r} for n, r in zip(s.member_names, s.roles, strict=True)],
             "bands": {band: None if values is None else [
                 {"star": v.calibrator.name, "role": v.calibrator.role, "p_pct": v.calibrator.p_pct,
                  "p_err_pct": v.calibrator.p_err_pct, "pa_deg": v.calibrator.pa_deg,
                  "pa_err_deg": v.calibrator.pa_err_deg, "origin": v.origin} for v in values]
                 for band, values in s.values_by_band.items()}}
            for s in summaries]))
        return
    console = stdout_console()
    for s in summaries:
        bands = [b for b, v in s.values_by_band.items() if v is not None]
        table = Table(title=f"{s.name} ({s.scenario}{', built-in' if s.builtin else ''}) — {s.description or ''}",
                      caption=("calibrator noise default "
                               f"{s.calibrator_noise_pct if s.calibrator_noise_pct is not None else 0.33} %; "
                               f"dither {'on' if s.dither else 'off'}"))
        table.add_column("role")
        table.add_column("calibrator")
        for band in bands:
            table.add_column(f"p B{band} [%]", justify="right")
            table.add_column(f"PA B{band} [°]", justify="right")
        table.add_column("from")
        for i, (name, role) in enumerate(zip(s.member_names, s.roles, strict=True)):
            cells = []
            origin = ""
            for band in bands:
                v = s.values_by_band[band][i]
                cells += [f"{v.calibrator.p_pct:.3f} ± {v.calibrator.p_err_pct:.3f}",
                          f"{v.calibrator.pa_deg:.1f} ± {v.calibrator.pa_err_deg:.1f}"]
                origin = v.origin
            table.add_row(role, name, *cells, origin)
        console.print(table)
