"""The one-band stars fitted all at once give the fits of the one-by-one path (real Heiles stars)."""

import numpy as np
import pytest
from helpers import shared_file

from polstd.catalog.readers import read_heiles2000
from polstd.polarimetry.fit_inputs import FitInput, FitMeasurement
from polstd.polarimetry.star_fits import fit_values, fit_values_many, make_design_factory


def _close(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return bool(np.isclose(a, b, rtol=1e-9, atol=1e-12))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _heiles_stars(limit: int):
    records, _ = read_heiles2000(shared_file("literature/heiles2000.csv"))
    stars = []
    for i, record in enumerate(records[:limit]):
        measurements = tuple(
            FitMeasurement(
                "V", None, None, None, None, None, m.p, m.p_err, m.pa, id=10 * i + k, reference="H00"
            )
            for k, m in enumerate(record.measurements)
        )
        stars.append(FitInput(i, record.names[0], None, record.spectral_type, measurements))
    return stars


def _mixed_stars():
    """Stars the batch must leave to the one-by-one path, and one-band stars of other kinds (stars measured at
    several wavelengths are batched too: tests/unit/test_multi_band_fits.py)."""

    def m(filter_name, p, pa, sigma=0.05, wavelength=None):
        return FitMeasurement(filter_name, wavelength, None, None, None, None, p, sigma, pa)

    return [
        FitInput(2, "one band twice", 0.8, None, (m("V", 1.0, 100), m("V", 1.2, 98))),
        FitInput(3, "monochromatic", None, "K0V", (m("mono", 3.0, 10, wavelength=650.0),)),
        FitInput(4, "weak", None, "A0V", (m("R", 0.05, 170, sigma=0.03),)),
        FitInput(5, "no uncertainty", None, None, (m("V", 1.0, 10, sigma=0.0),)),
        FitInput(6, "unknown filter", None, None, (m("NOPE", 1.0, 10),)),
    ]


@pytest.fixture(scope="module")
def heiles_inputs():
    """300 real Heiles stars (read once for the module) and the design factory."""
    return _heiles_stars(300), make_design_factory()


@pytest.mark.parametrize("k_mode", ["1.15", "wilking", "free"])
def test_batch_equals_one_by_one(k_mode, heiles_inputs):
    heiles, factory = heiles_inputs
    stars = heiles + _mixed_stars()
    batch = fit_values_many(stars, k_mode, factory, "test")
    assert [f.star_id for f in batch] == [s.star_id for s in stars]
    for star, fit in zip(stars, batch, strict=True):
        one = fit_values(star, k_mode, factory, "test")
        assert _close(one.values, fit.values), star.name
        assert _close(one.predictions, fit.predictions), star.name
    statuses = {f.values["status"] for f in batch}
    assert {"lambda_max_prior", "underdetermined", "failed"} <= statuses
