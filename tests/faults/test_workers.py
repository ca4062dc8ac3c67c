"""Fit worker processes stop when the command that started them is killed (kill -9): no orphan keeps fitting
and writing nowhere for a minute."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

# Process-pool start-up and kill loops: in the slow suite (.ci/run runs it).
pytestmark = pytest.mark.slow

PARENT = textwrap.dedent("""\
    import multiprocessing, os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    from polstd.execution import die_with_parent

    if __name__ == "__main__":
        pool = ProcessPoolExecutor(
            max_workers=2, mp_context=multiprocessing.get_context("spawn"),
            initializer=die_with_parent, initargs=(os.getpid(),),
        )
        futures = [pool.submit(time.sleep, 120) for _ in range(2)]
        time.sleep(3)
        print(" ".join(str(pid) for pid in pool._processes), flush=True)
        time.sleep(120)
    """)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


BACKGROUND_PARENT = textwrap.dedent("""\
    import time
    from polstd.polarimetry.star_fits import BackgroundFits, FitSettings

    if __name__ == "__main__":
        background = BackgroundFits(FitSettings(), "test")  # the streamed ingest's fit worker
        time.sleep(3)
        print(" ".join(str(pid) for pid in background._pool._processes), flush=True)
        time.sleep(120)
    """)


@pytest.mark.parametrize(
    "parent_script", [PARENT, BACKGROUND_PARENT], ids=["refit workers", "background fits"]
)
def test_fit_workers_die_with_their_parent(tmp_path, parent_script):
    script = tmp_path / "parent.py"
    script.write_text(parent_script)
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    workers = [int(pid) for pid in parent.stdout.readline().split()]
    assert len(workers) == (2 if parent_script is PARENT else 1) and all(_alive(pid) for pid in workers)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait(timeout=10)
    deadline = time.monotonic() + 5
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in workers)


UNGUARDED = textwrap.dedent("""\
    # A user's script without `if __name__ == "__main__":` (spawned workers would run it again)
    from polstd.polarimetry.fit_inputs import FitInput, FitMeasurement
    from polstd.polarimetry.star_fits import FitSettings, _workers_can_start, fit_stars

    stars = [
        FitInput(i, f"S{i}", 0.8, None, (FitMeasurement("V", None, None, None, None, None, 2.0, 0.05, 30.0),))
        for i in range(7000)
    ]
    fits = fit_stars(stars, FitSettings(), "test")
    print(len(fits), _workers_can_start(), flush=True)
    """)


def test_a_script_without_a_main_guard_fits_here_instead_of_hanging(tmp_path):
    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED.replace("__main__", "main guard"))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["7000", "False"]
