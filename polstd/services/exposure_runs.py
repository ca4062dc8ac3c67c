"""``polstd etc``: a calibrator visit's exposure, for a catalog star or a V magnitude and spectral type."""

from __future__ import annotations

import math
from dataclasses import dataclass

from polstd.budget.configuration import BudgetRequest, enclosed_flux
from polstd.errors import InputError
from polstd.exposure.calculator import (
    PAPER_ENCLOSED_FRACTION,
    ExposureRequest,
    ExposureResult,
    StarBrightness,
    exposure,
    noise_goal_from_snr,
    v_from_gaia,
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
