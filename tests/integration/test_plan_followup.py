"""``polstd plan followup`` and ``Catalog.followup``: the recommendations' fields, the precision fitted to the
catalog's HONIR sets, and one-line refusals."""

from __future__ import annotations

import json

import pytest
from honir_generator import glass_c_night

import polstd
from polstd.db import UnitOfWork
from polstd.services.night_ingest import ingest_night

SMALL = ("-n", "4000", "--start", "2026-12-24")


def test_followup_json_ranks_what_honir_can_observe(cli):
    result = cli("plan", "followup", "fpm", "--band", "1", "--goal-pp", "1.95", *SMALL, "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    assert data["bands"] == ["V", "R"] and data["precision"]["source"].startswith("default")
    first = data["recommendations"][0]
    assert {"star", "sets", "bands", "budget_before_pp", "budget_after_pp", "observable"} <= set(first)
    assert first["observable"]["windows"]  # HONIR can observe the first recommendation in the period
    glass_c = [r for r in data["recommendations"] if r["star"] == "Glass C"]
    assert glass_c and not glass_c[0]["observable"]["windows"]  # Dec −77°: never up from Japan, ranked last
    assert data["recommendations"][-1]["star"] == "Glass C"
    for m in data["members"]:
        assert m["budget_without_p_error_pp"] <= data["budget_pp"] + 0.02
        afters = [o["budget_after_pp"] for o in m["options"]]
        assert max(afters) <= data["budget_pp"] + 0.02  # more sets never cost budget beyond the MC noise


def test_the_precision_model_is_fitted_to_the_catalogs_honir_sets(ready_sqlite_url, tmp_path):
    with polstd.Catalog(ready_sqlite_url) as catalog:
        ingest_night(UnitOfWork(catalog._engine), glass_c_night(tmp_path))
        data = catalog.followup("fpm", 1, n=2000, start="2026-12-24", days=30)
    assert data["precision"]["source"].startswith("fitted to the catalog's")
    assert data["precision"]["sets"] >= 6
    glass_c = next(m for m in data["members"] if m["star"] == "Glass C")
    assert glass_c["serkowski"].get("shares_pct") is not None  # its night gave it a Serkowski fit


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--days", "0"), "error: --days: days must be within 1..730"),
        (("-n", "300000"), "at most 200,000 realizations"),
        (("--start", "christmas"), "error: --start: expected a date YYYY-MM-DD"),
        (("--goal-pp", "-1"), "error: --goal-pp: must be a budget in (0, 100] pp"),
    ],
)
def test_followup_refusals_are_one_line(cli, args, message):
    result = cli("plan", "followup", "fpm", "--band", "1", *args)
    assert result.exit_code == 1 and message in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_the_followup_feeds_the_honir_night_plan(cli):
    result = cli("plan", "honir", "--night", "2027-03-20", "--followup", "fpm", "--band", "1", "--json")
    assert result.exit_code == 0, result.output
    plan = json.loads(result.stdout)
    assert plan["ranked_by"].startswith("polstd plan followup fpm --band 1")
    scheduled = {row["star"]: row for row in plan["scheduled"]}
    assert scheduled and set(scheduled) <= {"TYC 3963-164-1", "TYC 3152-569-1"}  # Glass C never rises there
    assert all(row["bands"] == "VR" for row in plan["scheduled"])  # the bands that inform Band 1
    both = cli("plan", "honir", "--night", "2027-03-20", "--followup", "fpm", "--select", "cvz")
    assert both.exit_code == 1 and "give either --select or --followup" in both.output
