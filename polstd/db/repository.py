"""Repository functions: every query polstd makes, each taking a Session.

They return ORM objects (to be used inside the caller's session) or plain
values; they never commit: the caller's ``session_scope`` decides.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from polstd.db.models import (
    BandPrediction,
    BudgetRun,
    CalibratorSet,
    CalibratorSetMember,
    Identifier,
    SerkowskiFit,
    Star,
)
from polstd.errors import NotFoundError
from polstd.identifiers import normalize_identifier


def find_star(session: Session, name: str) -> Star | None:
    """The star one of whose identifiers normalizes like ``name``."""
    return session.scalars(
        select(Star).join(Identifier).where(Identifier.normalized == normalize_identifier(name))
    ).one_or_none()


def get_star(session: Session, name: str) -> Star:
    """Like :func:`find_star`, NotFoundError when there is no such star."""
    star = find_star(session, name)
    if star is None:
        raise NotFoundError(f"no star called {name!r} in the catalog")
    return star


def list_calibrator_sets(session: Session) -> list[CalibratorSet]:
    """All calibrator sets with their members and stars, built-in first, then by name."""
    return list(session.scalars(
        select(CalibratorSet)
        .options(selectinload(CalibratorSet.members).selectinload(CalibratorSetMember.star))
        .order_by(CalibratorSet.builtin.desc(), CalibratorSet.name)
    ))


def get_calibrator_set(session: Session, name: str) -> CalibratorSet:
    """The set called ``name`` (case-insensitive); NotFoundError naming the known sets."""
    sets = list_calibrator_sets(session)
    for candidate in sets:
        if candidate.name.casefold() == name.strip().casefold():
            return candidate
    known = ", ".join(s.name for s in sets) or "none"
    raise NotFoundError(f"unknown calibrator set {name!r} (known sets: {known})")


def band_prediction(session: Session, star_id: int, band: str) -> tuple[BandPrediction, SerkowskiFit] | None:
    """The prediction a star's set values come from in ``band``.

    The current fit's prediction when it has one for the band, else the
    newest published prediction for the band; None when neither exists.
    """
    current = session.execute(
        select(BandPrediction, SerkowskiFit).join(SerkowskiFit)
        .where(SerkowskiFit.star_id == star_id, SerkowskiFit.is_current, BandPrediction.band == band)
    ).first()
    if current is not None:
        return tuple(current)
    published = session.execute(
        select(BandPrediction, SerkowskiFit).join(SerkowskiFit)
        .where(SerkowskiFit.star_id == star_id, SerkowskiFit.method == "published", BandPrediction.band == band)
        .order_by(SerkowskiFit.created_at.desc(), SerkowskiFit.id.desc())
    ).first()
    return None if published is None else tuple(published)


def add_budget_run(session: Session, *, set_name: str, band: str, seed: int, realizations: int,
                   code_version: str, config: dict[str, Any], results: dict[str, Any]) -> int:
    """Store a budget run; returns its id."""
    run = BudgetRun(set_name=set_name, band=band, seed=seed, realizations=realizations,
                    code_version=code_version, config=config, results=results)
    session.add(run)
    session.flush()
    return run.id


def list_budget_runs(session: Session) -> list[BudgetRun]:
    """Saved budget runs, newest first."""
    return list(session.scalars(select(BudgetRun).order_by(BudgetRun.id.desc())))


def get_budget_run(session: Session, run_id: int) -> BudgetRun:
    """A saved run by id; NotFoundError when there is none."""
    run = session.get(BudgetRun, run_id)
    if run is None:
        raise NotFoundError(f"no saved budget run with id {run_id} (see 'polstd budget list')")
    return run
