"""The Monte Carlo engine: exactness, equivalence with the literal loop, seeding, the paper's checks."""

import datetime as dt
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polstd.budget.engine import (
    BudgetInputs,
    Calibrator,
    ErrorStatistics,
    ErrorSwitches,
    budget_terms,
    draw_errors,
    lpf_error,
    run_budget,
    simulate,
)
from polstd.budget.geometry import (
    axis_alignment_cost,
    calibration_matrix,
    choose_nominal_roll,
    condition_number,
)
from polstd.budget.reference_loop import lpf_error_loop
from polstd.errors import InputError
from polstd.polarimetry.mueller import resolve_mueller

FPM = (
    Calibrator("TYC 3963-164-1", "weak", 0.098, 0.021, 78.7, 6.5),
    Calibrator("TYC 3152-569-1", "polarized", 4.150, 0.196, 64.9, 0.2),
    Calibrator("Glass C", "polarized", 6.734, 0.126, 126.9, 0.9),
)
ZELLEM = (
    Calibrator("w", "weak", 0.0, 0.0, 30.0, 0.0),
    Calibrator("a", "polarized", 2.7, 0.1, 91.0, 1.0),
    Calibrator("b", "polarized", 4.3, 0.1, 32.0, 1.0),
)


def inputs_for(cals, band=1, offsets=(-15.0, 15.0), **kw):
    m = resolve_mueller(kw.pop("mueller", "model"), band).matrix
    weak_as_measured = kw.get("weak_as_measured", False)
    p = np.array([c.p_pct / 100 if (c.role == "polarized" or weak_as_measured) else 0.0 for c in cals])
    rolls = choose_nominal_roll(
        p, [c.pa_deg for c in cals], [c.role == "polarized" for c in cals], offsets, m
    )
    return BudgetInputs(cals, m, rolls.rolls_deg, **kw)


def test_no_errors_and_weak_as_measured_reconstruct_exactly():
    for mueller in ("identity", "model"):
        inputs = inputs_for(FPM, mueller=mueller, weak_as_measured=True)
        dp = lpf_error(inputs, draw_errors(inputs, ErrorSwitches(), 5, np.random.default_rng(0)))
        assert np.allclose(dp, 0.0, atol=1e-12)


def test_weak_star_treated_as_unpolarized_biases_without_any_noise():
    inputs = inputs_for(FPM)
    dp = lpf_error(inputs, draw_errors(inputs, ErrorSwitches(), 3, np.random.default_rng(0)))
    assert np.all(dp == dp[0]) and abs(dp[0]) > 1e-4  # deterministic, non-zero offset
    # With an unpolarized weak star the same reconstruction is exact.
    zero_weak = (replace(FPM[0], p_pct=0.0, p_err_pct=0.0),) + FPM[1:]
    inputs0 = inputs_for(zero_weak)
    assert np.allclose(
        lpf_error(inputs0, draw_errors(inputs0, ErrorSwitches(), 3, np.random.default_rng(0))), 0, atol=1e-12
    )


@pytest.mark.parametrize("band, per_roll", [(1, True), (4, False)])
def test_vectorized_engine_equals_the_literal_per_realization_loop(band, per_roll):
    inputs = inputs_for(FPM, band=band, target_detector_per_roll=per_roll, weak_as_measured=band == 4)
    draws = draw_errors(inputs, ErrorSwitches.all_on(), 300, np.random.default_rng(11))
    assert np.allclose(lpf_error(inputs, draws), lpf_error_loop(inputs, draws), rtol=1e-9, atol=1e-12)


def test_target_detector_fixed_uses_one_response_for_both_rolls():
    inputs = inputs_for(FPM, target_detector_per_roll=False)
    draws = draw_errors(inputs, ErrorSwitches(flat_field=True), 4, np.random.default_rng(1))
    assert np.array_equal(draws.f_target[0], draws.f_target[1])
    assert not np.array_equal(draws.f_cal[:, 0], draws.f_cal[:, 1])  # calibrators draw anew at each roll


def test_same_seed_same_numbers_and_streams_are_independent_of_other_terms():
    inputs = inputs_for(ZELLEM, noise_cal_pct=(0.1,) * 3)
    a = simulate(inputs, ErrorSwitches(flat_field=True), 1000, seed=5, stream=300, chunk_size=256)
    b = simulate(inputs, ErrorSwitches(flat_field=True), 1000, seed=5, stream=300, chunk_size=256)
    c = simulate(inputs, ErrorSwitches(flat_field=True), 1000, seed=6, stream=300, chunk_size=256)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    r1 = run_budget(inputs, 2000, seed=9)
    r2 = run_budget(inputs, 2000, seed=9)
    assert [t.stats for t in r1.terms] == [t.stats for t in r2.terms] and r1.total == r2.total


def test_standard_errors_describe_the_seed_to_seed_scatter():
    inputs = inputs_for(ZELLEM, noise_cal_pct=(0.1,) * 3)
    runs = [
        ErrorStatistics.from_samples(simulate(inputs, ErrorSwitches.all_on(), 3000, seed=s, stream=0))
        for s in range(40)
    ]
    for key in ("rmse", "bias", "scatter"):
        values = np.array([getattr(r, f"{key}_pp") for r in runs])
        se = np.mean([getattr(r, f"{key}_se_pp") for r in runs])
        assert 0.6 < values.std(ddof=1) / se < 1.5, key


def test_zellem22_detector_and_target_terms_match_the_paper():
    # Mizuki et al. (2026), Table 3, Zellem+22 column: flat field 0.35, CTI 0.71, target noise 0.51 pp.
    inputs = inputs_for(ZELLEM, noise_cal_pct=(0.1,) * 3)
    result = run_budget(inputs, 100_000, seed=2026)
    rms = {t.key: t.stats.rmse_pp for t in result.terms if t.star is None}
    assert rms["flat_field"] == pytest.approx(0.35, abs=0.03)
    assert rms["cti"] == pytest.approx(0.71, abs=0.05)
    assert rms["target_noise"] == pytest.approx(0.51, abs=0.04)
    assert len(result.terms) == len(budget_terms()) == 12
    assert result.quadrature_sum_pp == pytest.approx(np.sqrt(sum(t.stats.rmse_pp**2 for t in result.terms)))


def test_the_nd_set_is_heavy_tailed_and_says_so():
    nd = (
        Calibrator("HD 175634", "weak", 0.104, 0.039, 105.5, 10.4),
        Calibrator("CD-75 527", "polarized", 2.441, 0.056, 116.8, 0.6),
        Calibrator("HD 98143", "polarized", 8.083, 0.054, 131.2, 0.7),
    )
    result = run_budget(inputs_for(nd), 20_000, seed=1, per_term=False)
    assert result.total.rmse_pp > 3.0 * (result.total.p84_pp - result.total.p16_pp) / 2
    assert result.total.fraction_beyond_5pp > 0.01
    assert any("heavy-tailed" in w for w in result.warnings)


def test_condition_number_of_x_does_not_depend_on_the_roll():
    p, pa = np.array([0.0, 0.0415, 0.0673]), np.array([78.7, 64.9, 126.9])
    conds = [condition_number(calibration_matrix(p, pa, roll)) for roll in np.linspace(0, 180, 37)]
    assert np.ptp(conds) < 1e-9 * conds[0]


@settings(max_examples=50, deadline=None)
@given(st.floats(0, 180), st.floats(5, 85))
def test_nominal_roll_centres_the_pair_between_the_q_and_u_axes(pa1, separation):
    pa2 = pa1 + separation
    p = np.array([0.0, 0.03, 0.05])
    choice = choose_nominal_roll(p, [10.0, pa1, pa2], [False, True, True], [-15, 15], np.eye(3))
    # The cost is minimal: the instrument-frame PAs straddle 22.5° (mod 45°) symmetrically.
    mean_instrument_pa = (pa1 + pa2) / 2 - choice.nominal_deg
    assert np.isclose(np.mod(mean_instrument_pa - 22.5 + 22.5, 45.0) - 22.5, 0.0, atol=0.02)
    assert choice.alignment_cost_deg2 <= axis_alignment_cost([pa1, pa2], np.arange(0, 180, 0.5)).min() + 1e-6


def test_bad_inputs_are_refused():
    with pytest.raises(InputError, match="non-negative"):
        inputs_for(FPM, flat_pct=-1.0)
    with pytest.raises(InputError, match="roles"):
        BudgetInputs((FPM[1], FPM[0], FPM[2]), np.eye(3), (0.0,))
    with pytest.raises(InputError, match="must not be negative"):
        BudgetInputs((replace(FPM[0], p_err_pct=-0.1),) + FPM[1:], np.eye(3), (0.0,))
    with pytest.raises(InputError, match="positive"):
        run_budget(inputs_for(FPM), 0, seed=1)


def test_unconverged_rmse_is_flagged():
    nd4 = (
        Calibrator("HD 175634", "weak", 0.087, 0.033, 105.5, 10.4),
        Calibrator("CD-75 527", "polarized", 2.295, 0.074, 116.8, 0.6),
        Calibrator("HD 98143", "polarized", 6.938, 0.093, 131.2, 0.7),
    )
    result = run_budget(inputs_for(nd4, band=4), 100_000, seed=2026, per_term=False)
    assert result.total.rmse_se_pp > 0.1 * result.total.rmse_pp
    assert any("has not converged" in w for w in result.warnings)
    # The robust summaries stay sane even so.
    assert abs(result.total.median_pp) < 3.0 and result.total.p84_pp - result.total.p16_pp < 10.0


def test_member_rolls_equal_shared_rolls_when_identical_and_match_the_loop():
    base = inputs_for(FPM)
    same = replace(base, member_rolls_deg=(base.rolls_deg,) * 4)
    draws = draw_errors(base, ErrorSwitches.all_on(), 200, np.random.default_rng(3))
    assert np.array_equal(lpf_error(base, draws), lpf_error(same, draws))
    separate = replace(base, member_rolls_deg=((0.0, 30.0), (10.0, 40.0), (-20.0, 10.0), (5.0, 35.0)))
    assert np.allclose(lpf_error(separate, draws), lpf_error_loop(separate, draws), rtol=1e-9, atol=1e-12)
    with pytest.raises(InputError, match="member_rolls_deg"):
        replace(base, member_rolls_deg=((0.0,), (0.0,), (0.0,), (0.0,)))


def test_different_rolls_per_member_can_condition_a_close_pair():
    # Two polarized stars 14.4° apart in PA: observed 30.6° apart in roll, they sit 45° apart in the instrument.
    nd = (
        Calibrator("HD 175634", "weak", 0.104, 0.039, 105.5, 10.4),
        Calibrator("CD-75 527", "polarized", 2.441, 0.056, 116.8, 0.6),
        Calibrator("HD 98143", "polarized", 8.083, 0.054, 131.2, 0.7),
    )
    p = np.array([0.0, 0.02441, 0.08083])
    pa = np.array([c.pa_deg for c in nd])
    shared = condition_number(calibration_matrix(p, pa, 0.0))
    rotated = condition_number(calibration_matrix(p, pa, np.array([0.0, 0.0, -30.6])))
    assert rotated < 0.6 * shared


def test_the_weak_stars_catalog_errors_are_drawn_as_asked():
    # qu: an isotropic σp in (q, u), its PA error unused; paper: p ~ N(p, σp), θ ~ N(θ, σθ) as for every star.

    from helpers import fpm_calibrators

    from polstd.budget.engine import ErrorSwitches, _calibrator_values

    cals = fpm_calibrators()
    switches = ErrorSwitches(calibrator_pa=(True, False, False))
    rng = np.random.default_rng(5)
    _, theta_qu = _calibrator_values(cals, switches, 200_000, rng, "qu")
    p_paper, theta_paper = _calibrator_values(cals, switches, 200_000, np.random.default_rng(5), "paper")
    weak = cals[0]
    assert np.std(theta_paper[0]) == pytest.approx(weak.pa_err_deg, rel=0.01)  # 6.5°: the paper's draw
    assert np.all(p_paper[0] == pytest.approx(weak.p_pct / 100))  # its PA term leaves p alone
    assert np.std(theta_qu[0]) > 3 * weak.pa_err_deg  # σp = 0.021 % across p = 0.098 %: a wide PA spread


def test_the_calibrators_detector_response_is_shared_or_per_visit():
    shared = inputs_for(FPM)
    per_visit = replace(shared, detector_response="per-visit")
    one = draw_errors(shared, ErrorSwitches(flat_field=True), 50, np.random.default_rng(2))
    each = draw_errors(per_visit, ErrorSwitches(flat_field=True), 50, np.random.default_rng(2))
    assert np.array_equal(one.f_cal[0], one.f_cal[1]) and np.array_equal(one.f_cal[1], one.f_cal[2])
    assert not np.array_equal(each.f_cal[0], each.f_cal[1])  # a draw for each calibrator's visit
    draws = draw_errors(per_visit, ErrorSwitches.all_on(), 300, np.random.default_rng(3))
    assert np.allclose(lpf_error(per_visit, draws), lpf_error_loop(per_visit, draws), rtol=1e-9, atol=1e-12)
    with pytest.raises(InputError):
        replace(shared, detector_response="sometimes")


def test_a_window_shares_the_response_within_each_group_and_keeps_per_visits_numbers():
    from polstd.budget.inputs import parse_detector_response, window_groups

    per_visit = replace(inputs_for(FPM), detector_response="per-visit")
    window = replace(
        per_visit, detector_response="window", detector_groups=(0, 0, 1), detector_window_days=30.0
    )
    each = draw_errors(per_visit, ErrorSwitches(flat_field=True), 50, np.random.default_rng(2))
    grouped = draw_errors(window, ErrorSwitches(flat_field=True), 50, np.random.default_rng(2))
    assert np.array_equal(grouped.f_cal[0], grouped.f_cal[1]) and np.array_equal(
        grouped.f_cal[0], each.f_cal[0]
    )
    assert np.array_equal(grouped.f_cal[2], each.f_cal[2])  # its own visit: per visit's own draw
    draws = draw_errors(window, ErrorSwitches.all_on(), 300, np.random.default_rng(3))
    assert np.allclose(lpf_error(window, draws), lpf_error_loop(window, draws), rtol=1e-9, atol=1e-12)
    # one group is the shared model, three are per visit
    assert replace(window, detector_groups=(0, 0, 0)).response_groups == (0, 0, 0)
    d = [dt.date(2027, 1, 1), dt.date(2027, 1, 20), dt.date(2027, 3, 1)]
    assert (
        window_groups(d, 30) == (0, 0, 1)
        and window_groups(d, 10) == (0, 1, 2)
        and window_groups(d, 60) == (0, 0, 0)
    )
    assert window_groups([d[2], d[0], d[1]], 30) == (0, 1, 1)  # labels by first appearance
    assert parse_detector_response("window:30") == ("window", 30.0)
    with pytest.raises(InputError, match="window:DAYS"):
        parse_detector_response("window:-3")
