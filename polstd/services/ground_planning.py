"""Ground-site use cases: visibility of catalog stars from HONIR (or any site) and the night plan."""

from __future__ import annotations

import datetime as dt
from dataclasses import replace
from typing import Any

from polstd.errors import InputError
from polstd.observing.ground import GroundConstraints, ground_visibility, site
from polstd.observing.honir_plan import PlanCandidate, candidate, schedule_night
from polstd.observing.periods import date_range
from polstd.observing.targets import SkyTarget
from polstd.services.candidate_selection import selection_star_ids
from polstd.services.followup import FollowupRequest, followup
from polstd.times import parse_date


def visibility_from_site(
    targets: list[SkyTarget],
    observatory: str,
    start: str | None,
    end: str | None,
    constraints: GroundConstraints = GroundConstraints(),
    *,
    executor=None,
) -> dict[str, Any]:
    """Hours observable per night from a site (see :func:`polstd.observing.ground.ground_visibility`)."""
    first, last = date_range(start, end)
    return ground_visibility(targets, site(observatory), first, last, constraints, executor=executor)


def plan_candidates(uow, selection: str | None, names: list[str] | None = None) -> list[PlanCandidate]:
    """Every star of a saved selection (or the catalog, or the named stars) with what it has been measured in."""
    if names is not None:
        with uow:
            ids = [uow.stars.get(n).id for n in names]
    else:
        ids, _ = selection_star_ids(uow, selection or None)
    with uow:
        stars = uow.stars.by_ids(ids)
        measurements = uow.measurements.of_stars(ids, kinds=("single", "combined"), with_names=False)
        predictions = uow.fits.band_values(ids, ("1",))
    out = []
    for star in stars:
        b1 = predictions[star.id].get("1")
        out.append(
            candidate(
                star.name,
                star.ra_deg,
                star.dec_deg,
                v_mag=star.v_mag,
                measured_filters=[m.filter_name for m in measurements[star.id]],
                b1_error=b1.p_err if b1 else None,
            )
        )
    return out


def plan_night(
    uow,
    night: str,
    observatory: str = "honir",
    selection: str | None = None,
    max_targets: int = 30,
    *,
    followup_of: tuple[str, int | str] | None = None,
) -> dict[str, Any]:
    """A night schedule with astroplan's PriorityScheduler for the neediest observable candidates; with
    ``followup_of`` (a set and a CGI band), its members in the order of ``polstd plan followup``'s
    recommendations, observed in the bands that inform the CGI band."""
    date = parse_date(night, field="night", default=dt.date.today())
    if followup_of is None:
        return schedule_night(plan_candidates(uow, selection), site(observatory), date, max_targets)
    if selection is not None:
        raise InputError("give either --select or --followup, not both", field="selection")
    recommended = followup(
        uow,
        FollowupRequest(
            set_name=followup_of[0], band=followup_of[1], start=date.isoformat(), realizations=5_000
        ),
    )
    order = list(dict.fromkeys(r["star"] for r in recommended["recommendations"]))
    bands = tuple(recommended["bands"])
    candidates = [replace(c, missing_bands=bands) for c in plan_candidates(uow, None, names=order)]
    plan = schedule_night(candidates, site(observatory), date, max_targets, order=order)
    plan["ranked_by"] = (
        f"polstd plan followup {recommended['set']} --band {recommended['band']} (5,000 realizations per budget)"
    )
    return plan


def save_plan(plan: dict[str, Any], path: str) -> None:
    """The schedule as CSV or ECSV (by extension)."""
    from astropy.table import Table

    columns = [
        "start",
        "end",
        "minutes",
        "star",
        "bands",
        "frame_exposure_s",
        "V",
        "priority",
        "bands_measured",
    ]
    table = (
        Table(rows=[[r[c] for c in columns] for r in plan["scheduled"]], names=columns)
        if plan["scheduled"]
        else Table(names=columns)
    )
    table.meta.update({"night": plan["night"], "observatory": plan["observatory"], "time_scale": "UTC"})
    from polstd.io.atomic import write_with

    fmt_name = "ascii.ecsv" if str(path).endswith(".ecsv") else "ascii.csv"
    write_with(
        path, lambda temporary: table.write(temporary, format=fmt_name, overwrite=True), overwrite=True
    )
