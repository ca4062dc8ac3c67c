"""The stars measured at several wavelengths, fitted all at once, give the one-star fits (real Whittet stars).

The batch (polstd.polarimetry.multi_band_fits) iterates each star until its Newton decrement is negligible;
MINPACK, behind the one-star fit, stops on its default tolerances (1e-8) earlier.  So the two agree on every
status, reason and flag, and on every value to a small fraction of its uncertainty (measured on these stars:
1.2e-4 σ at most); against MINPACK run to 1e-15 they agree to 2e-5 σ, which shows where the difference
comes from.
"""

import re

import numpy as np
import pytest
from helpers import shared_file
from scipy.optimize import least_squares

import polstd.polarimetry.multi_band_fits as multi_band_fits
from polstd.catalog.readers import read_whittet1992_records
from polstd.polarimetry.batched_predictions import predict_many
from polstd.polarimetry.fit_inputs import FitInput, FitMeasurement
from polstd.polarimetry.multi_band_fits import fit_multi_band_stars
from polstd.polarimetry.serkowski import (
    FIXED_LAMBDA_MAX_NM,
    StarData,
    _NonlinearModel,
    fit_serkowski,
    predict_band_polarization,
)
from polstd.polarimetry.spectra import estimate_teff
from polstd.polarimetry.star_fits import fit_values, fit_values_many, make_design_factory
from polstd.polarimetry.synthetic import synthetic_star

K_MODES = ["1.15", "wilking", "whittet", "free"]
#: Fitted values agree to this fraction of their σ; uncertainties to this relative difference.
SIGMA_FRACTION = 1e-3


@pytest.fixture(scope="module")
def whittet():
    """The Whittet et al. (1992) stars (measured in up to eight bands) as fit inputs, and a design factory."""
    records, _ = read_whittet1992_records(shared_file("literature/whittet1992.csv"))
    stars = [
        FitInput(
            i,
            record.names[0],
            None,
            record.spectral_type,
            tuple(
                FitMeasurement(
                    m.band,
                    m.wavelength_nm,
                    None,
                    None,
                    None,
                    None,
                    m.p,
                    m.p_err,
                    m.pa,
                    id=100 * i + k,
                    reference="W92",
                )
                for k, m in enumerate(record.measurements)
            ),
        )
        for i, record in enumerate(records)
    ]
    assert len(stars) > 100
    return stars, make_design_factory()


def _star_data(star: FitInput, factory) -> StarData:
    teff = estimate_teff(star.bp_rp, star.spectral_type).teff_k
    usable = star.usable
    values = np.array([v for _, v in usable])
    designs = [factory.design(teff, m.filter_name, m.wavelength_nm) for m, _ in usable]
    return StarData(designs, values[:, 0], values[:, 1], values[:, 2])


NUMBER = re.compile(r"\d+(?:\.\d+)?")


def _same_reason(batch: str, one: str) -> bool:
    """The same reason, but for the numbers it quotes from a fit whose λmax is not constrained (its λmax and
    σλmax, rounded to 1 nm): where χ² is flat in λmax the two solvers stop a little apart, so a rounded
    value can differ in its last digit (at most 1 % apart)."""
    if NUMBER.sub("#", batch) != NUMBER.sub("#", one):
        return False
    pairs = zip(map(float, NUMBER.findall(batch)), map(float, NUMBER.findall(one)), strict=True)
    return all(abs(a - b) <= 0.01 * abs(b) for a, b in pairs)


def _assert_within_sigma(batch: dict, one: dict, pairs, name: str) -> None:
    for key, sigma_key in pairs:
        sigma = one[sigma_key] or 1.0
        assert abs(batch[key] - one[key]) <= SIGMA_FRACTION * sigma, (name, key, batch[key], one[key])
        assert batch[sigma_key] == pytest.approx(one[sigma_key], rel=SIGMA_FRACTION, abs=1e-12), (
            name,
            sigma_key,
        )


@pytest.mark.parametrize("k_mode", K_MODES)
def test_batch_equals_one_by_one_on_whittet_stars(k_mode, whittet):
    stars, factory = whittet
    batch = fit_values_many(stars, k_mode, factory, "test")
    statuses = set()
    for star, fit in zip(stars, batch, strict=True):
        one = fit_values(star, k_mode, factory, "test").values
        b = fit.values
        statuses.add(one["status"])
        for key in ("status", "flags", "n_meas", "is_current", "spectrum", "k_mode"):
            assert b[key] == one[key], (star.name, key)
        assert _same_reason(b["reason"] or "", one["reason"] or ""), star.name
        assert b["provenance"] == one["provenance"], star.name
        if not one["is_current"]:
            continue
        _assert_within_sigma(
            b,
            one,
            [
                ("p_max", "p_max_err"),
                ("pa", "pa_err"),
                ("lambda_max_nm", "lambda_max_err_nm"),
                ("k", "k_err"),
            ],
            star.name,
        )
        assert b["chi2_red"] == pytest.approx(one["chi2_red"], rel=SIGMA_FRACTION)
        one_predictions = fit_values(star, k_mode, factory, "test").predictions
        for pb, po in zip(fit.predictions, one_predictions, strict=True):
            assert pb["band"] == po["band"]
            _assert_within_sigma(pb, po, [("p", "p_err"), ("pa", "pa_err")], star.name)
    assert {"ok", "lambda_max_prior"} <= statuses


@pytest.mark.parametrize("k_mode", ["1.15", "wilking", "free"])
def test_batch_reaches_the_optimum_that_minpack_reaches_at_tight_tolerances(k_mode, whittet):
    stars, factory = whittet
    data = [_star_data(s, factory) for s in stars]
    results = fit_multi_band_stars(data, k_mode)
    free_k = k_mode == "free"
    compared = 0
    for star_data, result in zip(data, results, strict=True):
        if result is None or result.status != "ok":
            continue
        model = _NonlinearModel.of(star_data, k_mode, True, free_k)
        tight = least_squares(
            model.residuals,
            model.start(FIXED_LAMBDA_MAX_NM),
            jac=model.jacobian,
            method="lm",
            x_scale="jac",
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
        )
        q_max, u_max, lam, k, _ = model.unpack(tight.x)
        errors = np.sqrt(np.diag(result.covariance))  # the σ a user sees (inflated by sqrt(χ²_ν))
        fitted = np.array([result.q_max, result.u_max, result.lambda_max_nm, result.k])
        offsets = np.abs(fitted - [q_max, u_max, lam, k])[errors > 0] / errors[errors > 0]
        assert np.all(offsets <= 2e-5), (offsets, model.data_chi2(tight.x))
        compared += 1
    assert compared > 90


@pytest.mark.parametrize("k_mode", K_MODES)
def test_predict_many_equals_the_one_star_prediction(k_mode, whittet):
    stars, factory = whittet
    fits = [fit_serkowski(_star_data(s, factory), k_mode) for s in stars]
    modelled = [(s, f) for s, f in zip(stars, fits, strict=True) if f.has_model]
    assert {f.status for _, f in modelled} >= {"ok"}
    for band in ("1", "4"):
        designs = [
            factory.cgi_designs(estimate_teff(s.bp_rp, s.spectral_type).teff_k)[band] for s, _ in modelled
        ]
        many = predict_many([f for _, f in modelled], designs, band)
        for (_, fit), design, value in zip(modelled, designs, many, strict=True):
            one = predict_band_polarization(fit, design, band)
            for key in ("p", "p_err", "p_err_cov", "pa", "pa_err", "q", "u"):
                assert getattr(value, key) == pytest.approx(getattr(one, key), rel=1e-9, abs=1e-12), key


def test_a_star_fitted_alone_or_in_a_batch_gets_the_same_fit(whittet):
    stars, factory = whittet
    data = [_star_data(s, factory) for s in stars]
    together = fit_multi_band_stars(data, "wilking")
    for k in (0, 7, 50, len(data) - 1):
        alone = fit_multi_band_stars([data[k]], "wilking")[0]
        assert (alone is None) == (together[k] is None)
        if alone is not None:
            assert alone.reason == together[k].reason
            assert [alone.q_max, alone.u_max, alone.lambda_max_nm, alone.k] == pytest.approx(
                [together[k].q_max, together[k].u_max, together[k].lambda_max_nm, together[k].k], rel=1e-10
            )
            assert alone.covariance == pytest.approx(together[k].covariance, rel=1e-8, abs=1e-14)


def test_stars_the_batch_does_not_settle_are_fitted_one_by_one(whittet, monkeypatch):
    stars, factory = whittet
    monkeypatch.setattr(multi_band_fits, "MAX_ITERATIONS", 1)  # nobody converges in one iteration
    assert all(r is None for r in fit_multi_band_stars([_star_data(s, factory) for s in stars[:10]], "1.15"))
    batch = fit_values_many(stars[:10], "1.15", factory, "test")
    for star, fit in zip(stars[:10], batch, strict=True):
        one = fit_values(star, "1.15", factory, "test")
        assert fit.values == one.values
        assert fit.predictions == one.predictions


def test_two_filter_names_for_one_curve_take_the_one_star_closed_form(whittet):
    _, factory = whittet

    def m(filter_name, p, pa):
        return FitMeasurement(filter_name, None, None, None, None, None, p, 0.05, pa)

    star = FitInput(1, "V twice", None, "G2V", (m("V", 2.0, 30), m("GROUND_JOHNSON_V", 2.1, 31)))
    assert fit_multi_band_stars([_star_data(star, factory)], "1.15") == [None]
    (fit,) = fit_values_many([star], "1.15", factory, "test")
    one = fit_values(star, "1.15", factory, "test")
    assert fit.values == one.values
    assert fit.values["status"] == "lambda_max_prior"


def test_one_singular_system_does_not_stop_the_others():
    matrices = np.array([[[2.0, 0.0], [0.0, 4.0]], [[1.0, 1.0], [1.0, 1.0]], [[1.0, 0.5], [0.5, 1.0]]])
    vectors = np.array([[2.0, 4.0], [1.0, 1.0], [1.5, 1.5]])
    solved = multi_band_fits._solve_each(matrices, vectors)
    assert solved[0] == pytest.approx([1.0, 1.0])
    assert np.all(np.isnan(solved[1]))
    assert solved[2] == pytest.approx([1.0, 1.0])


@pytest.mark.parametrize("k_mode", ["1.15", "wilking"])
def test_two_band_stars_take_the_same_branches_as_one_by_one(k_mode, whittet):
    """Stars measured in V and R only (as most of a polarimetric compilation's multi-band stars): weak ones,
    λmax not constrained (too uncertain, at a bound) and constrained ones, all three statuses' reasons."""
    _, factory = whittet
    rng = np.random.default_rng(2026)
    data = []
    for _ in range(400):
        star = synthetic_star(
            factory,
            ("V", "R") if rng.random() < 0.7 else ("B", "V", "R", "I"),
            p_max=float(rng.uniform(0.05, 6.0)),
            lambda_max_nm=float(rng.uniform(400, 800)),
            pa_deg=float(rng.uniform(0, 180)),
            sigma=float(rng.uniform(0.02, 0.2)),
            k_mode=k_mode,
            rng=rng,
        )
        data.append(star.data)
    batch = fit_multi_band_stars(data, k_mode)
    # Left to the one-star fit: stars whose χ² is flat in λmax where the iteration ends (with Wilking's K,
    # V and R alone have a stationary point of their ratio near 270 nm, where JᵀJ is degenerate).
    assert sum(r is None for r in batch) <= 0.1 * len(batch)
    reasons = set()
    for star_data, result in zip(data, batch, strict=True):
        one = fit_serkowski(star_data, k_mode)
        if result is None:
            continue
        assert result.status == one.status
        assert _same_reason(result.reason, one.reason), (result.reason, one.reason)
        reasons.add(one.reason.split(" (")[0].split(":")[0])
        errors = np.sqrt(np.diag(one.covariance))
        fitted = np.array([result.q_max, result.u_max, result.lambda_max_nm, result.k])
        expected = np.array([one.q_max, one.u_max, one.lambda_max_nm, one.k])
        assert np.all(np.abs(fitted - expected) <= SIGMA_FRACTION * np.where(errors > 0, errors, 1.0))
    assert {"", "weakly polarized", "λmax not constrained"} <= reasons
