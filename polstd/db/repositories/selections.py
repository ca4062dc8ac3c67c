"""Saved candidate selections."""

from __future__ import annotations

from typing import Any

from sqlalchemy import delete, insert, select, update

from polstd.db.models import Selection, SelectionMember
from polstd.db.repositories.common import Repository
from polstd.errors import NotFoundError


class SelectionRepository(Repository):
    """Named selections and their members."""

    def save(self, name: str, criteria: dict[str, Any], members: list[dict[str, Any]]) -> int:
        """Store (or replace) a named selection; returns its id.

        A replaced selection keeps its row, locked first (``FOR UPDATE`` on PostgreSQL): that lock is what
        keeps two concurrent saves of one name from interleaving their delete-then-insert of the members
        (the second waits, then deletes what the first stored). Two first saves of a new name at once meet
        on the unique name instead (a ConflictError, which :func:`save_selection` retries)."""
        selection_id = self.session.scalars(
            select(Selection.id).where(Selection.name == name).with_for_update()
        ).one_or_none()
        if selection_id is None:
            selection = Selection(name=name, criteria=criteria)
            self.session.add(selection)
            self.session.flush()
            selection_id = selection.id
        else:
            self.session.execute(
                update(Selection).where(Selection.id == selection_id).values(criteria=criteria)
            )
            self.session.execute(delete(SelectionMember).where(SelectionMember.selection_id == selection_id))
        if members:
            self.session.execute(
                insert(SelectionMember), [{"selection_id": selection_id, **m} for m in members]
            )
        return selection_id

    def exists(self, name: str) -> bool:
        return self.session.scalars(select(Selection.id).where(Selection.name == name)).first() is not None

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
