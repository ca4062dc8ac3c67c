"""Saved budget runs (Core statements on :data:`polstd.db.tables.budget_runs`: listings load no ORM)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select

from polstd.db.records import BudgetRunRecord
from polstd.db.repositories.common import Repository, columns_of, insert_one
from polstd.db.tables import budget_runs
from polstd.errors import NotFoundError

RUN_COLUMNS = (
    "id",
    "created_at",
    "set_name",
    "band",
    "seed",
    "realizations",
    "code_version",
    "config",
    "results",
)


class BudgetRunRepository(Repository):
    """Budget runs with their full configuration and results."""

    def add(
        self,
        *,
        set_name: str,
        band: str,
        seed: int,
        realizations: int,
        code_version: str,
        config: dict[str, Any],
        results: dict[str, Any],
    ) -> int:
        """Store a budget run; returns its id."""
        return insert_one(
            self.core,
            budget_runs,
            set_name=set_name,
            band=band,
            seed=seed,
            realizations=realizations,
            code_version=code_version,
            config=config,
            results=results,
        )

    def list(self, set_name: str | None = None) -> list[BudgetRunRecord]:
        """Saved budget runs, newest first (those of ``set_name``, any case, when given)."""
        query = select(budget_runs).order_by(budget_runs.c.id.desc())
        if set_name is not None:
            query = query.where(func.lower(budget_runs.c.set_name) == set_name.lower())
        return [BudgetRunRecord(**columns_of(row, RUN_COLUMNS)) for row in self.core.execute(query)]

    def get(self, run_id: int) -> BudgetRunRecord:
        """A saved run by id; NotFoundError when there is none."""
        row = self.core.execute(select(budget_runs).where(budget_runs.c.id == run_id)).first()
        if row is None:
            raise NotFoundError(f"no saved budget run with id {run_id} (see 'polstd budget list')")
        return BudgetRunRecord(**columns_of(row, RUN_COLUMNS))
