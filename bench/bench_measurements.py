"""Benchmark of a large measurement file (issue: hardening — large files stream).

Writes a synthetic measurement CSV (seeded): ``--stars`` stars, each measured ``--epochs`` times, in one
band (``--bands 1``, a monitoring survey: every star gets the one-band fit) or cycling through V, R, I
(``--bands 3``: iterated multi-band fits), the first row of each star with its position and the others
naming it only; then ingests it into a new SQLite catalog and prints the time, the rows per second, the
peak resident memory of the process and the file's size.  The baseline printed beside it is the same
machine's rate for only reading and validating the rows (no database), measured in the same run.
Targets: ≤ 1 GB whatever the size; ≥ 50,000 rows/s.

Then (unless ``--no-floors``) the two parts of an ingest that no change to polstd's Python can remove, measured
on the catalog just made: the driver alone inserting the file's rows (one ``executemany`` of plain tuples on
the catalog's own connection, rolled back) and the fits alone (the stars' Serkowski fits, variability tests
and CGI-band predictions, on one core, from inputs already in memory).  A streamed ingest cannot fit a star
before its last row is read, so these two, with the fits spread over every core, bound its rate from above.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from polstd.catalog.measurement_files import StreamedUnitCheck
from polstd.db import UnitOfWork, ensure_ready, make_engine
from polstd.io.text_tables import streamed_csv_table
from polstd.polarimetry.passbands import FilterLibrary
from polstd.polarimetry.star_fits import FitSettings, fit_values_many, make_design_factory
from polstd.services.measurement_ingest import REFIT_BLOCK_STARS, STREAM_BLOCK_ROWS, ingest_measurements


def write_file(path: Path, stars: int, epochs: int, bands: int, seed: int = 7) -> int:
    rng = np.random.default_rng(seed)
    ra = rng.uniform(0, 360, stars)
    dec = np.rad2deg(np.arcsin(rng.uniform(-1, 1, stars)))
    p0 = rng.uniform(0.1, 5.0, stars)
    pa0 = rng.uniform(0, 180, stars)
    names = ("V", "R", "I")
    rows = 0
    with open(path, "w") as handle:
        handle.write("star,ra,dec,filter,p,p_err,pa,pa_err,reference,epoch\n")
        for e in range(epochs):
            noise = rng.normal(0, 0.05, stars)
            for k in range(stars):
                where = f"{ra[k]:.6f},{dec[k]:.6f}" if e == 0 else ","
                band = names[(k + e) % bands]
                handle.write(
                    f"Survey {k},{where},{band},{abs(p0[k] + noise[k]):.4f},0.05,{pa0[k]:.2f},0.7,survey,"
                    f"2026-01-{1 + e % 28:02d}T00:00:00Z\n"
                )
                rows += 1
    return rows


def read_only_rate(path: Path) -> float:
    """Rows per second for reading and validating the file alone (the baseline)."""
    library = FilterLibrary()
    units = StreamedUnitCheck(1.0, True)
    start, rows = time.perf_counter(), 0
    with streamed_csv_table(path, STREAM_BLOCK_ROWS) as (_, blocks):
        for block in blocks:
            rows += len(units.parse(block, str(path), library))
    return rows / (time.perf_counter() - start)


def insert_floor(engine) -> float:
    """Seconds for the driver alone to insert the catalog's measurement rows again into the emptied table
    (same columns, stars and source; the catalog's pragmas, foreign keys and indexes), rolled back."""
    connection = engine.raw_connection()
    try:
        cursor = connection.cursor()
        columns = [row[1] for row in cursor.execute("PRAGMA table_info(measurements)") if row[1] != "id"]
        names = ", ".join(columns)
        rows = cursor.execute(f"SELECT {names} FROM measurements").fetchall()
        cursor.execute("BEGIN")  # polstd's connections leave the driver in autocommit: one transaction here
        cursor.execute("DELETE FROM measurements")  # into an empty table, as the ingest did
        start = time.perf_counter()
        cursor.executemany(
            f"INSERT INTO measurements ({names}) VALUES ({', '.join('?' * len(columns))})", rows
        )
        elapsed = time.perf_counter() - start
        cursor.execute("ROLLBACK")
        return elapsed
    finally:
        connection.close()


def fit_floor(engine, source: str) -> float:
    """Seconds of the fits alone, on one core, of the stars the file went to (warm: the spectra and designs
    built beforehand), from their inputs read in :data:`REFIT_BLOCK_STARS` blocks, as an ingest fits them."""
    settings = FitSettings()
    factory = make_design_factory(settings.spectra_dir)
    elapsed, warm = 0.0, False
    with engine.connect() as connection:
        ids = sorted(
            star_id
            for (star_id,) in connection.exec_driver_sql(
                "SELECT DISTINCT star_id FROM measurements JOIN sources ON sources.id = source_id "
                "WHERE sources.name = ?",
                (source,),
            )
        )
    with UnitOfWork(engine) as uow:
        for k in range(0, len(ids), REFIT_BLOCK_STARS):
            stars = uow.measurements.fit_inputs(uow.fits.star_inputs(ids[k : k + REFIT_BLOCK_STARS]))
            if not warm:  # the first call's imports and spectra are paid once by a worker too
                fit_values_many(stars[:50], settings.k_mode, factory, "bench")
                warm = True
            start = time.perf_counter()
            fit_values_many(stars, settings.k_mode, factory, "bench")
            elapsed += time.perf_counter() - start
    return elapsed


def print_floors(engine, source: str, rows: int, elapsed: float) -> None:
    cores = os.cpu_count() or 1
    inserting, fitting = insert_floor(engine), fit_floor(engine, source)
    bound = inserting + fitting / cores
    print(
        f"floors: the driver's insert of the rows alone {inserting:.1f} s ({rows / inserting:,.0f} rows/s); "
        f"the fits alone {fitting:.1f} s on one core; these two alone, the fits over {cores} cores: "
        f"{bound:.1f} s, at most {rows / bound:,.0f} rows/s (the ingest took {elapsed / bound:.1f}× that)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--stars", type=int, default=320_000)
    parser.add_argument("--epochs", type=int, default=10)
    parser.add_argument("--bands", type=int, choices=(1, 3), default=1)
    parser.add_argument("--no-floors", action="store_true", help="skip the insert and fit floors")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "survey.csv"
        rows = write_file(path, args.stars, args.epochs, args.bands)
        size_mb = path.stat().st_size / 1e6
        baseline = read_only_rate(path)
        engine = make_engine(f"sqlite:///{Path(tmp) / 'catalog.sqlite'}")
        ensure_ready(engine)
        start = time.perf_counter()
        report = ingest_measurements(UnitOfWork(engine), path)
        elapsed = time.perf_counter() - start
        peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        worker_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # the fit worker, if any
        print(
            f"{rows:,} rows ({size_mb:.0f} MB; {args.stars:,} stars × {args.epochs} epochs, {args.bands} band(s)); "
            f"streamed: {report.streamed}"
        )
        print(
            f"ingest {elapsed:.0f} s: {rows / elapsed:,.0f} rows/s (target ≥ 50,000); peak RSS {peak_mb:,.0f} MB "
            f"+ {worker_mb:,.0f} MB in the fit worker (target ≤ 1,024 MB in all); {report.measurements:,} measurements, "
            f"{len(report.new_stars):,} new stars, refits {report.refit_counts}"
        )
        print(f"baseline: reading and validating only, {baseline:,.0f} rows/s")
        if not args.no_floors:
            print_floors(engine, report.source, rows, elapsed)
        engine.dispose()


if __name__ == "__main__":
    main()
