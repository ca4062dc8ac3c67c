"""The service's jobs run below its pages: a thread's niceness (Linux), raised for that thread only."""

from __future__ import annotations

import os
import sys
import threading

import pytest

from polstd.errors import InputError
from polstd.execution import MAX_NICENESS, lower_thread_priority

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a thread's niceness: Linux")


def _niceness(thread_id: int | None = None) -> int:
    return os.getpriority(os.PRIO_PROCESS, threading.get_native_id() if thread_id is None else thread_id)


def _in_a_thread(function):
    out: dict = {}

    def run():
        out["returned"], out["niceness"] = function(), _niceness()

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return out


@linux_only
def test_only_the_calling_thread_is_lowered_and_never_raised_again():
    before = _niceness()
    lowered = _in_a_thread(lambda: lower_thread_priority(min(before + 5, MAX_NICENESS)))
    assert lowered["niceness"] == lowered["returned"] == min(before + 5, MAX_NICENESS)
    assert _niceness() == before  # this thread (and so the pages' threads) as it was
    kept = _in_a_thread(
        lambda: (lower_thread_priority(min(before + 5, MAX_NICENESS)), lower_thread_priority(0))[1]
    )
    assert kept["niceness"] == kept["returned"] == min(before + 5, MAX_NICENESS)


@pytest.mark.parametrize("niceness", [-1, MAX_NICENESS + 1])
def test_a_niceness_out_of_range_names_the_option(niceness):
    with pytest.raises(InputError) as error:
        lower_thread_priority(niceness)
    assert error.value.field == "job_niceness"
