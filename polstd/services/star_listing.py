"""The catalog as a list: search by any name, filter by class, sample or saved selection, sort, page.

The value of a star in a band is the one the sets would use (the current fit's prediction, else the newest
published one: :meth:`FitRepository.band_values`); its class and sample are the selection's
(:func:`polstd.criteria.polarization_class`, :func:`polstd.criteria.brightness_sample`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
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


@dataclass(frozen=True)
class CatalogSnapshot:
    """Every star's listing entry in every band, and its identifiers, as of one catalog version: a server
    lists pages from it and rebuilds it only when :meth:`StarRepository.catalog_version` changes."""

    version: tuple
    star_ids: tuple[int, ...]
    entries: dict[str, tuple[dict[str, Any], ...]]  # band -> entries, in star_ids order
    identifiers: tuple[tuple[int, str], ...]
    #: (band, sort) -> the entries' order, computed on first use (a cache: the snapshot never changes)
    orders: dict[tuple[str, str], tuple[int, ...]] = field(default_factory=dict, compare=False, repr=False)

    def stars(self, band: str) -> tuple[dict[str, Any], ...]:
        """Every star's entry in ``band`` (InputError for a band that is not a CGI band)."""
        _check(str(band), CGI_BANDS, "band")
        return self.entries[str(band)]

    def order(self, band: str, sort: str) -> tuple[int, ...]:
        """Indices of the entries of ``band`` sorted by ``sort`` (``-`` first: descending; unknown last)."""
        if (band, sort) not in self.orders:
            entries, key = self.entries[band], sort.removeprefix("-")
            ranked = sorted(
                range(len(entries)), key=lambda i: _sort_key(key)(entries[i]), reverse=sort.startswith("-")
            )
            if sort.startswith("-"):
                ranked.sort(key=lambda i: entries[i][key] is None)
            self.orders[(band, sort)] = tuple(ranked)
        return self.orders[(band, sort)]


def catalog_snapshot(uow, previous: CatalogSnapshot | None = None) -> CatalogSnapshot:
    """The snapshot of the catalog now (``previous`` itself when nothing changed since it)."""
    with uow:
        version = uow.stars.catalog_version()
        if previous is not None and previous.version == version:
            return previous
        stars = uow.stars.selection_stars()
        values = uow.fits.band_values(None, list(CGI_BANDS))
        identifiers = tuple(uow.stars.normalized_identifiers())
    entries = {
        band: tuple(_entry(s, values.get(s.id, {}).get(band), band) for s in stars) for band in CGI_BANDS
    }
    return CatalogSnapshot(version, tuple(s.id for s in stars), entries, identifiers)


def _matching_ids(snapshot: CatalogSnapshot, search: str) -> set[int]:
    keys = {normalize_identifier(search), normalize_text(search)}
    return {star_id for star_id, name in snapshot.identifiers if any(k in name for k in keys)}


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
    snapshot: CatalogSnapshot | None = None,
) -> dict[str, Any]:
    """``{"total", "offset", "limit", "band", "stars": [...]}``: one page of the matching stars, from
    ``snapshot`` (its holder keeps it current, e.g. with :func:`catalog_snapshot` at its own pace), else from
    a snapshot made now."""
    band = str(band)
    _check(band, CGI_BANDS, "band")
    _check(cls, CLASSES, "class")
    _check(sample, SAMPLES, "sample")
    _check(sort.removeprefix("-"), SORT_KEYS, "sort")
    if not 1 <= limit <= MAX_PAGE:
        raise InputError(f"must be 1 to {MAX_PAGE}, got {limit}", field="limit")
    if offset < 0:
        raise InputError(f"must not be negative, got {offset}", field="offset")
    if snapshot is None:
        snapshot = catalog_snapshot(uow)
    wanted = _matching_ids(snapshot, search) if search and search.strip() else None
    if selection:
        with uow:
            members = set(uow.selections.star_ids(selection))
        wanted = members if wanted is None else wanted & members
    ids, band_entries = snapshot.star_ids, snapshot.entries[band]
    entries = [
        band_entries[i]
        for i in snapshot.order(band, sort)
        if (wanted is None or ids[i] in wanted)
        and (cls is None or band_entries[i]["class"] == cls)
        and (sample is None or band_entries[i]["sample"] == sample)
    ]
    return {
        "total": len(entries),
        "offset": offset,
        "limit": limit,
        "band": band,
        "stars": entries[offset : offset + limit],
    }
