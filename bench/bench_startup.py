"""Start-up time of the command line, side by side with its floor: ``python -c "import sqlalchemy, typer"``.

Issue 11's target: ``polstd --help`` and ``polstd sets`` within 1.5× of that baseline.  Each command is run
``--repeat`` times in a fresh interpreter (after one warm-up run, so the file cache is warm for all of them),
in rounds: every round runs every command once, so that this machine's drift in speed (±15-50 % within the
hour) reaches the baseline and the commands alike.  The median wall time is printed with its ratio to the
baseline's median, and the range of the per-round ratios.  ``polstd sets`` runs on a temporary SQLite
catalog created before the timing.  Run with ``python bench/bench_startup.py``.

Three reference lines show where the floor is: a one-option Typer command beside SQLAlchemy (Typer ≥ 0.29
validates every option with pydantic, which the baseline does not import); the same with numpy, rich and
the Core tables that today's listing is built on; and the same with the Core tables, an engine and one query
of the sets printed as plain lines, without numpy or rich (the least a listing of the catalog's sets can
cost).  Other read-only commands follow as references (the target names only the two).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _seconds(command: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, env=env, check=True, capture_output=True)
    return time.perf_counter() - start


def _rounds(commands: dict[str, list[str]], env: dict[str, str], repeat: int) -> dict[str, list[float]]:
    """Each command's wall times, one per round; every round runs every command once, in the same order."""
    for command in commands.values():
        subprocess.run(command, env=env, check=True, capture_output=True)  # warm-up
    times: dict[str, list[float]] = {label: [] for label in commands}
    for _ in range(repeat):
        for label, command in commands.items():
            times[label].append(_seconds(command, env))
    return times


#: A Typer command with one option, given: what any polstd command costs before doing anything.
TYPER_FLOOR = "import sqlalchemy, typer\ndef main(db: str = typer.Option('x')):\n    pass\ntyper.run(main)\n"
#: The same, with what the set listing needs: numpy (set values), rich (the table) and the schema's tables.
LISTING_FLOOR = TYPER_FLOOR.replace(
    "import sqlalchemy, typer", "import sqlalchemy, typer, numpy, rich.table, polstd.db.tables"
)
#: A listing with neither numpy nor rich: the Core tables, an engine, one query of the sets and their
#: members, printed as plain lines (what a listing costs at the least).
QUERY_FLOOR = """import os, sqlalchemy, typer
def main(db: str = typer.Option('x')):
    from polstd.db import tables
    engine = sqlalchemy.create_engine(os.environ['POLSTD_DB'])
    query = sqlalchemy.select(tables.calibrator_sets.c.name, tables.calibrator_set_members.c.star_id).join(
        tables.calibrator_set_members)
    with engine.connect() as connection:
        for row in connection.execute(query):
            print(*row)
typer.run(main)
"""

BASELINE = 'python -c "import sqlalchemy, typer"'
#: The lines that show where the floor is, or how other commands fare: no target of their own.
REFERENCE_PREFIXES = ("floor", "other", "python")


def _verdict(label: str, ratio: float) -> str:
    if label == BASELINE:
        return "(baseline)"
    if label.startswith(REFERENCE_PREFIXES):
        return "(reference)"
    return "met" if ratio <= 1.5 else "NOT met"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    polstd = shutil.which("polstd") or str(Path(sys.executable).with_name("polstd"))
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "POLSTD_DB": f"sqlite:///{Path(tmp) / 'bench.sqlite'}"}
        subprocess.run([polstd, "sets"], env=env, check=True, capture_output=True)  # create the catalog
        commands = {
            BASELINE: [sys.executable, "-c", "import sqlalchemy, typer"],
            "floor: one-option Typer command": [sys.executable, "-c", TYPER_FLOOR, "--db", "y"],
            "floor: + numpy, rich, Core tables": [sys.executable, "-c", LISTING_FLOOR, "--db", "y"],
            "floor: + Core tables, one query, no numpy/rich": [
                sys.executable,
                "-c",
                QUERY_FLOOR,
                "--db",
                "y",
            ],
            "polstd --help": [polstd, "--help"],
            "polstd sets": [polstd, "sets"],
            "polstd budget --help": [polstd, "budget", "--help"],
            'python -c "import polstd"': [sys.executable, "-c", "import polstd"],
            "other listings: polstd star HD 98143": [polstd, "star", "HD 98143"],
            "other listings: polstd nights": [polstd, "nights"],
            "other listings: polstd plan list": [polstd, "plan", "list"],
            "other listings: polstd budget list": [polstd, "budget", "list"],
        }
        times = _rounds(commands, env, args.repeat)
    baseline = statistics.median(times[BASELINE])
    print(f"{'command':48s} {'median [s]':>10s} {'× baseline':>10s} {'per round':>11s}  target ≤ 1.5×")
    for label, seconds in times.items():
        ratio = statistics.median(seconds) / baseline
        per_round = [s / b for s, b in zip(seconds, times[BASELINE], strict=True)]
        spread = f"{min(per_round):.2f}-{max(per_round):.2f}"
        print(
            f"{label:48s} {statistics.median(seconds):10.3f} {ratio:10.2f} {spread:>11s}  {_verdict(label, ratio)}"
        )


if __name__ == "__main__":
    main()
