"""The catalog search: the snapshot's indexed search finds exactly the stars the plain scan finds."""

import string

from hypothesis import given, settings
from hypothesis import strategies as st

from polstd.services.star_listing import CatalogSnapshot

NAME = st.text(alphabet=string.ascii_lowercase[:4] + " -+0123\x00é", max_size=8)


def snapshot_of(identifiers) -> CatalogSnapshot:
    return CatalogSnapshot((), tuple(sorted({s for s, _ in identifiers})), {}, tuple(identifiers))


def scanned(identifiers, keys) -> set[int]:
    return {star_id for star_id, name in identifiers if any(k in name for k in keys)}


@settings(max_examples=400, deadline=None)
@given(
    st.lists(st.tuples(st.integers(1, 12), NAME), max_size=30),
    st.sets(NAME, min_size=1, max_size=3),
)
def test_the_indexed_search_finds_what_the_scan_finds(identifiers, keys):
    snapshot = snapshot_of(identifiers)
    assert snapshot.matching_ids(keys) == scanned(identifiers, keys)
    assert snapshot.matching_ids(keys) == scanned(identifiers, keys)  # again, from the index made once


def test_the_search_at_the_edges_of_the_identifiers():
    identifiers = [(1, "hd 1"), (2, "hd 12"), (3, ""), (4, "bench 123"), (5, "bench 1230"), (6, "x")]
    snapshot = snapshot_of(identifiers)
    assert snapshot.matching_ids({"bench 123"}) == {4, 5}
    assert snapshot.matching_ids({"hd 1"}) == {1, 2}
    assert snapshot.matching_ids({"x"}) == {6}  # the last identifier
    assert snapshot.matching_ids({"1h"}) == set()  # never across two identifiers ("hd 1", "hd 12")
    assert snapshot.matching_ids({""}) == {1, 2, 3, 4, 5, 6}
    assert snapshot.matching_ids({"2\x00"}) == set()
    assert snapshot_of([]).matching_ids({"hd"}) == set()


def test_names_sort_naturally():
    from polstd.services.star_listing import natural_key

    names = ["HD 10009", "HD 100029", "HD 10002", "BD+62 2210", "HD 9", "hd 10", "CD-75 527"]
    assert sorted(names, key=natural_key) == [
        "BD+62 2210",
        "CD-75 527",
        "HD 9",
        "hd 10",
        "HD 10002",
        "HD 10009",
        "HD 100029",
    ]
