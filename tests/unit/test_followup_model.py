"""The HONIR follow-up model: the precision fit, the errors after more sets, the Serkowski shares, the ranking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from polstd.budget.followup import (
    DEFAULT_HONIR_PRECISION,
    SerkowskiFit,
    errors_after,
    fit_honir_precision,
    informing_bands,
    serkowski_shares,
)
from polstd.services.followup import recommendations


def test_the_precision_fit_recovers_a_known_model():
    v = np.linspace(8, 13, 40)
    sigma = np.sqrt(0.03**2 + 0.08**2 * 10 ** (0.4 * (v - 10)))
    model = fit_honir_precision(v, sigma)
    assert model.systematic_pct == pytest.approx(0.03, rel=1e-6)
    assert model.photon_pct_at_v10 == pytest.approx(0.08, rel=1e-6)
    assert model.per_set_pct(12.0) == pytest.approx(math.sqrt(0.03**2 + 0.08**2 * 10**0.8))
    assert model.source.startswith("fitted to the catalog's 40")


def test_too_few_sets_fall_back_to_the_documented_default():
    assert fit_honir_precision([10.0] * 5, [0.1] * 5) is DEFAULT_HONIR_PRECISION
    assert DEFAULT_HONIR_PRECISION.per_set_pct(10.0) == pytest.approx(math.sqrt(2) * 0.05)


def test_errors_after_combine_inverse_variances():
    p_err, pa_err = errors_after(4.0, 0.2, 1.0, sets=3, bands=2, per_set_pct=0.1)
    assert p_err == pytest.approx(1 / math.sqrt(1 / 0.2**2 + 6 / 0.1**2))
    pa_set = 28.6479 * 0.1 / 4.0
    assert pa_err == pytest.approx(1 / math.sqrt(1 / 1.0**2 + 6 / pa_set**2))
    assert errors_after(4.0, 0.2, 1.0, sets=0, bands=2, per_set_pct=0.1) == pytest.approx((0.2, 1.0))


def test_the_bands_that_inform_each_cgi_band():
    assert informing_bands(575.0) == ("V", "R")
    assert informing_bands(825.0) == ("I",)


def test_serkowski_shares_are_the_first_order_derivatives():
    fit = SerkowskiFit(5.0, 0.1, 550.0, 20.0, 1.15, 0.05)

    def band_p(p_max, lam, k, centre=825.0):
        return p_max * math.exp(-k * math.log(lam / centre) ** 2)

    shares = serkowski_shares(fit, 825.0)
    h = 1e-6
    assert shares["lambda_max"] == pytest.approx(
        abs(band_p(5, 550 + h, 1.15) - band_p(5, 550 - h, 1.15)) / (2 * h) * 20, rel=1e-5
    )
    assert shares["k"] == pytest.approx(
        abs(band_p(5, 550, 1.15 + h) - band_p(5, 550, 1.15 - h)) / (2 * h) * 0.05, rel=1e-5
    )
    assert shares["p_max"] == pytest.approx(band_p(1, 550, 1.15) * 0.1)


def member(star, budgets, observable=True):
    return {
        "star": star,
        "observable": {"windows": [["2027-01-01", "2027-02-01"]] if observable else [], "months": []},
        "options": [
            {"sets": s, "budget_after_pp": b, "honir_time_s": 100.0 * s}
            for s, b in zip((1, 3, 6, 12), budgets, strict=True)
        ],
    }


def test_recommendations_rank_observable_stars_first_then_the_goal_then_the_budget():
    members = [
        member("south", [1.0, 0.9, 0.8, 0.7], observable=False),  # the best budget, but HONIR cannot see it
        member("a", [1.95, 1.90, 1.85, 1.80]),
        member("b", [1.99, 1.98, 1.979, 1.978]),
    ]
    ranked = recommendations(members, 2.0, ("V", "R"), goal_pp=1.9)
    assert (ranked[0]["star"], ranked[0]["sets"]) == ("a", 3)  # the fewest sets that reach the goal
    assert ranked[-1]["star"] == "south"
    without_goal = recommendations(members, 2.0, ("V", "R"), goal_pp=None)
    assert (without_goal[0]["star"], without_goal[0]["sets"]) == ("a", 12)
    # b's 6 and 12 sets give the same budget to 0.01 pp: fewer sets first
    b_rows = [r["sets"] for r in without_goal if r["star"] == "b"]
    assert b_rows.index(6) < b_rows.index(12)
