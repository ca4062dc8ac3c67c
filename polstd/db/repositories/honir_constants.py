"""Versioned HONIR calibration constants (a version, once written, is never changed)."""

from __future__ import annotations

from sqlalchemy import select

from polstd.db.models import HonirConstants
from polstd.db.records import HonirConstantsRecord
from polstd.db.repositories.common import Repository, columns_of

CONSTANT_COLUMNS = ("version", "band", "efficiency", "q_inst", "u_inst", "pa_zero_deg", "note", "created_at")


class HonirConstantsRepository(Repository):
    """Rows of the constants table, one per version and band."""

    def version(self, version: str | None = None) -> list[HonirConstantsRecord]:
        """Rows of one version (default: the newest), by band; empty when there are none."""
        if version is None:
            newest = self.session.scalars(
                select(HonirConstants.version).order_by(
                    HonirConstants.created_at.desc(), HonirConstants.id.desc()
                )
            ).first()
            if newest is None:
                return []
            version = newest
        return [
            HonirConstantsRecord(**columns_of(r, CONSTANT_COLUMNS))
            for r in self.session.scalars(
                select(HonirConstants).where(HonirConstants.version == version).order_by(HonirConstants.band)
            )
        ]

    def all(self) -> list[HonirConstantsRecord]:
        """Every row, oldest first."""
        return [
            HonirConstantsRecord(**columns_of(r, CONSTANT_COLUMNS))
            for r in self.session.scalars(
                select(HonirConstants).order_by(HonirConstants.created_at, HonirConstants.id)
            )
        ]

    def add(
        self,
        *,
        version: str,
        band: str,
        efficiency: float,
        q_inst: float,
        u_inst: float,
        pa_zero_deg: float,
        note: str | None = None,
    ) -> None:
        self.session.add(
            HonirConstants(
                version=version,
                band=band,
                efficiency=efficiency,
                q_inst=q_inst,
                u_inst=u_inst,
                pa_zero_deg=pa_zero_deg,
                note=note,
            )
        )
        self.session.flush()
