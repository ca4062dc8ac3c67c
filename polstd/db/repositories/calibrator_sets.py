"""Calibrator sets and their members (Core statements on :mod:`polstd.db.tables`: listings load no ORM)."""

from __future__ import annotations

import builtins
from collections.abc import Sequence

from sqlalchemy import bindparam, delete, insert, select, update

from polstd.db.records import CalibratorSetRecord, MemberRecord
from polstd.db.repositories.common import Repository, columns_of, insert_one
from polstd.db.tables import calibrator_set_members, calibrator_sets, stars
from polstd.errors import NotFoundError
from polstd.names import check_name

SET_COLUMNS = (
    "id",
    "name",
    "scenario",
    "band",
    "description",
    "builtin",
    "calibrator_noise_pct",
    "dither",
    "created_at",
    "watched",
)
MEMBER_COLUMNS = ("position", "role", "star_id", "label", "p_pct", "p_err_pct", "pa_deg", "pa_err_deg")

_MEMBERS = (
    select(
        calibrator_set_members.c.set_id,
        *(calibrator_set_members.c[name] for name in MEMBER_COLUMNS),
        stars.c.name.label("star_name"),
        stars.c.ra_deg,
        stars.c.dec_deg,
    )
    .outerjoin(stars, stars.c.id == calibrator_set_members.c.star_id)
    .order_by(calibrator_set_members.c.set_id, calibrator_set_members.c.position)
)


#: The sets that have a star (by its canonical name) as a member: built once (a star page asks on every request;
#: building the statement and its cache key cost more than running it).
_SETS_WITH_MEMBER = (
    select(calibrator_sets.c.name)
    .join(calibrator_set_members, calibrator_set_members.c.set_id == calibrator_sets.c.id)
    .join(stars, stars.c.id == calibrator_set_members.c.star_id)
    .where(stars.c.name == bindparam("star_name"))
    .group_by(calibrator_sets.c.id, calibrator_sets.c.name, calibrator_sets.c.builtin)
    .order_by(calibrator_sets.c.builtin.desc(), calibrator_sets.c.name)
)


class CalibratorSetRepository(Repository):
    """Calibrator sets (the built-in ones included)."""

    def _records(self, *conditions) -> list[CalibratorSetRecord]:
        found = self.core.execute(
            select(calibrator_sets)
            .where(*conditions)
            .order_by(calibrator_sets.c.builtin.desc(), calibrator_sets.c.name)
        ).all()
        members: dict[int, list[MemberRecord]] = {row.id: [] for row in found}
        ids = list(members)
        if ids:
            for row in self.core.execute(_MEMBERS.where(calibrator_set_members.c.set_id.in_(ids))):
                members[row.set_id].append(
                    MemberRecord(
                        **columns_of(row, MEMBER_COLUMNS),
                        star_name=row.star_name,
                        ra_deg=row.ra_deg,
                        dec_deg=row.dec_deg,
                    )
                )
        return [
            CalibratorSetRecord(**columns_of(row, SET_COLUMNS), members=tuple(members[row.id]))
            for row in found
        ]

    def list(self) -> list[CalibratorSetRecord]:
        """All sets with their members, built-in first, then by name."""
        return self._records()

    def names_with_member(self, star_name: str) -> Sequence[str]:
        """The names of the sets that have the star called ``star_name`` (its canonical name) as a member,
        built-in first, then by name: one statement, whatever the number of sets."""
        return list(self.core.scalars(_SETS_WITH_MEMBER, {"star_name": star_name}))

    def get(self, name: str) -> CalibratorSetRecord:
        """The set called ``name`` (case-insensitive); NotFoundError naming the known sets."""
        sets = self.list()
        for candidate in sets:
            if candidate.name.casefold() == name.strip().casefold():
                return candidate
        known = ", ".join(s.name for s in sets) or "none"
        raise NotFoundError(f"unknown calibrator set {name!r} (known sets: {known})")

    def names(self) -> set[str]:
        """Case-folded names of every set."""
        return {n.casefold() for n in self.core.scalars(select(calibrator_sets.c.name))}

    def add(
        self,
        *,
        name: str,
        scenario: str,
        band: str | None,
        star_ids: Sequence[int],
        description: str | None = None,
    ) -> int:
        """Store a user set (weak first); returns its id."""
        set_id = insert_one(
            self.core,
            calibrator_sets,
            name=check_name(name, field="set name"),
            scenario=scenario,
            band=band,
            description=description,
            builtin=False,
            dither=True,
        )
        if not star_ids:
            return set_id
        self.core.execute(
            insert(calibrator_set_members),
            [
                {
                    "set_id": set_id,
                    "position": position,
                    "star_id": star_id,
                    "role": "weak" if position == 1 else "polarized",
                }
                for position, star_id in enumerate(star_ids, start=1)
            ],
        )
        return set_id

    def set_watched(self, set_id: int, watched: bool) -> None:
        self.core.execute(
            update(calibrator_sets).where(calibrator_sets.c.id == set_id).values(watched=watched)
        )

    def watched(self) -> builtins.list[CalibratorSetRecord]:
        """The watched sets, by name."""
        return sorted(self._records(calibrator_sets.c.watched), key=lambda s: s.name)

    def delete(self, set_id: int) -> None:
        """Remove a set and its members."""
        # The members go with it on every backend: their foreign key is ON DELETE CASCADE (SQLite's foreign keys
        # are on for every polstd connection).
        self.core.execute(delete(calibrator_sets).where(calibrator_sets.c.id == set_id))
