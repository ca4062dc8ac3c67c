"""Listings in every format (typed CSV/ECSV with units and UTC times), and progress reported by long steps."""

import json

from astropy.table import Table
from astropy.time import Time

from polstd.db import UnitOfWork
from polstd.services.measurement_ingest import ingest_measurements
from polstd.services.refits import refit_stars


def test_listings_in_every_format(cli):
    assert cli("budget", "fpm", "--band", "1", "-n", "2000", "--save").exit_code == 0
    as_json = json.loads(cli("sets", "--format", "json").stdout)
    assert as_json == json.loads(cli("sets", "--json").stdout)
    rows = Table.read(cli("sets", "--format", "ecsv").stdout, format="ascii.ecsv")
    assert rows["p_pct"].unit == "%" and set(rows["set"]) >= {"fpm", "nd", "zellem22"}
    runs = Table.read(cli("budget", "list", "--format", "ecsv").stdout, format="ascii.ecsv")
    assert isinstance(runs["created_at"], Time) and runs["created_at"].scale == "utc"
    assert runs["total_rmse_pp"].unit == "%" and runs["id"].dtype.kind == "i"
    csv_text = cli("budget", "list", "--format", "csv").stdout
    assert csv_text.splitlines()[1].split(",")[1].endswith("Z")  # CSV times say they are UTC
    windows = Table.read(cli("visibility", "--set", "fpm", "--format", "csv").stdout, format="ascii.csv")
    assert list(windows.colnames[:3]) == ["star", "start", "end"] and len(windows) >= 3
    bad = cli("nights", "--format", "xml")
    assert bad.exit_code == 1 and "--format must be one of table, csv, ecsv, json" in bad.stderr
    assert cli("nights", "--json", "--format", "csv").exit_code == 1


def test_long_steps_report_their_progress(ready_engine, tmp_path, monkeypatch):
    import polstd.polarimetry.star_fits

    monkeypatch.setattr(polstd.polarimetry.star_fits, "PROGRESS_BLOCK", 200)  # reports every 200 stars
    path = tmp_path / "m.csv"
    path.write_text(
        "star,ra,dec,filter,p,p_err,pa,pa_err,reference\n"
        + "".join(f"S{k},{10 + k},-70,V,2.0,0.05,10,0.7,X\n" for k in range(250))
    )
    calls = []
    ingest_measurements(UnitOfWork(ready_engine), path, progress=lambda *a: calls.append(a))
    assert calls[0] == ("fitting", 200, 250) and calls[-1] == ("fitting", 250, 250)
    calls.clear()
    refit_stars(UnitOfWork(ready_engine), all_stars=True, progress=lambda *a: calls.append(a))
    assert calls[-1] == ("fitting", 256, 256)
