"""The default geometry follows the paper's rule per member (issue 32): one common nominal roll when it puts
each polarized calibrator within 22.5° of its axis in 2θ' (fpm: 17°), else each member on the date whose
nominal roll puts it on its axis (nd: 31° with one roll). The first line says which; a result the RMSE cannot
summarize says so in a planner's words."""

import json

import pytest

from polstd.budget.geometry import COMMON_ROLL_MAX_MISALIGNMENT_DEG, common_roll_misalignments

FAST = ("-n", "20000")


def _budget(cli, *args) -> dict:
    result = cli("budget", *args, *FAST, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_the_threshold_of_the_rule(cli):
    assert COMMON_ROLL_MAX_MISALIGNMENT_DEG == 22.5
    # Two polarized PAs Δ apart sit 45° − Δ from their axes (in 2θ') at the best common roll.
    assert common_roll_misalignments([10.0, 10.0 + 22.6]) == pytest.approx((22.4, 22.4), abs=0.02)
    assert common_roll_misalignments([64.9, 126.9]) == pytest.approx((17.0, 17.0), abs=0.02)  # fpm
    assert common_roll_misalignments([116.8, 131.2]) == pytest.approx((30.6, 30.6), abs=0.02)  # nd


def test_nd_is_observed_per_member_and_converges(cli):
    report = _budget(cli, "nd", "--band", "1")
    geometry = report["config"]["geometry"]
    assert geometry["kind"] == "member" and len(geometry["member_dates"]) == 3
    assert max(geometry["misalignment_2theta_deg"].values()) < 1.0  # the calendars reach the axes
    assert report["config"]["member_dates"] == geometry["member_dates"]
    total = report["total"]
    assert total["converged"] and not total["heavy_tailed"] and total["rmse_pp"] <= 2.5
    common = _budget(cli, "nd", "--band", "1", "--geometry", "common")
    assert common["config"]["geometry"]["kind"] == "common" and not common["total"]["converged"]


def test_fpm_keeps_its_common_roll_and_its_numbers(cli):
    auto, common = (
        _budget(cli, "fpm", "--band", "1"),
        _budget(cli, "fpm", "--band", "1", "--geometry", "common"),
    )
    assert auto["config"]["geometry"] == {"kind": "common"} and auto["total"] == common["total"]
    member = _budget(cli, "fpm", "--band", "1", "--geometry", "member")
    assert member["config"]["geometry"]["kind"] == "member"


def test_the_first_line_names_the_geometry_and_an_unstable_rmse_says_what_to_quote(cli):
    lines = cli("budget", "nd", "--band", "1", *FAST, "--geometry", "common").stdout.splitlines()
    assert lines[0].startswith("geometry: one common nominal roll for every member")
    assert lines[1].startswith("headline: the RMSE (") and "quote the median" in lines[1]
    assert "'polstd plan nd --band 1'" in lines[1]  # a command to copy, on one line
    first = cli("budget", "nd", "--band", "1", *FAST).stdout.splitlines()[0]
    assert first.startswith(
        "geometry: each member on its own date, at the roll that puts it on its axis under the minus roll sign "
        "(HD 175634"
    )
    assert cli("budget", "fpm", "--band", "1", "--geometry", "sideways").exit_code == 1


def test_the_members_dates_follow_the_roll_sign(cli):
    # θ' = θ − φ or θ + φ: the dates that put the members on their axes under one sign put them off under
    # the other, so each sign gets its own (and each converges).
    minus, plus = (_budget(cli, "nd", "--band", "1", "--sign", sign) for sign in ("minus", "plus"))
    assert minus["config"]["geometry"]["member_dates"] != plus["config"]["geometry"]["member_dates"]
    assert plus["config"]["geometry"]["sign"] == "plus" and plus["total"]["converged"]
    assert max(plus["config"]["geometry"]["misalignment_2theta_deg"].values()) < 1.0


def test_a_detector_response_drawn_per_visit_does_not_cancel(cli):
    shared = _budget(cli, "fpm", "--band", "1")
    per_visit = _budget(cli, "fpm", "--band", "1", "--detector-response", "per-visit")
    assert (
        shared["config"]["detector_response"] == "shared"
        and per_visit["config"]["detector_response"] == "per-visit"
    )
    assert shared["total"]["fraction_beyond_5pp"] < 0.02 < 0.30 < per_visit["total"]["fraction_beyond_5pp"]
    assert cli("budget", "fpm", "--band", "1", "--detector-response", "weekly").exit_code == 1


def test_suggestions_are_ranked_under_the_detector_model_given(cli):
    args = ("set", "suggest", "--scenario", "fpm", "--band", "1", "-n", "2000", "--json")
    shared = json.loads(cli(*args).stdout)["suggestions"][0]["total_rmse_pp"]
    per_visit = json.loads(cli(*args, "--detector-response", "per-visit").stdout)["suggestions"][0]
    assert per_visit["total_rmse_pp"] > 10 * shared  # the confirmation's Monte Carlo draws it per visit


def test_rolls_given_are_recorded_as_given(cli):
    rolls = "0,30;10,40;20,50;-15,15"
    report = _budget(cli, "nd", "--band", "1", "--member-rolls", rolls)
    assert report["config"]["geometry"] == {"kind": "given"}
    dated = _budget(cli, "nd", "--band", "1", "--dates", "2027-03-01,2027-03-01,2027-03-01")
    assert dated["config"]["geometry"] == {"kind": "given"}
