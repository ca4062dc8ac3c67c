"""Saved plans and the instrument conventions they were made under."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select

from polstd.db.models import InstrumentConvention, Plan
from polstd.db.records import ConventionRecord, PlanRecord
from polstd.db.repositories.common import Repository, columns_of
from polstd.errors import InputError, NotFoundError

PLAN_COLUMNS = (
    "id",
    "name",
    "created_at",
    "set_name",
    "band",
    "objective",
    "convention_version",
    "code_version",
    "member_rolls",
    "plan",
)
CONVENTION_COLUMNS = ("version", "created_at", "sign", "axis_offset_deg", "description", "sources")


class PlanRepository(Repository):
    """Plans by name; the conventions by version (the newest is current)."""

    def check_name_free(self, name: str) -> None:
        """InputError (field ``save``) when a plan of that name exists."""
        if self.session.scalar(select(Plan.id).where(Plan.name == name)) is not None:
            raise InputError(f"a plan named {name!r} exists: choose another name", field="save")

    def add(self, **values: Any) -> int:
        """Store a plan (its name unused); returns its id."""
        self.check_name_free(values["name"])
        plan = Plan(**values)
        self.session.add(plan)
        self.session.flush()
        return plan.id

    def all(self) -> list[PlanRecord]:
        """Saved plans, newest first."""
        return [
            PlanRecord(**columns_of(p, PLAN_COLUMNS))
            for p in self.session.scalars(select(Plan).order_by(Plan.id.desc()))
        ]

    def get(self, name: str, *, set_name: str | None = None, band: str | None = None) -> PlanRecord:
        """A plan by name, or ``latest`` (of ``set_name`` in ``band``); NotFoundError when there is none."""
        query = select(Plan)
        if name == "latest":
            query = query.where(Plan.set_name == set_name, Plan.band == band).order_by(Plan.id.desc())
        else:
            query = query.where(Plan.name == name)
        plan = self.session.scalars(query.limit(1)).first()
        if plan is None:
            which = f"for set {set_name} in Band {band}" if name == "latest" else f"named {name!r}"
            raise NotFoundError(f"no saved plan {which} (see 'polstd plan list')")
        return PlanRecord(**columns_of(plan, PLAN_COLUMNS))

    def current_convention(self) -> ConventionRecord:
        """The newest instrument convention."""
        row = self.session.scalars(
            select(InstrumentConvention).order_by(InstrumentConvention.id.desc())
        ).first()
        if row is None:
            raise NotFoundError("the database has no instrument convention: run 'polstd db upgrade'")
        return ConventionRecord(**columns_of(row, CONVENTION_COLUMNS))

    def conventions(self) -> list[ConventionRecord]:
        """Every convention version, newest first."""
        return [
            ConventionRecord(**columns_of(r, CONVENTION_COLUMNS))
            for r in self.session.scalars(
                select(InstrumentConvention).order_by(InstrumentConvention.id.desc())
            )
        ]
