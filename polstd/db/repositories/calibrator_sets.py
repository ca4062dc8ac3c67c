"""Calibrator sets and their members."""

from __future__ import annotations

import builtins
from collections.abc import Sequence

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from polstd.db.models import CalibratorSet, CalibratorSetMember
from polstd.db.records import CalibratorSetRecord, MemberRecord
from polstd.db.repositories.common import columns_of
from polstd.errors import NotFoundError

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


def set_record(s: CalibratorSet) -> CalibratorSetRecord:
    members = tuple(
        MemberRecord(
            **columns_of(m, MEMBER_COLUMNS),
            star_name=m.star.name if m.star else None,
            ra_deg=m.star.ra_deg if m.star else None,
            dec_deg=m.star.dec_deg if m.star else None,
        )
        for m in s.members
    )
    return CalibratorSetRecord(**columns_of(s, SET_COLUMNS), members=members)


class CalibratorSetRepository:
    """Calibrator sets (the built-in ones included)."""

    def __init__(self, session: Session):
        self.session = session

    def _query(self):
        return select(CalibratorSet).options(
            selectinload(CalibratorSet.members).selectinload(CalibratorSetMember.star)
        )

    def list(self) -> list[CalibratorSetRecord]:
        """All sets with their members, built-in first, then by name."""
        return [
            set_record(s)
            for s in self.session.scalars(
                self._query().order_by(CalibratorSet.builtin.desc(), CalibratorSet.name)
            )
        ]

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
        return {n.casefold() for n in self.session.scalars(select(CalibratorSet.name))}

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
        calibrator_set = CalibratorSet(
            name=name, scenario=scenario, band=band, description=description, builtin=False, dither=True
        )
        for position, star_id in enumerate(star_ids, start=1):
            calibrator_set.members.append(
                CalibratorSetMember(
                    position=position, star_id=star_id, role="weak" if position == 1 else "polarized"
                )
            )
        self.session.add(calibrator_set)
        self.session.flush()
        return calibrator_set.id

    def set_watched(self, set_id: int, watched: bool) -> None:
        self.session.get(CalibratorSet, set_id).watched = watched  # type: ignore[union-attr]
        self.session.flush()

    def watched(self) -> builtins.list[CalibratorSetRecord]:
        """The watched sets."""
        return [
            set_record(s)
            for s in self.session.scalars(
                self._query().where(CalibratorSet.watched).order_by(CalibratorSet.name)
            )
        ]

    def delete(self, set_id: int) -> None:
        """Remove a set and its members."""
        self.session.delete(self.session.get(CalibratorSet, set_id))
        self.session.flush()
