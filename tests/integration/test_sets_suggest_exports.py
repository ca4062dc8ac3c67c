"""Calibrator sets: create/show/delete, suggestion (screening vs Monte Carlo), exports."""

import csv
import json
import re

import numpy as np
import pytest
from astropy.table import Table
from helpers import set_create_args, shared_file
from pool_generator import add_pool
from scipy.stats import spearmanr

from polstd.api.results import SuggestionResult
from polstd.budget.geometry import axis_alignment_cost
from polstd.budget.screening import alignment_roll_deg
from polstd.db import UnitOfWork, make_engine, session_scope
from polstd.errors import InputError
from polstd.services.set_suggestion import suggest_sets
from polstd.services.set_values import resolve_set


def test_closed_form_alignment_roll_is_the_grid_minimum():
    rng = np.random.default_rng(1)
    for a, b in rng.uniform(0, 180, (200, 2)):
        roll = alignment_roll_deg(a, b)
        assert (
            axis_alignment_cost([a, b], roll)
            <= axis_alignment_cost([a, b], np.arange(0, 180, 0.05)).min() + 1e-6
        )


def test_suggestion_finds_the_planted_triplet_and_screening_ranks_like_the_monte_carlo(ready_sqlite_url):
    # The ranking is the core's (the database only hands over the pool): one backend is enough.
    engine = make_engine(ready_sqlite_url)
    with session_scope(engine) as session:
        add_pool(session, 8, 16, planted=True, selection="pool")
    result = suggest_sets(
        UnitOfWork(engine),
        "fpm",
        1,
        selection="pool",
        top=5,
        confirm=30,
        realizations=20_000,
        common_date=True,
    )
    engine.dispose()
    assert result["model"] == "common date"
    best = result["suggestions"][0]
    assert (best["weak"], best["polarized"]) == ("Planted W", ["Planted A", "Planted B"])
    assert best["total_rmse_pp"] < result["builtin"]["total_rmse_pp"]
    assert result["builtin"]["set"] == "fpm"
    confirmed = result["all_confirmed"]
    rho = spearmanr([c["screening_rmse_pp"] for c in confirmed], [c["total_rmse_pp"] for c in confirmed])[0]
    assert rho > 0.7
    # First order is close wherever the error distribution has no tail, and too optimistic where it has one
    # (ill-conditioned triplets): which is why the best are confirmed with the Monte Carlo.
    tame = [c for c in confirmed if c["fraction_beyond_5pp"] < 1e-3]
    assert len(tame) >= 10
    for line in tame:
        assert line["screening_rmse_pp"] == pytest.approx(line["total_rmse_pp"], rel=0.2)
    for line in confirmed:
        if line["fraction_beyond_5pp"] > 0.01:
            assert line["screening_rmse_pp"] < line["total_rmse_pp"]


def test_plan_suggestion_finds_the_planted_triplet_on_its_own_dates(ready_sqlite_url):
    engine = make_engine(ready_sqlite_url)
    with session_scope(engine) as session:
        add_pool(session, 8, 16, planted=True, selection="pool")
    result = suggest_sets(
        UnitOfWork(engine), "fpm", 1, selection="pool", top=5, confirm=30, realizations=20_000
    )
    engine.dispose()
    assert result["model"] == "plan" and result["objective"] == "mean" and result["sign"] == "robust"
    from polstd.budget.report import code_version

    assert result["code_version"] == code_version() and result["convention"]["version"] == "polstd-1"
    assert result["triplets"] == 9 * (17 * 18 // 2) and result["pool"] == {"weak": 9, "polarized": 18}
    best = result["suggestions"][0]
    assert (best["weak"], best["polarized"]) == ("Planted W", ["Planted A", "Planted B"])
    assert best["total_rmse_pp"] < result["builtin"]["total_rmse_pp"] and result["builtin"]["set"] == "fpm"
    # Each member has its own date in the period, with rolls ∓15° about its nominal roll, the target's ∓15°.
    assert len(best["dates"]) == 3 and all("2026-10-30" <= d <= result["end"] for d in best["dates"])
    rolls = best["member_rolls_deg"]
    assert rolls[3] == [-15.0, 15.0] and all(b - a == pytest.approx(30.0) for a, b in rolls[:3])
    # Each member's date lies in one of its windows (the dates on which the same two rolls are achievable).
    for date, windows in zip(best["dates"], best["windows"], strict=True):
        assert any(start <= date <= end for start, end in windows)
    assert set(best["objective_by_sign_pp"]) == {"minus", "plus"}
    assert best["total_rmse_pp"] == max(best["objective_by_sign_pp"].values())
    confirmed = result["all_confirmed"]
    # The refined screening is within a few per cent of the Monte Carlo where the errors have no tail, within
    # ten per cent where they have one (the Monte Carlo's heavy tails: beyond first order), and ranks like it.
    for line in confirmed:
        tame = line["fraction_beyond_5pp"] < 0.01
        assert line["screening_rmse_pp"] == pytest.approx(line["total_rmse_pp"], rel=0.05 if tame else 0.1)
    assert result["rank_correlation"]["screening_vs_monte_carlo"] > 0.7
    assert result["rank_correlation"]["screening_vs_monte_carlo"] == pytest.approx(
        spearmanr([c["screening_rmse_pp"] for c in confirmed], [c["total_rmse_pp"] for c in confirmed])[0]
    )


def test_a_plan_suggestion_can_be_run_as_a_budget_with_its_member_rolls(cli):
    engine = make_engine(cli.url)
    with session_scope(engine) as session:
        add_pool(session, 3, 5, planted=True, selection="pool")
    engine.dispose()
    args = ("set", "suggest", "--scenario", "fpm", "--band", "1", "--select", "pool", "--confirm", "3")
    result = cli(*args, "--top", "1", "-n", "4000", "--save", "planned", "--json")
    assert result.exit_code == 0, result.output
    best = json.loads(result.stdout)["suggestions"][0]
    again = cli(
        "budget",
        "planned",
        "--band",
        "1",
        "-n",
        "4000",
        "--seed",
        "2026",
        "--target-pa",
        "all",
        "--member-rolls",
        best["member_rolls"],
        "--json",
    )
    assert again.exit_code == 0, again.output
    # The same Monte Carlo: `polstd budget` on the plan's rolls gives the suggestion's minus-sign objective.
    summary = json.loads(again.stdout)["summary"]
    assert summary["mean_rmse_pp"] == pytest.approx(best["objective_by_sign_pp"]["minus"], rel=1e-12)
    table = cli(*args, "--top", "2", "-n", "2000")
    assert table.exit_code == 0 and "each member on its own date" in table.stdout


def test_confirmed_triplets_share_a_pair_at_most_per_pair_times(ready_sqlite_url):
    engine = make_engine(ready_sqlite_url)
    with session_scope(engine) as session:
        add_pool(session, 4, 6, planted=True, selection="pool")
    options = {"selection": "pool", "top": 3, "confirm": 6, "realizations": 2000}
    spread = suggest_sets(UnitOfWork(engine), "fpm", 1, per_pair=1, **options)
    pairs = [tuple(line["polarized"]) for line in spread["all_confirmed"]]
    assert len(pairs) == 6 and len(set(pairs)) == 6 and spread["per_pair"] == 1
    plain = suggest_sets(UnitOfWork(engine), "fpm", 1, per_pair=0, **options)
    assert len({tuple(line["polarized"]) for line in plain["all_confirmed"]}) < 6  # the planted pair repeats
    with pytest.raises(InputError) as error:
        suggest_sets(UnitOfWork(engine), "fpm", 1, per_pair=-1, **options)
    assert error.value.field == "per_pair"
    engine.dispose()


def test_suggestion_lines_name_each_members_values_and_the_fit_they_come_from(ready_sqlite_url):
    engine = make_engine(ready_sqlite_url)
    with session_scope(engine) as session:
        add_pool(session, 3, 5, planted=True, selection="pool")
    options = {"selection": "pool", "confirm": 4, "top": 2, "realizations": 2000}
    for common_date in (False, True):
        result = suggest_sets(UnitOfWork(engine), "fpm", 1, common_date=common_date, **options)
        for line in result["all_confirmed"]:
            members = line["members"]
            assert [m["star"] for m in members] == [line["weak"], *line["polarized"]]
            assert [m["role"] for m in members] == ["weak", "polarized", "polarized"]
            for member in members:
                uow = UnitOfWork(engine)
                with uow:
                    star = uow.stars.get(member["star"])
                    fit = uow.fits.by_id(member["provenance"]["fit_id"])
                assert fit is not None and fit.star_id == star.id and fit.method == "published"
                prediction = fit.prediction("1")
                assert (member["p_pct"], member["pa_deg"]) == (prediction.p, prediction.pa)
                assert member["provenance"]["source"] == "synthetic pool 3"
                assert member["origin"] == "published (synthetic pool 3)"
        uow = UnitOfWork(engine)
        builtin = resolve_set(uow, "fpm", "1")
        assert result["builtin"]["members"] == [m.to_dict() for m in builtin.members]
    table = SuggestionResult(result).to_table()
    assert list(table["weak_fit_id"]) == [
        line["members"][0]["provenance"]["fit_id"] for line in result["suggestions"]
    ]
    engine.dispose()


def test_suggest_refuses_an_empty_pool(ready_engine):
    with pytest.raises(InputError, match="at least one and two"):
        suggest_sets(UnitOfWork(ready_engine), "nd", 1)


def test_set_commands_and_suggest_save(cli):
    assert cli("sets").exit_code == 0
    engine = make_engine(cli.url)
    with session_scope(engine) as session:
        add_pool(session, 4, 6, planted=True, selection="pool")
    engine.dispose()
    result = cli(
        "set",
        "suggest",
        "--scenario",
        "fpm",
        "--band",
        "1",
        "--confirm",
        "10",
        "--top",
        "3",
        "-n",
        "5000",
        "--save",
        "best",
        "--json",
        "--select",
        "pool",
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["saved"] == "best" and len(data["suggestions"]) == 3
    shown = json.loads(cli("set", "show", "best", "--json").stdout)[0]
    # The planted pair is best; its weak star may tie with another (shown as a tie, not as a ranking).
    assert [m["name"] for m in shown["members"]][1:] == ["Planted A", "Planted B"]
    best = data["suggestions"][0]
    assert best["rank"] == 1 and all(s["rank"] == 1 for s in data["suggestions"] if s["tied"])
    if [m["name"] for m in shown["members"]][0] != "Planted W":
        assert any(s["weak"] == "Planted W" and s["tied"] for s in data["all_confirmed"])
    assert cli("set", "list").exit_code == 0 and "best" in cli("set", "list").stdout
    one = ("set", "suggest", "--scenario", "fpm", "--band", "1", "--confirm", "3", "--top", "1", "-n", "2000")
    human = cli(*one, "--select", "pool")
    assert human.exit_code == 0, human.output
    sources = " ".join(human.stdout.split("values of #1: ")[1].split())  # the line, unwrapped
    top = json.loads(cli(*one, "--select", "pool", "--json").stdout)["suggestions"][0]
    for member in top["members"]:
        assert f"{member['star']}: published (synthetic pool 3) #{member['provenance']['fit_id']}" in sources
    created = cli(
        *set_create_args("mine", "TYC 3963-164-1", ("TYC 3152-569-1", "Glass C"), band=4),
    )
    assert created.exit_code == 0
    for args, message in [
        (
            set_create_args("mine", "TYC 3963-164-1", ("TYC 3152-569-1", "Glass C"), band=4),
            "exists already",
        ),
        (
            set_create_args("x", "TYC 3963-164-1", ("TYC 3152-569-1", "CD-75 527")),
            "too bright for fpm",
        ),
        (
            set_create_args("x", "TYC 3963-164-1", ("TYC 3152-569-1", "Glass C"), band=2),
            "no prediction in Band 2",
        ),
        (
            set_create_args("x", "HD 175634", ("HD 98143",), scenario="nd"),
            "exactly two polarized",
        ),
        (("set", "delete", "fpm"), "built-in set"),
    ]:
        result = cli(*args)
        assert result.exit_code == 1 and message in result.stderr, (args, result.stderr)
    forced = cli(
        *set_create_args("x", "TYC 3963-164-1", ("TYC 3152-569-1", "CD-75 527"), force=True),
    )
    assert forced.exit_code == 0 and "too bright" in forced.stderr
    assert cli("set", "delete", "x").exit_code == 0
    assert "unknown calibrator set" in cli("set", "show", "x").stderr


def test_corgidrp_export_reproduces_the_published_rows(cli, tmp_path):
    published = {}
    with open(shared_file("corgidrp/stellar_polarization_database.csv")) as handle:
        for row in csv.reader(handle, skipinitialspace=True):
            if row and row[0].strip() != "TARGET":
                published[row[0].strip()] = tuple(float(x) for x in row[1:])
    path = tmp_path / "stellar_polarization_database_band1.csv"
    assert cli("export", "corgidrp", str(path), "--band", "1").exit_code == 0
    with open(path) as handle:
        rows = list(csv.reader(handle, skipinitialspace=True))
    assert rows[0] == ["TARGET", "P", "P_err", "PA", "PA_err"]
    ours = {r[0]: tuple(float(x) for x in r[1:]) for r in rows[1:] if not r[0].startswith("#")}
    assert len(ours) == 6
    for name, values in ours.items():
        assert values == published[name]
    # The provenance follows the table, in lines corgidrp's own reader (pandas) takes as harmless rows.
    footer = [r for r in rows[1:] if r[0].startswith("#")]
    assert footer and all(len(r) == 1 for r in footer)
    text = path.read_text()
    assert "values published" in text and "fit #" in text and "database sqlite" in text
    import pandas as pd

    pol_ref = pd.read_csv(
        path, skipinitialspace=True
    )  # exactly as corgidrp 5.1.1's generate_mueller_matrix_cal
    assert pol_ref["P"].dtype.kind == "f" and pol_ref["PA"].dtype.kind == "f"
    row = pol_ref[pol_ref["TARGET"] == "TYC 3152-569-1"]
    assert row["P"].values[0] == 4.150 and row["PA"].values[0] == 64.9
    band4 = tmp_path / "band4.csv"
    assert cli("export", "corgidrp", str(band4), "--band", "4", "--set", "nd").exit_code == 0
    assert "CD-75 527, 2.295, 0.074, 116.8, 0.6" in band4.read_text()


def _check_latex(text: str, columns: int, rows: int):
    assert text.count(r"\begin{table*}") == text.count(r"\end{table*}") == 1
    assert r"\label{" in text and r"\small" in text
    assert text.count(r"\begin{tabular}") == text.count(r"\end{tabular}") == 1
    spec = re.search(r"\\begin\{tabular\}\{([lcr]+)\}", text).group(1)
    assert len(spec) == columns
    body = [line for line in text.splitlines() if line.endswith(r"\\")]
    assert len(body) in (rows + 1, rows + 2)  # header (and its units row) + rows
    assert all(line.count("&") == columns - 1 for line in body)
    assert text.count("{") == text.count("}")


def test_table_budget_and_catalog_exports(cli, tmp_path):
    assert cli("export", "table", str(tmp_path / "t.tex"), "--set", "fpm", "--set", "nd").exit_code == 0
    _check_latex((tmp_path / "t.tex").read_text(), columns=10, rows=6)
    assert cli("export", "table", str(tmp_path / "t.ecsv"), "--set", "fpm", "--format", "ecsv").exit_code == 0
    table = Table.read(tmp_path / "t.ecsv")
    assert (
        list(table["name"]) == ["TYC 3963-164-1", "TYC 3152-569-1", "Glass C"] and table["p_b1"].unit == "%"
    )
    for set_name in ("zellem22", "fpm"):
        assert cli("budget", set_name, "--band", "1", "-n", "2000", "--save").exit_code == 0
    assert cli("export", "budget", "1", "2", "-o", str(tmp_path / "b.tex")).exit_code == 0
    _check_latex((tmp_path / "b.tex").read_text(), columns=5, rows=14)
    assert cli("export", "budget", "1", "2", "-o", str(tmp_path / "b.csv"), "--format", "csv").exit_code == 0
    with open(tmp_path / "b.csv") as handle:
        comments = [line for line in handle if line.startswith("#")]
        handle.seek(0)
        rows = [r for r in csv.reader(handle) if not r[0].startswith("#")]
    assert any("#1: set zellem22" in line and "polstd" in line for line in comments)  # provenance header
    assert rows[0][0] == "Error term" and rows[-2][0] == "Total LPF rms" and len(rows[0]) == 5
    assert (
        "no saved budget run with id 9" in cli("export", "budget", "9", "-o", str(tmp_path / "x.tex")).stderr
    )
    for fmt, suffix in (("ecsv", "ecsv"), ("votable", "vot"), ("parquet", "parquet")):
        path = tmp_path / f"catalog.{suffix}"
        assert cli("export", "catalog", str(path), "--format", fmt).exit_code == 0, fmt
        catalog = Table.read(
            path, format={"ecsv": "ascii.ecsv", "vot": "votable", "parquet": "parquet"}[suffix]
        )
        assert len(catalog) == 6 and str(catalog["p_b1"].unit) in ("%", "percent")
    assert (
        "unknown catalog format" in cli("export", "catalog", str(tmp_path / "c.x"), "--format", "xls").stderr
    )


def test_suggest_refuses_a_pool_beyond_max_triplets_before_any_work(cli):
    result = cli("set", "suggest", "--scenario", "fpm", "--band", "1", "--max-triplets", "0")
    assert result.exit_code == 1 and len(result.stderr.splitlines()) == 1
    assert "--max-triplets" in result.stderr and "--select" in result.stderr and "triplets" in result.stderr


def test_python_api_suggestion_is_the_cli_suggestion(cli):
    import polstd

    engine = make_engine(cli.url)
    with session_scope(engine) as session:
        add_pool(session, 3, 5, planted=True, selection="pool")
    engine.dispose()
    options = ("--select", "pool", "--confirm", "4", "--top", "3", "-n", "2000", "--seed", "3", "--json")
    from_cli = json.loads(cli("set", "suggest", "--scenario", "fpm", "--band", "1", *options).stdout)
    result = polstd.Catalog(cli.url).suggest(
        "fpm", band=1, selection="pool", confirm=4, top=3, realizations=2000, seed=3
    )
    api = result.to_dict()
    for report in (api, from_cli):
        report.pop("screening_seconds")
        report.pop("total_seconds")
    assert api == from_cli
    table = result.to_table()
    assert len(table) == 3 and str(table["total_rmse"].unit) == "%"
    assert table["weak_date"][0].scale == "utc" and table.meta["model"] == "plan"
    assert list(table["weak"]) == [line["weak"] for line in api["suggestions"]]
    assert len(result.to_table(every_confirmed=True)) == 4


def test_a_set_whose_weak_member_is_polarized_blames_weak(cli):
    result = cli(
        "set", "create", "mine", "--scenario", "nd", "--band", "1",
        "--weak", "HD 98143", "--polarized", "CD-75 527", "--polarized", "HD 175634",
    )  # fmt: skip
    assert result.exit_code == 1
    assert result.stderr.startswith("error: --weak: HD 98143 is polarized in Band 1"), result.stderr


def test_the_suggestion_table_shows_every_date_whole(cli):
    shown = cli("set", "suggest", "--scenario", "fpm", "--band", "1", "-n", "2000")
    assert shown.exit_code == 0, shown.output
    report = json.loads(
        cli("set", "suggest", "--scenario", "fpm", "--band", "1", "-n", "2000", "--json").stdout
    )
    for date in report["suggestions"][0]["dates"]:
        assert date in shown.stdout  # each member's date, never cut to "2026-12…"
    assert "…" not in shown.stdout
