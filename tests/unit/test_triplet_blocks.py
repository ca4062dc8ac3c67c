"""The suggestion's triplets in blocks: the same triplets and the same best ones as the whole table, with
memory bounded by the block whatever the pool."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polstd.budget.triplets import BestTriplets, count_triplets, pair_members, visible_triplet_blocks


@given(st.integers(min_value=2, max_value=60))
def test_pair_numbers_give_the_triu_pairs(n):
    a, b = np.triu_indices(n, k=1)
    got_a, got_b = pair_members(np.arange(a.size), n)
    assert np.array_equal(got_a, a) and np.array_equal(got_b, b)


def test_pair_numbers_stay_exact_for_a_catalog_scale_pool():
    n = 45_000
    last = n * (n - 1) // 2 - 1
    a, b = pair_members(np.array([0, 1, n - 2, n - 1, last]), n)
    assert a.tolist() == [0, 0, 0, 1, n - 2] and b.tolist() == [1, 2, n - 1, 2, n - 1]


@settings(max_examples=30, deadline=None)
@given(
    n_weak=st.integers(1, 6),
    n_polarized=st.integers(2, 9),
    block=st.integers(1, 50),
    seed=st.integers(0, 2**32 - 1),
)
def test_blocks_hold_exactly_the_triplets_visible_on_a_common_day(n_weak, n_polarized, block, seed):
    rng = np.random.default_rng(seed)
    visible = rng.random((n_weak + n_polarized, 40)) < 0.3
    expected = {
        (w, n_weak + a, n_weak + b)
        for w in range(n_weak)
        for a in range(n_polarized)
        for b in range(a + 1, n_polarized)
        if np.any(visible[w] & visible[n_weak + a] & visible[n_weak + b])
    }
    got = []
    for _, tw, ta, tb in visible_triplet_blocks(n_weak, n_polarized, visible, block):
        assert tw.size <= block
        got.extend(zip(tw.tolist(), ta.tolist(), tb.tolist(), strict=True))
    assert len(got) == len(set(got)) and set(got) == expected
    assert count_triplets(n_weak, n_polarized) == n_weak * n_polarized * (n_polarized - 1) // 2


@pytest.mark.parametrize("block", [1, 7, 1000])
def test_the_best_kept_block_by_block_are_the_best_of_all(block):
    rng = np.random.default_rng(9)
    totals = rng.choice([1.0, 2.0, 3.0, 4.0], size=500)  # many ties: the earlier triplet comes first
    members = rng.integers(0, 100, size=(3, 500))
    best = BestTriplets(25)
    for start in range(0, 500, block):
        end = min(start + block, 500)
        best.merge(
            totals[start:end],
            np.arange(start, end),
            members[:, start:end],
            np.arange(start, end).astype(object),
        )
    expected = np.lexsort((np.arange(500), totals))[:25]
    assert best.order.tolist() == expected.tolist()
    assert np.array_equal(best.members, members[:, expected]) and best.dominant.tolist() == expected.tolist()
