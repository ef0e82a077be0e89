"""States packed into int64 words and unpacked: decode inverts encode for every layout (one word
or several, negative and large ranges, Booleans), and the keys sort as PRISM orders states."""

from __future__ import annotations

import random
from fractions import Fraction

import numpy as np
import pytest

from ridegen.errors import SourceText
from ridegen.prism import ast
from ridegen.prism import expressions as ex
from ridegen.prism.ast import LocatedError
from ridegen.prism.encoding import Layout, StateVariable, rational_arrays
from ridegen.prism.parser import parse_expression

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


# exact values of expressions over arrays ------------------------------------------------------


def random_expression(rng: random.Random, depth: int) -> str:
    """A numeric expression over ints x, y and a Boolean b, well typed as PRISM's checker
    wants: arithmetic, min, max, floor, ceil, mod, pow and conditions."""
    if depth == 0 or rng.random() < 0.2:
        return rng.choice(
            ["x", "y", str(rng.randint(-9, 9)), f"{rng.randint(1, 9)}/{rng.randint(1, 9)}"]
        )
    a, b = random_expression(rng, depth - 1), random_expression(rng, depth - 1)
    whole = rng.choice(["x", "y", f"floor({a})", f"ceil({b})", str(rng.randint(-3, 3))])
    return rng.choice(
        [
            f"({a}+{b})", f"({a}-{b})", f"({a}*{b})", f"({a}/{b})", f"-({a})",
            f"min({a},{b})", f"max({a},{b},{rng.randint(-3, 3)})", f"floor({a})", f"ceil({a})",
            f"({random_condition(rng, depth - 1)} ? {a} : {b})",
            f"mod({whole}, {rng.choice(['y', str(rng.randint(1, 4))])})",
            f"pow({rng.choice([a, whole])}, {rng.choice(['y', str(rng.randint(-2, 3)), '4/2'])})",
        ]
    )  # fmt: skip


def random_condition(rng: random.Random, depth: int) -> str:
    if depth == 0 or rng.random() < 0.2:
        return rng.choice(["b", "(!b)", "true", "false"])
    a, b = random_expression(rng, depth - 1), random_expression(rng, depth - 1)
    p, q = random_condition(rng, depth - 1), random_condition(rng, depth - 1)
    return rng.choice(
        [
            f"({a} {rng.choice(['<', '>', '<=', '>=', '=', '!='])} {b})",
            f"({p} & {q})", f"({p} | {q})", f"({p} => {q})", f"({p} <=> {q})", f"(!{p})",
            f"({p} = {q})", f"({p} != {q})",
        ]
    )  # fmt: skip


def by_fractions(expr, xs: list[int], ys: list[int], bs: list[bool]) -> list[Fraction] | None:
    """The expression's values row by row, as the scalar evaluator gives them; None if one
    is not exact (a division by zero gives a double) or is an error (mod by 0)."""
    values = []
    for x, y, b in zip(xs, ys, bs, strict=True):
        try:
            value = ex.evaluate(expr, lambda node, row={"x": x, "y": y, "b": b}: row[node.name])
        except LocatedError:  # ceil of an infinity, after a division by zero
            return None
        if not ex.is_exact(value):
            return None
        values.append(Fraction(value))
    return values


def rational_case(seed: int) -> tuple[str, tuple[np.ndarray, np.ndarray] | None, list | None]:
    """A random expression, its rational_arrays over 12 random rows, and its values there by
    the scalar evaluator (None if one is not exact)."""
    rng = random.Random(seed)
    text = random_expression(rng, 4)
    expr = parse_expression(SourceText(text, "expr"))
    xs = [rng.randint(-5, 5) for _ in range(12)]
    ys = [rng.randint(-5, 5) for _ in range(12)]
    bs = [rng.random() < 0.5 for _ in range(12)]
    columns = {
        "x": np.array(xs, dtype=np.int64),
        "y": np.array(ys, dtype=np.int64),
        "b": np.array(bs),
    }
    return text, rational_arrays(expr, columns.__getitem__, 12), by_fractions(expr, xs, ys, bs)


@pytest.mark.parametrize("seed", range(400))
def test_rational_arrays_are_the_values_by_fractions(seed: int) -> None:
    text, arrays, expected = rational_case(seed)
    if arrays is None:
        return  # left to the scalar evaluator (see the next test)
    num, den = arrays
    assert expected is not None, text
    assert np.all(den > 0)
    assert [Fraction(int(a), int(b)) for a, b in zip(num, den, strict=True)] == expected, text
    assert np.all(np.gcd(num, den) == 1)  # reduced, as Fractions are


def test_rational_arrays_tell_most_exact_values() -> None:
    """Left to the scalar evaluator, among exact values: those past a division by zero (whose
    double a floor or ceil may make whole again: ceil(min(5/7, 4/0)) is 1) or near int64."""
    cases = [rational_case(seed) for seed in range(400)]
    exact = [(text, arrays) for text, arrays, expected in cases if expected is not None]
    told = [text for text, arrays in exact if arrays is not None]
    assert len(exact) > 250
    assert len(told) > 0.9 * len(exact)


@pytest.mark.parametrize(
    "text",
    [
        "x*4611686018427387903",  # beyond int64 on the way
        "x/4611686018427387903 + y/4611686018427387902",
        "x/(y-y)",  # division by zero
        "b ? x/(y-y) : x",  # in a row that takes it
        "x>3 & x/(y-2) > 1",  # on the right of & where the left holds
        "pow(x, -1)",  # an error: PRISM's pow of ints is an int
        "pow(x/(y+1), -1) + pow(0/1, -1)",  # a double: 1/0
        "pow(x, 1/2)",
        "mod(x, y-2)",  # mod by 0 in one row, by -1 in the other
        "log(x, 2)",
        "pow(x, 61)",  # beyond int64
    ],
)
def test_rational_arrays_leave_what_they_cannot_tell_to_fractions(text: str) -> None:
    expr = parse_expression(SourceText(text, "expr"))
    columns = {
        "x": np.array([3, 4], dtype=np.int64),
        "y": np.array([1, 2], dtype=np.int64),
        "b": np.array([True, False]),
    }
    assert rational_arrays(expr, columns.__getitem__, 2) is None


def test_rational_arrays_leave_doubles_to_fractions() -> None:
    """A double (folded from pow(2, 0.5), say) is not exact: the caller finds that too."""
    root = ast.Binary("+", ast.Ident("x"), ast.Literal(2**0.5, "pow(2, 0.5)"))
    assert rational_arrays(root, {"x": np.array([1])}.__getitem__, 1) is None
    exact = ast.Binary("+", ast.Ident("x"), ast.Literal(Fraction(1, 2), "0.5"))
    num, den = rational_arrays(exact, {"x": np.array([1, -2])}.__getitem__, 2)
    assert num.tolist() == [3, -3] and den.tolist() == [2, 2]
