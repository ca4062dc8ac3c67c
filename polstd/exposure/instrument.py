"""The CGI's throughput and EXCAM's constants for polarimetric imaging, as carried from cgi-eetc (pure).

``cgi_instrument.json`` holds numbers only, each with the repository, commit and file it came from
(written by ``docs/sources/carry_cgi_eetc.py``): the telescope and CGI coatings of cgi-eetc's
``excam_imaging`` mode, the EXCAM quantum efficiency, the pupil/Lyot masks, the FPAM (clear and the two ND
filters), the CFAM filters, the two Wollaston prisms (DPAM), the collecting area, the Johnson V curve and
its Vega zero point, the EXCAM detector constants and the PSF's peak-pixel fraction.  Polarimetry uses the
NFOV Lyot stop in Band 1 and the WFOV one in Band 4 (the HLC and wide-field SPC modes); Bands 2 and 3 are
refused: cgi-eetc has no imaging PSF for them through these masks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from polstd.errors import InputError

DATA_FILE = Path(__file__).with_name("cgi_instrument.json")
SCENARIOS = ("fpm", "nd")
ND_FILTERS = ("ND225", "ND475")
#: The two Wollaston prisms: 0° (Q) and 45° (U); each splits the light into two orthogonal channels.
PRISMS = ("WP0", "WP45")
#: EXCAM's plate scale, mas per pixel: the value corgidrp's astrometric calibration is tested against
#: (roman-corgi/corgidrp, tests/test_astrom.py at 75276a7, ``expected_platescale = 21.8``; BSD-3-Clause).
PIXEL_SCALE_MAS = 21.8
PIXEL_SCALE_SOURCE = "roman-corgi/corgidrp@75276a7 tests/test_astrom.py (BSD-3-Clause)"
#: Per band: the pupil/Lyot curve and the FPAM clear-aperture curve of cgi-eetc's matching sequences.
BAND_MASKS = {
    "1": ("spam_lsam_nfov", "fpam_open_12", "cfam_1F"),
    "4": ("spam_lsam_wfov", "fpam_open_34", "cfam_4F"),
}
PRISM_CURVES = {"WP0": "dpam_wol0", "WP45": "dpam_wol45"}
ND_CURVES = {"ND225": "fpam_nd225", "ND475": "fpam_nd475"}


@dataclass(frozen=True)
class ExcamParameters:
    """EXCAM's detector constants (cgi-eetc's ``excam_config.yaml``; its key in brackets).

    Attributes
    ----------
    read_noise_e
        Read noise per pixel, e⁻ [rn].
    dark_e_per_s
        Dark current per pixel, e⁻ s⁻¹ [darke].
    cic_e
        Clock-induced charge per pixel and frame, e⁻ [cic].
    full_well_e, full_well_fraction
        Image-area full well and the usable fraction [fwc, alpha0].
    em_full_well_e, em_full_well_fraction
        EM-register full well and the usable fraction [fwc_em, alpha1].
    well_sigmas
        The signal must stay this many standard deviations below each usable well [n].
    em_elements
        Gain stages of the EM register, for the excess noise factor [Nem].
    max_em_gain
        Largest EM gain [gmax].
    min_frame_s, max_frame_s
        Frame-time limits, s [tmin, tmax].
    max_frames
        Frames allowed in one data-collection activity [Nmax].
    overhead_per_frame_s
        Readout and transfer time added to each frame, s [overhead].
    pc_max_e_per_frame
        Photon counting only while the brightest pixel's mean stays below this, e⁻ per frame [pc_ecount_max].
    pc_threshold_sigmas
        The photon-counting threshold in read-noise standard deviations [T_factor].
    cosmic_rate_per_m2_s, pixel_area_m2, cosmic_footprint_pixels
        Cosmic-ray hit rate, pixel area and the pixels a hit spoils [X, a, Lij].
    """

    read_noise_e: float
    dark_e_per_s: float
    cic_e: float
    full_well_e: float
    full_well_fraction: float
    em_full_well_e: float
    em_full_well_fraction: float
    well_sigmas: float
    em_elements: int
    max_em_gain: float
    min_frame_s: float
    max_frame_s: float
    max_frames: int
    overhead_per_frame_s: float
    pc_max_e_per_frame: float
    pc_threshold_sigmas: float
    cosmic_rate_per_m2_s: float
    pixel_area_m2: float
    cosmic_footprint_pixels: int

    @classmethod
    def from_eetc(cls, config: dict) -> ExcamParameters:
        """The constants from cgi-eetc's ``excam_config.yaml`` keys."""
        return cls(
            read_noise_e=float(config["rn"]),
            dark_e_per_s=float(config["darke"]),
            cic_e=float(config["cic"]),
            full_well_e=float(config["fwc"]),
            full_well_fraction=float(config["alpha0"]),
            em_full_well_e=float(config["fwc_em"]),
            em_full_well_fraction=float(config["alpha1"]),
            well_sigmas=float(config["n"]),
            em_elements=int(config["Nem"]),
            max_em_gain=float(config["gmax"]),
            min_frame_s=float(config["tmin"]),
            max_frame_s=float(config["tmax"]),
            max_frames=int(config["Nmax"]),
            overhead_per_frame_s=float(config["overhead"]),
            pc_max_e_per_frame=float(config["pc_ecount_max"]),
            pc_threshold_sigmas=float(config["T_factor"]),
            cosmic_rate_per_m2_s=float(config["X"]),
            pixel_area_m2=float(config["a"]),
            cosmic_footprint_pixels=int(config["Lij"]),
        )


@dataclass(frozen=True)
class CgiInstrument:
    """The carried numbers: curves on one wavelength grid (nm), EXCAM, the PSF and the collecting area."""

    wavelength_nm: np.ndarray
    curves: dict[str, np.ndarray]
    curve_files: dict[str, str]
    coating_curves: tuple[str, ...]
    excam: ExcamParameters
    psf_peak_fraction: dict[str, float]
    psf_sequences: dict[str, str]
    collecting_area_cm2: float
    vega_v_flux0: float
    vega_v_width_aa: float
    source: dict[str, str]

    def optics_throughput(self, band: str, scenario: str, nd: str | None, prism: str) -> np.ndarray:
        """The end-to-end throughput to the detector (QE included) through both of a prism's channels.

        Parameters
        ----------
        band
            ``"1"`` or ``"4"``.
        scenario
            ``fpm`` (the star clear of the focal-plane mask, no ND) or ``nd``.
        nd
            ``ND225`` or ``ND475`` for the ``nd`` scenario, else None.
        prism
            ``WP0`` or ``WP45``.

        Returns
        -------
        numpy.ndarray
            Throughput on :attr:`wavelength_nm` (the two channels together: each gets half).
        """
        lyot, fpam_open, cfam = BAND_MASKS[band]
        fpam = ND_CURVES[nd] if scenario == "nd" and nd is not None else fpam_open
        names = (*self.coating_curves, lyot, fpam, "fsam_open", cfam, PRISM_CURVES[prism])
        return np.prod([self.curves[name] for name in names], axis=0)

    def curve_sources(self, band: str, scenario: str, nd: str | None) -> list[str]:
        """The files of the curves a configuration multiplies (for a result's ``sources``)."""
        lyot, fpam_open, cfam = BAND_MASKS[band]
        fpam = ND_CURVES[nd] if scenario == "nd" and nd is not None else fpam_open
        names = dict.fromkeys((*self.coating_curves, lyot, fpam, "fsam_open", cfam, *PRISM_CURVES.values()))
        return [self.curve_files[name] for name in names]


@cache
def cgi_instrument() -> CgiInstrument:
    """The instrument of ``cgi_instrument.json`` (read once)."""
    data = json.loads(DATA_FILE.read_text())
    curves = {name: np.asarray(c["values"], dtype=float) for name, c in data["curves"].items()}
    return CgiInstrument(
        wavelength_nm=np.asarray(data["wavelength_nm"], dtype=float),
        curves=curves,
        curve_files={name: c["file"] for name, c in data["curves"].items()},
        coating_curves=tuple(e["curve"] for e in data["excam_imaging_elements"]),
        excam=ExcamParameters.from_eetc(data["excam"]),
        psf_peak_fraction={band: float(p["value"]) for band, p in data["psf_peak_fraction"].items()},
        psf_sequences={band: p["sequence"] for band, p in data["psf_peak_fraction"].items()},
        collecting_area_cm2=float(data["collecting_area_cm2"]["value"]),
        vega_v_flux0=float(data["vega_v"]["flux0_erg_s_cm2_aa"]),
        vega_v_width_aa=float(data["vega_v"]["filter_width_aa"]),
        source=data["source"],
    )


def check_configuration(band: str, scenario: str, nd: str | None) -> str | None:
    """The ND filter a valid configuration uses (None for ``fpm``); InputError naming the option otherwise.

    Parameters
    ----------
    band
        The CGI band, ``"1"`` .. ``"4"``.
    scenario
        ``fpm`` or ``nd``.
    nd
        ``ND225``, ``ND475`` or None (``nd`` then takes ND225).

    Returns
    -------
    str or None
        The ND filter, upper case.
    """
    if band not in BAND_MASKS:
        raise InputError(
            f"the exposure model covers Bands 1 and 4 (cgi-eetc has no polarimetric imaging PSF in Band {band})",
            field="band",
        )
    if scenario not in SCENARIOS:
        raise InputError(f"choose fpm or nd, got {scenario!r}", field="scenario")
    if scenario == "fpm":
        if nd is not None:
            raise InputError("--nd applies to --scenario nd only (fpm has no ND filter)", field="nd")
        return None
    key = (nd or "ND225").strip().upper()
    if key not in ND_FILTERS:
        raise InputError(f"choose ND225 or ND475, got {nd!r}", field="nd")
    return key
