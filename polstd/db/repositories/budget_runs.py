"""Saved budget runs."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from polstd.db.models import BudgetRun
from polstd.db.records import BudgetRunRecord
from polstd.db.repositories.common import columns_of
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


class BudgetRunRepository:
    """Budget runs with their full configuration and results."""

    def __init__(self, session: Session):
        self.session = session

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
        run = BudgetRun(
            set_name=set_name,
            band=band,
            seed=seed,
            realizations=realizations,
            code_version=code_version,
            config=config,
            results=results,
        )
        self.session.add(run)
        self.session.flush()
        return run.id

    def list(self, set_name: str | None = None) -> list[BudgetRunRecord]:
        """Saved budget runs, newest first (those of ``set_name``, any case, when given)."""
        query = select(BudgetRun).order_by(BudgetRun.id.desc())
        if set_name is not None:
            query = query.where(func.lower(BudgetRun.set_name) == set_name.lower())
        return [BudgetRunRecord(**columns_of(r, RUN_COLUMNS)) for r in self.session.scalars(query)]

    def get(self, run_id: int) -> BudgetRunRecord:
        """A saved run by id; NotFoundError when there is none."""
        run = self.session.get(BudgetRun, run_id)
        if run is None:
            raise NotFoundError(f"no saved budget run with id {run_id} (see 'polstd budget list')")
        return BudgetRunRecord(**columns_of(run, RUN_COLUMNS))
