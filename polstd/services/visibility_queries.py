"""Visibility use cases: Roman windows and rolls for catalog stars and calibrator sets.

The algorithms are in :mod:`polstd.observing`; these functions find the
targets in the catalog and call them.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import replace

import numpy as np

from polstd.budget.inputs import reconstruction_p_frac
from polstd.errors import InputError
from polstd.observing.rolls import RollTable, member_rolls_on_dates, roll_table
from polstd.observing.targets import SkyTarget
from polstd.services.candidate_selection import selection_star_ids


def _set_targets(uow, set_name: str) -> list[SkyTarget]:
    calibrator_set = uow.sets.get(set_name)
    ids = [m.star_id for m in calibrator_set.members if m.star_id is not None]
    band1 = uow.fits.band_values(ids, ("1",))
    out = []
    for member in calibrator_set.members:
        if member.star_id is None:
            raise InputError(
                f"set {calibrator_set.name} has reference values, not stars with positions", field="set_name"
            )
        value = band1[member.star_id].get("1")
        out.append(SkyTarget(member.star_name, member.ra_deg, member.dec_deg, value.pa if value else None))
    return out


def stars_for(
    uow, names: list[str] | None = None, set_name: str | None = None, selection: str | None = None
) -> list[SkyTarget]:
    """Stars by name, the members of a set (with their Band 1 PAs), or a selection (saved or built in)."""
    if sum(x is not None and x != [] for x in (names, set_name, selection)) != 1:
        raise InputError("name stars, or give exactly one of a set or a saved selection", field="stars")
    if selection is not None:  # a saved selection or a built-in one (cvz, faint, bright)
        ids, _ = selection_star_ids(uow, selection)
    with uow:
        if set_name is not None:
            return _set_targets(uow, set_name)
        if selection is not None:
            stars = uow.stars.by_ids(ids)
        else:
            stars = [uow.stars.get(n) for n in names or []]
    return [SkyTarget(s.name, s.ra_deg, s.dec_deg) for s in stars]


def set_roll_table(
    uow,
    set_name: str,
    *,
    start: str | None = None,
    end: str | None = None,
    band: str = "1",
    axis_offset_deg: float = 0.0,
) -> RollTable:
    """Per date, the members' allowed rolls and cond(X); the best dates (see :mod:`polstd.observing.rolls`)."""
    from polstd.services.set_values import resolve_set

    values = resolve_set(uow, set_name, band)
    targets = stars_for(uow, set_name=set_name)
    with uow:
        convention = uow.plans.current_convention()
    p = reconstruction_p_frac(values.calibrators)
    pa = np.array([c.pa_deg for c in values.calibrators])
    table = roll_table(
        targets,
        p,
        pa,
        set_name=values.name,
        band=values.band,
        start=start,
        end=end,
        axis_offset_deg=axis_offset_deg,
    )
    return replace(
        table,
        convention=convention.summary(),
    )


def member_rolls_for_dates(
    uow,
    set_name: str,
    dates: list[str | dt.date],
    offsets_deg: tuple[float, ...],
    axis_offset_deg: float = 0.0,
) -> tuple[tuple[float, ...], ...]:
    """Each member at its nominal roll on its date plus the offsets (then the target about 0°)."""
    return member_rolls_on_dates(stars_for(uow, set_name=set_name), dates, offsets_deg, axis_offset_deg)
