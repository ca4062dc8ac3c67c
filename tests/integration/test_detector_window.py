"""The detector response correlated within a time window: budgets group the members by their visit dates, and
plans choose dates under it."""

from __future__ import annotations

import datetime as dt
import json

import pytest

from polstd.budget.inputs import window_groups


def budget_json(cli, *args):
    result = cli("budget", "nd", "--band", "1", "-n", "4000", "--json", *args)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_a_budget_groups_the_members_by_their_dates(cli):
    dates = "2027-01-02,2027-01-20,2027-03-15"
    shared = budget_json(cli, "--dates", dates, "--detector-response", "shared")
    window = budget_json(cli, "--dates", dates, "--detector-response", "window:30")
    apart = budget_json(cli, "--dates", dates, "--detector-response", "window:5")
    per_visit = budget_json(cli, "--dates", dates, "--detector-response", "per-visit")
    assert window["config"]["detector_groups"] == [0, 0, 1] and window["config"]["detector_window_days"] == 30
    assert apart["config"]["detector_groups"] == [0, 1, 2]
    # three groups draw exactly per visit's numbers; a shared pair lies between
    assert apart["total"]["rmse_pp"] == pytest.approx(per_visit["total"]["rmse_pp"], rel=1e-12)
    assert shared["total"]["rmse_pp"] < window["total"]["rmse_pp"] < per_visit["total"]["rmse_pp"]


def test_a_plan_under_a_window_records_the_groups_of_its_dates(cli):
    result = cli(
        "plan",
        "nd",
        "--band",
        "1",
        "-n",
        "2000",
        "--screen-n",
        "500",
        "--detector-response",
        "window:30",
        "--json",
    )
    assert result.exit_code == 0, result.output
    plan = json.loads(result.stdout)
    dates = [dt.date.fromisoformat(m["date"]) for m in plan["members"]]
    assert plan["detector_response"]["model"] == "window"
    assert tuple(plan["detector_response"]["groups"]) == window_groups(dates, 30.0)


def test_a_bad_window_and_a_window_for_a_suggestion_are_refused(cli):
    bad = cli("budget", "nd", "--band", "1", "--detector-response", "window:often")
    assert bad.exit_code == 1 and "window:DAYS" in bad.output
    suggest = cli("set", "suggest", "--scenario", "nd", "--band", "1", "--detector-response", "window:30")
    assert suggest.exit_code == 1 and "a suggestion ranks under shared or per-visit" in suggest.output
