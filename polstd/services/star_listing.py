"""The catalog as a list: search by any name, filter by class, sample or saved selection, sort, page.

The value of a star in a band is the one the sets would use (the current fit's prediction, else the newest
published one: :meth:`FitRepository.band_values`); its class and sample are the selection's
(:func:`polstd.criteria.polarization_class`, :func:`polstd.criteria.brightness_sample`).
"""

from __future__ import annotations

import math
from typing import Any

from polstd.catalog.identifiers import normalize_identifier, normalize_text
from polstd.criteria import brightness_sample, polarization_class
from polstd.errors import InputError
from polstd.polarimetry.passbands import CGI_BANDS

MAX_PAGE = 500
CLASSES = ("polarized", "weak", "intermediate")
SAMPLES = ("faint", "bright")
#: Sort keys of ``polstd`` listings and ``GET /api/v1/stars?sort=`` (``-`` in front: descending).
SORT_KEYS = ("name", "ra_deg", "dec_deg", "ecl_lat_deg", "gaia_g", "v_mag", "p_pct", "pa_deg", "p_err_pct")


def _check(value, allowed, field: str):
    if value is not None and value not in allowed:
        raise InputError(f"choose {', '.join(allowed)}, got {value!r}", field=field)


def _entry(star, value, band: str) -> dict[str, Any]:
    p = None if value is None else value.p
    return {
        "name": star.name,
        "ra_deg": star.ra_deg,
        "dec_deg": star.dec_deg,
        "ecl_lat_deg": star.ecl_lat_deg,
        "gaia_g": star.gaia_g,
        "v_mag": star.v_mag,
        "band": band,
        "p_pct": p,
        "p_err_pct": None if value is None else value.p_err,
        "pa_deg": None if value is None else value.pa,
        "pa_err_deg": None if value is None else value.pa_err,
        "value_from": None if value is None else {"method": value.method, "fit_id": value.fit_id},
        "class": polarization_class(p),
        "sample": brightness_sample(star.gaia_g),
    }


def _sort_key(key: str):
    def value(entry):
        v = entry[key]
        missing = v is None or (isinstance(v, float) and math.isnan(v))
        return (missing, v.casefold() if isinstance(v, str) else (0 if missing else v))

    return value


def list_stars(
    uow,
    *,
    search: str | None = None,
    selection: str | None = None,
    cls: str | None = None,
    sample: str | None = None,
    band: str = "1",
    sort: str = "name",
    limit: int = 50,
    offset: int = 0,
) -> dict[str, Any]:
    """``{"total", "offset", "limit", "band", "stars": [...]}``: one page of the matching stars."""
    band = str(band)
    _check(band, CGI_BANDS, "band")
    _check(cls, CLASSES, "class")
    _check(sample, SAMPLES, "sample")
    _check(sort.removeprefix("-"), SORT_KEYS, "sort")
    if not 1 <= limit <= MAX_PAGE:
        raise InputError(f"must be 1 to {MAX_PAGE}, got {limit}", field="limit")
    if offset < 0:
        raise InputError(f"must not be negative, got {offset}", field="offset")
    with uow:
        stars = uow.stars.selection_stars()
        wanted = None
        if search and search.strip():
            wanted = uow.stars.search_ids([normalize_identifier(search)]) | uow.stars.search_ids(
                [normalize_text(search)]
            )
        if selection:
            members = set(uow.selections.star_ids(selection))
            wanted = members if wanted is None else wanted & members
        if wanted is not None:
            stars = [s for s in stars if s.id in wanted]
        values = uow.fits.band_values(None, [band])
    entries = [_entry(s, values.get(s.id, {}).get(band), band) for s in stars]
    entries = [
        e for e in entries if (cls is None or e["class"] == cls) and (sample is None or e["sample"] == sample)
    ]
    key = sort.removeprefix("-")
    entries.sort(key=_sort_key(key), reverse=sort.startswith("-"))
    if sort.startswith("-"):  # unknown values last in both directions
        entries.sort(key=lambda e: e[key] is None)
    return {
        "total": len(entries),
        "offset": offset,
        "limit": limit,
        "band": band,
        "stars": entries[offset : offset + limit],
    }
