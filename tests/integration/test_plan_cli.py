"""``polstd plan SET``: the plan JSON, its confirmation reproduced by ``polstd budget``, and bad input.

A plan search costs seconds, so the module runs ``polstd plan fpm --band 1 ... --save fpm-b1 --json`` once;
each test gets its own copy of the database holding that plan.
"""

import json
import shutil

import pytest
from helpers import cli_on

# A three-month period and small Monte Carlos keep the search to seconds (the full period: bench_plan.py).
FAST = ("-n", "1000", "--screen-n", "300", "--seed", "5", "--start", "2026-12-01", "--end", "2027-02-28")


@pytest.fixture(scope="module")
def planned_database(tmp_path_factory, sqlite_template):
    """A catalog holding the saved plan 'fpm-b1', and that plan's JSON as the command printed it."""
    path = tmp_path_factory.mktemp("planned") / "polstd.sqlite"
    shutil.copyfile(sqlite_template, path)
    with pytest.MonkeyPatch.context() as monkeypatch:
        cli = cli_on(f"sqlite:///{path}", monkeypatch)
        result = cli("plan", "fpm", "--band", "1", *FAST, "--save", "fpm-b1", "--json")
    assert result.exit_code == 0, result.output
    return path, json.loads(result.stdout)


@pytest.fixture
def planned(planned_database, tmp_path, monkeypatch):
    """``(cli, plan)``: the CLI on a copy of the planned catalog, and the saved plan's JSON."""
    source, plan = planned_database
    target = tmp_path / "polstd.sqlite"
    shutil.copyfile(source, target)
    return cli_on(f"sqlite:///{target}", monkeypatch), plan


def test_plan_json_and_its_budget_reproduced_by_polstd_budget(planned):
    cli, plan = planned
    assert (
        plan["objective"] == "mean"
        and plan["sign"] == "robust"
        and plan["optimized_for"] == ["minus", "plus"]
    )
    assert [m["role"] for m in plan["members"]] == ["weak", "polarized", "polarized"]
    for member in plan["members"]:
        assert len(member["rolls_deg"]) == 2 and member["windows"]
        assert any(a <= member["date"] <= b for a, b in member["windows"])
    for sign in ("minus", "plus"):
        assert plan["after"][sign]["objective_pp"] <= plan["before"][sign]["objective_pp"]
        assert plan["after"][sign]["floor_pp"] < plan["after"][sign]["objective_pp"]
    assert set(plan["summary"]) == {
        "mean_rmse_pp",
        "worst_rmse_pp",
        "worst_target_pa_deg",
        "worst_target_p_pct",
    }
    assert plan["calibrators"][0]["provenance"]["kind"] == "published"
    budget = json.loads(
        cli(
            "budget",
            "fpm",
            "--band",
            "1",
            "-n",
            "1000",
            "--seed",
            "5",
            "--target-pa",
            "all",
            "--member-rolls",
            plan["member_rolls"],
            "--json",
        ).stdout
    )
    assert budget["summary"] == plan["after"]["minus"]["summary"]


def test_plan_table_and_bad_objective(planned):
    cli, _ = planned
    table = cli("plan", "show", "fpm-b1")
    assert (
        table.exit_code == 0
        and "default geometry" in table.stdout
        and "run it: polstd budget fpm" in table.stdout
    )
    run_it = next(line for line in table.stdout.splitlines() if line.startswith("run it: "))
    assert run_it.endswith("--target-pa all") and run_it.count("'") == 2  # one line: copied whole, it runs
    bad = cli("plan", "fpm", "--band", "1", "--objective", "median")
    assert bad.exit_code == 1 and "--objective: choose mean, worst or pa=DEG" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    assert cli("plan", "fpm", "--band", "1", "--sign", "both").stderr.count("--sign") == 1


def test_saved_plan_runs_in_polstd_budget_under_either_sign(planned):
    cli, saved = planned
    assert saved["name"] == "fpm-b1" and saved["convention"]["version"] == "polstd-1"
    listed = json.loads(cli("plan", "list", "--json").stdout)
    assert [p["name"] for p in listed] == ["fpm-b1"] and listed[0]["convention_version"] == "polstd-1"
    shown = json.loads(cli("plan", "show", "fpm-b1", "--json").stdout)
    assert shown["member_rolls"] == saved["member_rolls"] and shown["after"] == saved["after"]
    common = ("budget", "fpm", "--band", "1", "-n", "1000", "--seed", "5", "--target-pa", "all", "--json")
    for sign in ("minus", "plus"):
        run = json.loads(cli(*common, "--plan", "latest", "--sign", sign).stdout)
        assert run["summary"] == saved["after"][sign]["summary"]
        assert run["config"]["plan"]["name"] == "fpm-b1" and run["config"]["sign"] == sign
        assert run["config"]["convention"]["version"] == "polstd-1"
    again = cli("plan", "fpm", "--band", "1", *FAST, "--save", "fpm-b1")
    assert again.exit_code == 1 and "--save: a plan named 'fpm-b1' exists" in again.stderr
    both = cli(*common, "--plan", "fpm-b1", "--member-rolls", saved["member_rolls"])
    assert both.exit_code == 1 and "not --member-rolls and --plan" in both.stderr
    other = cli("budget", "nd", "--band", "1", "-n", "2000", "--plan", "fpm-b1")
    assert other.exit_code == 1 and "plan 'fpm-b1' was made for set fpm in Band 1" in other.stderr
    missing = cli("budget", "nd", "--band", "1", "-n", "2000", "--plan", "latest")
    assert missing.exit_code == 1 and "no saved plan for set nd in Band 1" in missing.stderr
    assert "polstd-1 (current): sign robust" in cli("plan", "conventions").stdout


def test_python_api_plan_is_the_cli_plan(planned):
    import polstd

    cli, from_cli = planned
    plan = polstd.Catalog(cli.url).plan(
        "fpm",
        band=1,
        realizations=1000,
        screen_realizations=300,
        seed=5,
        start="2026-12-01",
        end="2027-02-28",
    )
    api = plan.to_dict()
    for key in ("members", "before", "after", "summary", "member_rolls"):
        assert api[key] == from_cli[key]
    assert polstd.DaskExecutor.__name__ == "DaskExecutor" and polstd.TargetGrid.__name__ == "TargetGrid"


def test_plan_refuses_sets_without_positions_and_bad_cluster_sizes(cli):
    reference = cli("plan", "zellem22", "--band", "1")
    assert reference.exit_code == 1 and "SET: set zellem22 has reference values" in reference.stderr
    workers = cli("budget", "fpm", "--band", "1", "--workers", "0")
    assert workers.exit_code == 1 and "--workers: must be from 1 to" in workers.stderr


def test_roll_keeps_cond_as_a_diagnostic(cli):
    data = json.loads(cli("roll", "fpm", "--objective", "cond", "--json").stdout)
    assert data["objective"].startswith("cond (a diagnostic") and data["sign"] == "minus"
    assert data["convention"]["version"] == "polstd-1"
    other = cli("roll", "fpm", "--objective", "mean")
    assert (
        other.exit_code == 1
        and "'polstd plan fpm --band 1 --objective mean' minimizes the budget" in other.stderr
    )


def test_an_axis_offset_with_a_saved_plan_is_refused_not_ignored(planned):
    cli, _ = planned
    refused = cli("budget", "fpm", "--band", "1", "--plan", "fpm-b1", "--axis-offset", "150", "-n", "1000")
    assert refused.exit_code == 1 and refused.stderr.startswith("error: --axis-offset: a saved plan's rolls")
    assert cli("budget", "fpm", "--band", "1", "--plan", "fpm-b1", "-n", "1000").exit_code == 0
