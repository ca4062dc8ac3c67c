"""The selection's measured p of each star: the inverse-variance mean, the plain mean where no measurement
has an uncertainty, NaN where none has a p — vectorized, and equal to the plain loop it replaced."""

import numpy as np

from polstd.db.records import SelectionMeasurement
from polstd.services.candidate_selection import _measured_p


def _loop(measurements, index, n):
    weight_sum, weighted_p, plain_sum, plain_count = (np.zeros(n) for _ in range(4))
    for m in measurements:
        i = index[m.star_id]
        if m.p is None:
            continue
        if m.p_err is not None and m.p_err > 0:
            weight_sum[i] += 1 / m.p_err**2
            weighted_p[i] += m.p / m.p_err**2
        plain_sum[i] += m.p
        plain_count[i] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        plain = np.where(plain_count > 0, plain_sum / plain_count, np.nan)
    return np.where(weight_sum > 0, weighted_p / np.where(weight_sum > 0, weight_sum, 1), plain)


def test_measured_p_equals_the_loop():
    rng = np.random.default_rng(5)
    n = 300
    index = {1000 + k: k for k in range(n)}
    measurements = [
        SelectionMeasurement(
            int(rng.integers(1000, 1000 + n)),
            None if rng.random() < 0.1 else float(rng.uniform(0, 8)),
            [None, 0.0, float(rng.uniform(0.01, 0.5))][int(rng.integers(0, 3))],
            None,
            1,
        )
        for _ in range(2000)
    ]
    np.testing.assert_allclose(_measured_p(measurements, index, n), _loop(measurements, index, n), rtol=1e-14)


def test_the_three_cases():
    index = {1: 0, 2: 1, 3: 2, 4: 3}
    rows = [
        SelectionMeasurement(1, 2.0, 0.1, None, 1),
        SelectionMeasurement(1, 4.0, 0.2, None, 1),  # weights 100 and 25: (200 + 100) / 125
        SelectionMeasurement(2, 1.0, None, None, 1),
        SelectionMeasurement(2, 3.0, 0.0, None, 1),  # no usable uncertainty: the plain mean
        SelectionMeasurement(3, None, 0.1, None, 1),  # no p
    ]
    got = _measured_p(rows, index, 4)
    assert got[0] == 300 / 125 and got[1] == 2.0 and np.isnan(got[2]) and np.isnan(got[3])
