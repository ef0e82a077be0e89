"""Array operations that numpy has, done by sorting: numpy 2.3+ hashes int64 keys in
``np.unique``, 10-30 times slower than sorting them (3 million keys: 1.4 s against 0.04 s),
and the builder and the graph algorithms call it on millions of keys."""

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
