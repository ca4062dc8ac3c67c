"""``polstd budget --target-pa all``: the grid JSON, the table, CSV, plot, saved runs and the Python API."""

import csv
import json

import numpy as np

import polstd

FAST = ("-n", "3000", "--seed", "9")


def test_target_pa_all_json_keeps_the_single_target_layout_per_point(cli):
    grid = json.loads(cli("budget", "fpm", "--band", "1", *FAST, "--target-pa", "all", "--json").stdout)
    single = json.loads(cli("budget", "fpm", "--band", "1", *FAST, "--json").stdout)
    assert len(grid["targets"]) == 12
    assert grid["config"]["target_pa_deg"] == [15.0 * k for k in range(12)]
    assert grid["config"]["target_p_pct"] == [20.0]
    at_30 = grid["targets"][2]
    assert set(at_30) == set(single) and at_30["config"]["target_pa_deg"] == 30.0
    for key in ("terms", "total", "quadrature_sum_pp", "diagnostics"):
        assert at_30[key] == single[key]
    totals = [point["total"]["rmse_pp"] for point in grid["targets"]]
    assert grid["summary"]["mean_rmse_pp"] == np.mean(totals)
    assert grid["summary"]["worst_rmse_pp"] == max(totals)
    assert grid["summary"]["worst_target_pa_deg"] == 15.0 * int(np.argmax(totals))
    assert [line["term"] for line in grid["terms_summary"]] == [t["term"] for t in single["terms"]]


def test_grid_of_lpfs_and_pas_table_csv_plot_and_saved_run(cli, tmp_path):
    out_csv, out_png = tmp_path / "grid.csv", tmp_path / "grid.png"
    args = ("budget", "fpm", "--band", "1", *FAST, "--target-p", "5,20", "--target-pa", "0,90")
    result = cli(*args, "--csv", str(out_csv), "--plot", str(out_png), "--save")
    assert result.exit_code == 0, result.output
    assert "LPF error budget over 4 targets" in result.stdout and "Total at each target" in result.stdout
    assert "target grid: p = 5, 20 %, PA = 0, 90°" in result.stdout
    rows = list(csv.DictReader(out_csv.open()))
    assert len(rows) == 4 * 13 and {(r["target_p_pct"], r["target_pa_deg"]) for r in rows} == {
        ("5.0", "0.0"),
        ("5.0", "90.0"),
        ("20.0", "0.0"),
        ("20.0", "90.0"),
    }
    assert out_png.stat().st_size > 10_000
    listed = json.loads(cli("budget", "list", "--json").stdout)
    shown = json.loads(cli("budget", "show", str(listed[0]["id"]), "--json").stdout)
    assert listed[0]["total_rmse_pp"] == shown["summary"]["mean_rmse_pp"]
    assert "LPF error budget over 4 targets" in cli("budget", "show", str(listed[0]["id"])).stdout


def test_python_api_grid_result(ready_sqlite_url):
    catalog = polstd.Catalog(ready_sqlite_url)
    result = catalog.budget("fpm", band=1, n=3000, seed=9, target_pa_deg="all")
    assert result.is_grid and result.total_rmse.value == result.to_dict()["summary"]["mean_rmse_pp"]
    table = result.to_table()
    assert len(table) == 12 * 13 and str(table["target_pa"].unit) == "deg"
    figure = result.plot()
    assert figure.axes[0].get_xlabel().startswith("target PA")


def test_corgidrp_reconstruction_through_the_cli(cli):
    report = json.loads(
        cli("budget", "fpm", "--band", "1", *FAST, "--reconstruction", "corgidrp", "--json").stdout
    )
    assert report["config"]["reconstruction"] == "corgidrp"
    assert 5e-4 < max(report["reconstruction_error"]["qu_rows_max_abs"]) < 1e-3
    full = json.loads(cli("budget", "fpm", "--band", "1", *FAST, "--json").stdout)
    assert full["config"]["reconstruction"] == "full" and full["total"] != report["total"]
