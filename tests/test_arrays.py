"""The sort-based array operations and the reductions over groups against numpy's own, and
the first entry of each group against a loop over the groups."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ridegen.arrays import RAGGED_COLUMNS, GroupReduction, first_in_groups, unique, unique_counts


def test_unique_keys_as_numpy_gives_them() -> None:
    rng = np.random.default_rng(1)
    keys = rng.integers(0, 50, 1000)
    assert np.array_equal(unique(keys), np.unique(keys))
    pairs = np.ascontiguousarray(rng.integers(0, 3, (500, 2))).view([("a", "<i8"), ("b", "<i8")])
    assert np.array_equal(unique(pairs.ravel()), np.unique(pairs.ravel()))
    assert len(unique(keys[:0])) == 0


def test_unique_counts_as_numpy_gives_them() -> None:
    rng = np.random.default_rng(2)
    for keys in (
        rng.integers(0, 50, 1000),
        rng.integers(-5, 5, 7),
        np.array([3]),
        np.zeros(0, int),
    ):
        values, counts = unique_counts(keys)
        expected_values, expected_counts = np.unique(keys, return_counts=True)
        assert np.array_equal(values, expected_values)
        assert np.array_equal(counts, expected_counts)
        assert counts.sum() == len(keys)


def test_first_in_groups_is_each_groups_first_marked_entry() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        sizes = rng.integers(0, 4, rng.integers(0, 8))  # empty groups, first and last too
        starts = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
        mask = rng.random(int(starts[-1])) < 0.4
        expected = [
            next((i for i in range(a, b) if mask[i]), -1) for a, b in itertools.pairwise(starts)
        ]
        assert first_in_groups(mask, starts).tolist() == expected


@pytest.mark.parametrize("widest", [1, 3, RAGGED_COLUMNS, RAGGED_COLUMNS + 1])
def test_group_reduction_is_reduceat(widest: int) -> None:
    rng = np.random.default_rng(widest)
    sizes = rng.integers(1, widest + 1, 300)
    sizes[7] = widest
    starts = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
    groups = GroupReduction(starts)
    assert (groups.columns is None) == (widest > RAGGED_COLUMNS)
    values = rng.normal(size=(int(starts[-1]), 2))
    big = np.array([int(v) << 80 for v in rng.integers(-1000, 1000, int(starts[-1]))], dtype=object)
    for ufunc in (np.maximum, np.minimum):
        for column in (values[:, 0], values):
            assert np.array_equal(groups.reduce(ufunc, column), ufunc.reduceat(column, starts[:-1]))
        assert groups.reduce(ufunc, big).tolist() == ufunc.reduceat(big, starts[:-1]).tolist()
    assert len(GroupReduction(np.zeros(1, dtype=np.int64)).reduce(np.maximum, values[:0])) == 0
    with pytest.raises(ValueError):
        GroupReduction(np.array([0, 2, 2, 3]))
