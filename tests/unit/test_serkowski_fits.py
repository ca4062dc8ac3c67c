"""Serkowski fits of synthetic stars: recovery, pull widths, statuses, inflation, predictions."""

import numpy as np
import pytest

from polstd.polarimetry.band_designs import DesignFactory
from polstd.polarimetry.passbands import FilterLibrary
from polstd.polarimetry.serkowski import (
    StarData,
    band_average_serkowski,
    fit_serkowski,
    k_of_lambda,
    monochromatic_design,
    predict_band_polarization,
)
from polstd.polarimetry.synthetic import synthetic_star

FILTERS = ("U", "B", "V", "R", "I", "J", "H", "K")


@pytest.fixture(scope="module")
def factory():
    return DesignFactory(FilterLibrary())  # blackbody spectra: the fits do not care which


@pytest.mark.parametrize("k_mode", ["1.15", "wilking", "whittet", "free"])
def test_pulls_have_unit_width(factory, k_mode):
    rng = np.random.default_rng(20261212)
    pulls = {"p_max": [], "lambda_max": [], "pa": [], "k": []}
    trials = 160
    for _ in range(trials):
        filters = tuple(
            sorted(rng.choice(FILTERS, size=int(rng.integers(5, 9)), replace=False), key=FILTERS.index)
        )
        lam = float(rng.uniform(400, 900))
        k_true = float(rng.uniform(0.8, 1.6)) if k_mode == "free" else None
        star = synthetic_star(
            factory,
            filters,
            p_max=float(rng.uniform(1.0, 10.0)),
            lambda_max_nm=lam,
            pa_deg=float(rng.uniform(0, 180)),
            sigma=float(rng.uniform(0.03, 0.1)),
            k_mode=k_mode,
            k=k_true,
            teff_k=float(rng.uniform(4000, 10000)),
            rng=rng,
        )
        fit = fit_serkowski(star.data, k_mode)
        assert fit.status == "ok", fit.reason
        pulls["p_max"].append((fit.p_max - star.p_max) / fit.p_max_err)
        pulls["lambda_max"].append((fit.lambda_max_nm - lam) / fit.lambda_max_err_nm)
        pulls["pa"].append(((fit.pa - star.pa_deg + 90) % 180 - 90) / fit.pa_err)
        if k_mode == "free":
            pulls["k"].append((fit.k - star.k) / fit.k_err)
    for name, values in pulls.items():
        if not values:
            continue
        values = np.array(values)
        # Errors are inflated when χ²_ν > 1 and never shrunk, so pulls are slightly narrower than N(0, 1).
        assert abs(np.mean(values)) < 0.25, name
        assert 0.75 < np.std(values) < 1.15, (name, np.std(values))
        assert np.mean(np.abs(values) < 2) > 0.9, name


def test_weak_stars_take_lambda_max_and_k_from_the_prior(factory):
    rng = np.random.default_rng(3)
    star = synthetic_star(
        factory, ("B", "V", "R", "I"), p_max=0.2, lambda_max_nm=550, pa_deg=70, sigma=0.02, rng=rng
    )
    fit = fit_serkowski(star.data)
    assert fit.status == "lambda_max_prior" and "weakly polarized" in fit.reason and fit.has_model
    assert "lambda_max_prior" in fit.flags and [name for name, _, _ in fit.priors] == ["lambda_max_nm", "K"]
    # The data barely constrain λmax: the posterior is close to the prior (545 ± 100 nm).
    assert abs(fit.lambda_max_nm - 545) < 100 and 50 < fit.lambda_max_err_nm <= 101
    assert abs(fit.p_max - 0.2) < 3 * fit.p_max_err


def test_unconstrained_and_underdetermined_statuses(factory):
    one = synthetic_star(factory, ("V",), p_max=3.0, lambda_max_nm=600, pa_deg=10, sigma=0.05, rng=1)
    fit = fit_serkowski(one.data)
    assert fit.status == "lambda_max_prior" and "1 distinct wavelength" in fit.reason
    # One band, two priors: two equations for four parameters plus two prior terms, no degrees of freedom.
    assert fit.dof == 0 and fit.chi2_red is None and fit.inflation == 1.0
    assert fit.lambda_max_nm == pytest.approx(545, abs=1) and fit.lambda_max_err_nm == pytest.approx(
        100, rel=0.01
    )
    two = synthetic_star(factory, ("V", "R"), p_max=3.0, lambda_max_nm=600, pa_deg=10, sigma=0.05, rng=1)
    assert fit_serkowski(two.data, "free").status == "lambda_max_prior"
    empty = fit_serkowski(StarData([], np.array([]), np.array([]), np.array([])))
    assert empty.status == "underdetermined"
    bad = fit_serkowski(
        StarData([monochromatic_design(550.0)], np.array([1.0]), np.array([np.nan]), np.array([0.1]))
    )
    assert bad.status == "failed" and bad.reason


def test_inflation_only_when_reduced_chi2_exceeds_one(factory):
    rng = np.random.default_rng(9)
    star = synthetic_star(factory, FILTERS, p_max=4.0, lambda_max_nm=560, pa_deg=120, sigma=0.15, rng=rng)
    honest = fit_serkowski(star.data)
    # The same data claiming three times smaller errors: χ²_ν ≈ 9, errors inflated back.
    data = StarData(star.data.designs, star.data.q, star.data.u, star.data.sigma / 3)
    overconfident = fit_serkowski(data)
    assert overconfident.chi2_red > 1 and overconfident.inflation == pytest.approx(
        np.sqrt(overconfident.chi2_red)
    )
    assert overconfident.p_max == pytest.approx(honest.p_max, rel=1e-6)
    uninflated_honest = honest.p_max_err / honest.inflation
    assert overconfident.p_max_err == pytest.approx(uninflated_honest / 3 * overconfident.inflation, rel=1e-3)
    if honest.chi2_red <= 1:
        assert honest.inflation == 1.0


def test_band_predictions(factory):
    rng = np.random.default_rng(4)
    star = synthetic_star(factory, FILTERS, p_max=5.0, lambda_max_nm=650, pa_deg=33, sigma=0.05, rng=rng)
    fit = fit_serkowski(star.data)
    designs = factory.cgi_designs(5800.0)
    predictions = {b: predict_band_polarization(fit, d, b) for b, d in designs.items()}
    for band, value in predictions.items():
        s = band_average_serkowski(designs[band], fit.lambda_max_nm, fit.k)
        assert value.p == pytest.approx(fit.p_max * s)
        assert np.hypot(value.q, value.u) == pytest.approx(value.p)
        assert value.pa == fit.pa  # the Serkowski model has no rotation of PA with wavelength
        truth = 5.0 * band_average_serkowski(designs[band], 650.0, 1.15)
        assert abs(value.p - truth) < 3 * value.p_err
        assert 0.3 < value.p_err / value.p_err_cov < 3.0
    # λmax 650 nm: Band 4 (825 nm) is further from the peak than Band 1 (575 nm).
    assert predictions["4"].p < predictions["1"].p


def test_k_prescriptions():
    assert k_of_lambda("wilking", 550)[0] == pytest.approx(-0.10 + 1.86 * 0.55)
    assert k_of_lambda("whittet", 550)[0] == pytest.approx(0.01 + 1.66 * 0.55)
    assert k_of_lambda("1.15", 900)[0] == 1.15


@pytest.mark.parametrize("k_mode", ["1.15", "wilking", "free"])
@pytest.mark.parametrize("filters", [("V",), ("R", "R", "R"), ("I", "I")])
def test_one_band_prior_fits_in_closed_form_equal_the_iterated_solution(factory, k_mode, filters):
    from scipy.optimize import least_squares

    from polstd.polarimetry.serkowski import ADOPTED_PRIOR, _NonlinearModel, _solve

    rng = np.random.default_rng(17)
    star = synthetic_star(factory, filters, p_max=3.0, lambda_max_nm=600, pa_deg=20, sigma=0.07, rng=rng)
    params, cov, chi2 = _solve(
        star.data, k_mode, True, True, ADOPTED_PRIOR.lambda_max_nm, prior=ADOPTED_PRIOR
    )
    model = _NonlinearModel.of(star.data, k_mode, True, True, ADOPTED_PRIOR)
    assert model.single_design()
    start = model.start(ADOPTED_PRIOR.lambda_max_nm) * np.array([1.3, 0.7, 1.02, 1.2])  # away from it
    iterated = least_squares(model.residuals, start, jac=model.jacobian, method="lm", xtol=1e-14, ftol=1e-14)
    q_max, u_max, lam, k, _ = model.unpack(iterated.x)
    assert params == pytest.approx([q_max, u_max, lam, k], rel=1e-6, abs=1e-9)
    assert cov == pytest.approx(model.covariance(model.jacobian(iterated.x), lam), rel=1e-5, abs=1e-12)
    assert chi2 == pytest.approx(model.data_chi2(iterated.x), rel=1e-6, abs=1e-12)


def test_the_inflation_rule_at_its_threshold():
    # χ²_ν > 1 inflates by sqrt(χ²_ν); at or below 1 nothing: this fails when the threshold or the factor moves.
    from polstd.polarimetry.serkowski import INFLATE_ABOVE_CHI2_RED, covariance_inflation

    assert INFLATE_ABOVE_CHI2_RED == 1.0
    assert (
        covariance_inflation(1.0) == 1.0
        and covariance_inflation(0.3) == 1.0
        and covariance_inflation(None) == 1.0
    )
    assert covariance_inflation(1.21) == pytest.approx(1.1) and covariance_inflation(1.5) == pytest.approx(
        1.5**0.5
    )


@pytest.mark.parametrize("relative, constrained", [(0.49, True), (0.5, False), (0.51, False)])
def test_lambda_max_is_constrained_below_half_its_value(relative, constrained):
    from types import SimpleNamespace

    from polstd.polarimetry.serkowski import MAX_RELATIVE_LAMBDA_ERROR, unconstrained_reason

    assert MAX_RELATIVE_LAMBDA_ERROR == 0.5
    fit = SimpleNamespace(lambda_max_nm=600.0, lambda_max_err_nm=relative * 600.0)
    reason = unconstrained_reason(fit)
    assert (reason is None) == constrained
    if not constrained:
        assert "≥ 50 % of λmax" in reason  # the message says the rule's own number
