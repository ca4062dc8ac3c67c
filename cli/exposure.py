"""``polstd etc``: the exposure of one calibrator visit (the CGI exposure-time model)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table

from polstd.errors import InputError
from polstd.json_text import strict_json
from polstd_cli.support import api_catalog, stdout_console


def etc_command(
    ctx: typer.Context,
    star: Annotated[str | None, typer.Argument(metavar="[STAR]", help="a catalog star (or --vmag)")] = None,
    vmag: Annotated[float | None, typer.Option("--vmag", help="V, mag (instead of STAR)")] = None,
    sptype: Annotated[
        str | None, typer.Option("--sptype", help="spectral type with --vmag, e.g. G0V")
    ] = None,
    band: Annotated[int, typer.Option(help="CGI band: 1 or 4")] = 1,
    scenario: Annotated[str, typer.Option(help="fpm (no ND, star clear of the mask) | nd")] = "fpm",
    nd: Annotated[
        str | None, typer.Option("--nd", help="ND225 | ND475 (with --scenario nd; default ND225)")
    ] = None,
    noise: Annotated[float | None, typer.Option("--noise", help="goal: per-channel noise, %")] = None,
    snr: Annotated[
        float | None, typer.Option("--snr", help="goal: SNR of a channel's total flux (as budget --snr-cal)")
    ] = None,
    exposure_s: Annotated[
        float | None, typer.Option("--exposure-s", help="exposure per prism, s: the noise it gives")
    ] = None,
    frames: Annotated[int | None, typer.Option("--frames", help="frames of --exposure-s")] = None,
    frame_time: Annotated[float | None, typer.Option("--frame-time", help="fix the frame time, s")] = None,
    em_gain: Annotated[float | None, typer.Option("--em-gain", help="fix the EM gain")] = None,
    dither: Annotated[
        bool, typer.Option("--dither/--no-dither", help="3x3 dither: frames in multiples of 9")
    ] = True,
    f_enc: Annotated[
        str | None, typer.Option("--f-enc", help="enclosed fraction: paper (0.70) | airy | a number")
    ] = None,
    throughput_scale: Annotated[
        float, typer.Option("--throughput-scale", help="multiplies cgi-eetc's throughput (0.1-2)")
    ] = 1.0,
    spectra: Annotated[str | None, typer.Option("--spectra", help="Kurucz grid directory")] = None,
    as_json: Annotated[bool, typer.Option("--json")] = False,
) -> None:
    """Count rate, saturation, noise and the cheapest detector setting of one calibrator visit.

    Give a goal: --noise PCT, --snr S, or --exposure-s T [--frames N]. exposure_s and wall_s are one
    Wollaston prism's frames (its two channels); visit_wall_s is both prisms'."""
    if sum(x is not None for x in (noise, snr, exposure_s)) != 1:
        raise InputError("give exactly one goal: --noise PCT, --snr S or --exposure-s T")
    if star is not None and vmag is not None:
        raise InputError("give either STAR or --vmag, not both")
    if star is None and vmag is None:
        raise InputError("give a catalog STAR or --vmag V")
    with api_catalog(ctx) as catalog:
        result = catalog.etc(
            star,
            band=band,
            scenario=scenario,
            nd=nd,
            vmag=vmag,
            sptype=sptype,
            noise_pct=noise,
            snr=snr,
            exposure_s=exposure_s,
            frames=frames,
            frame_time_s=frame_time,
            em_gain=em_gain,
            dithered=dither,
            f_enc=f_enc,
            throughput_scale=throughput_scale,
            spectra_dir=spectra,
        )
    data = result.to_dict()
    if as_json:
        typer.echo(strict_json(data))
        return
    _print(data)


def _print(data: dict) -> None:
    console = stdout_console()
    what = data["star"] or f"V = {data['v_mag']:.2f}"
    nd = f" {data['nd']}" if data["nd"] else ""
    table = Table(
        title=f"{what}, Band {data['band']} {data['scenario']}{nd} ({data['spectrum']}; {data['v_source']})",
        caption=f"per channel; throughput scale {data['throughput_scale']:g}; f_enc {data['enclosed_fraction']:.3f}",
    )
    for column in (
        "prism",
        "rate e⁻/s",
        "peak e⁻/pix/s",
        "frame s",
        "frames",
        "gain",
        "mode",
        "exposure s",
        "wall s",
        "noise %",
    ):
        table.add_column(column)
    for p in data["prisms"]:
        table.add_row(
            p["prism"],
            f"{p['rate_e_per_s_per_channel']:.4g}",
            f"{p['peak_e_per_pixel_per_s']:.4g}",
            f"{p['frame_time_s']:.3g}",
            str(p["frames"]),
            f"{p['em_gain']:.3g}",
            p["mode"],
            f"{p['exposure_s']:.4g}",
            f"{p['wall_s']:.4g}",
            f"{p['noise_pct']:.3g}",
        )
    console.print(table)
    console.print(f"visit (both prisms): {data['visit_wall_s']:.0f} s wall clock")
