"""Where independent chunks of work run: here, or on a Dask cluster (``dask.distributed``).

The Monte Carlo's chunks are keyed by (seed, run, chunk) (:func:`polstd.budget.engine.simulate`), so a
chunk computed on any worker gives the same numbers as here: a budget on 1, 2 or 20 workers is identical
to the in-process one for the same seed.  An executor only maps a function over tasks and returns the
results in the tasks' order.

* :class:`LocalExecutor` runs them in this process (the default);
* :class:`DaskExecutor` submits them to a cluster: an existing scheduler (``address``), or a
  ``LocalCluster`` of ``workers`` processes bound to 127.0.0.1, started for the executor's lifetime and
  closed with it (use it as a context manager).

``dask.distributed`` is optional (``pip install '.[distributed]'``); asking for a cluster without it is a
clear error.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

from polstd.errors import InputError

#: How long to try to reach an existing scheduler (seconds).
SCHEDULER_TIMEOUT_S = 10
#: A cluster works this many tasks per worker ahead of the one whose result is collected next.
IN_FLIGHT_PER_WORKER = 3


class Executor(Protocol):
    """Maps a function over tasks, results in the tasks' order."""

    def map_ordered(self, function: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Any]: ...


class LocalExecutor:
    """Every task in this process, one after the other."""

    def map_ordered(self, function: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Any]:
        return (function(task) for task in tasks)

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def describe(self) -> str:
        return "in process"


def dask_installed() -> bool:
    """Whether Dask's distributed scheduler can be imported (the ``distributed`` extra)."""
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        return False
    return True


def max_local_workers() -> int:
    """The most worker processes a local cluster may start: 4 per core of this machine."""
    return 4 * (os.cpu_count() or 1)


class DaskExecutor:
    """Tasks on a Dask cluster: ``address`` of a running scheduler, or a LocalCluster of ``workers``
    single-threaded worker processes on 127.0.0.1."""

    def __init__(self, *, workers: int | None = None, address: str | None = None):
        if (workers is None) == (address is None):
            raise InputError("give a number of workers or a scheduler address", field="workers")
        if workers is not None and not 1 <= workers <= max_local_workers():
            raise InputError(
                f"must be from 1 to {max_local_workers()} (4 × this machine's cores), got {workers}",
                field="workers",
            )
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise InputError(
                "Dask is not installed: pip install 'polstd[distributed]' (dask[distributed])",
                field="workers",
            ) from None
        self._cluster = None
        if address is None:
            self._cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            )
            self.client = Client(self._cluster)
            self.client.run(keep_freed_memory)  # the workers are ours: tune their allocator as the CLI's
        else:
            try:
                self.client = Client(address, timeout=SCHEDULER_TIMEOUT_S)
            except OSError as exc:
                raise InputError(
                    f"cannot reach the Dask scheduler at {address}: {exc}", field="scheduler"
                ) from None
        self.address = str(self.client.scheduler_info().get("address", address or ""))

    def map_ordered(self, function: Callable[[Any], Any], tasks: Iterable[Any]) -> Iterator[Any]:
        """Results in order, with at most :data:`IN_FLIGHT_PER_WORKER` tasks per worker submitted ahead
        (so that the results waiting to be collected stay bounded, however many tasks there are)."""
        from collections import deque

        window = max(1, IN_FLIGHT_PER_WORKER * max(self.workers(), 1))
        pending: deque = deque()
        for task in tasks:
            pending.append(self.client.submit(function, task, pure=False))
            if len(pending) >= window:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()

    def workers(self) -> int:
        return len(self.client.scheduler_info()["workers"])

    def describe(self) -> str:
        kind = "local cluster" if self._cluster is not None else "cluster"
        return f"Dask {kind} at {self.address}, {self.workers()} worker(s)"

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def executor_for(workers: int | None = None, scheduler: str | None = None):
    """The executor of ``--workers N`` / ``--scheduler ADDRESS`` (neither: in process)."""
    if workers is not None and scheduler is not None:
        raise InputError("give a number of workers or a scheduler address, not both", field="workers")
    if workers is None and scheduler is None:
        return LocalExecutor()
    return DaskExecutor(workers=workers, address=scheduler)


#: glibc malloc tunables (mallopt parameters): allocations below this size come from the heap, not mmap ...
_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES = -3, 64 << 20
#: ... and free heap memory is returned to the system only above this much.
_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES = -1, 256 << 20


def keep_freed_memory() -> None:
    """Tell glibc's allocator to keep the memory polstd frees for its next arrays.

    The budget and the fits allocate and free the same few-megabyte numpy temporaries once per chunk; by
    default glibc hands each back to the kernel (mmap/munmap, trimming) and takes it again, page by page:
    N = 10⁷ spent 20 s of system time in 2.4 million page faults per 2×10⁶ realizations.  Kept, the same
    budget runs 20 % faster with no system time.  The command owns its process, so it sets this, and so does a
    LocalCluster's workers that :class:`DaskExecutor` starts; a library user can do the same (or set
    ``MALLOC_MMAP_THRESHOLD_``, also for the workers of an existing cluster).  No effect off glibc.
    """
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
        libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES)
    except (OSError, AttributeError):
        pass  # not glibc (musl, ...): nothing to tune


#: The highest niceness (the lowest priority) Linux gives a thread.
MAX_NICENESS = 19
#: The niceness of a server's job threads (its own, or its LocalCluster's workers): a budget slows down
#: rather than the pages (:func:`lower_thread_priority`).
DEFAULT_JOB_NICENESS = 10
#: Requests a ``polstd serve`` process works on at once (anyio's default is 40 threads, far beyond
#: SQLAlchemy's default pool of 5 connections: the pool's overflow opened and closed a connection per unit of
#: work under load).
DEFAULT_REQUEST_THREADS = 16


def lower_thread_priority(niceness: int) -> int:
    """Run the calling thread at ``niceness`` (0-19) or lower priority, and return its niceness.

    The service's jobs (budgets, ingests, suggestions) run at a lower priority than its pages, so that a long
    budget on a worker slows down rather than the pages answering beside it on the same cores.  On Linux a
    niceness is a thread's, so this changes only the thread that runs the job (never the pages' threads);
    it is only raised (an ordinary user cannot lower it again).  Elsewhere: nothing is changed.
    """
    import os
    import sys
    import threading

    if not 0 <= niceness <= MAX_NICENESS:
        raise InputError(f"must be 0 to {MAX_NICENESS}, got {niceness}", field="job_niceness")
    if not sys.platform.startswith("linux"):
        return 0
    thread = threading.get_native_id()
    current = os.getpriority(os.PRIO_PROCESS, thread)
    if niceness > current:
        os.setpriority(os.PRIO_PROCESS, thread, niceness)
    return max(niceness, current)


#: How often a child process checks that the process that started it is still alive (seconds).
PARENT_CHECK_S = 0.5


def die_with_parent(parent_pid: int) -> None:
    """In a child process (a fit worker, a server process): stop when the parent dies (kill -9 included),
    instead of working for nobody.

    On Linux the kernel sends SIGKILL at once (``PR_SET_PDEATHSIG``); everywhere, a thread checks the
    parent's pid every :data:`PARENT_CHECK_S`."""
    import os
    import sys
    import threading
    import time

    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        try:
            ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_CHECK_S)
        os._exit(1)

    if os.getppid() != parent_pid:  # the parent died before the child started
        os._exit(1)
    threading.Thread(target=watch, name="polstd-parent-watch", daemon=True).start()
