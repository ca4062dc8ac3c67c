"""Benchmark of ``polstd plan``: every built-in set with positions, in Bands 1 and 4 (issue: calibration
plans that hold for any target).

For each set and band: the time, the PA-averaged budget of the set's default geometry (the baseline, in
the same run) → the plan's, under both roll sign conventions, and the floor (the plan's geometry with
perfect calibrators) with the ratio.  Targets: fpm Band 1 at least 25 % below its default geometry; nd
finite and ≤ 2 pp in both bands; aim for 1.2× the floor.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from polstd.db import UnitOfWork, ensure_ready, make_engine
from polstd.services.plans import DEFAULT_PLAN_REALIZATIONS, PlanRequest, plan_set

SETS = (("fpm", 1), ("fpm", 4), ("nd", 1), ("nd", 4))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("-n", type=int, default=DEFAULT_PLAN_REALIZATIONS, help="confirmation realizations")
    parser.add_argument("--objective", default="mean")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        engine = make_engine(f"sqlite:///{Path(tmp) / 'catalog.sqlite'}")
        ensure_ready(engine)
        print(f"objective {args.objective} over 12 target PAs (0-165°), N = {args.n:,}, sign robust")
        header = "set  band  time   sign   default → plan (pp)   change   floor   plan/floor   dates"
        print(header)
        for name, band in SETS:
            start = time.perf_counter()
            plan = plan_set(
                UnitOfWork(engine),
                PlanRequest(set_name=name, band=band, realizations=args.n, objective=args.objective),
            ).to_dict()
            elapsed = time.perf_counter() - start
            dates = ", ".join(m["date"] for m in plan["members"])
            for sign in ("minus", "plus"):
                before = plan["before"][sign]["objective_pp"]
                after = plan["after"][sign]
                print(
                    f"{name:4} {band:4} {elapsed:5.1f}s {sign:6} {before:8.2f} → {after['objective_pp']:5.2f}"
                    f"      {100 * (after['objective_pp'] - before) / before:+5.0f} %  {after['floor_pp']:5.2f}"
                    f"   {after['ratio_to_floor']:6.2f}       {dates}"
                )
        engine.dispose()


if __name__ == "__main__":
    main()
