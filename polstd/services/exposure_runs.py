"""``polstd etc``: a calibrator visit's exposure, for a catalog star or a V magnitude and spectral type."""

from __future__ import annotations

import math
from dataclasses import dataclass

from polstd.budget.configuration import DEFAULT_NOISE_CAL_PCT, BudgetRequest, enclosed_flux
from polstd.budget.observing_time import cheapest_visit
from polstd.errors import InputError, NotFoundError
from polstd.exposure.calculator import (
    PAPER_ENCLOSED_FRACTION,
    ExposureRequest,
    ExposureResult,
    StarBrightness,
    exposure,
    noise_goal_from_snr,
    v_from_gaia,
    visits_over_nd_filters,
)
from polstd.polarimetry.passbands import cgi_band
from polstd.polarimetry.spectra import KuruczGrid, estimate_teff, stellar_spectrum

#: ``--f-enc`` choices besides a number: the paper's value, or polstd's dithered Airy PSF (as the budget uses).
ENCLOSED_FRACTION_CHOICES = ("paper", "airy")


def brightness(
    *,
    name: str | None = None,
    v_mag: float | None = None,
    spectral_type: str | None = None,
    gaia_g: float | None = None,
    bp_rp: float | None = None,
    spectra_dir: str | None = None,
) -> StarBrightness:
    """V (else from Gaia G and BP−RP) and a spectrum (Kurucz when a grid is found, else a blackbody).

    Parameters
    ----------
    name
        The star's name, for the result.
    v_mag, spectral_type, gaia_g, bp_rp
        What is known of the star.
    spectra_dir
        A Kurucz grid (default: ``$POLSTD_SPECTRA``).

    Returns
    -------
    StarBrightness
        V with its source and the spectrum.
    """
    if v_mag is not None and math.isfinite(v_mag):
        v, v_source = float(v_mag), "V given" if name is None else "V from the catalog"
    elif gaia_g is not None and bp_rp is not None:
        v, v_source = (
            v_from_gaia(gaia_g, bp_rp),
            f"V from Gaia G {gaia_g:.2f}, BP-RP {bp_rp:.2f} (Riello+2021)",
        )
    else:
        raise InputError(f"{name or 'the star'} has no V and no Gaia G and BP-RP: give --vmag", field="vmag")
    teff = estimate_teff(bp_rp, spectral_type)
    spectrum = stellar_spectrum(teff.teff_k, KuruczGrid.locate(spectra_dir))
    return StarBrightness(v, spectrum, v_source, name)


def catalog_brightness(uow, name: str, spectra_dir: str | None = None) -> StarBrightness:
    """:func:`brightness` for a catalog star (NotFoundError with the closest names otherwise)."""
    with uow:
        star = uow.stars.get(name)
    return brightness(
        name=star.name,
        v_mag=star.v_mag,
        spectral_type=star.spectral_type,
        gaia_g=star.gaia_g,
        bp_rp=star.bp_rp,
        spectra_dir=spectra_dir,
    )


def enclosed_fraction(choice: str | float | None, band: str) -> tuple[float, str]:
    """The enclosed fraction: ``paper`` (0.70, the default), ``airy`` (the budget's dithered Airy value) or a number."""
    if choice is None or choice == "paper":
        return PAPER_ENCLOSED_FRACTION, "the paper's 0.70 (2 λ/D aperture, 3×3 dither, its §4.3)"
    if choice == "airy":
        value, source = enclosed_flux(BudgetRequest(set_name="", band=band), dither=True)
        return value, source
    try:
        value = float(choice)
    except (TypeError, ValueError):
        raise InputError(
            f"expected paper, airy or a number in (0, 1], got {choice!r}", field="f_enc"
        ) from None
    return value, "given"


@dataclass(frozen=True, kw_only=True)
class VisitCommand:
    """What ``polstd etc`` asks for: the configuration, one goal and the parts of the setting it fixes.

    Attributes
    ----------
    band, scenario, nd
        Band 1 or 4; ``fpm`` or ``nd`` (ND225 / ND475).
    noise_pct, snr, exposure_s
        The goal (one of them): per-channel noise (%), total-flux SNR (converted as ``polstd budget
        --snr-cal`` does), or the exposure per prism (s).
    frames, frame_time_s, em_gain
        Fix part of the setting.
    dithered
        A 3×3 dither (frames in multiples of 9).
    f_enc
        ``paper``, ``airy`` or a number.
    throughput_scale
        Multiplies the throughput (1 = cgi-eetc's curves).
    """

    band: int | str
    scenario: str = "fpm"
    nd: str | None = None
    noise_pct: float | None = None
    snr: float | None = None
    exposure_s: float | None = None
    frames: int | None = None
    frame_time_s: float | None = None
    em_gain: float | None = None
    dithered: bool = True
    f_enc: str | float | None = None
    throughput_scale: float = 1.0


def run_exposure(star: StarBrightness, command: VisitCommand) -> ExposureResult:
    """The visit's exposure for the command's goal.

    Parameters
    ----------
    star
        V and the spectrum.
    command
        The configuration and the goal.

    Returns
    -------
    ExposureResult
        Both prisms' settings.
    """
    band_name = cgi_band(command.band).name
    fraction, fraction_source = enclosed_fraction(command.f_enc, band_name)
    noise_pct = command.noise_pct
    if command.snr is not None:
        if noise_pct is not None:
            raise InputError("give either --noise or --snr, not both", field="snr")
        noise_pct = noise_goal_from_snr(command.snr, fraction)
    request = ExposureRequest(
        band=band_name,
        scenario=command.scenario,
        nd=command.nd,
        noise_pct=noise_pct,
        exposure_s=command.exposure_s,
        frames=command.frames,
        frame_time_s=command.frame_time_s,
        em_gain=command.em_gain,
        dithered=command.dithered,
        enclosed_fraction=fraction,
        enclosed_fraction_source=fraction_source,
        throughput_scale=command.throughput_scale,
    )
    return exposure(star, request)


def _least_noise(star: StarBrightness, request: ExposureRequest) -> ExposureResult:
    """The exposure's least-noise ND filter in the ``nd`` scenario (the only configuration in ``fpm``)."""
    visits, refusals = visits_over_nd_filters(star, request)
    if not visits:
        raise refusals[0]
    return min(visits, key=lambda v: v.noise_pct)


def member_exposures(values: float | tuple[float, ...]) -> tuple[float, float, float]:
    """``--exposure-s``: one value for the three members or one each."""
    seconds = (values,) * 3 if isinstance(values, (int, float)) else tuple(values)
    if len(seconds) != 3:
        raise InputError(
            f"give one exposure or three (weak star first), got {len(seconds)}", field="exposure_s"
        )
    return (float(seconds[0]), float(seconds[1]), float(seconds[2]))


def exposure_noise(
    uow, request, set_values, saved_plan=None
) -> tuple[tuple[float, float, float], str] | None:
    """The calibrators' noise (%) from the exposure model, and its origin: for ``request.exposure_s`` (seconds
    of frames per prism and roll), else a saved plan's chosen exposures; None when neither applies.

    Parameters
    ----------
    uow
        The unit of work (the members' photometry).
    request
        The budget's request (``exposure_s``, ``noise_cal_pct``, ``snr_cal``).
    set_values
        The set in the band (its scenario and members).
    saved_plan
        The plan the budget uses, or None.

    Returns
    -------
    tuple or None
        The three noises and where they come from.
    """
    if request.exposure_s is None:
        return _plan_noise(request, saved_plan)
    seconds = member_exposures(request.exposure_s)
    noises, parts = [], []
    for member, t in zip(set_values.members, seconds, strict=True):
        star = catalog_brightness(uow, member.calibrator.name)
        config = ExposureRequest(band=set_values.band, scenario=set_values.scenario, exposure_s=t)
        result = _least_noise(star, config)
        first = result.prisms[0].settings
        noises.append(result.noise_pct)
        nd = f" {result.nd}" if result.nd else ""
        parts.append(
            f"{star.name} {t:g} s per prism{nd} ({first.frames}×{first.frame_time_s:.3g} s, gain "
            f"{first.em_gain:.3g}) → {result.noise_pct:.3g} %"
        )
    return (noises[0], noises[1], noises[2]), "exposure model: " + "; ".join(parts)


def _plan_noise(request, saved_plan) -> tuple[tuple[float, float, float], str] | None:
    if saved_plan is None or request.noise_cal_pct is not None or request.snr_cal is not None:
        return None
    time = saved_plan.plan.get("time") or {}
    goal = time.get("goal") or {}
    if not time.get("members") or "default" in goal:
        return None
    a, b, c = (float(m["noise_pct"]) for m in time["members"])
    return (a, b, c), f"plan {saved_plan.name!r}'s exposures (exposure model): " + ", ".join(
        f"{m['star']} {m['noise_pct']:.3g} %" for m in time["members"]
    )


#: The bands the exposure model covers (cgi-eetc's polarimetric imaging PSFs).
MODEL_BANDS = ("1", "4")


def set_exposures(uow, summary) -> list[dict]:
    """Each member's cheapest visit at the set's calibrator noise (0.33 % when the set has none), in every band
    the model covers where the set has values: the set page's exposure table.

    Parameters
    ----------
    uow
        The unit of work (the members' photometry).
    summary
        The set's summary (:func:`polstd.services.set_management.show_set`).

    Returns
    -------
    list of dict
        ``band``, ``star``, ``noise_pct`` and the visit's ``nd``, ``frames``, ``frame_time_s``, ``em_gain``,
        ``mode``, ``visit_wall_s`` — or ``error``, one line, where the model gives none.
    """
    noise = (
        summary.calibrator_noise_pct if summary.calibrator_noise_pct is not None else DEFAULT_NOISE_CAL_PCT
    )
    rows = []
    for band, values in summary.values_by_band.items():
        if not values or band not in MODEL_BANDS:
            continue
        for name in summary.member_names:
            row: dict = {"band": band, "star": name, "noise_pct": noise}
            try:
                visit = cheapest_visit(
                    catalog_brightness(uow, name),
                    ExposureRequest(band=band, scenario=summary.scenario, noise_pct=noise),
                )
            except (InputError, NotFoundError) as error:
                rows.append({**row, "error": str(error)})
                continue
            if visit is None:
                rows.append(
                    {**row, "error": "no setting reaches this noise (it saturates, or needs too many frames)"}
                )
                continue
            first = visit.prisms[0].settings
            rows.append(
                {
                    **row,
                    "nd": visit.nd,
                    "frames": first.frames,
                    "frame_time_s": first.frame_time_s,
                    "em_gain": first.em_gain,
                    "mode": first.mode,
                    "visit_wall_s": visit.visit_wall_s,
                }
            )
    return rows
