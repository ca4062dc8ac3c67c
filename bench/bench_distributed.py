"""Benchmark of distributed execution: the fpm Band 1 budget (13 runs) in process and on a local Dask
cluster of 1 and 2 worker processes (issue: calibration plans ... on Dask).

Prints the time, the throughput (realizations per second, summed over the 13 runs) and the throughput per
worker, with the in-process run as the baseline measured in the same run, and checks that every result is
identical to the in-process one.  On a machine with C cores the cluster cannot beat C workers; the
throughput per worker is what projects a larger cluster.
"""

from __future__ import annotations

import argparse
import time

from polstd.budget.engine import BudgetInputs, Calibrator, run_budget, total_runs
from polstd.execution import DaskExecutor, keep_freed_memory
from polstd.polarimetry.mueller import resolve_mueller

FPM = (
    Calibrator("TYC 3963-164-1", "weak", 0.098, 0.021, 78.7, 6.5),
    Calibrator("TYC 3152-569-1", "polarized", 4.150, 0.196, 64.9, 0.2),
    Calibrator("Glass C", "polarized", 6.734, 0.126, 126.9, 0.9),
)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("-n", type=int, default=2_000_000, help="realizations per run")
    parser.add_argument("--workers", default="1,2", help="cluster sizes to try")
    args = parser.parse_args()
    keep_freed_memory()
    inputs = BudgetInputs(
        calibrators=FPM, mueller=resolve_mueller("model", "1").matrix, rolls_deg=(148.4, 178.4)
    )
    total = total_runs() * args.n
    start = time.perf_counter()
    baseline = run_budget(inputs, args.n, 2026)
    here = time.perf_counter() - start
    print(f"fpm Band 1, N = {args.n:,} per run ({total:,} realizations in all)")
    print(f"in process (baseline): {here:6.1f} s, {total / here:10,.0f} realizations/s")
    for workers in (int(w) for w in args.workers.split(",")):
        with DaskExecutor(workers=workers) as executor:
            start = time.perf_counter()
            result = run_budget(inputs, args.n, 2026, executor=executor)
            elapsed = time.perf_counter() - start
        same = result.total == baseline.total and result.terms == baseline.terms
        print(
            f"{workers} worker(s):           {elapsed:6.1f} s, {total / elapsed:10,.0f} realizations/s, "
            f"{total / elapsed / workers:10,.0f} per worker, × {here / elapsed:.2f} the baseline; "
            f"identical: {same}"
        )


if __name__ == "__main__":
    main()
