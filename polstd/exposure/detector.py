"""EXCAM's noise per frame and the cheapest frame settings for a noise goal (pure, vectorized).

The formulas are the standard ones for an EMCCD, written here from their physics (the same ones cgi-eetc's
``excam_tools`` documents):

* excess noise factor of an EM register of N stages at gain g:
  ``ENF² = 2 (g − 1) g^(−(N+1)/N) + 1/g`` (1 at g = 1, → 2 at high gain, so ENF → √2);
* analog frame, aperture of n pixels holding signal s: ``var = ENF² (s + n (D t + CIC)) + n σ_read² / g²``;
* photon counting (gain at its maximum, threshold T = k σ_read): a photon is kept with probability
  ``ε = exp(−T / g)`` and coincidence losses inflate the variance by ``(e^λ − 1) / λ`` at the mean count λ
  of the brightest pixel (conservative for the rest of the aperture): ``var = (s + n (D t + CIC)) (e^λ − 1) / (λ ε)``;
* a cosmic ray spoils a pixel with probability ``1 − exp(−X a L t)`` per frame; the spoiled data are lost;
* the brightest pixel must stay ``k`` standard deviations below the usable image-area well
  (``b + k √b ≤ α₀ FWC``, b = peak e⁻ + dark) and, after gain, below the EM register's
  (``g (b + CIC) + k ENF g √(b + CIC) ≤ α₁ FWC_EM``).

The search evaluates every frame time and gain of a logarithmic grid (301 × 301 points, 3 % steps) at once
and keeps the setting of least wall-clock time (for a given exposure: the least wall-clock time within 1 %
of the least noise); frames come in multiples of 9 when the visit is dithered 3×3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polstd.exposure.instrument import ExcamParameters

GRID_POINTS = 301
#: For a given exposure: settings whose noise is within this fraction of the least count as equal.
NOISE_TOLERANCE = 0.01
DITHER_FRAMES = 9


def excess_noise_factor(gain, elements: int) -> np.ndarray:
    """The EM register's excess noise factor at ``gain`` with ``elements`` multiplying stages.

    Parameters
    ----------
    gain
        EM gain(s), ≥ 1.
    elements
        Gain stages in the register.

    Returns
    -------
    numpy.ndarray
        ENF (1 at unit gain, → √2 at high gain).
    """
    g = np.asarray(gain, dtype=float)
    return np.sqrt(2.0 * (g - 1.0) * g ** (-(elements + 1.0) / elements) + 1.0 / g)


@dataclass(frozen=True)
class ChannelFlux:
    """What one Wollaston channel delivers to EXCAM.

    Attributes
    ----------
    rate_e_per_s
        The channel's total count rate, e⁻ s⁻¹.
    peak_e_per_pixel_per_s
        The brightest pixel's rate, e⁻ s⁻¹.
    enclosed_fraction
        The fraction of the channel's flux inside the photometric aperture.
    aperture_pixels
        Pixels in the aperture (for dark current, CIC and read noise).
    """

    rate_e_per_s: float
    peak_e_per_pixel_per_s: float
    enclosed_fraction: float
    aperture_pixels: float


@dataclass(frozen=True)
class FrameSettings:
    """A chosen detector setting and what it gives.

    Attributes
    ----------
    frame_time_s, frames, em_gain, mode
        The setting (``mode``: ``analog`` or ``photon_counting``).
    noise_frac
        The channel's fractional noise after ``frames`` frames.
    exposure_s, wall_s
        Frames × frame time, and the same with the per-frame overhead.
    """

    frame_time_s: float
    frames: int
    em_gain: float
    mode: str
    noise_frac: float
    exposure_s: float
    wall_s: float


def _frame_snr2(flux: ChannelFlux, excam: ExcamParameters, t, g, mode: str):
    """Per frame: the squared SNR of the aperture sum, and whether the setting stays within the wells."""
    signal = flux.enclosed_fraction * flux.rate_e_per_s * t
    background = flux.aperture_pixels * (excam.dark_e_per_s * t + excam.cic_e)
    bright = (flux.peak_e_per_pixel_per_s + excam.dark_e_per_s) * t
    survival = np.exp(-excam.cosmic_rate_per_m2_s * excam.pixel_area_m2 * excam.cosmic_footprint_pixels * t)
    if mode == "analog":
        enf = excess_noise_factor(g, excam.em_elements)
        variance = enf**2 * (signal + background) + flux.aperture_pixels * excam.read_noise_e**2 / g**2
        em_signal = bright + excam.cic_e
        fits = (
            bright + excam.well_sigmas * np.sqrt(bright) <= excam.full_well_fraction * excam.full_well_e
        ) & (
            g * em_signal + excam.well_sigmas * enf * g * np.sqrt(em_signal)
            <= excam.em_full_well_fraction * excam.em_full_well_e
        )
        return survival * signal**2 / variance, fits
    mean_count = bright + excam.cic_e
    kept = np.exp(-excam.pc_threshold_sigmas * excam.read_noise_e / g)
    with np.errstate(over="ignore"):  # a saturated count only marks the setting as not fitting
        coincidence = np.expm1(np.minimum(mean_count, 700.0)) / mean_count
    variance = (signal + background) * coincidence / kept
    return survival * signal**2 / variance, mean_count <= excam.pc_max_e_per_frame


def _grid(low: float, high: float, fixed: float | None) -> np.ndarray:
    return np.array([float(fixed)]) if fixed is not None else np.geomspace(low, high, GRID_POINTS)


def _round_frames(frames, dithered: bool):
    frames = np.maximum(np.asarray(frames, dtype=float), 1.0)
    if dithered:
        return np.ceil(frames / DITHER_FRAMES) * DITHER_FRAMES
    return np.ceil(frames)


@dataclass(frozen=True)
class SearchOutcome:
    """The best setting, or why there is none: ``saturated`` (no setting fits the wells) or ``frames``
    (the goal needs more frames than one activity allows; ``best_noise_frac`` is what the limit gives)."""

    settings: FrameSettings | None
    failure: str | None = None
    best_noise_frac: float | None = None


def _modes(excam: ExcamParameters, gain: float | None) -> list[tuple[str, np.ndarray]]:
    modes = [("analog", _grid(1.0, excam.max_em_gain, gain))]
    if gain is None or gain == excam.max_em_gain:
        modes.append(("photon_counting", np.array([excam.max_em_gain])))
    return modes


def settings_for_noise(
    flux: ChannelFlux,
    excam: ExcamParameters,
    noise_frac: float,
    *,
    dithered: bool = True,
    frame_time_s: float | None = None,
    em_gain: float | None = None,
) -> SearchOutcome:
    """The setting of least wall-clock time whose noise is at most ``noise_frac``.

    Parameters
    ----------
    flux
        The channel's rates.
    excam
        The detector.
    noise_frac
        The goal, a fraction (0.0033 for 0.33 %).
    dithered
        Frames in multiples of 9 (a 3×3 dither).
    frame_time_s, em_gain
        Fix the frame time or the gain instead of choosing them.

    Returns
    -------
    SearchOutcome
        The setting, or the reason there is none.
    """
    best: FrameSettings | None = None
    any_fits, floor = False, np.inf
    t = _grid(excam.min_frame_s, excam.max_frame_s, frame_time_s)[:, None]
    for mode, gains in _modes(excam, em_gain):
        g = gains[None, :]
        snr2, fits = _frame_snr2(flux, excam, t, g, mode)
        fits = np.broadcast_to(fits, snr2.shape)
        if not fits.any():
            continue
        any_fits = True
        frames = _round_frames(1.0 / (noise_frac**2 * snr2), dithered)
        floor = min(floor, float(np.min(1.0 / np.sqrt(excam.max_frames * snr2[fits]))))
        ok = fits & (frames <= excam.max_frames)
        if not ok.any():
            continue
        wall = np.where(ok, frames * (t + excam.overhead_per_frame_s), np.inf)
        i, j = np.unravel_index(int(np.argmin(wall)), wall.shape)
        candidate = _settings(
            (float(t[i, 0]), int(frames[i, j]), float(gains[j]), mode, float(snr2[i, j])), excam
        )
        if best is None or candidate.wall_s < best.wall_s:
            best = candidate
    if best is not None:
        return SearchOutcome(best)
    return SearchOutcome(None, "frames" if any_fits else "saturated", floor if any_fits else None)


def settings_for_exposure(
    flux: ChannelFlux,
    excam: ExcamParameters,
    exposure_s: float,
    *,
    frames: int | None = None,
    dithered: bool = True,
    em_gain: float | None = None,
) -> SearchOutcome:
    """The setting of least noise that spends ``exposure_s`` seconds of frames (``frames`` of them if given).

    Parameters
    ----------
    flux
        The channel's rates.
    excam
        The detector.
    exposure_s
        Frames × frame time, s.
    frames
        Fix the number of frames (the frame time is then ``exposure_s / frames``).
    dithered
        Frames in multiples of 9.
    em_gain
        Fix the gain.

    Returns
    -------
    SearchOutcome
        The setting, or ``saturated`` / ``frames`` when none fits.
    """
    if frames is not None:
        counts = np.array([float(frames)])
    else:
        t_grid = _grid(excam.min_frame_s, excam.max_frame_s, None)
        counts = np.unique(_round_frames(np.round(exposure_s / t_grid), dithered))
    t = (exposure_s / counts)[:, None]
    usable = ((t >= excam.min_frame_s * (1 - 1e-9)) & (t <= excam.max_frame_s * (1 + 1e-9)))[:, 0]
    usable &= counts <= excam.max_frames
    if not usable.any():
        return SearchOutcome(None, "frames")
    t, counts = t[usable], counts[usable]
    candidates = []
    for mode, gains in _modes(excam, em_gain):
        snr2, fits = _frame_snr2(flux, excam, t, gains[None, :], mode)
        noise = np.where(np.broadcast_to(fits, snr2.shape), 1.0 / np.sqrt(counts[:, None] * snr2), np.inf)
        if np.isfinite(noise).any():
            candidates.append((mode, gains, snr2, noise))
    if not candidates:
        return SearchOutcome(None, "saturated")
    # Many frames of short exposure cost overhead for a negligible gain in noise: of the settings within
    # NOISE_TOLERANCE of the least noise, the one of least wall-clock time.
    least = min(float(np.min(c[3])) for c in candidates)
    best: FrameSettings | None = None
    wall = counts[:, None] * (t + excam.overhead_per_frame_s)
    for mode, gains, snr2, noise in candidates:
        close = np.where(noise <= least * (1.0 + NOISE_TOLERANCE), np.broadcast_to(wall, noise.shape), np.inf)
        i, j = np.unravel_index(int(np.argmin(close)), close.shape)
        if np.isfinite(close[i, j]):
            candidate = _settings(
                (float(t[i, 0]), int(counts[i]), float(gains[j]), mode, float(snr2[i, j])), excam
            )
            if best is None or candidate.wall_s < best.wall_s:
                best = candidate
    return SearchOutcome(best)


def _settings(choice: tuple[float, int, float, str, float], excam: ExcamParameters) -> FrameSettings:
    """A setting (frame time, frames, gain, mode, per-frame SNR²) and what it gives."""
    t, frames, gain, mode, snr2 = choice
    return FrameSettings(
        frame_time_s=t,
        frames=frames,
        em_gain=gain,
        mode=mode,
        noise_frac=float(1.0 / np.sqrt(frames * snr2)),
        exposure_s=frames * t,
        wall_s=frames * (t + excam.overhead_per_frame_s),
    )
