"""The collector pause around batches: off inside, restored after (also on an error, and when nested), and
left off when it was off."""

import gc

import pytest

from polstd.garbage_collection import cyclic_gc_paused


@pytest.fixture(autouse=True)
def _restore_gc():
    enabled = gc.isenabled()
    yield
    (gc.enable if enabled else gc.disable)()


def test_paused_inside_and_restored_after_even_on_an_error():
    gc.enable()
    with pytest.raises(ValueError), cyclic_gc_paused():
        assert not gc.isenabled()
        with cyclic_gc_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()  # the inner pause leaves it to the outer one
        raise ValueError
    assert gc.isenabled()


def test_left_off_when_it_was_off():
    gc.disable()
    with cyclic_gc_paused():
        pass
    assert not gc.isenabled()


def test_ecliptic_latitudes_leave_no_cyclic_garbage_and_are_astropys():
    """A catalog ingest computes β inside its batches: astropy's parse of the string "J2000" left the whole
    ingest (records, fits) in reference cycles, freed only by the collector at the end."""
    import numpy as np
    from astropy import units as u
    from astropy.coordinates import BarycentricTrueEcliptic, SkyCoord

    from polstd.sky import ecliptic_latitude

    rng = np.random.default_rng(3)
    ra, dec = rng.uniform(0, 360, 50), np.rad2deg(np.arcsin(rng.uniform(-1, 1, 50)))
    reference = SkyCoord(ra * u.deg, dec * u.deg).transform_to(BarycentricTrueEcliptic(equinox="J2000"))
    ecliptic_latitude(ra, dec)  # astropy's first-use caches
    gc.collect()
    with cyclic_gc_paused():
        beta = ecliptic_latitude(ra, dec)
        assert gc.collect() == 0
    np.testing.assert_array_equal(beta, reference.lat.deg)
