"""The CGI exposure-time model against hand calculations, its documented constants and its refusals."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from polstd.errors import InputError
from polstd.exposure.calculator import (
    PAPER_ENCLOSED_FRACTION,
    ExposureRequest,
    StarBrightness,
    _photon_flux,
    aperture_pixels,
    exposure,
    noise_goal_from_snr,
    v_from_gaia,
)
from polstd.exposure.detector import (
    ChannelFlux,
    excess_noise_factor,
    settings_for_exposure,
    settings_for_noise,
)
from polstd.exposure.instrument import cgi_instrument
from polstd.polarimetry.spectra import stellar_spectrum

SUN_LIKE = stellar_spectrum(5800.0, None)


def quiet_detector():
    """EXCAM without read noise, dark, CIC or cosmic rays: the photon limit a hand calculation gives."""
    return replace(
        cgi_instrument().excam, read_noise_e=0.0, dark_e_per_s=0.0, cic_e=0.0, cosmic_rate_per_m2_s=0.0
    )


def test_excess_noise_factor_has_its_exact_form_and_limits():
    assert excess_noise_factor(1.0, 604) == pytest.approx(1.0)
    g, n = 10.0, 604
    assert excess_noise_factor(g, n) == pytest.approx(math.sqrt(2 * (g - 1) * g ** (-(n + 1) / n) + 1 / g))
    assert excess_noise_factor(8000.0, 604) == pytest.approx(math.sqrt(2.0), rel=0.02)


def test_photon_limited_exposure_matches_the_hand_calculation():
    # noise² = 1 / (f_enc R N t) at unit gain: N t = 1 / (goal² f_enc R) = 142.86 s for these numbers
    flux = ChannelFlux(
        rate_e_per_s=1.0e4, peak_e_per_pixel_per_s=1.0, enclosed_fraction=0.7, aperture_pixels=100.0
    )
    outcome = settings_for_noise(flux, quiet_detector(), 0.001, dithered=True)
    hand = 1.0 / (0.001**2 * 0.7 * 1.0e4)
    s = outcome.settings
    assert s is not None and s.frames == 9 and s.em_gain == pytest.approx(1.0)
    assert hand <= s.exposure_s <= hand * 1.03  # the frame-time grid's 3 % step
    assert s.noise_frac <= 0.001
    assert s.wall_s == pytest.approx(s.exposure_s + 9 * cgi_instrument().excam.overhead_per_frame_s)


def test_halving_the_throughput_doubles_the_photon_limited_exposure():
    detector = quiet_detector()
    times = []
    for rate in (1.0e4, 0.5e4):
        flux = ChannelFlux(rate, 1.0, 0.7, 100.0)
        times.append(settings_for_exposure(flux, detector, 100.0, frames=9).settings.noise_frac)
    assert times[1] / times[0] == pytest.approx(math.sqrt(2.0), rel=1e-6)


def test_a_zero_magnitude_star_gives_about_a_thousand_photons_per_angstrom_at_550nm():
    # V = 0: F_λ(550 nm) ≈ 3.6e-9 erg s⁻¹ cm⁻² Å⁻¹, ≈ 1000 photons s⁻¹ cm⁻² Å⁻¹ (10⁴ per nm)
    instrument = cgi_instrument()
    photons = _photon_flux(StarBrightness(0.0, SUN_LIKE, "given"), instrument)
    at_550 = float(np.interp(550.0, instrument.wavelength_nm, photons))
    assert at_550 == pytest.approx(1.0e4, rel=0.15)


def test_the_count_rate_falls_by_the_magnitude_law_and_each_channel_has_half():
    bright = exposure(
        StarBrightness(9.0, SUN_LIKE, "given"), ExposureRequest(band="1", scenario="fpm", noise_pct=1.0)
    )
    faint = exposure(
        StarBrightness(11.5, SUN_LIKE, "given"), ExposureRequest(band="1", scenario="fpm", noise_pct=1.0)
    )
    ratio = bright.prisms[0].flux.rate_e_per_s / faint.prisms[0].flux.rate_e_per_s
    assert ratio == pytest.approx(10.0, rel=1e-9)
    instrument = cgi_instrument()
    both = instrument.collecting_area_cm2 * np.trapezoid(
        _photon_flux(StarBrightness(9.0, SUN_LIKE, "given"), instrument)
        * instrument.optics_throughput("1", "fpm", None, "WP0"),
        instrument.wavelength_nm,
    )
    assert bright.prisms[0].flux.rate_e_per_s == pytest.approx(0.5 * both)


def test_the_nd_filters_attenuate_by_their_optical_density():
    star = StarBrightness(6.0, SUN_LIKE, "given")
    rates = {
        nd: exposure(
            star, ExposureRequest(band="4", scenario="fpm" if nd is None else "nd", nd=nd, noise_pct=1.0)
        )
        .prisms[0]
        .flux.rate_e_per_s
        for nd in (None, "ND225", "ND475")
    }
    # the measured ND curves at the band's centre against the FPAM's clear position: OD 2.14 and 2.43 more at 825 nm
    curves, wavelength = cgi_instrument().curves, cgi_instrument().wavelength_nm

    def at_825(name):
        return float(np.interp(825.0, wavelength, curves[name]))

    expected = math.log10(at_825("fpam_open_34") / at_825("fpam_nd225"))
    assert math.log10(rates[None] / rates["ND225"]) == pytest.approx(expected, abs=0.05)
    assert math.log10(rates["ND225"] / rates["ND475"]) == pytest.approx(
        math.log10(at_825("fpam_nd225") / at_825("fpam_nd475")), abs=0.05
    )
    assert 2.0 < math.log10(rates[None] / rates["ND225"]) < 2.4  # nominally 2.25


def test_the_aperture_is_2_lambda_over_d_on_21_8_mas_pixels():
    lambda_over_d_mas = math.degrees(575e-9 / 2.36) * 3.6e6
    assert aperture_pixels("1") == pytest.approx(math.pi * (2 * lambda_over_d_mas / 21.8) ** 2)


def test_v_from_gaia_uses_the_riello_relation():
    # G − V = −0.02704 + 0.01424 x − 0.2156 x² + 0.01426 x³ at x = BP−RP = 0.65
    x = 0.65
    assert v_from_gaia(8.0, x) == pytest.approx(
        8.0 - (-0.02704 + 0.01424 * x - 0.2156 * x**2 + 0.01426 * x**3)
    )
    with pytest.raises(InputError, match="outside the G-V relation"):
        v_from_gaia(8.0, 3.5)


def test_snr_goal_converts_as_the_budget_does():
    assert noise_goal_from_snr(300.0, PAPER_ENCLOSED_FRACTION) == pytest.approx(100 / (math.sqrt(0.7) * 300))


def test_a_star_that_saturates_is_refused_with_what_would_work():
    with pytest.raises(
        InputError, match=r"saturates at the shortest frame \(0.1 s\).*--scenario nd --nd ND225"
    ):
        exposure(
            StarBrightness(5.0, SUN_LIKE, "given"), ExposureRequest(band="1", scenario="fpm", noise_pct=0.1)
        )


def test_a_goal_beyond_one_activity_names_the_frame_limit_and_what_it_reaches():
    with pytest.raises(InputError, match=r"more than 1000 frames in one activity; 1000 frames reach"):
        exposure(
            StarBrightness(13.0, SUN_LIKE, "given"),
            ExposureRequest(band="1", scenario="nd", nd="ND475", noise_pct=0.03),
        )


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"band": "2"}, "Bands 1 and 4"),
        ({"scenario": "coronagraph"}, "choose fpm or nd"),
        ({"nd": "ND225"}, "--nd applies to --scenario nd only"),
        ({"noise_pct": None}, "exactly one goal"),
        ({"noise_pct": 0.0}, "positive number"),
        ({"throughput_scale": 5.0}, r"within 0.1..2"),
        ({"frame_time_s": 500.0}, r"within 0.1..120 s"),
        ({"em_gain": 9000.0}, "at most 8000"),
        ({"noise_pct": None, "exposure_s": 100.0, "frames": 10}, "multiple of 9"),
        ({"noise_pct": None, "exposure_s": 100.0, "frames": 2000}, r"within 1..1000"),
    ],
)
def test_bad_requests_are_refused_before_any_work(changes, message):
    request = replace(ExposureRequest(band="1", scenario="fpm", noise_pct=0.1), **changes)
    with pytest.raises(InputError, match=message):
        exposure(StarBrightness(9.0, SUN_LIKE, "given"), request)


def test_v_out_of_range_is_refused():
    with pytest.raises(InputError, match="V must be within"):
        StarBrightness(float("nan"), SUN_LIKE, "given")


def test_frames_come_in_multiples_of_nine_when_dithered_and_not_otherwise():
    star = StarBrightness(11.0, SUN_LIKE, "given")
    dithered = exposure(star, ExposureRequest(band="1", scenario="nd", noise_pct=0.33))
    single = exposure(star, ExposureRequest(band="1", scenario="nd", noise_pct=0.33, dithered=False))
    assert all(p.settings.frames % 9 == 0 for p in dithered.prisms)
    assert single.prisms[0].settings.wall_s <= dithered.prisms[0].settings.wall_s  # fewer constraints
    assert dithered.visit_wall_s == pytest.approx(sum(p.settings.wall_s for p in dithered.prisms))


def test_a_given_exposure_takes_the_least_wall_time_within_one_percent_of_the_least_noise(monkeypatch):
    import polstd.exposure.detector as detector

    star = StarBrightness(7.0, SUN_LIKE, "given")
    request = ExposureRequest(band="4", scenario="nd", nd="ND225", exposure_s=300.0)
    chosen = exposure(star, request).prisms[0].settings
    monkeypatch.setattr(detector, "NOISE_TOLERANCE", 0.0)
    least = exposure(star, request).prisms[0].settings
    assert least.noise_frac <= chosen.noise_frac <= 1.01 * least.noise_frac
    assert chosen.wall_s < least.wall_s  # the rule matters here: the least noise costs many short frames
    assert chosen.exposure_s == pytest.approx(300.0) and least.exposure_s == pytest.approx(300.0)


def test_the_default_enclosed_fraction_is_the_papers():
    assert ExposureRequest(band="1", scenario="fpm", noise_pct=1.0).enclosed_fraction == 0.70
