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
