"""Array operations that numpy has, done faster for ridegen's arrays.

- ``unique`` by sorting: numpy 2.3+ hashes int64 keys in ``np.unique``, 10-30 times slower
  than sorting them (3 million keys: 1.4 s against 0.04 s), and the builder and the graph
  algorithms call it on millions of keys;
- reductions over groups of consecutive entries (a state's choices, a choice's transitions):
  the first entry of each group with a mask set, and ``ufunc.reduceat`` column by column.
"""

from __future__ import annotations

import numpy as np


def unique(keys: np.ndarray) -> np.ndarray:
    """The distinct keys, sorted: ``np.unique(keys)``."""
    ordered = np.sort(keys)
    if len(ordered) < 2:
        return ordered
    first = np.empty(len(ordered), dtype=bool)
    first[0] = True
    first[1:] = ordered[1:] != ordered[:-1]  # structured keys too
    return ordered[first]


def unique_counts(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct keys, sorted, and how often each occurs: ``np.unique(keys,
    return_counts=True)``."""
    ordered = np.sort(keys)
    if len(ordered) == 0:
        return ordered, np.zeros(0, dtype=np.int64)
    first = np.empty(len(ordered), dtype=bool)
    first[0] = True
    first[1:] = ordered[1:] != ordered[:-1]
    starts = np.flatnonzero(first)
    return ordered[starts], np.diff(np.append(starts, len(ordered)))


def first_in_groups(mask: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per group of consecutive entries (group i is ``starts[i]:starts[i + 1]``), the index of
    its first entry with ``mask`` set, or -1 (empty groups too, where ``reduceat`` alone would
    read the next group's first entry)."""
    n = len(mask)
    groups = len(starts) - 1
    if groups <= 0:
        return np.zeros(0, dtype=np.int64)
    index = np.append(np.where(mask, np.arange(n, dtype=np.int64), n), n)
    first = np.minimum.reduceat(index, starts[:-1])
    first[np.diff(starts) == 0] = n
    return np.where(first == n, -1, first)


RAGGED_COLUMNS = 64
"""Groups of at most this many entries are reduced column by column; larger ones by
``reduceat`` (a Python step per column would cost more than it saves)."""


class GroupReduction:
    """A ufunc's reduction over each group of consecutive entries (group i is
    ``starts[i]:starts[i + 1]``, none empty): what ``ufunc.reduceat(values, starts[:-1])``
    gives, column by column of the groups' entries. ``reduceat`` takes 16 ms for 2 million
    entries in groups of 1 and 3 (policy iteration's look-ahead makes hundreds of such
    reductions); the columns take 6 ms."""

    def __init__(self, starts: np.ndarray) -> None:
        counts = np.diff(starts)
        if np.any(counts <= 0):
            raise ValueError("every group needs an entry")
        self.first = starts[:-1]
        self.columns: list[tuple[np.ndarray, np.ndarray]] | None = None
        widest = int(counts.max(initial=0))
        if widest <= RAGGED_COLUMNS:
            self.columns = []
            for j in range(1, widest):
                groups = np.flatnonzero(counts > j)
                self.columns.append((groups, self.first[groups] + j))

    def reduce(self, ufunc: np.ufunc, values: np.ndarray) -> np.ndarray:
        """Per group, ``ufunc`` over its entries of ``values`` (along the first axis)."""
        if self.columns is None:
            return ufunc.reduceat(values, self.first, axis=0)
        result = values[self.first]
        for groups, entries in self.columns:
            result[groups] = ufunc(result[groups], values[entries])
        return result


def concatenated_ranges(starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """``np.concatenate([np.arange(a, b) for a, b in zip(starts, stops)])``, vectorised."""
    lengths = stops - starts
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    nonempty = lengths > 0
    starts, lengths = starts[nonempty], lengths[nonempty]
    offsets = np.cumsum(lengths) - lengths
    steps = np.ones(total, dtype=np.int64)
    steps[0] = starts[0]
    steps[offsets[1:]] = starts[1:] - (starts[:-1] + lengths[:-1] - 1)
    return np.cumsum(steps)


def group_starts(sizes: np.ndarray | list[int]) -> np.ndarray:
    """Where each of consecutive groups of these sizes starts, and the end: ``[0, cumsum]``."""
    starts = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=starts[1:])
    return starts
