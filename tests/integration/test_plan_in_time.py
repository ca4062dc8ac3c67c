"""``polstd plan run`` in observing time: the goal is met, the time adds up, the goals refuse bad values."""

from __future__ import annotations

import json

import pytest

SMALL = ("-n", "4000", "--screen-n", "1000")


def plan_json(cli, *args):
    result = cli("plan", "run", "nd", "--band", "4", *SMALL, "--json", *args)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))


def test_the_goal_is_met_and_the_time_adds_up(cli):
    plan = plan_json(cli, "--goal-pp", "2.0")
    time = plan["time"]
    assert time["goal_met"] and time["budget_pp"] <= 2.0
    assert all(plan["after"][sign]["objective_pp"] <= 2.0 for sign in ("minus", "plus"))
    assert plan["calibrator_noise_pct"] == [m["noise_pct"] for m in time["members"]]
    # each member: two rolls, two prisms; the visit's cost is its frames plus the visit and roll overheads
    assert len(time["visits"]) == 3 * 2 * 2
    for member in time["members"]:
        frames = sum(v["wall_s"] for v in time["visits"] if v["star"] == member["star"])
        overheads = time["overheads"]["visit_s"] + time["overheads"]["roll_change_s"]
        assert member["visit_s"] == pytest.approx(frames + overheads)
    assert time["total_s"] == pytest.approx(sum(m["visit_s"] for m in time["members"]))
    totals = [p["total_s"] for p in time["curve"]]
    assert totals == sorted(totals)
    assert time["marks_s"]["2 pp"] is not None and time["marks_s"]["2 pp"] <= time["marks_s"]["1.5 pp"]
    from polstd.plots import time_curve_figure
    from polstd.plots.common import layout_problems

    assert layout_problems(time_curve_figure(plan)) == []


def test_a_time_budget_buys_the_lowest_budget_within_it(cli):
    short = plan_json(cli, "--time-budget-h", "2.3")
    long = plan_json(cli, "--time-budget-h", "4")
    assert short["time"]["total_h"] <= 2.3 and long["time"]["total_h"] <= 4
    assert long["time"]["budget_pp"] < short["time"]["budget_pp"]


def test_without_a_goal_the_plan_prices_its_own_noise(cli):
    plan = plan_json(cli)
    assert plan["calibrator_noise_pct"] == [0.33, 0.33, 0.33]
    assert [m["noise_pct"] for m in plan["time"]["members"]] == [0.33, 0.33, 0.33]
    assert "default" in plan["time"]["goal"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ("--goal-pp", "2", "--time-budget-h", "3"),
            "error: --goal-pp: give either --goal-pp or --time-budget-h",
        ),
        (("--goal-pp", "0"), "error: --goal-pp: must be a budget in (0, 100] pp"),
        (("--visit-overhead-s", "-5"), "error: --visit-overhead-s: must be within 0..86400 s"),
    ],
)
def test_bad_goals_are_one_line(cli, args, message):
    result = cli("plan", "run", "nd", "--band", "4", *args)
    assert result.exit_code == 1 and message in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_budget_takes_each_calibrators_noise_from_its_exposure(cli, ready_sqlite_url):
    from polstd import Catalog

    result = cli("budget", "fpm", "--band", "1", "-n", "2000", "--exposure-s", "30,60,90", "--json")
    assert result.exit_code == 0, result.output
    config = json.loads(result.stdout)["config"]
    assert config["noise_origin"]["calibrators"].startswith("exposure model: TYC 3963-164-1 30 s per prism")
    with Catalog(ready_sqlite_url) as catalog:
        names = [c["star"] for c in config["calibrators"]]
        expected = [
            catalog.etc(n, band=1, exposure_s=t).noise_pct for n, t in zip(names, (30, 60, 90), strict=True)
        ]
    assert config["noise_cal_pct"] == pytest.approx(expected)
    refused = cli("budget", "fpm", "--band", "1", "--exposure-s", "30", "--noise-cal", "0.1")
    assert refused.exit_code == 1 and "give either --exposure-s or --noise-cal" in refused.output


def test_a_saved_plan_in_time_gives_the_budget_its_exposures(cli):
    saved = cli("plan", "run", "nd", "--band", "4", *SMALL, "--goal-pp", "2.0", "--save", "timed", "--json")
    assert saved.exit_code == 0, saved.output
    plan = json.loads(saved.stdout)
    result = cli(
        "budget", "nd", "--band", "4", "--plan", "timed", "-n", "4000", "--target-pa", "all", "--json"
    )
    assert result.exit_code == 0, result.output
    config = json.loads(result.stdout)["config"]
    assert config["noise_cal_pct"] == plan["calibrator_noise_pct"]
    assert config["noise_origin"]["calibrators"].startswith("plan 'timed''s exposures (exposure model)")
