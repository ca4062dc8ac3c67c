"""corgidrp's six-element reconstruction (I row (1, 0, 0)) against the full 3x3 solve."""

from dataclasses import replace

import numpy as np
import pytest
from helpers import fpm_calibrators

from polstd.budget.engine import (
    BudgetInputs,
    ErrorDraws,
    ErrorSwitches,
    lpf_error,
    reconstruction_error,
    simulate,
)
from polstd.errors import InputError
from polstd.polarimetry.mueller import resolve_mueller

FPM = fpm_calibrators()


def _inputs(mueller, **changes) -> BudgetInputs:
    return BudgetInputs(calibrators=FPM, mueller=mueller, rolls_deg=(148.4, 178.4), **changes)


def test_without_i_row_leakage_the_six_element_model_is_exact():
    inputs = _inputs(np.diag([1.0, -0.99, 0.97]))  # M01 = M02 = 0
    error = reconstruction_error(inputs)
    assert max(error["qu_rows_max_abs"]) < 1e-12 and abs(error["lpf_offset_pp"]) < 1e-10
    noiseless = ErrorDraws(n=1)
    full = lpf_error(inputs, noiseless)
    six = lpf_error(replace(inputs, reconstruction="corgidrp"), noiseless)
    assert six == pytest.approx(full, abs=1e-12)


def test_the_optical_model_costs_the_six_element_model_about_7e_4_in_band_1():
    """The CGI model has M01 ≈ 9×10⁻³: the fractional Stokes the six-element fit uses absorb it into its Q
    and U rows (≈ 7×10⁻⁴, as an independent check found) and the LPF moves by < 0.01 pp."""
    inputs = _inputs(resolve_mueller("model", "1").matrix)
    error = reconstruction_error(inputs)
    assert 5e-4 < max(error["qu_rows_max_abs"]) < 1e-3
    assert all(abs(m01 - 9.2e-3) < 5e-4 for m01, _ in error["i_row_ignored"])
    assert 0 < abs(error["lpf_offset_pp"]) < 0.01


def test_with_noise_the_two_reconstructions_agree_to_the_monte_carlo():
    inputs = _inputs(resolve_mueller("model", "1").matrix)
    full = simulate(inputs, ErrorSwitches.all_on(), 20_000, 5, 0)
    six = simulate(replace(inputs, reconstruction="corgidrp"), ErrorSwitches.all_on(), 20_000, 5, 0)
    assert not np.array_equal(full, six)
    assert np.sqrt(np.mean(six**2)) == pytest.approx(np.sqrt(np.mean(full**2)), rel=0.02)


def test_unknown_reconstruction_is_refused():
    with pytest.raises(InputError) as error:
        _inputs(np.eye(3), reconstruction="diagonal")
    assert error.value.field == "reconstruction"
