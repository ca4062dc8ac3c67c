"""corgidrp's six-element reconstruction (I row (1, 0, 0), one matrix from every roll's frames by least squares,
as corgidrp 5.1.1's generate_mueller_matrix_cal) against the full 3x3 solve per roll."""

from dataclasses import replace

import numpy as np
import pytest
from helpers import fpm_calibrators

from polstd.budget.engine import (
    ANALYZER,
    BudgetInputs,
    ErrorDraws,
    ErrorSwitches,
    _observe,
    draw_errors,
    lpf_error,
    reconstruction_error,
    simulate,
)
from polstd.budget.geometry import with_sign
from polstd.errors import InputError
from polstd.polarimetry.mueller import resolve_mueller

FPM = fpm_calibrators()


def _inputs(mueller, **changes) -> BudgetInputs:
    return BudgetInputs(calibrators=FPM, mueller=mueller, rolls_deg=(148.4, 178.4), **changes)


def test_without_i_row_leakage_the_six_element_model_is_exact():
    # M01 = M02 = 0, and the references as the stars are (the weak star as measured): every frame agrees
    inputs = _inputs(np.diag([1.0, -0.99, 0.97]), weak_as_measured=True)
    error = reconstruction_error(inputs)
    assert max(error["qu_rows_max_abs"]) < 1e-12 and abs(error["lpf_offset_pp"]) < 1e-10
    noiseless = ErrorDraws(n=1)
    full = lpf_error(inputs, noiseless)
    six = lpf_error(replace(inputs, reconstruction="corgidrp"), noiseless)
    assert six == pytest.approx(full, abs=1e-12)


def test_the_optical_model_costs_the_six_element_model_about_7e_4_in_band_1():
    """The CGI model has M01 ≈ 9×10⁻³: the fractional Stokes the six-element fit uses absorb it into its Q
    and U rows (≈ 7×10⁻⁴, as an independent check found) and the LPF moves by < 0.01 pp."""
    inputs = _inputs(resolve_mueller("model", "1").matrix, weak_as_measured=True)
    error = reconstruction_error(inputs)
    assert 5e-4 < max(error["qu_rows_max_abs"]) < 1e-3
    assert all(abs(m01 - 9.2e-3) < 5e-4 for m01, _ in error["i_row_ignored"])
    assert 0 < abs(error["lpf_offset_pp"]) < 0.01


def test_the_corgidrp_reconstruction_is_one_least_squares_matrix_from_every_roll():
    """Each realization against an explicit least-squares solve of the six frames (numpy's lstsq)."""
    inputs = _inputs(resolve_mueller("model", "1").matrix, reconstruction="corgidrp")
    draws = draw_errors(inputs, ErrorSwitches.all_on(), 40, np.random.default_rng(3))
    dp = lpf_error(inputs, draws)
    am = ANALYZER @ inputs.mueller
    p_x = inputs.reconstruction_p_frac
    for i in range(draws.n):
        design, fq, fu, targets = [], [], [], []
        for r, roll in enumerate(inputs.rolls_deg):
            for k, c in enumerate(inputs.calibrators):
                two = np.deg2rad(2 * (draws.theta_sim_deg[k, i] - roll))
                obs = _observe(
                    am,
                    draws.p_sim[k, i] * np.cos(two),
                    draws.p_sim[k, i] * np.sin(two),
                    draws.f_cal[k, r, :, i],
                    draws.eps_cal[k, r, :, i],
                )
                two_x = np.deg2rad(2 * (c.pa_deg - roll))
                design.append([1.0, p_x[k] * np.cos(two_x), p_x[k] * np.sin(two_x)])
                fq.append(obs[1] / obs[0])
                fu.append(obs[2] / obs[0])
            two_t = np.deg2rad(2 * (inputs.target_pa_deg - inputs.target_roll(r)))
            p_t = inputs.target_p_pct / 100
            targets.append(
                _observe(
                    am,
                    p_t * np.cos(two_t),
                    p_t * np.sin(two_t),
                    draws.f_target[r, :, i],
                    draws.eps_target[r, :, i],
                )
            )
        m_q = np.linalg.lstsq(np.array(design), np.array(fq), rcond=None)[0]
        m_u = np.linalg.lstsq(np.array(design), np.array(fu), rcond=None)[0]
        block = np.array([m_q[1:], m_u[1:]])
        lpf = [
            np.hypot(*np.linalg.solve(block, [s_q / s_i - m_q[0], s_u / s_i - m_u[0]]))
            for s_i, s_q, s_u in targets
        ]
        assert dp[i] == pytest.approx(np.mean(lpf) - p_t, abs=1e-10)


#: The fpm Band 1 plan's member rolls (three calibrators on their own dates, then the target).
PLAN_ROLLS = ((188.57, 218.57), (101.95, 131.95), (191.88, 221.88), (-15.0, 15.0))


def test_the_one_matrix_helps_at_one_common_roll_and_costs_where_the_members_have_their_own():
    """The full solve is made per roll and absorbs each roll's shared detector response; corgidrp's one matrix
    cannot, which costs it where the members are observed at rolls of their own (the plan's geometry, corgidrp's
    sign), and pays at one common roll, where the six frames' least squares averages the noise (the e2e bench
    through corgidrp 5.1.1 finds the first)."""
    model = resolve_mueller("model", "1").matrix
    detector = ErrorSwitches(flat_field=True, cti=True)

    def rmse(inputs, switches):
        return float(np.sqrt(np.mean(simulate(inputs, switches, 20_000, 5, 0) ** 2)))

    plan = with_sign(
        BudgetInputs(calibrators=FPM, mueller=model, rolls_deg=(-15.0, 15.0), member_rolls_deg=PLAN_ROLLS),
        "plus",
    )
    assert rmse(replace(plan, reconstruction="corgidrp"), detector) > 2.0 * rmse(plan, detector)
    common = _inputs(model)
    everything = ErrorSwitches.all_on()
    assert rmse(replace(common, reconstruction="corgidrp"), everything) < 0.8 * rmse(common, everything)


def test_unknown_reconstruction_is_refused():
    with pytest.raises(InputError) as error:
        _inputs(np.eye(3), reconstruction="diagonal")
    assert error.value.field == "reconstruction"
