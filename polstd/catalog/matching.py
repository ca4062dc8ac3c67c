"""The one star matcher of every ingest (measurements, HONIR nights, literature catalogs).

A record (its names, Gaia DR3 id and position) is matched to a catalog star by

1. its Gaia DR3 source id;
2. else one of its identifiers (normalized, :func:`polstd.catalog.identifiers.normalize_identifier`);
3. else position: the nearest star within the match radius whose identifiers do
   not contradict the record's (HD 1 and HD 2 within 2″ are two stars).

Unmatched records of one file that are one star (a shared Gaia id or name, or
within the radius without contradicting names) are grouped, so that a file
creates each new star once.  Positions are ICRS degrees; the match is a chord
search on unit vectors (a KD-tree), vectorized over records.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Generic, TypeVar

import numpy as np

from polstd.cached_attribute import cached_attribute
from polstd.catalog.identifiers import contradicts, normalize_identifier
from polstd.sky import unit_vectors

T = TypeVar("T")

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

#: Catalog positions (J2000, the catalogs' precision) agree to this radius for one star.
DEFAULT_MATCH_RADIUS_ARCSEC = 2.0
#: HONIR files give the telescope's pointing, good to a few arcseconds.
HONIR_MATCH_RADIUS_ARCSEC = 5.0
#: Neighbours examined when the nearest star contradicts a record's names.
NEAREST_CANDIDATES = 4


def chord(radius_arcsec: float) -> float:
    """The chord length on the unit sphere of an angular radius."""
    return float(2.0 * np.sin(np.deg2rad(radius_arcsec / 3600.0) / 2.0))


@dataclass(frozen=True)
class MatchRecord:
    """What a record says about its star: names (as written), Gaia DR3 id, ICRS position (deg)."""

    names: tuple[str, ...]
    gaia_source_id: int | None = None
    ra: float | None = None
    dec: float | None = None

    @classmethod
    def with_keys(
        cls,
        names: tuple[str, ...],
        keys_of: IdentifierKeys,
        gaia_source_id: int | None = None,
        ra: float | None = None,
        dec: float | None = None,
    ) -> MatchRecord:
        """A record whose names are normalized through ``keys_of`` (a file's rows name the same stars again
        and again: each name is normalized once)."""
        # The fields and the cached :attr:`keys` set at once (one per row of a file: the frozen dataclass's
        # constructor, a ``object.__setattr__`` per field, was a third of the cost of matching it).
        record = object.__new__(cls)
        record.__dict__.update(
            names=names,
            gaia_source_id=gaia_source_id,
            ra=ra,
            dec=dec,
            keys=tuple(map(keys_of.__getitem__, names)),
        )
        return record

    @cached_attribute
    def keys(self) -> tuple[str, ...]:
        """Each name normalized, in the order of :attr:`names` (computed once: matching, grouping and storing
        the new identifiers all ask)."""
        return tuple(normalize_identifier(n) for n in self.names)

    @cached_attribute
    def normalized(self) -> frozenset[str]:
        """The names normalized, as a set."""
        return frozenset(self.keys)


class IdentifierKeys(dict[str, str]):
    """Name as written → :func:`~polstd.catalog.identifiers.normalize_identifier`, each name computed once
    (an ingest's records name the same stars in every block).  Bounded: emptied when it holds
    :attr:`max_names` names, so a file of any size keeps at most that many."""

    max_names = 1_000_000

    def __missing__(self, name: str) -> str:
        if len(self) >= self.max_names:
            self.clear()
        key = self[name] = normalize_identifier(name)
        return key


class MatchRecordCache(Generic[T]):
    """Each input record's :class:`MatchRecord`, made once (``make``) for an ingest: the plan before its
    write transaction and the assignment inside it match the same records, and a match record caches its
    normalized names, most of the matching's cost.  Keyed by the records' identity: the ingest holds its
    records until the end, so their ids stay theirs."""

    def __init__(self, make: Callable[[T], MatchRecord]):
        self._make = make
        self._by_record: dict[int, MatchRecord] = {}

    def of(self, records: Sequence[T]) -> list[MatchRecord]:
        out = []
        for record in records:
            match = self._by_record.get(id(record))
            if match is None:
                match = self._by_record[id(record)] = self._make(record)
            out.append(match)
        return out


@dataclass
class StarMatcher:
    """The catalog's stars as the matcher sees them; stars created during an ingest are added as it goes.

    Parameters
    ----------
    identifiers
        Normalized identifier → star id.
    gaia
        Gaia DR3 source id → star id.
    star_ids, ra, dec
        Every star's id and ICRS position (deg).
    radius_arcsec
        The positional match radius.
    nearest_only
        When the nearest star within the radius contradicts a record's names, match no star rather than a
        farther one (a HONIR frame names the one star the telescope pointed at: a name that contradicts that
        star is a wrong name or another star, never a reason to attach it to a neighbour).
    """

    identifiers: dict[str, int]
    gaia: dict[int, int]
    star_ids: list[int]
    ra: list[float]
    dec: list[float]
    radius_arcsec: float = DEFAULT_MATCH_RADIUS_ARCSEC
    nearest_only: bool = False
    names_of: dict[int, set[str]] = field(default_factory=dict, repr=False)
    #: The stars' canonical names, case-folded (a new star's name must differ): filled by the caller when
    #: first needed, and kept up to date as stars are added.
    taken_names: set[str] | None = field(default=None, repr=False)
    _tree: cKDTree | None = field(default=None, repr=False)
    _tree_size: int = field(default=0, repr=False)
    _located: set[int] = field(default_factory=set, repr=False)

    def __post_init__(self):
        self._located = set(self.star_ids)
        for normalized, star_id in self.identifiers.items():
            self.names_of.setdefault(star_id, set()).add(normalized)

    def _kd_tree(self) -> cKDTree | None:
        if not self.star_ids:
            return None
        if self._tree is None or self._tree_size != len(self.star_ids):
            from scipy.spatial import cKDTree

            self._tree = cKDTree(unit_vectors(self.ra, self.dec).reshape(-1, 3))
            self._tree_size = len(self.star_ids)
        return self._tree

    def same_catalog(self, other: StarMatcher) -> bool:
        """True when ``other`` sees the same stars (ids, positions, identifiers, Gaia ids) at the same radius:
        every match it makes is then this one's."""
        return (
            self.radius_arcsec == other.radius_arcsec
            and self.star_ids == other.star_ids
            and self.ra == other.ra
            and self.dec == other.dec
            and self.gaia == other.gaia
            and self.identifiers == other.identifiers
        )

    def by_id_or_name(self, record: MatchRecord) -> int | None:
        """Steps 1 and 2: the Gaia id, then an identifier."""
        if record.gaia_source_id is not None and record.gaia_source_id in self.gaia:
            return self.gaia[record.gaia_source_id]
        keys = record.keys
        if len(keys) == 1:  # most records: one name (no set to build and sort)
            return self.identifiers.get(keys[0])
        for normalized in sorted(record.normalized):
            if normalized in self.identifiers:
                return self.identifiers[normalized]
        return None

    def by_position(self, records: list[MatchRecord], radius_arcsec: float | None = None) -> list[int | None]:
        """Step 3 for many records at once: the nearest non-contradicting star within the radius."""
        out: list[int | None] = [None] * len(records)
        tree = self._kd_tree()
        located = [i for i, r in enumerate(records) if r.ra is not None and r.dec is not None]
        if tree is None or not located:
            return out
        k = min(NEAREST_CANDIDATES, len(self.star_ids))
        distance, index = tree.query(
            unit_vectors([records[i].ra for i in located], [records[i].dec for i in located]).reshape(-1, 3),
            k=k,
            distance_upper_bound=chord(radius_arcsec or self.radius_arcsec),
        )
        distance, index = distance.reshape(len(located), k), index.reshape(len(located), k)
        for row, i in enumerate(located):
            names = records[i].normalized
            for d, j in zip(distance[row], index[row], strict=True):
                if not np.isfinite(d):
                    break
                star_id = self.star_ids[j]
                if not contradicts(names, self.names_of.get(star_id, set())):
                    out[i] = star_id
                    break
                if self.nearest_only:
                    break
        return out

    def contradicting_neighbour(self, record: MatchRecord) -> tuple[int, float] | None:
        """The nearest star within the radius and its separation (arcsec), when its identifiers contradict
        the record's names; else None."""
        tree = self._kd_tree()
        if tree is None or record.ra is None or record.dec is None:
            return None
        distance, index = tree.query(
            unit_vectors([record.ra], [record.dec]).reshape(-1, 3),
            distance_upper_bound=chord(self.radius_arcsec),
        )
        distance, index = float(np.ravel(distance)[0]), int(np.ravel(index)[0])
        if not np.isfinite(distance):
            return None
        star_id = self.star_ids[index]
        if not contradicts(record.normalized, self.names_of.get(star_id, set())):
            return None
        return star_id, float(np.rad2deg(2 * np.arcsin(distance / 2)) * 3600)

    def match(self, record: MatchRecord, radius_arcsec: float | None = None) -> int | None:
        """The star of one record (steps 1-3), or None."""
        found = self.by_id_or_name(record)
        return found if found is not None else self.by_position([record], radius_arcsec)[0]

    def match_all(self, records: list[MatchRecord], radius_arcsec: float | None = None) -> list[int | None]:
        """The star of every record (steps 1-3), None where there is none."""
        out = [self.by_id_or_name(r) for r in records]
        pending = [i for i, s in enumerate(out) if s is None]
        for i, star_id in zip(
            pending, self.by_position([records[i] for i in pending], radius_arcsec), strict=True
        ):
            out[i] = star_id
        return out

    def add(self, star_id: int, record: MatchRecord) -> list[str]:
        """Record a star (new, or newly named): its names, Gaia id and position; returns the names that were
        new to the catalog (as written) so that the caller can store them."""
        added = []
        for name, normalized in zip(record.names, record.keys, strict=True):
            if normalized not in self.identifiers:
                self.identifiers[normalized] = star_id
                self.names_of.setdefault(star_id, set()).add(normalized)
                added.append(name)
        if record.gaia_source_id is not None and record.gaia_source_id not in self.gaia:
            self.gaia[record.gaia_source_id] = star_id
        if record.ra is not None and record.dec is not None and star_id not in self._located:
            self.star_ids.append(star_id)
            self.ra.append(record.ra)
            self.dec.append(record.dec)
            self._located.add(star_id)
        return added


class _UnionFind:
    def __init__(self, n: int):
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)


def group_records(
    records: list[MatchRecord], radius_arcsec: float = DEFAULT_MATCH_RADIUS_ARCSEC
) -> list[list[int]]:
    """Clusters (lists of indices) of records that are one star: a shared Gaia id or name, or within the
    radius of each other without contradicting names.  Clusters are in the order of their first record."""
    groups = _UnionFind(len(records))
    first_with: dict[object, int] = {}
    names = [r.normalized for r in records]
    for k, record in enumerate(records):
        keys: list[object] = list(names[k])
        if record.gaia_source_id is not None:
            keys.append(("gaia", record.gaia_source_id))
        for key in keys:
            if key in first_with:
                groups.union(k, first_with[key])
            else:
                first_with[key] = k
    located = [k for k, r in enumerate(records) if r.ra is not None]
    if len(located) > 1:
        vectors = unit_vectors([records[k].ra for k in located], [records[k].dec for k in located]).reshape(
            -1, 3
        )
        from scipy.spatial import cKDTree

        for a, b in cKDTree(vectors).query_pairs(chord(radius_arcsec)):
            if not contradicts(names[located[a]], names[located[b]]):
                groups.union(located[a], located[b])
    clusters: dict[int, list[int]] = {}
    for k in range(len(records)):
        clusters.setdefault(groups.find(k), []).append(k)
    return list(clusters.values())
