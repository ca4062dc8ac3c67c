"""A watched set's saved budgets run again whenever a member's current fit moves, whatever moved it: a
measurement or night ingest (tested beside them), a literature catalog ingest, ``polstd fit``, and the Gaia
and SIMBAD refits (which go through the same queueing after their refits)."""

import json

from polstd.db import UnitOfWork, make_engine
from polstd.polarimetry.fit_inputs import FitSettings
from polstd.services.refits import refit_stars

GLASS_C = (
    "Name,RAJ2000,DEJ2000,Pol,e_Pol,PA,e_PA,Filter,Ref\nGlass C,165.798,-77.351,6.5,0.05,127,0.3,V,2001A\n"
)


def _queued_budgets(engine) -> list[tuple[str, str]]:
    uow = UnitOfWork(engine)
    with uow:
        listed = uow.jobs.list()
    return [(j.kind, j.request["set"]) for j in listed if j.state == "queued"]


def test_a_catalog_ingest_and_a_fit_that_move_a_member_queue_its_watched_set(cli, tmp_path):
    assert cli("budget", "fpm", "--band", "1", "-n", "2000", "--save").exit_code == 0
    assert cli("set", "watch", "fpm").exit_code == 0
    engine = make_engine(cli.url)
    source = tmp_path / "glass.csv"
    source.write_text(GLASS_C)
    ingested = cli("ingest", "catalog", "table", str(source), "--p-unit", "percent", "--json")
    assert ingested.exit_code == 0, ingested.output
    assert len(json.loads(ingested.stdout)["watched_budget_jobs"]) == 1
    assert _queued_budgets(engine) == [("budget", "fpm")]
    refits = refit_stars(UnitOfWork(engine), ["Glass C"], settings=FitSettings(k_mode="free"))
    assert [r.star for r in refits if r.became_current] == ["Glass C"]
    assert _queued_budgets(engine) == [("budget", "fpm")] * 2
    unwatched = refit_stars(UnitOfWork(engine), ["HD 98143"], settings=FitSettings(k_mode="free"))
    assert unwatched and _queued_budgets(engine) == [("budget", "fpm")] * 2  # not a member of fpm
    engine.dispose()
