"""Saved candidate selections."""

from __future__ import annotations

from typing import Any

from sqlalchemy import insert, select

from polstd.db.models import Selection, SelectionMember
from polstd.db.repositories.common import Repository
from polstd.errors import NotFoundError


class SelectionRepository(Repository):
    """Named selections and their members."""

    def save(self, name: str, criteria: dict[str, Any], members: list[dict[str, Any]]) -> int:
        """Store (or replace) a named selection; returns its id."""
        existing = self.session.scalars(select(Selection).where(Selection.name == name)).one_or_none()
        if existing is not None:
            self.session.delete(existing)
            self.session.flush()
        selection = Selection(name=name, criteria=criteria)
        self.session.add(selection)
        self.session.flush()
        if members:
            self.session.execute(
                insert(SelectionMember), [{"selection_id": selection.id, **m} for m in members]
            )
        return selection.id

    def star_ids(self, name: str) -> list[int]:
        """The stars of a saved selection; NotFoundError when there is none of that name."""
        selection_id = self.session.scalars(select(Selection.id).where(Selection.name == name)).one_or_none()
        if selection_id is None:
            raise NotFoundError(
                f"no saved selection called {name!r} (save one with 'polstd select --save NAME')"
            )
        return list(
            self.session.scalars(
                select(SelectionMember.star_id).where(SelectionMember.selection_id == selection_id)
            )
        )
