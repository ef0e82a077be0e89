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


class _Unknown(Exception):
    """What :func:`rational_arrays` cannot tell; the caller evaluates row by row."""


# An exact value over some rows: reduced numerators, positive denominators, and whether the
# scalar evaluator's value is a Python int there (pow(2, -1) is an error, pow(2/1, -1) is 1/2).
_Rational = tuple[np.ndarray, np.ndarray, np.ndarray]


def rational_arrays(
    expr: ast.Expr, column: Callable[[str], np.ndarray], n: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """An arithmetic expression's exact values over n rows, as reduced int64 fractions
    (denominators positive), the variables' values read by column: what evaluating it with
    Fractions row by row gives (:func:`ridegen.prism.expressions.evaluate`), at the cost of a
    few array operations per node. Conditions (``? :``, comparisons, ``& | => <=> !``) are
    exact comparisons of fractions, and, as in the scalar evaluator, a branch or the right of
    ``& | =>`` is evaluated only in the rows that take it. None where it cannot tell here: a
    double, ``log``, a division by zero, an error (``mod`` by 0, a negative exponent), or an
    intermediate value near int64's limits (the caller evaluates row by row then)."""
    try:
        value = _exact(expr, column, np.arange(n))
    except (_Unknown, RecursionError):
        return None
    if not isinstance(value, tuple):  # a Boolean
        return None
    return value[0], value[1]


def _exact(
    node: ast.Expr, column: Callable[[str], np.ndarray], rows: np.ndarray
) -> _Rational | np.ndarray:
    """The exact values of ``node`` at ``rows``: a :data:`_Rational`, or a Boolean array."""
    kind = type(node)
    m = len(rows)
    if kind is ast.Paren:
        return _exact(node.inner, column, rows)
    if kind is ast.Literal:
        value = node.value
        if isinstance(value, bool):
            return np.full(m, value)
        if isinstance(value, float):
            raise _Unknown
        f = Fraction(value)
        if abs(f.numerator) >= WORD_LIMIT or f.denominator >= WORD_LIMIT:
            raise _Unknown
        return (
            np.full(m, f.numerator, dtype=np.int64),
            np.full(m, f.denominator, dtype=np.int64),
            np.full(m, isinstance(value, int)),
        )
    if kind is ast.Ident:
        col = column(node.name)[rows]
        if col.dtype == bool:
            return col
        return np.asarray(col, dtype=np.int64), np.ones(m, dtype=np.int64), np.ones(m, bool)
    if kind is ast.Unary:
        operand = _exact(node.operand, column, rows)
        if node.op == "!":
            return ~_boolean(operand)
        a, b, integer = _number(operand)
        return -a, b, integer
    if kind is ast.Ite:
        condition = _boolean(_exact(node.condition, column, rows))
        then = _exact(node.then, column, rows[condition])
        otherwise = _exact(node.otherwise, column, rows[~condition])
        return _select(condition, then, otherwise)
    if kind is ast.Binary:
        return _exact_binary(node, column, rows)
    if kind is ast.Call:
        return _exact_call(node, [_number(_exact(a, column, rows)) for a in node.args])
    raise _Unknown


def _boolean(value: _Rational | np.ndarray) -> np.ndarray:
    if isinstance(value, tuple):
        raise _Unknown
    return value


def _number(value: _Rational | np.ndarray) -> _Rational:
    if not isinstance(value, tuple):
        raise _Unknown
    return value


def _select(
    condition: np.ndarray, then: _Rational | np.ndarray, otherwise: _Rational | np.ndarray
) -> _Rational | np.ndarray:
    """Each row's value from ``then`` where the condition holds, from ``otherwise`` where not
    (each given at those rows only)."""
    if isinstance(then, tuple) != isinstance(otherwise, tuple):
        raise _Unknown
    if not isinstance(then, tuple):
        assert not isinstance(otherwise, tuple)
        out = np.empty(len(condition), dtype=bool)
        out[condition], out[~condition] = then, otherwise
        return out
    assert isinstance(otherwise, tuple)
    parts = []
    for t, o in zip(then, otherwise, strict=True):
        part = np.empty(len(condition), dtype=t.dtype)
        part[condition], part[~condition] = t, o
        parts.append(part)
    return parts[0], parts[1], parts[2]


def _exact_binary(
    node: ast.Binary, column: Callable[[str], np.ndarray], rows: np.ndarray
) -> _Rational | np.ndarray:
    op = node.op
    left = _exact(node.left, column, rows)
    if op in ("&", "|", "=>"):  # left to right, the right only where the left leaves it open
        a = _boolean(left)
        open_ = ~a if op == "|" else a
        result = a.copy() if op == "|" else ~a if op == "=>" else np.zeros(len(rows), bool)
        result[open_] = _boolean(_exact(node.right, column, rows[open_]))
        return result
    right = _exact(node.right, column, rows)
    if op == "<=>":
        return _boolean(left) == _boolean(right)
    if op in ("=", "!=") and not isinstance(left, tuple):
        same = _boolean(left) == _boolean(right)
        return same if op == "=" else ~same
    (a, b, i), (c, d, j) = _number(left), _number(right)
    if op in ("+", "-", "*", "/"):
        found = _rational_step(op, (a, b), (c, d))
        if found is None:
            raise _Unknown
        return found[0], found[1], i & j & (op != "/")
    x, y = _cross((a, b), (c, d))
    compare = {"<": np.less, ">": np.greater, "<=": np.less_equal, ">=": np.greater_equal}
    if op in compare:
        return compare[op](x, y)
    if op == "=":
        return x == y
    if op == "!=":
        return x != y
    raise _Unknown


def _cross(
    x: tuple[np.ndarray, np.ndarray], y: tuple[np.ndarray, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """a d and c b for x = a/b and y = c/d: in the order of the fractions (denominators are
    positive)."""
    (a, b), (c, d) = x, y
    if _too_large(a, d) or _too_large(c, b):
        raise _Unknown
    return a * d, c * b


def _exact_call(node: ast.Call, args: list[_Rational]) -> _Rational:
    name = node.name
    if name in ("min", "max") and args:
        num, den, integer = args[0]
        for other in args[1:]:
            right, left = _cross((num, den), (other[0], other[1]))
            take = left < right if name == "min" else left > right
            num, den = np.where(take, other[0], num), np.where(take, other[1], den)
            integer = integer & other[2]
        return num, den, integer
    if name in ("floor", "ceil") and len(args) == 1:
        a, b, _ = args[0]
        whole = a // b if name == "floor" else -(-a // b)
        return whole, np.ones(len(a), dtype=np.int64), np.ones(len(a), dtype=bool)
    if name == "mod" and len(args) == 2:  # of ints (the type checker sees to it)
        (a, b, i), (c, d, j) = args
        if np.any(b != 1) or np.any(d != 1) or np.any(c <= 0):
            raise _Unknown
        return np.mod(a, c), b, i & j
    if name == "pow" and len(args) == 2:
        return _exact_pow(*args)
    raise _Unknown


def _exact_pow(base: _Rational, exponent: _Rational) -> _Rational:
    """pow(base, e) of a whole e, exact as the scalar evaluator's. Left to it: a negative
    exponent of an int base (an error there) or of 0 (a double), a fractional exponent, and a
    result near int64's limits."""
    (a, b, i), (e, f, j) = base, exponent
    negative = e < 0
    if np.any(f != 1) or np.any(np.abs(e) > ex.MAX_EXACT_EXPONENT):
        raise _Unknown
    if np.any(negative & ((i & j) | (a == 0))):
        raise _Unknown
    size = np.log2(np.maximum(np.abs(a), b).astype(np.float64))
    if np.any(np.abs(e) * size >= 60.0):
        raise _Unknown
    power = np.abs(e)
    num = np.where(negative, np.sign(a) ** power * b**power, a**power)
    den = np.where(negative, np.abs(a) ** power, b**power)
    return num, den, i & j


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
