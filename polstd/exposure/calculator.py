"""One calibrator visit of the CGI: count rates, saturation, noise after an exposure, exposure for a goal.

A star is its V magnitude and a spectrum shape (a Kurucz model or a blackbody at its Teff).  The spectrum is
scaled so that its flux through Johnson V is the Vega zero point's times 10^(−0.4 V) (cgi-eetc's
convention: ``∫F_λ T_V dλ = F₀ W_V 10^(−0.4 V)``), turned into photons, multiplied by the end-to-end
throughput of :meth:`~polstd.exposure.instrument.CgiInstrument.optics_throughput` and by the collecting
area.  Each Wollaston channel gets half.  The peak pixel holds cgi-eetc's peak-pixel fraction of the channel's
flux; the photometric aperture has radius 2 λ/D at the band's centre on EXCAM's 21.8 mas pixels and holds
``enclosed_fraction`` of the flux.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from polstd.errors import InputError
from polstd.exposure.detector import (
    ChannelFlux,
    FrameSettings,
    SearchOutcome,
    settings_for_exposure,
    settings_for_noise,
)
from polstd.exposure.instrument import (
    ND_FILTERS,
    PIXEL_SCALE_MAS,
    PIXEL_SCALE_SOURCE,
    PRISMS,
    CgiInstrument,
    cgi_instrument,
    check_configuration,
)
from polstd.polarimetry.passbands import cgi_band
from polstd.polarimetry.spectra import Spectrum

#: The paper's enclosed fraction in a 2 λ/D aperture of the 3×3-dithered image (its §4.3).
PAPER_ENCLOSED_FRACTION = 0.70
APERTURE_RADIUS_LAMBDA_OVER_D = 2.0
ROMAN_DIAMETER_M = 2.36
#: Throughput scale: 1 is cgi-eetc's measured curves; the public sources disagree by up to ~3× in Band 4
#: (cgi_noise's 2020 throughput against cgi-eetc's curves), hence the documented range.
DEFAULT_THROUGHPUT_SCALE = 1.0
THROUGHPUT_SCALE_RANGE = (0.1, 2.0)
V_RANGE = (-2.0, 20.0)
PLANCK_ERG_S = 6.62607015e-27
LIGHT_CM_S = 2.99792458e10


@dataclass(frozen=True)
class StarBrightness:
    """A star for the exposure model: V, its spectrum shape, and where each comes from."""

    v_mag: float
    spectrum: Spectrum
    v_source: str
    name: str | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.v_mag) and V_RANGE[0] <= self.v_mag <= V_RANGE[1]):
            raise InputError(
                f"V must be within {V_RANGE[0]:g}..{V_RANGE[1]:g}, got {self.v_mag}", field="vmag"
            )


#: Gaia DR3's G − V as a cubic in BP − RP (Riello et al. 2021, A&A 649, A3, Table C.2; σ 0.03 mag),
#: valid for −0.5 < BP − RP < 2.75.
G_MINUS_V_COEFFICIENTS = (-0.02704, 0.01424, -0.2156, 0.01426)
G_MINUS_V_RANGE = (-0.5, 2.75)


def v_from_gaia(g_mag: float, bp_rp: float) -> float:
    """V from Gaia G and BP − RP (the fallback when a star has no V).

    Parameters
    ----------
    g_mag, bp_rp
        Gaia G and BP − RP, mag.

    Returns
    -------
    float
        V, mag; InputError outside the relation's colour range.
    """
    if not (G_MINUS_V_RANGE[0] < bp_rp < G_MINUS_V_RANGE[1]):
        raise InputError(
            f"BP-RP {bp_rp:.2f} is outside the G-V relation ({G_MINUS_V_RANGE[0]}..{G_MINUS_V_RANGE[1]}): give --vmag",
            field="vmag",
        )
    g_minus_v = sum(c * bp_rp**i for i, c in enumerate(G_MINUS_V_COEFFICIENTS))
    return float(g_mag - g_minus_v)


@dataclass(frozen=True, kw_only=True)
class ExposureRequest:
    """One visit's configuration and its goal (exactly one of ``noise_pct``, ``exposure_s``).

    ``noise_pct`` is the per-channel fractional noise goal in percent; ``exposure_s`` the frames' total time
    for one prism, with ``frames`` optionally fixing how many.
    """

    band: str
    scenario: str
    nd: str | None = None
    noise_pct: float | None = None
    exposure_s: float | None = None
    frames: int | None = None
    frame_time_s: float | None = None
    em_gain: float | None = None
    dithered: bool = True
    enclosed_fraction: float = PAPER_ENCLOSED_FRACTION
    enclosed_fraction_source: str = "the paper's 0.70 (2 λ/D, 3×3 dither)"
    throughput_scale: float = DEFAULT_THROUGHPUT_SCALE


def _positive(value, name: str, upper: float | None = None) -> None:
    if value is None:
        return
    if not (math.isfinite(value) and value > 0 and (upper is None or value <= upper)):
        bound = f" and at most {upper:g}" if upper is not None else ""
        raise InputError(f"must be a positive number{bound}, got {value}", field=name)


def check_request(request: ExposureRequest, instrument: CgiInstrument) -> str | None:
    """InputError (before any work) for anything out of range; the ND filter the request uses."""
    nd = check_configuration(request.band, request.scenario, request.nd)
    if (request.noise_pct is None) == (request.exposure_s is None):
        raise InputError("give exactly one goal: --noise, --snr or --exposure-s", field="noise_pct")
    excam = instrument.excam
    _positive(request.noise_pct, "noise_pct", 100.0)
    _positive(request.exposure_s, "exposure_s", excam.max_frames * excam.max_frame_s)
    _positive(request.em_gain, "em_gain", excam.max_em_gain)
    if request.em_gain is not None and request.em_gain < 1:
        raise InputError(f"EM gain is at least 1, got {request.em_gain}", field="em_gain")
    if request.frame_time_s is not None and not (
        excam.min_frame_s <= request.frame_time_s <= excam.max_frame_s
    ):
        raise InputError(
            f"the frame time must be within {excam.min_frame_s:g}..{excam.max_frame_s:g} s, got {request.frame_time_s}",
            field="frame_time_s",
        )
    if request.frames is not None:
        if request.exposure_s is None:
            raise InputError("--frames goes with --exposure-s", field="frames")
        if not (1 <= request.frames <= excam.max_frames):
            raise InputError(
                f"frames must be within 1..{excam.max_frames}, got {request.frames}", field="frames"
            )
        if request.dithered and request.frames % 9:
            raise InputError(
                f"a 3x3-dithered visit takes a multiple of 9 frames, got {request.frames}", field="frames"
            )
    if not (0 < request.enclosed_fraction <= 1):
        raise InputError(f"must be in (0, 1], got {request.enclosed_fraction}", field="f_enc")
    low, high = THROUGHPUT_SCALE_RANGE
    if not (math.isfinite(request.throughput_scale) and low <= request.throughput_scale <= high):
        raise InputError(
            f"must be within {low:g}..{high:g}, got {request.throughput_scale}", field="throughput_scale"
        )
    return nd


def _photon_flux(star: StarBrightness, instrument: CgiInstrument) -> np.ndarray:
    """The star's photon flux density at the telescope, photons s⁻¹ cm⁻² nm⁻¹, on the instrument's grid."""
    wavelength = instrument.wavelength_nm
    shape = np.interp(wavelength, star.spectrum.wavelength_nm, star.spectrum.flux)
    v_curve = instrument.curves["johnson_V"]
    through_v = np.trapezoid(shape * v_curve, wavelength * 10.0)  # ∫ F T_V dλ with λ in Å
    target = instrument.vega_v_flux0 * instrument.vega_v_width_aa * 10.0 ** (-0.4 * star.v_mag)
    f_lambda = shape * target / through_v  # erg s⁻¹ cm⁻² Å⁻¹
    photon_energy = PLANCK_ERG_S * LIGHT_CM_S / (wavelength * 1e-7)
    return f_lambda * 10.0 / photon_energy  # per nm


def aperture_pixels(band: str) -> float:
    """Pixels in the 2 λ/D photometric aperture at the band's centre (EXCAM's 21.8 mas pixels)."""
    lambda_over_d_mas = math.degrees(cgi_band(band).center_nm * 1e-9 / ROMAN_DIAMETER_M) * 3.6e6
    return math.pi * (APERTURE_RADIUS_LAMBDA_OVER_D * lambda_over_d_mas / PIXEL_SCALE_MAS) ** 2


def channel_flux(
    star: StarBrightness, request: ExposureRequest, nd: str | None, prism: str, instrument: CgiInstrument
) -> ChannelFlux:
    """What one channel of ``prism`` delivers to EXCAM for ``star`` in the request's configuration.

    Parameters
    ----------
    star
        V and the spectrum.
    request
        The band, scenario, enclosed fraction and throughput scale.
    nd
        The ND filter (``nd`` scenario) or None.
    prism
        ``WP0`` or ``WP45``.
    instrument
        The carried curves.

    Returns
    -------
    ChannelFlux
        Its count rate, peak-pixel rate, enclosed fraction and aperture size.
    """
    throughput = instrument.optics_throughput(request.band, request.scenario, nd, prism)
    photons = _photon_flux(star, instrument)
    total = instrument.collecting_area_cm2 * np.trapezoid(photons * throughput, instrument.wavelength_nm)
    rate = 0.5 * request.throughput_scale * float(total)
    return ChannelFlux(
        rate_e_per_s=rate,
        peak_e_per_pixel_per_s=rate * instrument.psf_peak_fraction[request.band],
        enclosed_fraction=request.enclosed_fraction,
        aperture_pixels=aperture_pixels(request.band),
    )


@dataclass(frozen=True)
class PrismExposure:
    """One prism's setting (both its channels are read in the same frames)."""

    prism: str
    flux: ChannelFlux
    settings: FrameSettings


@dataclass(frozen=True)
class ExposureResult:
    """A visit: the star, the configuration, each prism's setting, and where the numbers come from."""

    star: StarBrightness
    request: ExposureRequest
    nd: str | None
    prisms: tuple[PrismExposure, ...]
    sources: tuple[dict[str, str], ...]

    @property
    def visit_wall_s(self) -> float:
        """Both prisms' frames with their overheads, s."""
        return float(sum(p.settings.wall_s for p in self.prisms))

    @property
    def noise_pct(self) -> float:
        """The worse prism's per-channel noise, %."""
        return 100.0 * max(p.settings.noise_frac for p in self.prisms)

    def to_dict(self) -> dict:
        """The ``polstd etc --json`` document (the first prism's setting at the top level)."""
        first = self.prisms[0]
        return {
            "star": self.star.name,
            "v_mag": self.star.v_mag,
            "v_source": self.star.v_source,
            "spectrum": self.star.spectrum.label,
            "band": int(self.request.band),
            "scenario": self.request.scenario,
            "nd": self.nd,
            "prism": first.prism,
            "rate_e_per_s_per_channel": first.flux.rate_e_per_s,
            "peak_e_per_pixel_per_s": first.flux.peak_e_per_pixel_per_s,
            **{k: v for k, v in asdict(first.settings).items() if k != "noise_frac"},
            "noise_pct": 100.0 * first.settings.noise_frac,
            "visit_wall_s": self.visit_wall_s,
            "visit_noise_pct": self.noise_pct,
            "dithered": self.request.dithered,
            "enclosed_fraction": self.request.enclosed_fraction,
            "enclosed_fraction_source": self.request.enclosed_fraction_source,
            "aperture_pixels": first.flux.aperture_pixels,
            "throughput_scale": self.request.throughput_scale,
            "prisms": [
                {
                    "prism": p.prism,
                    "rate_e_per_s_per_channel": p.flux.rate_e_per_s,
                    "peak_e_per_pixel_per_s": p.flux.peak_e_per_pixel_per_s,
                    **{k: v for k, v in asdict(p.settings).items() if k != "noise_frac"},
                    "noise_pct": 100.0 * p.settings.noise_frac,
                }
                for p in self.prisms
            ],
            "sources": list(self.sources),
        }


def _sources(
    request: ExposureRequest, nd: str | None, instrument: CgiInstrument
) -> tuple[dict[str, str], ...]:
    eetc = instrument.source
    base = {"repository": eetc["repository"], "commit": eetc["commit"], "licence": eetc["licence"]}
    files = instrument.curve_sources(request.band, request.scenario, nd)
    return (
        {"what": "throughput curves", **base, "files": ", ".join(files)},
        {"what": "EXCAM constants", **base, "files": "eetc/config/excam_config.yaml"},
        {
            "what": f"PSF peak-pixel fraction ({instrument.psf_sequences[request.band]})",
            **base,
            "files": "eetc/config/sequences.yaml",
        },
        {
            "what": "collecting area, Johnson V and its Vega zero point",
            **base,
            "files": "eetc/flux_grid_generation",
        },
        {"what": f"plate scale {PIXEL_SCALE_MAS} mas/pixel", "repository": PIXEL_SCALE_SOURCE},
        {"what": "enclosed fraction", "repository": request.enclosed_fraction_source},
    )


def _refusal(
    star: StarBrightness, request: ExposureRequest, outcome: SearchOutcome, instrument
) -> InputError:
    where = f"V = {star.v_mag:.2f} in Band {request.band} ({request.scenario}{' ' + request.nd if request.nd else ''})"
    if outcome.failure == "saturated":
        working = [
            label
            for label, scenario, nd in (
                ("--scenario fpm", "fpm", None),
                *((f"--scenario nd --nd {f}", "nd", f) for f in ND_FILTERS),
            )
            if (scenario, nd)
            != (request.scenario, request.nd or ("ND225" if request.scenario == "nd" else None))
            and not _saturates(star, request, scenario, nd, instrument)
        ]
        hint = f": {' or '.join(working)} would not" if working else ": no scenario or ND filter avoids it"
        return InputError(
            f"{where} saturates at the shortest frame ({instrument.excam.min_frame_s:g} s) in every mode{hint}",
            field="scenario",
        )
    if outcome.best_noise_frac is not None:
        return InputError(
            f"{where}: the goal needs more than {instrument.excam.max_frames} frames in one activity; "
            f"{instrument.excam.max_frames} frames reach {100 * outcome.best_noise_frac:.3g} %",
            field="noise_pct",
        )
    return InputError(
        f"{where}: no frame count and frame time within the limits spends {request.exposure_s:g} s",
        field="exposure_s",
    )


def _saturates(
    star: StarBrightness, request: ExposureRequest, scenario: str, nd: str | None, instrument
) -> bool:
    probe = replace(request, scenario=scenario, nd=nd, noise_pct=100.0, exposure_s=None, frames=None)
    flux = channel_flux(star, probe, nd, PRISMS[0], instrument)
    return settings_for_noise(flux, instrument.excam, 1.0, dithered=False).failure == "saturated"


def _search(flux: ChannelFlux, request: ExposureRequest, instrument: CgiInstrument) -> SearchOutcome:
    if request.exposure_s is not None:
        return settings_for_exposure(
            flux,
            instrument.excam,
            request.exposure_s,
            frames=request.frames,
            dithered=request.dithered,
            em_gain=request.em_gain,
        )
    assert request.noise_pct is not None  # check_request: exactly one goal
    return settings_for_noise(
        flux,
        instrument.excam,
        request.noise_pct / 100.0,
        dithered=request.dithered,
        frame_time_s=request.frame_time_s,
        em_gain=request.em_gain,
    )


def exposure(
    star: StarBrightness, request: ExposureRequest, instrument: CgiInstrument | None = None
) -> ExposureResult:
    """Each prism's cheapest setting for the request's noise goal, or its least-noise setting for its exposure.

    Parameters
    ----------
    star
        V and the spectrum.
    request
        The configuration and the goal.
    instrument
        The carried curves (default: polstd's data file).

    Returns
    -------
    ExposureResult
        The two prisms' settings and the sources; InputError (one line) when the star saturates in every mode,
        or the goal needs more frames than one activity allows.
    """
    instrument = instrument or cgi_instrument()
    nd = check_request(request, instrument)
    prisms = []
    for prism in PRISMS:
        flux = channel_flux(star, request, nd, prism, instrument)
        outcome = _search(flux, request, instrument)
        if outcome.settings is None:
            raise _refusal(star, request, outcome, instrument)
        prisms.append(PrismExposure(prism, flux, outcome.settings))
    return ExposureResult(star, request, nd, tuple(prisms), _sources(request, nd, instrument))


def visits_over_nd_filters(
    star: StarBrightness, request: ExposureRequest, instrument: CgiInstrument | None = None
) -> tuple[list[ExposureResult], list[InputError]]:
    """The request's visit with each ND filter of its scenario (the one configuration in ``fpm``), and the
    refusals of those that cannot meet it (saturated, or beyond one activity's frames).

    Parameters
    ----------
    star
        V and the spectrum.
    request
        The configuration and its goal (its ``nd`` is replaced by each filter in the ``nd`` scenario).
    instrument
        The carried curves (default: polstd's data file).

    Returns
    -------
    tuple
        The visits, and the refusals.
    """
    results, refusals = [], []
    for nd in [None] if request.scenario == "fpm" else list(ND_FILTERS):
        try:
            results.append(exposure(star, replace(request, nd=nd), instrument))
        except InputError as error:
            refusals.append(error)
    return results, refusals


def noise_goal_from_snr(snr: float, enclosed_fraction: float) -> float:
    """The per-channel noise (%) of a total-flux photon SNR, as ``polstd budget --snr-cal`` converts it.

    Parameters
    ----------
    snr
        SNR of the channel's total flux.
    enclosed_fraction
        The aperture's enclosed fraction.

    Returns
    -------
    float
        ``100 / (√f_enc · SNR)``.
    """
    if not (math.isfinite(snr) and snr > 0):
        raise InputError(f"must be a positive number, got {snr}", field="snr")
    return 100.0 / (math.sqrt(enclosed_fraction) * snr)


__all__ = [
    "ExposureRequest",
    "ExposureResult",
    "StarBrightness",
    "exposure",
    "noise_goal_from_snr",
    "v_from_gaia",
    "visits_over_nd_filters",
]
