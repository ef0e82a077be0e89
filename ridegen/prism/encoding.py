"""How states are stored while exploring: packed into int64 words, collected in sorted runs.

A state's variable values are packed mixed-radix (first variable most significant) into one
int64 word, or several when the ranges' product exceeds 2^62; as 1-D keys (int64, or a
structured dtype of several words) they sort lexicographically by variable values, which is
PRISM's order of states. Exact probabilities travel as int64 numerator/denominator arrays.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ridegen.arrays import unique
from ridegen.prism import ast
from ridegen.prism import expressions as ex
from ridegen.prism.ast import LocatedError

WORD_LIMIT = 1 << 62
_SAFE = float(1 << 60)  # float estimates below this leave room for their rounding


@dataclass
class StateVariable:
    """A variable of the model's state, with its range (0..1 for a Boolean) and initial value."""

    name: str
    low: int
    high: int
    is_bool: bool
    init: int
    module: int  # -1 for a global variable
    decl: ast.VariableDecl

    @property
    def type(self) -> str:
        return ex.BOOL if self.is_bool else ex.INT

    def show(self, value: int) -> str:
        if self.is_bool:
            return "true" if value else "false"
        return str(int(value))


class Layout:
    """State values <-> int64 words: mixed radix, first variable most significant."""

    def __init__(self, variables: list[StateVariable]) -> None:
        self.low = np.array([v.low for v in variables], dtype=np.int64)
        radix = [v.high - v.low + 1 for v in variables]
        self.radix = np.array(radix, dtype=np.int64)
        groups: list[list[int]] = []
        product = WORD_LIMIT
        for i, r in enumerate(radix):
            if r >= WORD_LIMIT:
                decl = variables[i].decl
                raise LocatedError.at(decl, f"the range of {variables[i].name} is too large")
            if product * r >= WORD_LIMIT:
                groups.append([])
                product = 1
            groups[-1].append(i)
            product *= r
        self.groups = groups
        self.k = len(groups)
        stride = [0] * len(radix)
        word = [0] * len(radix)
        for w, group in enumerate(groups):
            s = 1
            for i in reversed(group):
                stride[i] = s
                word[i] = w
                s *= radix[i]
        self.stride = np.array(stride, dtype=np.int64)
        self.word = np.array(word, dtype=np.int64)
        self.starts = np.array([g[0] for g in groups], dtype=np.int64)
        if self.k > 1:
            self.dtype = np.dtype([(f"w{i}", "<i8") for i in range(self.k)])

    def encode(self, values: np.ndarray) -> np.ndarray:
        scaled = (values - self.low) * self.stride
        return np.add.reduceat(scaled, self.starts, axis=1)

    def decode(self, words: np.ndarray) -> np.ndarray:
        """The variable values of states (n x variables, column-major: expressions read a
        column at a time). Each word is divided down variable by variable, last first, by
        a scalar radix, which numpy divides several times faster than by an array of them;
        what is left is the group's first variable."""
        values = np.empty((len(words), len(self.radix)), dtype=np.int64, order="F")
        for w, group in enumerate(self.groups):
            rest = np.array(words[:, w], dtype=np.int64)
            quotient = np.empty_like(rest)
            for i in reversed(group[1:]):
                column = values[:, i]
                r = int(self.radix[i])
                np.floor_divide(rest, r, out=quotient)
                np.multiply(quotient, r, out=column)
                np.subtract(rest, column, out=column)
                if self.low[i]:
                    column += self.low[i]
                rest, quotient = quotient, rest
            first = group[0]
            np.add(rest, self.low[first], out=values[:, first])
        return values

    def keys(self, words: np.ndarray) -> np.ndarray:
        if self.k == 1:
            return np.ascontiguousarray(words[:, 0])
        return np.ascontiguousarray(words).view(self.dtype).ravel()

    def words(self, keys: np.ndarray) -> np.ndarray:
        if self.k == 1:
            return keys.reshape(-1, 1)
        return np.ascontiguousarray(keys).view(np.int64).reshape(-1, self.k)


def unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of an integer matrix, sorted, and where each row is among them:
    ``np.unique(rows, axis=0, return_inverse=True)``, by sorting one key per row, the row
    packed mixed radix over the columns' spans (numpy sorts rows as records, many times
    slower); by sorting the rows themselves where the spans do not fit in a word."""
    n, width = rows.shape
    if n == 0 or width == 0:
        return rows[: min(n, 1)], np.zeros(n, dtype=np.int64)
    lows = rows.min(axis=0)
    spans = [
        int(h) - int(lo) + 1 for lo, h in zip(lows.tolist(), rows.max(axis=0).tolist(), strict=True)
    ]
    if math.prod(spans) < WORD_LIMIT:
        if width == 1:
            keys = rows[:, 0]
        else:
            strides = np.ones(width, dtype=np.int64)
            for i in range(width - 2, -1, -1):
                strides[i] = strides[i + 1] * spans[i + 1]
            keys = ((rows - lows) * strides).sum(axis=1)
        order = np.argsort(keys)
        ordered = keys[order]
        first = np.ones(n, dtype=bool)
        np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
    else:
        order = np.lexsort(rows.T[::-1])
        ordered_rows = rows[order]
        first = np.ones(n, dtype=bool)
        first[1:] = np.any(ordered_rows[1:] != ordered_rows[:-1], axis=1)
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = np.cumsum(first) - 1
    return rows[order[first]], inverse


def members(run: np.ndarray, keys: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
    """Which keys are in the sorted array ``run`` (``index``: where searchsorted places them)."""
    if index is None:
        index = np.searchsorted(run, keys)
    found = np.zeros(len(keys), dtype=bool)
    inside = index < len(run)
    found[inside] = run[index[inside]] == keys[inside]
    return found


class KeySet:
    """The states discovered so far: sorted runs of geometric sizes (cheap inserts and lookups)."""

    def __init__(self) -> None:
        self.runs: list[np.ndarray] = []
        self.count = 0

    def add_new(self, keys: np.ndarray) -> np.ndarray:
        keys = unique(keys)
        for run in self.runs:
            if len(keys) == 0:
                break
            keys = keys[~members(run, keys)]
        if len(keys):
            self.runs.append(keys)
            self.count += len(keys)
            while len(self.runs) > 1 and len(self.runs[-2]) <= 2 * len(self.runs[-1]):
                last = self.runs.pop()
                self.runs[-1] = np.sort(np.concatenate([self.runs[-1], last]), kind="stable")
        return keys

    def contains(self, keys: np.ndarray) -> np.ndarray:
        found = np.zeros(len(keys), dtype=bool)
        for run in self.runs:
            found |= members(run, keys)
        return found

    def all(self) -> np.ndarray:
        if not self.runs:
            return np.zeros(0, dtype=np.int64)
        return np.sort(np.concatenate(self.runs), kind="stable")


# exact arithmetic on arrays ------------------------------------------------------------------


def multiply_exact(
    n1: np.ndarray, d1: np.ndarray, n2: np.ndarray, d2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Products of reduced fractions, reduced; False when some part would overflow int64."""
    g1 = np.gcd(n1, d2)
    g2 = np.gcd(n2, d1)
    g1[g1 == 0] = 1
    g2[g2 == 0] = 1
    a, b = n1 // g1, n2 // g2
    c, d = d1 // g2, d2 // g1
    big = float(WORD_LIMIT)
    if np.any(np.abs(a).astype(float) * np.abs(b) >= big) or np.any(c.astype(float) * d >= big):
        return a * b, c * d, False
    return a * b, c * d, True


def fraction_arrays(values: list[Fraction]) -> tuple[np.ndarray, np.ndarray] | None:
    if any(abs(v.numerator) >= WORD_LIMIT or v.denominator >= WORD_LIMIT for v in values):
        return None
    num = np.array([v.numerator for v in values], dtype=np.int64)
    den = np.array([v.denominator for v in values], dtype=np.int64)
    return num, den


def merge_exact(
    num: np.ndarray, den: np.ndarray, starts: np.ndarray
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Exact sums of the groups of repeated targets starting at starts; None on overflow.

    Added up in numpy, element by element over all groups at once, where the float estimates
    of the products stay far below 2^62; the few other groups with Fractions. Sums of reduced
    fractions, reduced, are the same however they are computed.
    """
    lengths = np.diff(np.append(starts, len(num)))
    out_num = num[starts]  # fancy indexing copies
    out_den = den[starts]
    groups = np.flatnonzero(lengths > 1)
    slow = np.zeros(len(starts), dtype=bool)
    for j in range(1, int(lengths.max(initial=1))):
        g = groups[(lengths[groups] > j) & ~slow[groups]]
        a, b = out_num[g], out_den[g]
        c, d = num[starts[g] + j], den[starts[g] + j]
        common = np.gcd(b, d)
        bs, ds = b // common, d // common
        estimate = np.abs(a) * ds.astype(float) + np.abs(c) * bs.astype(float)
        risky = (estimate >= _SAFE) | (bs.astype(float) * d >= _SAFE)
        slow[g[risky]] = True
        total_num = a * ds + c * bs
        total_den = bs * d
        reduce = np.gcd(total_num, total_den)
        reduce[reduce == 0] = 1
        ok = ~risky
        out_num[g[ok]] = (total_num // reduce)[ok]
        out_den[g[ok]] = (total_den // reduce)[ok]
    for g in np.flatnonzero(slow):
        s = starts[g]
        total = sum(
            (Fraction(int(num[i]), int(den[i])) for i in range(s, s + lengths[g])), Fraction(0)
        )
        if total.denominator >= WORD_LIMIT or total.numerator >= WORD_LIMIT:
            return None, None
        out_num[g], out_den[g] = total.numerator, total.denominator
    return out_num, out_den


def rational_arrays(
    expr: ast.Expr, column: Callable[[str], np.ndarray], n: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """An arithmetic expression's exact values over n rows, as reduced int64 fractions
    (denominators positive), the integer variables' values read by column: what evaluating it
    with Fractions row by row gives, at the cost of a few array operations per node. None
    where it cannot tell here: an operation other than + - * / min max floor ceil, a double,
    a Boolean, a division by zero or an intermediate value near int64's limits (the caller
    evaluates row by row then)."""
    values: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for node in ex.postorder(expr):
        kind = type(node)
        if kind is ast.Literal:
            value = node.value
            if isinstance(value, (bool, float)):
                return None
            f = Fraction(value)
            if abs(f.numerator) >= WORD_LIMIT or f.denominator >= WORD_LIMIT:
                return None
            result = (
                np.full(n, f.numerator, dtype=np.int64),
                np.full(n, f.denominator, dtype=np.int64),
            )
        elif kind is ast.Ident:
            col = column(node.name)
            if col.dtype == bool:
                return None
            result = (np.asarray(col, dtype=np.int64), np.ones(n, dtype=np.int64))
        elif kind is ast.Paren:
            result = values[id(node.inner)]
        elif kind is ast.Unary and node.op == "-":
            a, b = values[id(node.operand)]
            result = (-a, b)
        elif kind is ast.Binary and node.op in ("+", "-", "*", "/"):
            found = _rational_step(node.op, values[id(node.left)], values[id(node.right)])
            if found is None:
                return None
            result = found
        elif kind is ast.Call and node.name in ("min", "max") and node.args:
            result = values[id(node.args[0])]
            for arg in node.args[1:]:
                other = values[id(arg)]
                if _too_large(result[0], other[1]) or _too_large(other[0], result[1]):
                    return None
                left, right = other[0] * result[1], result[0] * other[1]
                take = left < right if node.name == "min" else left > right
                result = (np.where(take, other[0], result[0]), np.where(take, other[1], result[1]))
        elif kind is ast.Call and node.name in ("floor", "ceil") and len(node.args) == 1:
            a, b = values[id(node.args[0])]
            whole = a // b if node.name == "floor" else -(-a // b)
            result = (whole, np.ones(n, dtype=np.int64))
        else:
            return None
        values[id(node)] = result
    return values[id(expr)]


def _too_large(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether some product of a and b may leave the int64 range with room for a sum."""
    return bool(np.any(np.abs(a.astype(np.float64)) * np.abs(b.astype(np.float64)) >= _SAFE))


def _rational_step(
    op: str, x: tuple[np.ndarray, np.ndarray], y: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray] | None:
    (a, b), (c, d) = x, y
    if op == "/":
        if np.any(c == 0):
            return None
        c, d = np.where(c < 0, -d, d), np.abs(c)
        op = "*"
    if op == "*":
        if _too_large(a, c) or _too_large(b, d):
            return None
        num, den = a * c, b * d
    else:
        if _too_large(a, d) or _too_large(c, b) or _too_large(b, d):
            return None
        num = a * d + c * b if op == "+" else a * d - c * b
        den = b * d
    g = np.gcd(num, den)
    g[g == 0] = 1
    return num // g, den // g
