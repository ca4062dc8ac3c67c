"""Sphinx extension: the exposure model's tables, computed at every docs build (``_generated/exposure_tables.md``).

* the exposure table (V = 5, 7, 9, 11; Bands 1 and 4; FPM and ND225; 0.33, 0.10 and 0.03 % per channel);
* three cases against cgi-eetc's recipe and SNR formula, evaluated here from their published form;
* the saturation limits, and the detector setting at which the paper's "V ≈ 10.9 saturates without ND" holds;
* the throughput scale's effect and the two enclosed fractions.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from polstd.budget.configuration import BudgetRequest, enclosed_flux
from polstd.errors import InputError
from polstd.exposure.calculator import ExposureRequest, StarBrightness, _photon_flux, channel_flux, exposure
from polstd.exposure.detector import excess_noise_factor, settings_for_noise
from polstd.exposure.instrument import BAND_MASKS, ND_CURVES, PRISM_CURVES, cgi_instrument
from polstd.polarimetry.spectra import KuruczGrid, stellar_spectrum

SPECTRA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "spectra" / "kurucz91_logg45"
GOALS = (0.33, 0.10, 0.03)
CONFIGURATIONS = (("1", "fpm", None), ("1", "nd", "ND225"), ("4", "fpm", None), ("4", "nd", "ND225"))


def _spectrum():
    grid = KuruczGrid(SPECTRA) if SPECTRA.is_dir() else None
    return stellar_spectrum(5800.0, grid)


def _cell(star, band, scenario, nd, goal) -> str:
    try:
        result = exposure(star, ExposureRequest(band=band, scenario=scenario, nd=nd, noise_pct=goal))
    except InputError as error:
        return "saturates" if "saturates" in str(error) else "> 1000 frames"
    first = result.prisms[0].settings
    return f"{result.visit_wall_s:.0f} s ({first.frames}×{first.frame_time_s:.3g} s, g {first.em_gain:.3g})"


def exposure_table() -> str:
    spectrum = _spectrum()
    header = "| V | configuration | " + " | ".join(f"{g:g} %" for g in GOALS) + " |"
    lines = [header, "|" + " --- |" * (2 + len(GOALS))]
    for v in (5.0, 7.0, 9.0, 11.0):
        star = StarBrightness(v, spectrum, "given")
        for band, scenario, nd in CONFIGURATIONS:
            label = f"Band {band} {scenario}{' ' + nd if nd else ''}"
            cells = [_cell(star, band, scenario, nd, g) for g in GOALS]
            lines.append(f"| {v:g} | {label} | " + " | ".join(cells) + " |")
    return (
        "\n".join(lines)
        + f"\n\nSpectrum: {spectrum.label}. Each cell: the visit's wall-clock time (both prisms, "
        "with the 3.264 s per-frame overhead) and the first prism's frames × frame time and EM gain."
    )


def _eetc_recipe_rate(star, band, scenario, nd, instrument) -> float:
    """cgi-eetc's recipe: the photon rate through the CFAM filter at the telescope, times the product of every other
    element's throughput at the filter's mean wavelength (its ``calc_flux_rate``), halved for one channel."""
    wavelength = instrument.wavelength_nm
    lyot, fpam_open, cfam = BAND_MASKS[band]
    cfam_curve = instrument.curves[cfam]
    photons = _photon_flux(star, instrument)
    in_filter = instrument.collecting_area_cm2 * np.trapezoid(photons * cfam_curve, wavelength)
    centre = float(np.trapezoid(wavelength * cfam_curve, wavelength) / np.trapezoid(cfam_curve, wavelength))
    fpam = ND_CURVES[nd] if nd else fpam_open
    others = (*instrument.coating_curves, lyot, fpam, "fsam_open", PRISM_CURVES["WP0"])
    thpt = np.prod([np.interp(centre, wavelength, instrument.curves[name]) for name in others])
    return 0.5 * float(in_filter * thpt)


def _eetc_resel_noise(flux, settings, excam, footprint_scale: bool = True) -> float:
    """cgi-eetc's resel SNR (``_SNR_CR_resel``): the per-pixel SNR at the aperture's mean pixel flux, its cosmic-ray
    footprint scaled by √(4 n / π) (or not, ``footprint_scale=False``: polstd's per-pixel loss), times √n."""
    n = flux.aperture_pixels
    per_pixel = flux.enclosed_fraction * flux.rate_e_per_s / n
    t, g, frames = settings.frame_time_s, settings.em_gain, settings.frames
    area = (math.sqrt(4 * n / math.pi) if footprint_scale else 1.0) * excam.pixel_area_m2
    survival = math.exp(-excam.cosmic_rate_per_m2_s * area * excam.cosmic_footprint_pixels * t)
    enf = float(excess_noise_factor(g, excam.em_elements))
    den = math.sqrt(
        excam.read_noise_e**2 / g**2 + enf**2 * (per_pixel * t + excam.dark_e_per_s * t + excam.cic_e)
    )
    return 1.0 / (math.sqrt(frames * survival) * per_pixel * t / den * math.sqrt(n))


def eetc_comparison() -> str:
    instrument, spectrum = cgi_instrument(), _spectrum()
    lines = [
        "| case | rate polstd (e⁻/s/channel) | rate, cgi-eetc's recipe | ratio | noise polstd | noise, cgi-eetc's "
        "resel SNR | ratio | the same with polstd's per-pixel cosmic-ray loss | ratio |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for v, band, scenario, nd, goal in (
        (7.0, "1", "nd", "ND225", 0.10),
        (9.0, "4", "fpm", None, 0.10),
        (11.0, "1", "fpm", None, 0.03),
    ):
        star = StarBrightness(v, spectrum, "given")
        result = exposure(star, ExposureRequest(band=band, scenario=scenario, nd=nd, noise_pct=goal))
        first = result.prisms[0]
        recipe = _eetc_recipe_rate(star, band, scenario, nd, instrument)
        theirs = 100 * _eetc_resel_noise(first.flux, first.settings, instrument.excam)
        per_pixel = 100 * _eetc_resel_noise(
            first.flux, first.settings, instrument.excam, footprint_scale=False
        )
        ours = 100 * first.settings.noise_frac
        label = f"V {v:g}, Band {band} {scenario}{' ' + nd if nd else ''}, {goal:g} %"
        lines.append(
            f"| {label} | {first.flux.rate_e_per_s:.4g} | {recipe:.4g} | {first.flux.rate_e_per_s / recipe:.3f} "
            f"| {ours:.4f} % | {theirs:.4f} % | {ours / theirs:.3f} | {per_pixel:.4f} % | {ours / per_pixel:.3f} |"
        )
    return "\n".join(lines)


def brightest_unsaturated(band, scenario, nd, spectrum) -> float:
    """The brightest V (0.01 mag) that fits the wells at the shortest frame in some mode."""
    instrument = cgi_instrument()
    request = ExposureRequest(band=band, scenario=scenario, nd=nd, noise_pct=100.0)

    def fits(v: float) -> bool:
        flux = channel_flux(StarBrightness(v, spectrum, "given"), request, nd, "WP0", instrument)
        return settings_for_noise(flux, instrument.excam, 1.0, dithered=False).failure != "saturated"

    low, high = -2.0, 20.0
    while high - low > 0.005:
        mid = 0.5 * (low + high)
        low, high = (low, mid) if fits(mid) else (mid, high)
    return high


def saturation_section() -> str:
    instrument, spectrum = cgi_instrument(), _spectrum()
    excam = instrument.excam
    rows = ["| configuration | brightest V at the shortest frame (0.1 s) |", "| --- | --- |"]
    for band, scenario, nd in (*CONFIGURATIONS, ("1", "nd", "ND475"), ("4", "nd", "ND475")):
        label = f"Band {band} {scenario}{' ' + nd if nd else ''}"
        limit = brightest_unsaturated(band, scenario, nd, spectrum)
        rows.append(
            f"| {label} | {'brighter than −2 (none saturates)' if limit < -1.99 else f'{limit:.2f}'} |"
        )
    request = ExposureRequest(band="1", scenario="fpm", noise_pct=100.0)
    peak = channel_flux(
        StarBrightness(10.9, spectrum, "given"), request, None, "WP0", instrument
    ).peak_e_per_pixel_per_s
    well = excam.full_well_fraction * excam.full_well_e
    # b + k√b = well  →  √b = (−k + √(k² + 4 well)) / 2
    b = ((-excam.well_sigmas + math.sqrt(excam.well_sigmas**2 + 4 * well)) / 2) ** 2
    t_unit_gain = b / peak
    em_well = excam.em_full_well_fraction * excam.em_full_well_e
    gains = np.geomspace(1, excam.max_em_gain, 20001)
    signal = peak * excam.min_frame_s + excam.cic_e
    em = gains * signal + excam.well_sigmas * excess_noise_factor(gains, excam.em_elements) * gains * np.sqrt(
        signal
    )
    g_limit = float(gains[np.argmax(em > em_well)])
    return "\n".join(rows) + (
        f"\n\nAt V = 10.9 the Band 1 FPM peak pixel receives {peak:.4g} e⁻/s. It reaches the usable image-area "
        f"well ({well:.0f} e⁻ less {excam.well_sigmas:g}σ) in a {t_unit_gain:.1f} s frame at unit gain, and the "
        f"EM register's ({em_well:.0f} e⁻) at the shortest frame ({excam.min_frame_s:g} s) above an EM gain of "
        f"{g_limit:.0f}. So the paper's statement that stars brighter than V ≈ 10.9 saturate without the ND filter "
        f"holds in this model for frames of {t_unit_gain:.0f} s or longer at unit gain, or for EM gains above "
        f"{g_limit:.0f} at 0.1 s; with the default settings (the frame time and gain chosen per star) the "
        "brightest star that can be observed without ND is the one in the table above."
    )


def throughput_section() -> str:
    spectrum = _spectrum()
    rows = ["| visit | scale 0.33 | scale 0.5 | scale 1 (default) |", "| --- | --- | --- | --- |"]
    for v, band, scenario, nd in (
        (9.0, "4", "fpm", None),
        (9.0, "1", "nd", "ND225"),
        (11.0, "4", "nd", "ND225"),
    ):
        star = StarBrightness(v, spectrum, "given")
        cells = []
        for scale in (0.33, 0.5, 1.0):
            request = ExposureRequest(
                band=band, scenario=scenario, nd=nd, noise_pct=0.10, throughput_scale=scale
            )
            try:
                cells.append(f"{exposure(star, request).visit_wall_s:.0f} s")
            except InputError:
                cells.append("> 1000 frames")
        rows.append(
            f"| V {v:g}, Band {band} {scenario}{' ' + nd if nd else ''}, 0.1 % | " + " | ".join(cells) + " |"
        )
    airy, source = enclosed_flux(BudgetRequest(set_name="", band=1), dither=True)
    return "\n".join(rows) + (
        f"\n\nEnclosed fraction: the paper's 0.70 (the default of `polstd etc`) and polstd's {source}: "
        f"{airy:.3f} (`--f-enc airy`)."
    )


PLAN_SETS = (("fpm", 1), ("fpm", 4), ("nd", 1), ("nd", 4))
#: The throughput scales whose plan the page shows (1: cgi-eetc's curves; 0.33: Band 4's ~3× disagreement).
SCALES = (0.33, 0.5, 1.0)


def plan_time_section(figures: Path) -> str:
    """Every built-in set and band planned with ``--goal-pp 2.0`` (the documented defaults otherwise): the
    budget reached, the time, and the curve's marks; a figure of each curve in ``figures``."""
    import tempfile

    import polstd
    from polstd.plots import save_figure, time_curve_figure

    rows = [
        "| set | band | goal 2.0 pp: budget (worse sign) | total time | to 2 pp | to 1.5 pp | to 1.3× floor | "
        "floor | each member's noise per channel |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    pictures = []
    with (
        tempfile.TemporaryDirectory() as tmp,
        polstd.Catalog(f"sqlite:///{Path(tmp) / 'plans.sqlite'}") as cat,
    ):
        for name, band in PLAN_SETS:
            plan = cat.plan(name, band, goal_pp=2.0).to_dict()
            time = plan["time"]
            marks = [
                f"{v / 3600:.2f} h" if v is not None else "not reached" for v in time["marks_s"].values()
            ]
            noise = ", ".join(f"{m['star']} {m['noise_pct']:.3g} %" for m in time["members"])
            met = "" if time["goal_met"] else " (not met)"
            rows.append(
                f"| {name} | {band} | {time['budget_pp']:.2f} pp{met} | {time['total_h']:.2f} h | {marks[0]} | "
                f"{marks[1]} | {marks[2]} | {time['floor_pp']:.2f} pp | {noise} |"
            )
            figure = figures / f"time_curve_{name}_{band}.png"
            save_figure(time_curve_figure(plan), figure)
            pictures.append(
                f"```{{image}} /_generated/{figure.name}\n:alt: budget against time, set {name}, Band {band}\n```"
            )
        scaled = [
            cat.plan("nd", 4, goal_pp=2.0, throughput_scale=scale).to_dict()["time"] for scale in SCALES
        ]
    overheads = "1800 s per visit and 600 s per roll change (placeholders), 3.264 s per frame"
    scale_rows = ["| throughput scale | budget | total time | to 1.5 pp |", "| --- | --- | --- | --- |"]
    for scale, time in zip(SCALES, scaled, strict=True):
        to_15 = time["marks_s"]["1.5 pp"]
        scale_rows.append(
            f"| {scale:g} | {time['budget_pp']:.2f} pp | {time['total_h']:.2f} h | "
            f"{'not reached' if to_15 is None else f'{to_15 / 3600:.2f} h'} |"
        )
    return (
        "\n".join(rows)
        + f"\n\nOverheads: {overheads}.\n\nThe throughput scale's effect on a plan (nd, Band 4, `--goal-pp 2.0`):\n\n"
        + "\n".join(scale_rows)
        + "\n\n"
        + "\n\n".join(pictures)
    )


def generate(figures: Path | None = None) -> str:
    """The page's tables; with ``figures`` (a folder) the plans in time too, their figures written there."""
    sections = [
        "### Exposure for a noise goal\n\n" + exposure_table(),
        "### Against cgi-eetc's formulas\n\n" + eetc_comparison(),
        "### Saturation\n\n" + saturation_section(),
        "### Throughput scale and enclosed fraction\n\n" + throughput_section(),
    ]
    if figures is not None:
        sections.append("### Plans in observing time\n\n" + plan_time_section(figures))
    return "\n\n".join(sections) + "\n"


def write(app) -> None:
    target = Path(app.srcdir) / "_generated" / "exposure_tables.md"
    target.parent.mkdir(exist_ok=True)
    target.write_text(generate(target.parent))


def setup(app):
    app.connect("builder-inited", write)
    return {"parallel_read_safe": True}
