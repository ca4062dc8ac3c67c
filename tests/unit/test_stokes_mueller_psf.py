"""Pure modules: Stokes conversions, Mueller matrices, the PSF enclosed flux."""

import json

import numpy as np
import pytest
from helpers import shared_file
from hypothesis import given
from hypothesis import strategies as st

from polstd.budget.psf import (
    DitherPattern,
    airy_encircled_energy,
    airy_offset_aperture_fraction,
    enclosed_flux_fraction,
)
from polstd.errors import InputError
from polstd.polarimetry.mueller import MODEL_MUELLER_4X4, load_mueller_table, reduce_to_iqu, resolve_mueller
from polstd.polarimetry.stokes import (
    fold_pa_deg,
    normalize_pa,
    p_pa_from_qu,
    pa_error_from_p,
    pa_of,
    qu_from_p_pa,
    qu_of,
)


@given(st.floats(0.0, 50.0), st.floats(-720.0, 720.0))
def test_qu_round_trip(p, pa):
    q, u = qu_from_p_pa(p, pa)
    p2, pa2 = p_pa_from_qu(q, u)
    assert p2 == pytest.approx(p, abs=1e-9)
    assert 0.0 <= pa2 < 180.0
    if p > 1e-6:
        assert np.cos(np.deg2rad(2 * (pa2 - pa))) == pytest.approx(1.0, abs=1e-9)


def test_position_angle_conventions():
    # PA 0 is +q, PA 45 is +u, PA 90 is -q (east of north, folded into [0, 180)).
    assert np.allclose(qu_from_p_pa(1.0, 0.0), (1.0, 0.0))
    assert np.allclose(qu_from_p_pa(1.0, 45.0), (0.0, 1.0), atol=1e-12)
    assert np.allclose(qu_from_p_pa(1.0, 90.0), (-1.0, 0.0), atol=1e-12)
    assert normalize_pa(-10.0) == pytest.approx(170.0)
    assert normalize_pa(180.0) == 0.0
    assert pa_error_from_p(2.0, 0.1) == pytest.approx(28.6479 * 0.05, rel=1e-4)


def test_the_scalar_forms_follow_the_array_rules():
    rng = np.random.default_rng(3)
    pa = np.concatenate([rng.uniform(-400, 400, 2000), [-1e-17, -0.0, 0.0, 180.0, 360.0, 179.99999999999997]])
    p = rng.uniform(0, 10, pa.size)
    folded = normalize_pa(pa)
    assert [fold_pa_deg(x) for x in pa.tolist()] == folded.tolist()
    assert all(0.0 <= x < 180.0 for x in folded.tolist())
    q, u = qu_from_p_pa(p, pa)
    scalar = np.array([qu_of(pi, ai) for pi, ai in zip(p.tolist(), pa.tolist(), strict=True)])
    assert np.allclose(scalar[:, 0], q, rtol=1e-15, atol=1e-15)
    assert np.allclose(scalar[:, 1], u, rtol=1e-15, atol=1e-15)
    scalar_pa = np.array([pa_of(qi, ui) for qi, ui in zip(q.tolist(), u.tolist(), strict=True)])
    assert np.all((scalar_pa >= 0.0) & (scalar_pa < 180.0))
    # numpy's arctan2 (like its cos and sin above) is its own SIMD code on CPUs with AVX-512, not the C
    # library's atan2 that math uses: the two may differ in the last bit (seen at 104.23003267447618 against
    # ...616), and a PA next to 0 may then fold to just below 180 on one side: compare on the circle.
    difference = (scalar_pa - p_pa_from_qu(q, u)[1] + 90.0) % 180.0 - 90.0
    assert np.max(np.abs(difference)) <= 1e-12


def test_model_mueller_leakage_matches_the_paper():
    # I→Q leakage of an unpolarized source: ≈0.92 % (Band 1) and 0.44 % (Band 4); lower U response in Band 4.
    m1 = resolve_mueller("model", 1).matrix
    m4 = resolve_mueller("model", 4).matrix
    assert abs(m1[1, 0]) * 100 == pytest.approx(0.92, abs=0.01)
    assert abs(m4[1, 0]) * 100 == pytest.approx(0.44, abs=0.01)
    assert m1[0, 0] == 1.0 and m4[0, 0] == 1.0
    assert abs(m4[2, 2]) < abs(m4[1, 1]) - 0.05
    assert np.allclose(resolve_mueller("identity", 4).matrix, np.eye(3))
    with pytest.raises(InputError, match="Bands 1 and 4 only"):
        resolve_mueller("model", 2)
    with pytest.raises(InputError, match="unknown CGI band"):
        resolve_mueller("model", 7)


def test_band_averaged_shared_table_is_close_to_the_band_centre_matrix():
    path = shared_file("mueller/cgi_optical_model_mueller.json")
    for band in (1, 4):
        averaged = resolve_mueller(str(path), band).matrix
        centre = reduce_to_iqu(MODEL_MUELLER_4X4[str(band)])
        assert np.allclose(averaged, centre, atol=0.02)
        assert not np.allclose(averaged, centre, atol=1e-9)  # it is an average, not a lookup
    # Bands 2 and 3 work from a table.
    assert resolve_mueller(str(path), 2).matrix.shape == (3, 3)


@pytest.mark.parametrize(
    "content, field",
    [
        ("{not json", None),
        ('{"matrices": []}', "wavelength_nm"),
        ('{"wavelength_nm": [500, 600], "matrices": [[[1,0,0,0]]]}', "matrices"),
        (
            '{"wavelength_nm": [600, 500], "matrices": ' + json.dumps([np.eye(4).tolist()] * 2) + "}",
            "wavelength_nm",
        ),
        (
            '{"wavelength_nm": ["a", 500], "matrices": ' + json.dumps([np.eye(4).tolist()] * 2) + "}",
            "wavelength_nm",
        ),
        (
            '{"wavelength_nm": [700, 900], "matrices": ' + json.dumps([np.eye(4).tolist()] * 2) + "}",
            "wavelength_nm",
        ),
    ],
)
def test_malformed_mueller_files_name_file_and_field(tmp_path, content, field):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(InputError) as info:
        resolve_mueller(str(path), 1)
    assert str(path) in str(info.value)
    if field:
        assert field in str(info.value)


def test_missing_mueller_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_mueller_table(tmp_path / "absent.json")


def test_offset_aperture_integral_matches_closed_form_and_limits():
    radii = np.array([0.5, 1.22, 2.0, 3.0])
    for radius in radii:
        assert airy_offset_aperture_fraction(np.array([0.0]), radius)[0] == pytest.approx(
            airy_encircled_energy(radius), abs=2e-4
        )
    # Moving the PSF off the aperture centre only loses flux.
    fractions = airy_offset_aperture_fraction(np.linspace(0, 3, 7), 2.0)
    assert np.all(np.diff(fractions) < 0)


def test_dithered_enclosed_flux_is_seeded_and_below_single_pointing():
    a = enclosed_flux_fraction(DitherPattern(), rng=3)
    b = enclosed_flux_fraction(DitherPattern(), rng=3)
    single = enclosed_flux_fraction(None, rng=3)
    assert a == b
    assert 0.80 < a < single < 0.91
