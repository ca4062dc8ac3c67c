"""Benchmark of ``polstd plan``: every built-in set with positions, in Bands 1 and 4 (issue: calibration
plans that hold for any target).

For each set and band: the time, the PA-averaged budget of the set's default geometry (the baseline, in
the same run) → the plan's, under both roll sign conventions, and the floor (the plan's geometry with
perfect calibrators) with the ratio.  Targets: fpm Band 1 at least 25 % below its default geometry; nd
finite and ≤ 2 pp in both bands; aim for 1.2× the floor.

Then the plan in time (issue 33 §2): the same set and band with ``--goal-pp 2.0`` (the baseline is the first
table's plan at the set's fixed 0.33 % noise, from the same run): the budget reached, the calibration's total
time, and the time to 2.0 pp, 1.5 pp and 1.3× the floor on the pp-versus-time curve.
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
        print()
        print("plan in time, --goal-pp 2.0 (before: the plan at the set's 0.33 % noise, above)")
        print("set  band  time   before → goal (pp)  met   total h   to 2 pp   to 1.5 pp   to 1.3x floor")
        for name, band in SETS:
            start = time.perf_counter()
            fixed = plan_set(UnitOfWork(engine), PlanRequest(set_name=name, band=band, realizations=args.n))
            before = max(fixed.after.value(s) for s in fixed.signs)
            plan = plan_set(
                UnitOfWork(engine), PlanRequest(set_name=name, band=band, realizations=args.n, goal_pp=2.0)
            ).to_dict()
            elapsed = time.perf_counter() - start
            timed = plan["time"]
            marks = [None if v is None else v / 3600 for v in timed["marks_s"].values()]
            text = ["     —" if m is None else f"{m:6.2f}" for m in marks]
            print(
                f"{name:4} {band:4} {elapsed:5.1f}s {before:8.2f} → {timed['budget_pp']:5.2f}      "
                f"{'yes' if timed['goal_met'] else 'NO ':3}  {timed['total_h']:7.2f}   {text[0]}    {text[1]}"
                f"      {text[2]}"
            )
        engine.dispose()


if __name__ == "__main__":
    main()
