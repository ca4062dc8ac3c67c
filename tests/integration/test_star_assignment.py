"""An ingest plans where its records go before its write transaction; the write keeps the plan only while
the catalog is as it was read (another writer may have added the star a record names)."""

import pytest

import polstd.services.star_assignment as star_assignment
from polstd.catalog.matching import MatchRecord
from polstd.db import UnitOfWork
from polstd.services.star_assignment import assign_stars, plan_assignment


def _records():
    return [
        MatchRecord(("HD 900001",), None, 10.0, -70.0),
        MatchRecord(("HD 900002",), None, 20.0, -71.0),
        MatchRecord(("Planned 3",), None, 20.0 + 0.5 / 3600, -71.0),  # within 2″ of the second: one star
    ]


def _plan(engine, records):
    uow = UnitOfWork(engine)
    with uow:
        return plan_assignment(uow, records, attributes=[{} for _ in records])


def test_a_plan_is_kept_while_the_catalog_is_unchanged(ready_engine, monkeypatch):
    records = _records()
    plan = _plan(ready_engine, records)
    assert plan.star_of == [None, None, None] and [len(c) for c in plan.clusters] == [1, 2]
    monkeypatch.setattr(star_assignment, "plan_assignment", lambda *a, **k: pytest.fail("matched again"))
    uow = UnitOfWork(ready_engine)
    with uow.writes():
        assignment = assign_stars(uow, records, attributes=[{} for _ in records], planned=plan)
        assert assignment.created == ["HD 900001", "HD 900002"]
        assert len(set(assignment.star_ids)) == 2 and assignment.star_ids[1] == assignment.star_ids[2]
        assert uow.stars.find_id("Planned 3") == assignment.star_ids[2]  # the names learned are stored


@pytest.mark.parametrize("change", ["identifier", "star"])
def test_a_plan_is_made_again_when_another_writer_changed_the_catalog(ready_engine, change):
    records = _records()
    plan = _plan(ready_engine, records)
    other = UnitOfWork(ready_engine)
    with other.writes():  # committed between the plan and the write
        if change == "identifier":  # a star is given the first record's name
            star_id = other.stars.find_id("HD 175634")
        else:  # a new star of that name (its canonical name is taken too)
            (star_id,) = other.stars.insert([{"name": "HD 900001", "ra_deg": 10.0, "dec_deg": -70.0}])
        other.stars.add_identifiers([{"star_id": star_id, "name": "HD 900001", "normalized": "hd 900001"}])
        other.commit()
    uow = UnitOfWork(ready_engine)
    with uow.writes():
        assignment = assign_stars(uow, records, attributes=[{} for _ in records], planned=plan)
    assert assignment.star_ids[0] == star_id and assignment.created == ["HD 900002"]


def test_a_plan_of_other_records_is_not_used(ready_engine):
    records = _records()
    plan = _plan(ready_engine, records[:2])
    uow = UnitOfWork(ready_engine)
    with uow.writes():
        assignment = assign_stars(uow, records, attributes=[{} for _ in records], planned=plan)
    assert len(assignment.created) == 2 and assignment.star_ids[1] == assignment.star_ids[2]
