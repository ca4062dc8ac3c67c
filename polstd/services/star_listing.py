"""The catalog as a list: search by any name, filter by class, sample or saved selection, sort, page.

The value of a star in a band is the one the sets would use (the current fit's prediction, else the newest
published one: :meth:`FitRepository.band_values`); its class and sample are the selection's
(:func:`polstd.criteria.polarization_class`, :func:`polstd.criteria.brightness_sample`).
"""

from __future__ import annotations

import bisect
import itertools
import math
import re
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


def natural_key(text: str) -> tuple:
    """A name's natural sort key: its runs of digits compared as numbers (HD 10002 before HD 100029; as
    strings, HD 100029 came between HD 10002 and HD 10009), the rest case-folded.

    Parameters
    ----------
    text
        A name.

    Returns
    -------
    tuple
        The key.
    """
    return tuple(
        (0, int(part), "") if part.isdigit() else (1, 0, part.casefold()) for part in _RUNS.findall(text)
    )


_RUNS = re.compile(r"\d+|\D+")


def _sort_key(key: str):
    def value(entry):
        v = entry[key]
        missing = v is None or (isinstance(v, float) and math.isnan(v))
        return (missing, natural_key(v) if isinstance(v, str) else (0 if missing else v))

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
    #: The identifiers as one text and where each starts (:meth:`matching_ids`), made on first use.
    search_index: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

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

    def matching_ids(self, keys) -> set[int]:
        """The stars with an identifier that contains one of ``keys`` (``key in identifier``).  A search
        scanned every identifier in Python (4 ms a page for 10,000 stars); the identifiers are one text
        here, searched by ``str.find`` at C speed, each hit mapped to its identifier by bisection."""
        if not self.identifiers:
            return set()
        if any(IDENTIFIER_SEPARATOR in key for key in keys):  # not a name: the plain scan gives the answer
            return {star_id for star_id, name in self.identifiers if any(k in name for k in keys)}
        if not self.search_index:
            names = [name for _, name in self.identifiers]
            starts = list(itertools.accumulate((len(name) + 1 for name in names[:-1]), initial=0))
            self.search_index.update(text=IDENTIFIER_SEPARATOR.join(names), starts=starts)
        text, starts = self.search_index["text"], self.search_index["starts"]
        found: set[int] = set()
        for key in keys:
            position = text.find(key)
            while position >= 0:
                # a key without the separator lies within one identifier: the one that starts at or before it
                k = bisect.bisect_right(starts, position) - 1
                found.add(self.identifiers[k][0])
                if k + 1 == len(starts):
                    break
                position = text.find(key, starts[k + 1])
        return found


#: Between identifiers in the search text: NUL, which no name may contain (:func:`polstd.names.check_name`).
IDENTIFIER_SEPARATOR = "\x00"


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
    return snapshot.matching_ids({normalize_identifier(search), normalize_text(search)})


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
    order = snapshot.order(band, sort)
    if wanted is None and cls is None and sample is None:  # every star: only the page's entries are made
        total, page = len(order), [band_entries[i] for i in order[offset : offset + limit]]
    else:
        entries = [
            band_entries[i]
            for i in order
            if (wanted is None or ids[i] in wanted)
            and (cls is None or band_entries[i]["class"] == cls)
            and (sample is None or band_entries[i]["sample"] == sample)
        ]
        total, page = len(entries), entries[offset : offset + limit]
    return {"total": total, "offset": offset, "limit": limit, "band": band, "stars": page}
