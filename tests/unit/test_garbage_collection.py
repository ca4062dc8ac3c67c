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


INGEST_IN_A_NEW_INTERPRETER = """
import collections, gc, sys
from pathlib import Path
from polstd.db import UnitOfWork, ensure_ready, make_engine
from polstd.services.measurement_ingest import ingest_measurements
folder = Path(sys.argv[1])
lines = ["star,ra,dec,filter,p,p_err,pa,pa_err,reference,epoch"]
for epoch in ("2025-01-01T00:00:00Z", "2025-02-01T00:00:00Z"):
    lines += [f"Cycle {k},{3.6 * k},{-60 + k},V,1.5,0.05,{k},1.0,me,{epoch}" for k in range(40)]
(folder / "m.csv").write_text("\\n".join(lines) + "\\n")
engine = make_engine(f"sqlite:///{folder / 'c.sqlite'}")
ensure_ready(engine)
gc.collect()
gc.set_debug(gc.DEBUG_SAVEALL)
ingest_measurements(UnitOfWork(engine), str(folder / "m.csv"))
gc.collect()
print(sum(type(o).__module__.startswith("polstd") for o in gc.garbage))
"""


def test_an_ingest_in_a_new_interpreter_leaves_no_records_in_reference_cycles(tmp_path):
    """The first ecliptic latitude of a process imports astropy's coordinates, whose import leaves cycles
    holding the frames above it: imported before the ingest's records exist, they hold none of them."""
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", INGEST_IN_A_NEW_INTERPRETER, str(tmp_path)], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-1] == "0"
