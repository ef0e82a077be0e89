"""States packed into int64 words and unpacked: decode inverts encode for every layout (one word
or several, negative and large ranges, Booleans), and the keys sort as PRISM orders states."""

from __future__ import annotations

import numpy as np
import pytest

from ridegen.prism.encoding import Layout, StateVariable

LAYOUTS = {
    "one variable": [(0, 9)],
    "Booleans and small ranges": [(0, 1), (0, 2), (-3, 4), (0, 1), (5, 5), (0, 30)],
    "negative lows": [(-7, -2), (-1000, 1000), (-1, 0)],
    "several words": [(0, 2**40), (3, 2**40 + 3), (-5, 6), (0, 10**12)],
    "a word of one variable": [(0, 2**62 - 2), (0, 3), (-(2**61), 2**61 - 2)],
    "many variables": [(0, r) for r in [1, 2, 4, 6, 10, 16, 3, 1, 1, 30, 5, 5, 8] * 3],
}


def layout_of(ranges: list[tuple[int, int]]) -> Layout:
    return Layout(
        [StateVariable(f"v{i}", lo, hi, False, lo, 0, None) for i, (lo, hi) in enumerate(ranges)]
    )


def random_values(ranges: list[tuple[int, int]], n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    columns = [rng.integers(lo, hi, size=n, endpoint=True) for lo, hi in ranges]
    values = np.stack(columns, axis=1)
    values[0] = [lo for lo, _ in ranges]  # the corners of the space too
    values[1] = [hi for _, hi in ranges]
    return values


@pytest.mark.parametrize("what", sorted(LAYOUTS))
def test_decode_inverts_encode(what: str) -> None:
    ranges = LAYOUTS[what]
    layout = layout_of(ranges)
    values = random_values(ranges, 500, seed=len(what))
    words = layout.encode(values)
    assert words.shape == (500, layout.k)
    decoded = layout.decode(words)
    assert decoded.dtype == np.int64 and decoded.shape == values.shape
    assert np.array_equal(decoded, values)
    # from keys, as the explorer stores states
    assert np.array_equal(layout.decode(layout.words(layout.keys(words))), values)


@pytest.mark.parametrize("what", sorted(LAYOUTS))
def test_keys_sort_as_the_variable_values(what: str) -> None:
    ranges = LAYOUTS[what]
    layout = layout_of(ranges)
    values = random_values(ranges, 300, seed=7)
    keys = layout.keys(layout.encode(values))
    by_keys = values[np.argsort(keys, kind="stable")]
    by_values = values[np.lexsort(values.T[::-1])]
    assert np.array_equal(by_keys, by_values)


def test_decode_of_no_states() -> None:
    layout = layout_of(LAYOUTS["several words"])
    decoded = layout.decode(np.zeros((0, layout.k), dtype=np.int64))
    assert decoded.shape == (0, 4)
