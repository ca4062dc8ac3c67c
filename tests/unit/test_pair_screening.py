"""The closed-form first-order budget against forward differences of the Monte Carlo's own engine."""

import numpy as np
import pytest

from polstd.budget.engine import BudgetInputs, Calibrator, ErrorDraws, lpf_error
from polstd.budget.pair_screening import (
    ScreeningModel,
    pair_terms,
    triplet_breakdown,
    triplet_mse,
    weak_frame_qu,
    weak_offset,
    weak_phase,
)
from polstd.budget.screening import screen
from polstd.polarimetry.mueller import resolve_mueller

OFFSETS = np.array([-15.0, 15.0])


def random_triplet(rng, *, p_weak_pct, per_roll, detector_response="shared"):
    calibrators = (
        Calibrator("w", "weak", p_weak_pct, 0.05, rng.uniform(0, 180), 5.0),
        Calibrator("a", "polarized", rng.uniform(2, 6), 0.2, rng.uniform(0, 180), 1.0),
        Calibrator("b", "polarized", rng.uniform(2, 6), 0.3, rng.uniform(0, 180), 1.5),
    )
    nominal = rng.uniform(0, 180, 3)
    rolls = tuple((float(p - 15), float(p + 15)) for p in nominal) + ((-15.0, 15.0),)
    inputs = BudgetInputs(
        calibrators,
        resolve_mueller("model", "1").matrix,
        (-15.0, 15.0),
        target_pa_deg=rng.uniform(0, 180),
        member_rolls_deg=rolls,
        target_detector_per_roll=per_roll,
        detector_response=detector_response,
    )
    return inputs, nominal


def closed_form(inputs, nominal, *, linearize_at_weak: bool):
    cal = inputs.calibrators
    model = ScreeningModel.of(inputs, np.array([[inputs.target_p_pct, inputs.target_pa_deg]]), (-15.0, 15.0))
    column = lambda values: np.array([[values[1]], [values[2]]])  # noqa: E731
    beta = np.array([weak_phase(cal[0].pa_deg, nominal[0])])
    p_weak = cal[0].p_pct / 100.0
    terms = pair_terms(
        model,
        p_frac=column([c.p_pct / 100.0 for c in cal]),
        p_err_frac=column([c.p_err_pct / 100.0 for c in cal]),
        pa_deg=column([c.pa_deg for c in cal]),
        pa_err_deg=column([c.pa_err_deg for c in cal]),
        rolls_deg=np.array([[inputs.member_rolls_deg[1]], [inputs.member_rolls_deg[2]]]).transpose(0, 2, 1),
        weak_roll_offsets_deg=OFFSETS,
        weak_qu=weak_frame_qu(p_weak, beta, OFFSETS) if linearize_at_weak else None,
    )
    return terms, p_weak, cal[0].p_err_pct / 100.0, beta


@pytest.mark.parametrize(
    "per_roll, detector_response",
    [(True, "shared"), (False, "shared"), (True, "per-visit"), (False, "per-visit")],
)
def test_every_term_equals_the_engines_forward_differences(per_roll, detector_response):
    rng = np.random.default_rng(11)
    for _ in range(6):
        inputs, nominal = random_triplet(
            rng, p_weak_pct=rng.uniform(0.0, 0.5), per_roll=per_roll, detector_response=detector_response
        )
        numeric = screen(inputs, 1)
        terms, p_weak, sigma, beta = closed_form(inputs, nominal, linearize_at_weak=True)
        breakdown = triplet_breakdown(terms, p_weak, sigma, beta, exact=True)
        assert set(breakdown) == set(numeric.term_rmse_pp)
        for key, value in breakdown.items():
            assert np.sqrt(value[0, 0]) * 100 == pytest.approx(numeric.term_rmse_pp[key][0], rel=2e-3), key
        total = np.sqrt(triplet_mse(terms, p_weak, sigma, beta, exact=True)[0, 0]) * 100
        assert total == pytest.approx(numeric.total_rmse_pp[0], rel=2e-3)
        # The offset is exact, not linearized: the engine's own deterministic Δp₀.
        assert terms.offset[0, 0] == pytest.approx(lpf_error(inputs, ErrorDraws(n=1))[0], rel=1e-9, abs=1e-12)


def test_the_first_order_weak_offset_is_the_linear_part_of_the_exact_one():
    rng = np.random.default_rng(5)
    for _ in range(5):
        inputs, nominal = random_triplet(rng, p_weak_pct=0.002, per_roll=True)
        terms, p_weak, _, beta = closed_form(inputs, nominal, linearize_at_weak=False)
        exact = lpf_error(inputs, ErrorDraws(n=1))[0]
        assert np.sqrt(weak_offset(terms, p_weak, beta)[0, 0]) == pytest.approx(abs(exact), rel=2e-3)
        assert terms.offset[0, 0] == pytest.approx(0.0, abs=1e-15)  # about an unpolarized weak star


def test_the_weak_form_reproduces_the_offset_at_every_weak_orientation():
    rng = np.random.default_rng(8)
    inputs, nominal = random_triplet(rng, p_weak_pct=0.0, per_roll=True)
    terms, _, _, _ = closed_form(inputs, nominal, linearize_at_weak=False)
    c, rho, chi = terms.form_parts()
    for beta in np.linspace(0, np.pi, 7):
        direct = weak_offset(terms, 0.003, np.array([beta]))[0, 0]
        assert 0.003**2 * (c[0] + rho[0] * np.cos(2 * beta - chi[0])) == pytest.approx(direct, rel=1e-10)
    assert c[0] - rho[0] >= 0.0  # positive semi-definite: the least the weak star can add is ≥ 0
