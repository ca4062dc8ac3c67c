"""The polstd command line, run in-process with typer's CliRunner on a fresh SQLite database."""

import csv
import json

import numpy as np
import pytest
from helpers import shared_file, table_contents

from polstd.db import make_engine, session_scope
from polstd.db.models import CalibratorSet, CalibratorSetMember

FAST = ("-n", "2000")
TERM_KEYS = {"calibrator_lpf", "calibrator_pa", "flat_field", "cti", "target_noise", "calibrator_noise"}


def run_json(cli, *args):
    result = cli(*args, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_budget_json_has_the_documented_shape(cli):
    report = run_json(cli, "budget", "fpm", "--band", "1", *FAST, "--seed", "7")
    assert report["set"] == "fpm" and report["band"] == 1 and report["realizations"] == 2000
    assert report["seed"] == 7
    assert {t["term"] for t in report["terms"]} == TERM_KEYS
    assert len(report["terms"]) == 12
    for term in report["terms"]:
        assert {"term", "star", "bias_pp", "scatter_pp", "rmse_pp"} <= term.keys()
        assert (term["star"] is None) == (term["term"] in {"flat_field", "cti", "target_noise"})
    assert {"bias_pp", "scatter_pp", "rmse_pp", "rmse_se_pp"} <= report["total"].keys()
    assert report["quadrature_sum_pp"] > 0
    config = report["config"]
    for key in (
        "target_p_pct",
        "target_pa_deg",
        "flat_pct",
        "cti_pct",
        "noise_target_pct",
        "noise_cal_pct",
        "dither",
        "f_enc",
        "nominal_roll_deg",
        "roll_offsets_deg",
        "rolls_deg",
        "mueller",
        "weak_as_measured",
        "calibrators",
    ):
        assert key in config
    assert config["dither"] is True and config["rolls_deg"][1] - config["rolls_deg"][0] == pytest.approx(30)
    assert [c["star"] for c in config["calibrators"]] == ["TYC 3963-164-1", "TYC 3152-569-1", "Glass C"]
    assert config["calibrators"][1]["p_pct"] == 4.150


def test_same_seed_same_numbers_through_the_cli(cli):
    args = ("budget", "nd", "--band", "4", *FAST, "--seed", "3")
    assert run_json(cli, *args) == run_json(cli, *args)
    assert (
        run_json(cli, *args)["total"]
        != run_json(cli, "budget", "nd", "--band", "4", *FAST, "--seed", "4")["total"]
    )


def test_zellem22_uses_its_own_noise_and_no_dither(cli):
    report = run_json(cli, "budget", "zellem22", "--band", "1", *FAST)
    assert report["config"]["noise_cal_pct"] == [0.10, 0.10, 0.10]
    assert report["config"]["dither"] is False
    assert report["config"]["calibrators"][0]["p_pct"] == 0.0


def test_snr_options_use_the_enclosed_flux_fraction(cli):
    report = run_json(cli, "budget", "fpm", "--band", "1", *FAST, "--snr-cal", "300", "--f-enc", "0.7")
    assert report["config"]["noise_cal_pct"][0] == pytest.approx(100 / (np.sqrt(0.7) * 300))


def test_table_output_plot_csv_and_saved_runs(cli, tmp_path):
    png, table = tmp_path / "budget.png", tmp_path / "budget.csv"
    result = cli("budget", "fpm", "--band", "4", *FAST, "--plot", str(png), "--csv", str(table), "--save")
    assert result.exit_code == 0, result.output
    for text in (
        "Total LPF rms",
        "Total LPF offset",
        "Flat field",
        "CTI",
        "f_enc",
        "target: p = 20 %",
        "nominal φ0",
        "cond(X)",
        "seed 2026",
        "saved as budget run 1",
    ):
        assert text in result.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with table.open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 13 and rows[-1]["term"] == "total"
    listing = cli("budget", "list")
    assert listing.exit_code == 0 and "fpm" in listing.stdout
    shown = run_json(cli, "budget", "show", "1")
    assert shown["id"] == 1 and shown["set"] == "fpm" and shown["band"] == 4
    assert cli("budget", "show", "1").exit_code == 0


def test_sets_lists_per_band_values(cli):
    sets = {s["set"]: s for s in run_json(cli, "sets")}
    assert set(sets) == {"fpm", "nd", "zellem22"}
    nd_b1 = sets["nd"]["bands"]["1"]
    assert [(v["star"], v["p_pct"], v["pa_deg"]) for v in nd_b1] == [
        ("HD 175634", 0.104, 105.5),
        ("CD-75 527", 2.441, 116.8),
        ("HD 98143", 8.083, 131.2),
    ]
    assert sets["fpm"]["bands"]["4"][2]["p_pct"] == 6.288
    assert sets["fpm"]["bands"]["2"] is None
    result = cli("sets")
    assert result.exit_code == 0 and "Glass C" in result.stdout


def test_mueller_file_option(cli):
    path = shared_file("mueller/cgi_optical_model_mueller.json")
    report = run_json(cli, "budget", "fpm", "--band", "1", *FAST, "--mueller", str(path))
    assert "averaged over 546.2-603.8 nm" in report["config"]["mueller_description"]


def _polarized_pair_at_same_pa(url):
    engine = make_engine(url)
    with session_scope(engine) as session:
        s = CalibratorSet(name="parallel", scenario="fpm", builtin=False)
        for position, (label, p, pa) in enumerate([("w", 0.1, 10.0), ("a", 3.0, 40.0), ("b", 5.0, 40.0)], 1):
            s.members.append(
                CalibratorSetMember(
                    position=position,
                    role="weak" if position == 1 else "polarized",
                    label=label,
                    p_pct=p,
                    p_err_pct=0.1,
                    pa_deg=pa,
                    pa_err_deg=1.0,
                )
            )
        session.add(s)
    engine.dispose()


@pytest.mark.parametrize(
    "args, message",
    [
        (("budget", "nosuchset", "--band", "1"), "unknown calibrator set 'nosuchset'"),
        (("budget", "fpm", "--band", "7"), "--band: unknown CGI band 7: choose one of 1, 2, 3, 4"),
        (("budget", "fpm", "--band", "2"), "TYC 3963-164-1 of set fpm has no published value in Band 2"),
        (("budget", "fpm", "--band", "1", "--flat", "-0.5"), "--flat: must be a non-negative"),
        (("budget", "fpm", "--band", "1", "--noise-cal", "-1"), "--noise-cal: must be a non-negative"),
        (("budget", "fpm", "--band", "1", "--snr-target", "0"), "--snr-target: must be a positive"),
        (("budget", "fpm", "--band", "1", "-n", "0"), "-n: must be a positive number of realizations"),
        (("budget", "fpm", "--band", "1", "--roll-offsets", "-15;15"), "--roll-offsets"),
        (("budget", "fpm", "--band", "1", "--noise-cal", "0.3", "--snr-cal", "100"), "not both"),
        (
            ("budget", "fpm", "--band", "1", "--mueller", "/nonexistent/m.json"),
            "/nonexistent/m.json: no such file",
        ),
        (("budget", "fpm", "--band", "1", "-n", "many"), "Invalid value"),
        (("budget", "show", "99"), "no saved budget run with id 99"),
        (("budget", "fpm", "--band", "1", "--target-pa", "north"), "--target-pa: not a number"),
        (
            ("budget", "fpm", "--band", "1", "--target-p", "5,100", "--target-pa", "all"),
            "--target-p: must be",
        ),
        (("budget", "fpm", "--band", "1", "--target-pa", "0,inf"), "--target-pa: must be a finite angle"),
        (
            ("budget", "fpm", "--band", "1", "--reconstruction", "diag"),
            "--reconstruction: choose full or corgidrp",
        ),
        (("budget", "fpm", "--band", "1", "--sign", "both"), "--sign: choose minus or plus"),
    ],
)
def test_bad_input_gives_one_line_error_and_changes_nothing(cli, args, message):
    assert cli("sets").exit_code == 0  # the database exists
    engine = make_engine(cli.url)
    before = table_contents(engine)
    result = cli(*args)
    assert result.exit_code != 0
    assert message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "Traceback" not in result.output
    assert result.stdout == ""
    assert table_contents(engine) == before
    engine.dispose()


def test_missing_band_prediction_and_singular_geometry_are_clear_errors(cli, tmp_path):
    path = shared_file("mueller/cgi_optical_model_mueller.json")
    result = cli("budget", "nd", "--band", "2", "--mueller", str(path))
    assert result.exit_code == 1 and "HD 175634 of set nd has no published value in Band 2" in result.stderr
    assert cli("sets").exit_code == 0
    _polarized_pair_at_same_pa(cli.url)
    result = cli("budget", "parallel", "--band", "1", *FAST, "--save")
    assert result.exit_code == 1 and "singular" in result.stderr and "PA=40.0°" in result.stderr
    assert "Traceback" not in result.output
    assert "no saved" in cli("budget", "show", "1").stderr


def test_bad_mueller_file_through_the_cli(cli, tmp_path):
    bad = tmp_path / "m.json"
    bad.write_text('{"wavelength_nm": [500, 600], "matrices": [[1, 2]]}')
    result = cli("budget", "fpm", "--band", "1", "--mueller", str(bad))
    assert result.exit_code == 1 and f"{bad}: matrices:" in result.stderr


def test_db_commands(new_cli, tmp_path):
    cli = new_cli
    result = cli("db", "current")
    assert result.exit_code == 0 and "revision (none)" in result.stdout
    assert cli("db", "upgrade").exit_code == 0
    assert "up to date" in cli("db", "current").stdout
    refused = cli("db", "downgrade", "0001")  # drops the built-in instrument convention, among others
    assert refused.exit_code == 1 and "instrument_conventions (1 row)" in refused.stderr
    assert "up to date" in cli("db", "current").stdout
    assert cli("db", "downgrade", "0001", "--yes").exit_code == 0
    assert "upgrade available" in cli("db", "current").stdout
    assert cli("budget", "fpm", "--band", "1").exit_code == 1  # outdated: asks for an upgrade
    assert cli("db", "upgrade", "head").exit_code == 0
    backup = tmp_path / "backup.sqlite"
    assert cli("db", "backup", str(backup)).exit_code == 0 and backup.exists()
    again = cli("db", "backup", str(backup))
    assert again.exit_code == 1 and "already exists" in again.stderr


def test_db_option_overrides_the_environment(cli, tmp_path):
    other = f"sqlite:///{tmp_path / 'other.sqlite'}"
    assert cli("--db", other, "sets").exit_code == 0
    assert (tmp_path / "other.sqlite").exists()


@pytest.mark.parametrize("group, option", [("budget", "--target-pa"), ("resolve", "--all")])
def test_a_groups_help_shows_its_main_commands_options(cli, group, option):
    shown = cli(group, "--help")
    assert (
        shown.exit_code == 0
        and f"{group} ARGS... is '" in shown.stdout
        and f"{group} run ARGS...'" in shown.stdout
    )
    assert option in shown.stdout


def test_a_band_without_values_says_which_bands_have_them_and_what_it_needs(cli):
    published = cli("budget", "fpm", "--band", "2", "-n", "1000")
    assert published.exit_code == 1
    assert "set fpm has published values in Bands 1, 4" in published.stderr
    assert "Band 2 needs current values" in published.stderr and "--mueller FILE" in published.stderr
    current = cli("budget", "fpm", "--band", "3", "-n", "1000", "--values", "current")
    assert current.exit_code == 1 and "has no measurements to fit: ingest its polarimetry" in current.stderr


def test_sets_never_truncate_their_values(cli):
    shown = cli("sets").stdout
    assert "…" not in shown  # no value, name or role cut short
    assert "Zellem22 polarized 1" in shown and "2.700±0.100" in shown and "p B1-4 [%]" in shown
    assert "8.083±0.054" in shown and "131.2±0.7" in shown
