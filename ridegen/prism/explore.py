"""The reachable state space of a compiled model, built breadth-first into the MDP type.

A whole frontier is expanded at a time: each state is one row of a matrix of variable values,
guards and updates are numpy functions evaluated over all the rows they can apply to, and states
are packed into int64 words (mixed radix over the variable ranges, first variable most
significant) so that discovering new states is sorting and searching. Commands are indexed by
the values their guards fix (``s=5 & ...``): a command is only evaluated on the states it can
match, and commands that are nothing but fixed values and constant updates (the flat form
``ridegen export`` writes) are matched against the frontier in one join. Deep models of small
product spaces (a counter stepping by one) switch to expanding the whole product space at once
and keeping what is reachable, which breadth-first search would find the same; deep models of
larger ones expand a window of keys beside a small frontier (a tube along the way its variables
move) and take the search's layers inside it at once.

Semantics follow PRISM's for MDPs: every enabled unlabelled command is a choice of its own; for
each action, every combination of one enabled command from each module that has the action in
its alphabet is a choice (none if some such module has no enabled command, and then, as in
Storm, the later modules' commands are not evaluated in that state), with the product of the
probabilities and the union of the assignments. States are numbered as PRISM does, in
lexicographic order of their variable values (globals first, then each module's variables).
Deadlocks get a self-loop and a warning, PRISM's default.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from ridegen.arrays import group_starts, unique
from ridegen.errors import RidegenError, SourceText
from ridegen.mdp import BEYOND_INT64, MDP, NOT_RATIONAL, ExactProbabilities, Variable
from ridegen.prism import ast
from ridegen.prism import expressions as ex
from ridegen.prism.ast import Expr, LocatedError, Value
from ridegen.prism.encoding import (
    WORD_LIMIT,
    KeySet,
    Layout,
    StateVariable,
    fraction_arrays,
    members,
    merge_exact,
    multiply_exact,
    rational_arrays,
    unique_rows,
)

ENUMERATE_LIMIT = 1 << 22
"""Product spaces up to this many states may be expanded whole (see ``_enumerate_rest``)."""

LAYER_STATES = 2048
"""About as many state expansions as the fixed cost of one breadth-first layer."""

WINDOW_MIN, WINDOW_MAX = 256, 1 << 16
"""The sizes in states of the windows expanded around small frontiers (``_expand_window``)."""

SMALL_RANGE = 16
"""A moving variable of at most this many values is not shifted in a window (``_Window``)
unless it goes round its range at a steady velocity: its velocity says little (a counter
modulo 10 wraps, a flag toggles)."""

TUBE_WORK = 4
"""The points a tube (``_Window._tube``) may generate, in windows' sizes: consecutive layers'
boxes overlap (by as much as the last tube's did, 1.25 times that)."""

SUM_TOLERANCE = 1e-5  # PRISM's default tolerance for distributions that do not sum to one
_BATCH = 1 << 18  # frontier rows expanded at once, to bound memory
_EXACT_MEMO_LIMIT = 100_000
_SUM_LIMIT = float(1 << 62)  # exact sums in int64 below this, their rounding estimated in doubles
_STATE_NAME = re.compile(r"^[ \t]*//[ \t]*state[ \t]+(\d+)[ \t]*:[ \t]*(\S(?:.*\S)?)[ \t]*$", re.M)
# The same comment after a line end: a literal first character lets re skip ahead quickly, where
# "^" is tried at every position.
_STATE_NAME_AFTER_NEWLINE = re.compile("\n" + _STATE_NAME.pattern.removeprefix("^"), re.M)

Rewards = dict[str, tuple[np.ndarray, np.ndarray]]
RewardItems = dict[str, list[tuple[str | None, ex.Vectorized, ex.Vectorized, ast.RewardItem]]]


# commands prepared for exploration ----------------------------------------------------------------


def floating_reason(inexact: set[str]) -> str | None:
    """Why a model's probabilities are floating-point (:attr:`MDP.floating`)."""
    for reason in (NOT_RATIONAL, BEYOND_INT64):
        if reason in inexact:
            return reason
    return None


@dataclass
class CompiledUpdate:
    node: ast.Update
    number: int
    probability: Expr | None  # folded; None means 1
    constant: Value | None  # the probability when it does not depend on the state
    vector: ex.Vectorized | None
    assignments: list[tuple[int, Expr, ex.Vectorized | None, ast.Assignment]]  # None: a constant


@dataclass
class CompiledCommand:
    index: int
    module: int
    number: int  # 1-based within its module, as PRISM counts in its errors
    action: str
    node: ast.Command
    fixed: dict[int, int]
    rest: ex.Vectorized | None
    never: bool
    updates: list[CompiledUpdate]
    table: bool = False


@dataclass
class _ChoiceSet:
    """Choices (or one module's command instances) over frontier rows, branches in CSR form."""

    rows: np.ndarray
    bstart: np.ndarray
    prob: np.ndarray
    num: np.ndarray | None
    den: np.ndarray | None
    delta: np.ndarray
    cmds: np.ndarray | None = None

    @property
    def bcount(self) -> np.ndarray:
        return np.diff(self.bstart)

    @staticmethod
    def empty(k: int, exact: bool) -> _ChoiceSet:
        z = np.zeros(0, dtype=np.int64)
        return _ChoiceSet(
            z,
            np.zeros(1, dtype=np.int64),
            np.zeros(0),
            z.copy() if exact else None,
            z.copy() if exact else None,
            np.zeros((0, k), dtype=np.int64),
            z.copy(),
        )


class _Window:
    """Which states :meth:`_Explorer._expand_window` expands beside a small frontier, as a
    sorted array of keys, and when. Where variables moved since the previous frontier, a tube
    along their way: the box of the frontier's values (one more on each side of the variables
    moving at a velocity that is not whole; a moving variable of at most :data:`SMALL_RANGE`
    values over the values frontiers took, one more each side, unless it goes round its range
    at a steady velocity) shifted by the frontier's velocity once per layer ahead, as many
    layers as fit; a counter seen going round its range (modulo 100) goes round it in the
    tube too. Counters moving together, or at different rates, lie on a line that a box of
    values holds only with the square of its length. Where nothing moved or there is
    no previous frontier, a box of the frontier's values widened both ways. From 2048 states,
    doubled while the layers it does pay for it, halved when they do not, and while the
    frontier meets a discarded window (see :meth:`discarded`)."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self.first = layout.low
        self.end = layout.low + layout.radix  # one past each variable's highest value
        self.size = min(2048, WINDOW_MAX)
        self.seen: tuple[np.ndarray, np.ndarray] | None = None  # the last frontier's spans
        self.avoid: np.ndarray | None = None  # the keys of the last discarded window
        self.restore = self.size  # the size once the frontier has left avoid
        self.candidates = np.zeros(0, dtype=np.int64)  # the window's keys, sorted
        self.local: np.ndarray | None = None  # for keys of several words: see _hold
        self.bounds = (self.first, self.end, np.zeros(0, dtype=np.int64))
        # the variables seen moving: one toggling may look still after an even number of layers
        self.moved = np.zeros(len(layout.radix), dtype=bool)
        self.taken = (self.end - 1, self.first)  # the lowest and highest values frontiers had
        # per layer, of the spans' ends, as last measured
        self.velocities: tuple[np.ndarray, np.ndarray] | None = None
        self.measured = np.ones(len(layout.radix))  # the layers the velocities have held
        self.wraps = np.zeros(len(layout.radix), dtype=bool)  # seen moving round its range
        # small variables going round their range at one velocity, measured twice: shifted,
        # as long as the frontier does not hold all their values
        self.steady = np.zeros(len(layout.radix), dtype=bool)
        self.overlap = float(TUBE_WORK)  # the last tube's points per distinct point

    def fits(self, frontier: np.ndarray, layers: int) -> bool:
        """Whether a window fits beside ``frontier``, ``layers`` layers after the frontier of
        the previous call (set it if so); notes the frontier's spans."""
        if self.avoid is not None and not members(self.avoid, frontier).any():
            self.avoid, self.size = None, max(self.size, self.restore)
        if self.size < WINDOW_MIN or len(frontier) * 16 > self.size:
            self.seen = None
            return False
        values = self.layout.decode(self.layout.words(frontier))
        low, high = values.min(axis=0), values.max(axis=0)
        seen, self.seen = self.seen, (low, high)
        if 2 * math.prod((high - low + 1).tolist()) > self.size:
            return False
        if seen is not None:
            self.moved |= (low != seen[0]) | (high != seen[1])
        self.taken = (np.minimum(self.taken[0], low), np.maximum(self.taken[1], high))
        if seen is None or not self.moved.any():
            return self._box(low, high)
        moved_low, moved_high = low - seen[0], high - seen[1]
        last = None if self.velocities is None else (self.velocities[0] + self.velocities[1]) / 2
        if last is not None:
            # the move modulo the range nearest the last velocity: a counter that wraps
            radix = self.end - self.first
            turns = np.rint((last * layers - moved_low) / radix).astype(np.int64)
            turns[~self.moved] = 0
            moved_low, moved_high = moved_low + turns * radix, moved_high + turns * radix
            self.wraps |= turns != 0
        v_low, v_high = moved_low / layers, moved_high / layers
        if self.velocities is None:
            self.measured = np.full(len(low), float(layers))
        else:
            self.steady = (
                self.wraps
                & (high - low + 1 < self.end - self.first)  # over all its values it only stays
                & (v_low == v_high)
                & (np.abs((v_low + v_high) / 2 - last) <= 1.0 / layers)
            )
            held = (v_low == self.velocities[0]) & (v_high == self.velocities[1])
            self.measured = np.where(held, self.measured + layers, layers)
        self.velocities = (v_low, v_high)
        return self._tube(low, high, v_low, v_high, 1.0 / self.measured)

    def _box(self, low: np.ndarray, high: np.ndarray) -> bool:
        """The frontier's box, the variables not at their ends widened both ways, the reach
        doubled while it fits."""
        ways = (low > self.first) | (high + 1 < self.end)
        lo, hi = low, high + 1
        reach = 1
        while True:
            wider_lo = np.where(ways, np.maximum(low - reach, self.first), low)
            wider_hi = np.where(ways, np.minimum(high + 1 + reach, self.end), high + 1)
            if math.prod((wider_hi - wider_lo).tolist()) > self.size:
                break
            grew = not (np.array_equal(wider_lo, lo) and np.array_equal(wider_hi, hi))
            lo, hi = wider_lo, wider_hi
            if not grew:
                break
            reach *= 2
        if np.array_equal(lo, low) and np.array_equal(hi, high + 1):
            return False  # every variable is at its ends
        values, _ = _box_points(lo[None], (hi - lo)[None])
        self._hold(values)
        return True

    def _tube(
        self,
        low: np.ndarray,
        high: np.ndarray,
        v_low: np.ndarray,
        v_high: np.ndarray,
        spread: np.ndarray,
    ) -> bool:
        """The frontier's box shifted by its velocity once per layer ahead: the keys of the
        first layers whose boxes together hold at most the window's size. A velocity that has
        held over n layers (the same in consecutive measurements) is known to 1/n a layer (the
        spans are integers): the boxes widen by ``spread`` on each side every layer, from one
        value where the velocity is not whole (a counter up one every tenth layer moves at some
        layers, not at others)."""
        moving = self.moved
        speed = np.maximum(np.abs(v_low), np.abs(v_high))
        radix = self.end - self.first
        # over the values taken, one more each side, unless steady
        small = moving & (radix <= SMALL_RANGE) & ~self.steady
        small_lo = np.maximum(self.taken[0] - 1, self.first)
        small_hi = np.minimum(self.taken[1] + 2, self.end)
        # a whole velocity moves the box by whole values; any other one by whole values
        # at some layers, not others (y up one every tenth layer): one more each side
        margin = np.where((v_low == np.rint(v_low)) & (v_high == np.rint(v_high)), 0, 1)
        full = np.zeros(len(low), dtype=bool)
        while True:
            shifted = np.flatnonzero(moving & ~small & ~full)
            if len(shifted) == 0:
                return self._box(low, high)
            # the variables that do not shift, over the values they take in every layer
            fixed_lo = np.where(full, self.first, np.where(small, small_lo, low))
            fixed_hi = np.where(full, self.end, np.where(small, small_hi, high + 1))
            fixed_lo[shifted], fixed_hi[shifted] = 0, 1
            fixed = math.prod((fixed_hi - fixed_lo).tolist())
            width = high[shifted] - low[shifted] + 1 + 2 * margin[shifted]
            opening = math.prod(width.tolist())  # the first box
            if opening * fixed > self.size:
                return False
            # about how many points each step adds to the shifted variables' boxes
            share = np.minimum(speed[shifted] / width, 1.0)
            added = max(1.0, opening * (1.0 - float(np.prod(1.0 - share))))
            # each layer the window does holds a new state: no more layers than its size
            ahead = max(1, int(min(1.25 * self.size / fixed / added, self.size)))
            # a variable that would cross its whole range (or wrap) within the layers ahead
            # ends the tube there: taken over its whole range where that fits
            crossing = moving & ~small & ~full & ~self.wraps & (speed * ahead > radix)
            if not crossing.any() or fixed * math.prod(radix[crossing].tolist()) > self.size:
                break
            full |= crossing
        fixed, _ = _box_points(fixed_lo[None], (fixed_hi - fixed_lo)[None])
        steps = np.arange(ahead + 1, dtype=np.float64)[:, None]
        slack = np.floor(steps * spread[shifted]) + margin[shifted]
        box_lo = np.floor(low[shifted] + steps * v_low[shifted] - slack).astype(np.int64)
        box_hi = np.ceil(high[shifted] + steps * v_high[shifted] + slack).astype(np.int64) + 1
        wraps = self.wraps[shifted]  # its boxes go round the range
        box_lo = np.where(wraps, box_lo, np.maximum(box_lo, self.first[shifted]))
        box_hi = np.minimum(box_hi, np.where(wraps, box_lo + radix[shifted], self.end[shifted]))
        widths = np.maximum(box_hi - box_lo, 0)
        # the boxes' points, first in doubles (a wide box's product may pass int64)
        total = np.cumsum(np.prod(widths.astype(np.float64), axis=1))
        work = min(TUBE_WORK, 1.25 * self.overlap) * self.size
        ahead = int(np.searchsorted(total, work, side="right")) - 1
        if ahead < 1:
            return False
        values, step = _box_points(box_lo[: ahead + 1], widths[: ahead + 1])
        if wraps.any():
            first, span = self.first[shifted][wraps], radix[shifted][wraps]
            values[:, wraps] = first + (values[:, wraps] - first) % span
        lo, hi = box_lo[: ahead + 1], box_hi[: ahead + 1]
        apart = ~wraps & (np.all(lo[1:] >= hi[:-1], axis=0) | np.all(hi[1:] <= lo[:-1], axis=0))
        if apart.any():  # a variable's spans one after another: no two boxes meet
            distinct, met = values, step
        else:
            distinct, where = unique_rows(values)
            met = np.full(len(distinct), ahead + 1, dtype=np.int64)  # the first step holding it
            np.minimum.at(met, where, step)
        self.overlap = len(values) / len(distinct)
        counts = np.cumsum(np.bincount(met, minlength=ahead + 1)) * len(fixed)
        taken = int(np.searchsorted(counts, self.size, side="right")) - 1
        if taken < 1 or counts[taken] == counts[0]:
            return False  # no room past the frontier's box, or nothing in range there
        distinct = distinct[met <= taken]
        tube = np.repeat(fixed, len(distinct), axis=0)
        tube[:, shifted] = np.tile(distinct, (len(fixed), 1))
        self._hold(tube)
        return True

    def _hold(self, values: np.ndarray) -> None:
        """Make these distinct states the window. Keys of several words are searched through
        one word over the window's bounds where that fits (numpy compares records slowly)."""
        self.local = None
        if self.layout.k > 1:
            lo, spans = values.min(axis=0), values.max(axis=0) - values.min(axis=0) + 1
            if math.prod(spans.tolist()) < WORD_LIMIT:
                stride = np.append(np.cumprod(spans[:0:-1])[::-1], 1).astype(np.int64)
                local = (values - lo) @ stride
                order = np.argsort(local)
                self.local, self.bounds = local[order], (lo, lo + spans, stride)
                self.candidates = self.layout.keys(self.layout.encode(values[order]))
                return
        self.candidates = np.sort(self.layout.keys(self.layout.encode(values)))

    def place(self) -> int:
        """The number of states in the window :meth:`fits` set."""
        return len(self.candidates)

    def keys(self, offsets: np.ndarray) -> np.ndarray:
        """The keys at these places in the window."""
        return self.candidates[offsets]

    def offsets(self, keys: np.ndarray) -> np.ndarray:
        """The keys' places in the window, -1 for those outside it."""
        if self.local is None:
            at = np.searchsorted(self.candidates, keys)
            return np.where(members(self.candidates, keys, at), at, -1)
        lo, hi, stride = self.bounds
        values = self.layout.decode(self.layout.words(keys))
        inside = np.all((values >= lo) & (values < hi), axis=1)
        local = np.where(inside, (values - lo) @ stride, -1)
        at = np.searchsorted(self.local, local)
        return np.where(inside & members(self.local, local, at), at, -1)

    def used(self, layers: int) -> None:
        if layers * LAYER_STATES >= 4 * self.size and self.avoid is None:
            self.size = min(2 * self.size, WINDOW_MAX)
        elif layers * LAYER_STATES < self.size:
            self.size //= 2

    def discarded(self) -> None:
        """Smaller windows, never larger, while the frontier meets the first of the discarded
        windows in a row (they may stop short of what discarded it); half its size once the
        frontier has left it (windows that keep failing fade out)."""
        if self.avoid is None:
            self.restore, self.avoid = self.size // 2, self.candidates
        self.size //= 2


def _box_points(lows: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every point of each box (row i: from ``lows[i]``, ``widths[i]`` wide), box by box, each
    in mixed-radix order (first variable most significant), and the box each point is of."""
    points = np.prod(widths, axis=1)
    total = np.cumsum(points)
    box = np.repeat(np.arange(len(widths), dtype=np.int64), points)
    rest = np.arange(int(total[-1]) if len(total) else 0, dtype=np.int64) - (total - points)[box]
    values = np.empty((len(rest), widths.shape[1]), dtype=np.int64)
    for v in range(widths.shape[1] - 1, -1, -1):
        width = widths[box, v]
        values[:, v] = lows[box, v] + rest % width
        rest //= width
    return values, box


class _Rows:
    """Some rows of a frontier's values, read a column at a time as the expressions over them
    need (a command reads a few of the variables: copying whole rows costs them all)."""

    def __init__(self, values: np.ndarray, rows: np.ndarray, bools: list[bool]) -> None:
        self.values = values
        self.rows = rows
        self.bools = bools
        self._raw: dict[int, np.ndarray] = {}
        self._typed: dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, index: int) -> np.ndarray:
        """A variable's values (int64, 0/1 for Booleans)."""
        col = self._raw.get(index)
        if col is None:
            col = self._raw[index] = self.values[self.rows, index]
        return col

    def typed(self, index: int) -> np.ndarray:
        """A variable's values as expressions see them (bool for Booleans)."""
        col = self._typed.get(index)
        if col is None:
            raw = self.column(index)
            col = self._typed[index] = raw.astype(bool) if self.bools[index] else raw
        return col

    def row(self, i: int) -> np.ndarray:
        return self.values[self.rows[i]]

    def select(self, keep: np.ndarray) -> _Rows:
        """The rows where keep is True, with the columns read so far."""
        kept = _Rows(self.values, self.rows[keep], self.bools)
        kept._raw = {i: col[keep] for i, col in self._raw.items()}
        return kept


class _ExactMemo:
    """The exact values of a state-dependent probability at the valuations met so far (the
    first _EXACT_MEMO_LIMIT of them), by the valuation packed into one key: a breadth-first
    search meets the same valuations layer after layer, and each costs an evaluation (by
    arrays of fractions, or by Fractions) only once."""

    def __init__(self, deps: list[int], layout: Layout) -> None:
        radix = [int(layout.radix[v]) for v in deps]
        self.packed = math.prod(radix) < WORD_LIMIT
        strides = [1] * len(deps)
        for i in range(len(deps) - 2, -1, -1):
            strides[i] = strides[i + 1] * radix[i + 1]
        self.lows = layout.low[deps]
        self.strides = np.array(strides, dtype=np.int64)
        self.keys = np.zeros(0, dtype=np.int64)
        self.num = np.zeros(0, dtype=np.int64)
        self.den = np.zeros(0, dtype=np.int64)

    def values(
        self,
        rows: np.ndarray,
        evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray] | None],
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The values at the distinct rows (sorted), those not met before evaluated."""
        if not self.packed:
            return evaluate(rows)
        keys = ((rows - self.lows) * self.strides).sum(axis=1)  # ascending, as the rows
        at = np.minimum(np.searchsorted(self.keys, keys), max(len(self.keys) - 1, 0))
        known = self.keys[at] == keys if len(self.keys) else np.zeros(len(keys), dtype=bool)
        num, den = self.num[at[known]], self.den[at[known]]
        if known.all():
            return num, den
        new = evaluate(rows[~known])
        if new is None:
            return None
        if len(self.keys) < _EXACT_MEMO_LIMIT:  # each insert copies the memo: bounded
            place = np.searchsorted(self.keys, keys[~known])
            self.keys = np.insert(self.keys, place, keys[~known])
            self.num = np.insert(self.num, place, new[0])
            self.den = np.insert(self.den, place, new[1])
        all_num = np.empty(len(keys), dtype=np.int64)
        all_den = np.empty(len(keys), dtype=np.int64)
        all_num[known], all_den[known] = num, den
        all_num[~known], all_den[~known] = new
        return all_num, all_den


@dataclass
class _Chunk:
    """Expanded states, as much as the MDP needs of them: per choice its state's key, action
    and branch count; per branch its target's key and probability (exact ones beside)."""

    keys: np.ndarray
    actions: np.ndarray
    counts: np.ndarray
    targets: np.ndarray
    prob: np.ndarray
    num: np.ndarray | None
    den: np.ndarray | None

    @staticmethod
    def of(
        keys: np.ndarray,
        words: np.ndarray,
        expanded: list[tuple[_ChoiceSet, int]],
        layout: Layout,
    ) -> list[_Chunk]:
        """The chunks of the choices expanded over the states of keys (their words beside),
        each choice's branches in the MDP's order: by target, repeated targets merged (their
        probabilities added in the order of the updates). Done here, a batch at a time, the
        assembly only places them; a chunk whose exact sums overflow has no exact values."""
        chunks = []
        for choices, action in expanded:
            counts = choices.bcount
            targets = layout.keys(words[np.repeat(choices.rows, counts)] + choices.delta)
            prob, num, den = choices.prob, choices.num, choices.den
            order = _branch_order(choices.bstart, counts, targets, layout.k)
            if order is not None:
                targets, prob = targets[order], prob[order]
                if num is not None and den is not None:
                    num, den = num[order], den[order]
                first = np.ones(len(targets), dtype=bool)
                first[1:] = targets[1:] != targets[:-1]  # structured keys too
                inner = choices.bstart[1:-1]
                first[inner[inner < len(first)]] = True
                if not first.all():
                    starts = np.flatnonzero(first)
                    targets = targets[starts]
                    prob = np.add.reduceat(prob, starts)
                    if num is not None and den is not None:
                        num, den = merge_exact(num, den, starts)
                    firsts = group_starts(first)
                    counts = firsts[choices.bstart[1:]] - firsts[choices.bstart[:-1]]
            chunks.append(
                _Chunk(
                    keys[choices.rows],
                    np.full(len(counts), action, dtype=np.int32),
                    counts,
                    targets,
                    prob,
                    num,
                    den,
                )
            )
        return chunks

    def select(self, keep: np.ndarray) -> _Chunk:
        """The choices where keep is True."""
        branch_keep = np.repeat(keep, self.counts)
        return _Chunk(
            self.keys[keep],
            self.actions[keep],
            self.counts[keep],
            self.targets[branch_keep],
            self.prob[branch_keep],
            None if self.num is None else self.num[branch_keep],
            None if self.den is None else self.den[branch_keep],
        )


def _concat(sets: list[_ChoiceSet], k: int, exact: bool) -> _ChoiceSet:
    sets = [s for s in sets if len(s.rows)]
    if not sets:
        return _ChoiceSet.empty(k, exact)
    if len(sets) == 1:
        return sets[0]
    offsets = np.cumsum([0] + [len(s.prob) for s in sets[:-1]])
    bstart = np.concatenate(
        [np.zeros(1, dtype=np.int64)]
        + [s.bstart[1:] + off for s, off in zip(sets, offsets, strict=True)]
    )
    return _ChoiceSet(
        rows=np.concatenate([s.rows for s in sets]),
        bstart=bstart,
        prob=np.concatenate([s.prob for s in sets]),
        num=np.concatenate([s.num for s in sets]) if exact else None,
        den=np.concatenate([s.den for s in sets]) if exact else None,
        delta=np.concatenate([s.delta for s in sets]),
        cmds=np.concatenate([s.cmds for s in sets])
        if all(s.cmds is not None for s in sets)
        else None,
    )


def _take(s: _ChoiceSet, order: np.ndarray, exact: bool) -> _ChoiceSet:
    """The choices of s in the given order (branches moved along)."""
    counts = s.bcount[order]
    total = int(counts.sum())
    starts = s.bstart[:-1][order]
    gather = np.repeat(starts - (np.cumsum(counts) - counts), counts) + np.arange(total)
    bstart = group_starts(counts)
    return _ChoiceSet(
        rows=s.rows[order],
        bstart=bstart,
        prob=s.prob[gather],
        num=s.num[gather] if exact else None,
        den=s.den[gather] if exact else None,
        delta=s.delta[gather],
        cmds=s.cmds[order] if s.cmds is not None else None,
    )


def _branch_order(
    bstart: np.ndarray, counts: np.ndarray, targets: np.ndarray, words: int
) -> np.ndarray | None:
    """The order of the branches that sorts each choice's by target, stably (a repeated
    target's branches stay in the order of their updates); None if every choice's targets
    already rise. The choices are sorted in groups of the same number of branches, each
    group as the rows of one matrix."""
    if len(targets) < 2:
        return None
    size = int(counts[0])
    if size == len(targets) // len(counts) and np.all(counts == size):  # a matrix of branches
        if size == 1:
            return None
        matrix = targets.reshape(-1, size)
        if words == 1 and np.all(matrix[:, 1:] > matrix[:, :-1]):
            return None
        by_target = np.argsort(matrix, axis=1, kind="stable")
        by_target += np.arange(0, len(targets), size, dtype=np.int64)[:, None]
        return by_target.ravel()
    if words == 1:
        falls = targets[1:] <= targets[:-1]
        inner = bstart[1:-1]
        falls[inner[(inner > 0) & (inner < len(targets))] - 1] = False
        if not falls.any():
            return None
        choice_of = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
        unsorted = np.zeros(len(counts), dtype=bool)
        unsorted[choice_of[1:][falls]] = True
    else:  # keys of several words compare as records: no <, so every choice is sorted
        unsorted = counts > 1
    order = np.arange(len(targets), dtype=np.int64)
    for size in unique(counts[unsorted]).tolist():
        group = np.flatnonzero(unsorted & (counts == size))
        at = bstart[group][:, None] + np.arange(size, dtype=np.int64)
        by_target = np.argsort(targets[at], axis=1, kind="stable")
        order[at] = np.take_along_axis(at, by_target, axis=1)
    return order


class _StateIndex:
    """Where keys are among the states' sorted keys: by a table over the keys' range where
    that is at most a few times the number of states (one gather, not a binary search per
    key), by searching otherwise."""

    def __init__(self, keys: np.ndarray) -> None:
        self.keys = keys
        self.table: np.ndarray | None = None
        self.low = 0
        if keys.dtype == np.int64 and len(keys):
            self.low = int(keys[0])
            span = int(keys[-1]) - self.low + 1
            if span <= 4 * len(keys) + 4096:
                dtype = np.int32 if len(keys) <= np.iinfo(np.int32).max else np.int64
                self.table = np.zeros(span, dtype=dtype)
                self.table[keys - self.low] = np.arange(len(keys), dtype=dtype)

    def of(self, found: np.ndarray) -> np.ndarray:
        """The states of keys that are among them."""
        if self.table is None:
            return np.searchsorted(self.keys, found)
        return self.table[found - self.low]


@dataclass
class _Table:
    """Flat commands (fixed values, constant updates) of one module and action, sorted by key."""

    vars: np.ndarray  # the variables the guards fix
    lows: np.ndarray
    strides: np.ndarray  # mixed radix over the fixed variables: one key per guard
    keys: np.ndarray
    cmd_index: np.ndarray
    upd_start: np.ndarray  # per command, its updates (CSR)
    prob: np.ndarray
    num: np.ndarray | None
    den: np.ndarray | None
    const_delta: np.ndarray  # per update, the words of the values it assigns
    assigned: np.ndarray  # per update, the variables it assigns
    bad: list[_Message | None]  # per command, the error to raise if it is ever enabled
    bad_any: np.ndarray


@dataclass
class _Index:
    """Commands of one module and action whose guards fix the same variables, sorted by the
    key of their fixed values (mixed radix over those variables): one sort of the frontier's
    keys gives each command the rows that have its values, and only those are evaluated."""

    vars: np.ndarray  # the fixed variables in the key: all, or as many as fit in a word
    lows: np.ndarray
    strides: np.ndarray
    keys: np.ndarray
    commands: list[CompiledCommand]
    beyond: list[list[tuple[int, int]]]  # per command, its fixed values not in the key


@dataclass
class _Group:
    """The commands of one module and action, arranged for matching against a frontier."""

    tables: list[_Table]
    indexes: list[_Index]


@dataclass
class Program:
    """A model ready for exploration: what the builder checked, typed, folded and compiled."""

    source: SourceText
    variables: list[StateVariable]
    variable_index: dict[str, int]
    module_names: list[str]
    commands: list[CompiledCommand]
    synchs: list[str]
    alphabets: list[set[str]]
    labels: dict[str, Expr]
    reward_items: RewardItems
    terminal: Expr | None = None
    """States not explored past (each given a self-loop): where the properties' outcome is
    settled (see :func:`ridegen.pctl.properties.settled_states`)."""


def explore(
    program: Program, max_states: int, warnings: list[str]
) -> tuple[MDP, Rewards, dict[str, LocatedError], int]:
    """The MDP of the reachable states, the reward arrays beside it, per reward structure
    with a negative reward the error to give if a property uses it (at the reward item), and
    how many states are terminal (see :attr:`Program.terminal`)."""
    explorer = _Explorer(program, max_states, warnings)
    mdp, rewards = explorer.run()
    return mdp, rewards, explorer.negative_rewards, explorer.terminal_states


def reward_arrays(program: Program, mdp: MDP) -> tuple[Rewards, dict[str, LocatedError]]:
    """The reward arrays of ``program``'s reward structures over ``mdp``, built elsewhere (by
    the flat reader) over the same variables, and the negative rewards' errors, as
    :func:`explore` gives them."""
    explorer = _Explorer(program, mdp.n_states, [])
    assert mdp.state_values is not None
    return explorer._rewards(mdp, mdp.state_values), explorer.negative_rewards


class _Explorer:
    def __init__(self, program: Program, max_states: int, warnings: list[str]) -> None:
        self.source = program.source
        self.variables = program.variables
        self.variable_index = program.variable_index
        self.module_names = program.module_names
        self.commands = program.commands
        self.synchs = program.synchs
        self.alphabets = program.alphabets
        self.labels = program.labels
        self.terminal = program.terminal
        self.terminal_states = 0  # how many states the terminal expression held in
        self.reward_items = program.reward_items
        self.max_states = max_states
        self.warnings = warnings
        self.negative_rewards: dict[str, LocatedError] = {}
        self.exact = True
        self.inexact: set[str] = set()
        """Why the probabilities are floats where they are (:data:`NOT_RATIONAL`,
        :data:`BEYOND_INT64`), for the messages that say so."""
        self.layout = Layout(program.variables)
        self._bools = [v.is_bool for v in program.variables]
        self._distributions: dict[int, tuple[_Message | None, list[Value]]] = {}
        self._normalised_totals: dict[int, float] = {}
        self._checked_distributions: dict[
            tuple[Value, ...], tuple[str | None, list[Value], float]
        ] = {}
        self._exact_memos: dict[int, _ExactMemo] = {}  # by id of a state-dependent update

    # exploration ----------------------------------------------------------------------------

    def _state_text(self, row: np.ndarray) -> str:
        return (
            "("
            + ",".join(f"{v.name}={v.show(x)}" for v, x in zip(self.variables, row, strict=True))
            + ")"
        )

    def _columns(self, values: np.ndarray) -> Callable[[str], np.ndarray]:
        cache: dict[str, np.ndarray] = {}

        def column(name: str) -> np.ndarray:
            if name not in cache:
                index = self.variable_index[name]
                col = values[:, index]
                cache[name] = col.astype(bool) if self.variables[index].is_bool else col
            return cache[name]

        return column

    def _evaluate(self, vector: ex.Vectorized, state: _Rows) -> np.ndarray:
        index = self.variable_index
        try:
            return vector(lambda name: state.typed(index[name]), len(state))
        except ex.EvaluationError as e:
            raise LocatedError.at(
                e.node, f"{e.message} in state {self._state_text(state.row(e.row))}"
            ) from None

    def run(self) -> tuple[MDP, Rewards]:
        layout = self.layout
        self.action_names = ["", *self.synchs]
        self._group_commands()
        init = np.array([[v.init for v in self.variables]], dtype=np.int64)
        keyset = KeySet()
        frontier = keyset.add_new(layout.keys(layout.encode(init)))
        init_key = frontier[:1]
        chunks: list[_Chunk] = []
        steps, enumerate_tried = 0, False
        product = math.prod(int(r) for r in layout.radix) if layout.k == 1 else None
        window = _Window(layout)
        layers = 1  # since the previous frontier
        while len(frontier):
            steps += 1  # a layer or a window: each costs numpy's fixed overhead once
            if (
                not enumerate_tried
                and product is not None
                and product <= min(ENUMERATE_LIMIT, self.max_states)
                and product <= max(8 * keyset.count, steps * LAYER_STATES)
            ):
                enumerate_tried = True
                rest = self._enumerate_rest(product, keyset, frontier)
                if rest is not None:
                    chunks.extend(rest)
                    del rest  # chunks holds them alone: _assemble frees them as it goes
                    break
            if window.fits(frontier, layers):
                advanced = self._expand_window(window, keyset, frontier, chunks)
                if advanced is not None:
                    frontier, layers = advanced
                    continue
            layers = 1
            discovered: list[np.ndarray] = []
            for start in range(0, len(frontier), _BATCH):
                keys = frontier[start : start + _BATCH]
                words = layout.words(keys)
                batch = _Chunk.of(keys, words, self._expand_batch(layout.decode(words)), layout)
                chunks.extend(batch)
                targets = np.concatenate([c.targets for c in batch]) if batch else keys[:0]
                discovered.append(keyset.add_new(targets))
                if keyset.count > self.max_states:
                    raise self._too_many_states()
            frontier = np.concatenate(discovered) if discovered else frontier[:0]
        return self._assemble(keyset.all(), init_key, chunks)

    def _enumerate_rest(
        self, product: int, keyset: KeySet, frontier: np.ndarray
    ) -> list[_Chunk] | None:
        """Expand every state of the product space not expanded yet, keep the reachable ones.

        A deep model (a counter stepping by one: consensus, a long road) has thousands of
        small frontiers, and each costs numpy's fixed overhead of about :data:`LAYER_STATES`
        state expansions; once that adds up to the size of the whole product space, expanding
        all of it at once is cheaper. Expanding a state depends only on its values, so the
        states reachable from the frontier through these expansions, with their choices, are
        exactly what breadth-first search would find. Anything the search might not have met
        -- an error or a warning in an unreachable state, exact arithmetic given up there --
        discards the attempt (None), and the search goes on as if it had not been made.
        """
        layout = self.layout
        unexpanded = np.ones(product, dtype=bool)
        unexpanded[keyset.all()] = False
        unexpanded[frontier] = True
        todo = np.flatnonzero(unexpanded)
        warnings, exact, inexact = len(self.warnings), self.exact, set(self.inexact)
        pieces: list[_Chunk] = []
        failed = False
        try:
            for start in range(0, len(todo), _BATCH):
                keys = todo[start : start + _BATCH]
                words = layout.words(keys)
                pieces.extend(
                    _Chunk.of(keys, words, self._expand_batch(layout.decode(words)), layout)
                )
        except Exception:  # whatever went wrong, the search meets it only if it is reachable
            failed = True
        if failed or len(self.warnings) != warnings or self.exact != exact:
            del self.warnings[warnings:]
            self.exact, self.inexact = exact, inexact
            return None
        # The graph of the expanded branches, and a node (product) leading to the frontier;
        # int32 indices where they fit, as scipy would make them.
        edges = sum(len(p.targets) for p in pieces) + len(frontier)
        index = np.int32 if product < np.iinfo(np.int32).max else np.int64
        sources = np.empty(edges, dtype=index)
        targets = np.empty(edges, dtype=index)
        at = 0
        for p in pieces:
            end = at + len(p.targets)
            sources[at:end] = np.repeat(p.keys, p.counts)
            targets[at:end] = p.targets
            at = end
        sources[at:] = product
        targets[at:] = frontier
        graph = sp.csr_array(
            (np.ones(edges, dtype=bool), (sources, targets)), shape=(product + 1, product + 1)
        )
        del sources, targets
        order = breadth_first_order(graph, product, directed=True, return_predecessors=False)
        del graph
        reached = np.zeros(product + 1, dtype=bool)
        reached[order] = True
        keyset.add_new(np.flatnonzero(reached[:product]))
        if keyset.count > self.max_states:
            raise self._too_many_states()
        kept: list[_Chunk] = []
        for piece in pieces:
            keep = reached[piece.keys]
            kept.append(piece if np.all(keep) else piece.select(keep))
        return kept

    def _expand_window(
        self, window: _Window, keyset: KeySet, frontier: np.ndarray, chunks: list[_Chunk]
    ) -> tuple[np.ndarray, int] | None:
        """Breadth-first layers from a small frontier at once, through a window of states.

        A deep model whose product space is too large to expand whole (a counter to 10^12)
        has one small layer after another, each costing numpy's fixed overhead. Every state
        of the window (a tube or a box of values beside the frontier, see :class:`_Window`) is
        expanded; as long as the layers stay inside the window, they are what breadth-first
        search would find, layer by layer: its distances in the window's graph. The layers
        are taken up to the first that reaches a state outside the window, with the state
        limit checked after each as the search does. As in :meth:`_enumerate_rest`, an error,
        a warning or exact arithmetic given up anywhere in the window discards it (None), and
        the search expands the layer.
        Returns the next frontier and the number of layers done.
        """
        layout = self.layout
        size = window.place()
        keys = window.keys(np.arange(size, dtype=np.int64))
        known = keyset.contains(keys)
        frontier_at = window.offsets(frontier)
        known[frontier_at] = False
        keys = keys[~known]  # the frontier and the states not discovered yet
        warnings, exact, inexact = len(self.warnings), self.exact, set(self.inexact)
        pieces: list[_Chunk] = []
        failed = False
        try:
            words = layout.words(keys)
            pieces = _Chunk.of(keys, words, self._expand_batch(layout.decode(words)), layout)
        except Exception:  # whatever went wrong, the search meets it only if it is reachable
            failed = True
        if failed or len(self.warnings) != warnings or self.exact != exact:
            del self.warnings[warnings:]
            self.exact, self.inexact = exact, inexact
            window.discarded()
            return None
        sources = window.offsets(
            np.concatenate([np.repeat(p.keys, p.counts) for p in pieces]) if pieces else keys[:0]
        )
        targets = np.concatenate([p.targets for p in pieces]) if pieces else keys[:0]
        target_at = window.offsets(targets)
        inside = target_at >= 0
        new = np.zeros(len(targets), dtype=bool)
        new[inside] = ~known[target_at[inside]]
        new[inside] &= np.isin(target_at[inside], frontier_at, invert=True)
        outside = ~inside
        new[outside] = ~keyset.contains(targets[outside])
        step = new & inside
        graph = sp.csr_array(
            (
                np.ones(int(step.sum()) + len(frontier), dtype=np.int8),
                (
                    np.concatenate([sources[step], np.full(len(frontier), size)]),
                    np.concatenate([target_at[step], frontier_at]),
                ),
            ),
            shape=(size + 1, size + 1),
        )
        distance = dijkstra(graph, directed=True, indices=size, unweighted=True)[:size] - 1
        exits = new & outside
        # The search expands layer after layer of the window; the layer that first reaches
        # past it is the last one done here.
        last = distance[sources[exits]].min(initial=np.inf)
        reached = np.isfinite(distance)
        if np.isfinite(last):
            done = int(last) + 1
            expanded = reached & (distance <= last)
        else:
            done = int(distance[reached].max()) + 1
            expanded = reached
        found = reached & (distance >= 1) & (distance <= done)
        layer_sizes = np.bincount(distance[found].astype(np.int64), minlength=done + 1)[1:]
        out = unique(targets[exits & expanded[sources]])
        counts = keyset.count + np.cumsum(layer_sizes)
        counts[-1] += len(out)
        if counts[-1] > self.max_states:  # the search stops at the layer that passes the limit
            raise self._too_many_states()
        for piece in pieces:
            keep = expanded[window.offsets(piece.keys)]
            if np.any(keep):
                chunks.append(piece if np.all(keep) else piece.select(keep))
        keyset.add_new(window.keys(np.flatnonzero(found)))
        keyset.add_new(out)
        next_frontier = np.concatenate(
            [window.keys(np.flatnonzero(found & (distance == done))), out]
        )
        window.used(done)
        return np.sort(next_frontier), done

    def _too_many_states(self) -> RidegenError:
        return RidegenError(
            f"the model has more than {self.max_states:,} reachable states",
            file=self.source.name,
            hint="raise the limit with --max-states, or use smaller constants",
        )

    def _group_commands(self) -> None:
        """Per module and action: tables for the flat commands, indexes for the others."""
        self.groups: dict[tuple[int, str], _Group] = {}
        for m in range(len(self.module_names)):
            for action in ["", *sorted(self.alphabets[m], key=self.synchs.index)]:
                cmds = [
                    c for c in self.commands if c.module == m and c.action == action and not c.never
                ]
                tables: dict[tuple[int, ...], list[CompiledCommand]] = {}
                others: dict[tuple[int, ...], list[CompiledCommand]] = {}
                for c in cmds:
                    fixed = tuple(sorted(c.fixed))
                    if c.table and self._table_fits(fixed):
                        tables.setdefault(fixed, []).append(c)
                    else:
                        others.setdefault(fixed, []).append(c)
                self.groups[(m, action)] = _Group(
                    tables=[self._make_table(fv, tcs) for fv, tcs in tables.items()],
                    indexes=[self._make_index(fv, ocs) for fv, ocs in others.items()],
                )

    def _make_index(self, fixed_vars: tuple[int, ...], cmds: list[CompiledCommand]) -> _Index:
        layout = self.layout
        key_vars: list[int] = []
        product = 1
        for v in fixed_vars:
            if product * int(layout.radix[v]) >= WORD_LIMIT:
                break
            key_vars.append(v)
            product *= int(layout.radix[v])
        strides = [1] * len(key_vars)
        for i in range(len(key_vars) - 2, -1, -1):
            strides[i] = strides[i + 1] * int(layout.radix[key_vars[i + 1]])
        keys = [
            sum(
                (c.fixed[v] - int(layout.low[v])) * x
                for v, x in zip(key_vars, strides, strict=True)
            )
            for c in cmds
        ]
        order = sorted(range(len(cmds)), key=keys.__getitem__)
        return _Index(
            vars=np.array(key_vars, dtype=np.int64),
            lows=layout.low[key_vars],
            strides=np.array(strides, dtype=np.int64),
            keys=np.array([keys[i] for i in order], dtype=np.int64),
            commands=[cmds[i] for i in order],
            beyond=[[(v, x) for v, x in cmds[i].fixed.items() if v not in key_vars] for i in order],
        )

    def _table_fits(self, fixed_vars: tuple[int, ...]) -> bool:
        product = 1
        for v in fixed_vars:
            product *= self.variables[v].high - self.variables[v].low + 1
        return product < WORD_LIMIT

    # flat commands: one join against the frontier --------------------------------------------

    def _make_table(self, fixed_vars: tuple[int, ...], cmds: list[CompiledCommand]) -> _Table:
        layout = self.layout
        k = layout.k
        lows = [v.low for v in self.variables]
        radix = [v.high - v.low + 1 for v in self.variables]
        word = [int(w) for w in layout.word]
        stride = [int(x) for x in layout.stride]
        strides = [1] * len(fixed_vars)
        for i in range(len(fixed_vars) - 2, -1, -1):
            strides[i] = strides[i + 1] * radix[fixed_vars[i + 1]]
        keys = np.array(
            [
                sum((c.fixed[v] - lows[v]) * s for v, s in zip(fixed_vars, strides, strict=True))
                for c in cmds
            ],
            dtype=np.int64,
        )
        order = np.argsort(keys, kind="stable")
        cmds = [cmds[i] for i in order]
        upd_start = [0]
        prob: list[float] = []
        exact: list[Fraction] = []
        const_delta: list[list[int]] = []
        assigned_rows: list[int] = []
        assigned_vars: list[int] = []
        bad: list[_Message | None] = []
        for c in cmds:
            problem, probabilities = self._distribution(c)
            for u, p in zip(c.updates, probabilities, strict=True):
                if p == 0:
                    continue
                delta = [0] * k
                for index, value_expr, _, a in u.assignments:
                    var = self.variables[index]
                    value = int(value_expr.value)
                    if problem is None and not var.low <= value <= var.high:
                        problem = self._range_message(var, value, a)
                    delta[word[index]] += (value - lows[index]) * stride[index]
                    assigned_rows.append(len(prob))
                    assigned_vars.append(index)
                prob.append(float(p))
                if not ex.is_exact(p):
                    self._drop_exact(NOT_RATIONAL)
                elif self.exact:
                    exact.append(Fraction(p))
                const_delta.append(delta)
            upd_start.append(len(prob))
            bad.append(problem)
        fractions = fraction_arrays(exact) if self.exact else None
        if fractions is None and self.exact:
            self._drop_exact(BEYOND_INT64)
        assigned = np.zeros((len(prob), len(self.variables)), dtype=bool)
        assigned[assigned_rows, assigned_vars] = True
        return _Table(
            vars=np.array(fixed_vars, dtype=np.int64),
            lows=layout.low[list(fixed_vars)],
            strides=np.array(strides, dtype=np.int64),
            keys=keys[order],
            cmd_index=np.array([c.index for c in cmds], dtype=np.int64),
            upd_start=np.array(upd_start, dtype=np.int64),
            prob=np.array(prob, dtype=np.float64),
            num=fractions[0] if fractions else None,
            den=fractions[1] if fractions else None,
            const_delta=np.array(const_delta, dtype=np.int64).reshape(-1, k),
            assigned=assigned,
            bad=bad,
            bad_any=np.array([b is not None for b in bad], dtype=bool),
        )

    def _constant_distribution(self, c: CompiledCommand) -> tuple[_Message | None, list[Value]]:
        """The constant probabilities of a command, checked (and normalised) once."""
        probabilities: list[Value] = [u.constant for u in c.updates]
        key = tuple(probabilities)
        known = self._checked_distributions.get(key)
        if known is None:
            known = self._checked_distributions[key] = _check_constant_distribution(probabilities)
        problem, normalised, total = known
        if problem == "invalid":
            u = next(u for u in c.updates if not math.isfinite(float(u.constant)))
            message = _Message(
                f"the probability of update {u.number} in {self._where(c)} is {u.constant}", u.node
            )
            return message, probabilities
        if problem == "negative":
            u = next(u for u, p in zip(c.updates, probabilities, strict=True) if p < 0)
            return self._negative_message(c, u, float(u.constant)), probabilities
        if problem == "sum":
            return self._sum_message(c, total), probabilities
        if normalised is not probabilities and problem == "normalised":
            self._normalised_totals[c.index] = total
        return None, normalised

    def _match_table(self, table: _Table, values: np.ndarray) -> _ChoiceSet | None:
        fk = ((values[:, table.vars] - table.lows) * table.strides).sum(axis=1)
        lo = np.searchsorted(table.keys, fk, "left")
        hi = np.searchsorted(table.keys, fk, "right")
        counts = hi - lo
        total = int(counts.sum())
        if total == 0:
            return None
        rows = np.repeat(np.arange(len(values), dtype=np.int64), counts)
        entries = lo[rows] + (np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts))
        if np.any(table.bad_any[entries]):
            at = int(np.argmax(table.bad_any[entries]))
            message = table.bad[int(entries[at])]
            raise self._in_state(message, values[rows[at]])
        upd_start = table.upd_start
        n_upd = upd_start[entries + 1] - upd_start[entries]
        keep = n_upd > 0
        rows, entries, n_upd = rows[keep], entries[keep], n_upd[keep]
        branches = int(n_upd.sum())
        inst = np.repeat(np.arange(len(rows), dtype=np.int64), n_upd)
        upd = upd_start[entries][inst] + (
            np.arange(branches) - np.repeat(np.cumsum(n_upd) - n_upd, n_upd)
        )
        brow = rows[inst]
        layout = self.layout
        # The old values of the variables the updates assign, a column at a time: the
        # commands' few variables, not whole rows of the state.
        delta = table.const_delta[upd]
        for v in np.flatnonzero(table.assigned.any(axis=0)).tolist():
            old = (values[brow, v] - layout.low[v]) * layout.stride[v]
            delta[:, layout.word[v]] -= np.where(table.assigned[upd, v], old, 0)
        bstart = group_starts(n_upd)
        return _ChoiceSet(
            rows=rows,
            bstart=bstart,
            prob=table.prob[upd],
            num=table.num[upd] if self.exact else None,
            den=table.den[upd] if self.exact else None,
            delta=delta,
            cmds=table.cmd_index[entries],
        )

    # general commands: evaluated over the rows their fixed values select ------------------------

    def _instances(self, m: int, action: str, values: np.ndarray) -> _ChoiceSet:
        group = self.groups[(m, action)]
        k = self.layout.k
        sets: list[_ChoiceSet] = []
        for table in group.tables:
            matched = self._match_table(table, values)
            if matched is not None:
                sets.append(matched)
        all_rows = np.arange(len(values), dtype=np.int64)
        matched: list[tuple[CompiledCommand, np.ndarray, list[tuple[int, int]]]] = []
        for index in group.indexes:
            if len(index.vars) == 0:
                matched.extend(
                    (c, all_rows, b) for c, b in zip(index.commands, index.beyond, strict=True)
                )
                continue
            if len(index.vars) == 1:
                keys = values[:, int(index.vars[0])] - index.lows[0]
            else:
                keys = ((values[:, index.vars] - index.lows) * index.strides).sum(axis=1)
            order = np.argsort(keys, kind="stable")
            ordered = keys[order]
            lo = np.searchsorted(ordered, index.keys, "left")
            hi = np.searchsorted(ordered, index.keys, "right")
            for j in np.flatnonzero(hi > lo):
                matched.append((index.commands[j], order[lo[j] : hi[j]], index.beyond[j]))
        # In the model's order: of two errors in one frontier, the first command's is raised.
        matched.sort(key=lambda item: item[0].index)
        for c, rows, beyond in matched:
            found = self._command_instances(c, rows, values, beyond)
            if found is not None:
                sets.append(found)
        result = _concat(sets, k, self.exact)
        if len(sets) > 1:
            assert result.cmds is not None
            result = _take(result, np.lexsort((result.cmds, result.rows)), self.exact)
        return result

    def _command_instances(
        self,
        c: CompiledCommand,
        rows: np.ndarray,
        values: np.ndarray,
        beyond: list[tuple[int, int]],
    ) -> _ChoiceSet | None:
        """The command's instances in those of the rows (which have its fixed values in the
        key of its index) that satisfy the rest of its guard."""
        state = _Rows(values, rows, self._bools)
        if beyond:
            enabled = np.ones(len(rows), dtype=bool)
            for index, value in beyond:
                enabled &= state.column(index) == value
            if not enabled.all():
                state = state.select(enabled)
        if c.rest is not None and len(state):
            enabled = np.broadcast_to(self._evaluate(c.rest, state), (len(state),))
            if not enabled.all():
                state = state.select(enabled)
        n = len(state)
        if n == 0:
            return None
        num = den = None
        if all(u.vector is None for u in c.updates):
            problem, probabilities = self._distribution(c)
            if problem is not None:
                raise self._in_state(problem, state.row(0))
            prob = np.tile(np.array([float(p) for p in probabilities], dtype=np.float64), (n, 1))
            if self.exact:
                arrays = None
                if not all(ex.is_exact(p) for p in probabilities):
                    self._drop_exact(NOT_RATIONAL)
                elif (arrays := fraction_arrays([Fraction(p) for p in probabilities])) is None:
                    self._drop_exact(BEYOND_INT64)
                else:
                    num, den = np.tile(arrays[0], (n, 1)), np.tile(arrays[1], (n, 1))
        else:
            prob, num, den = self._state_dependent_distribution(c, state)
        keep = prob > 0
        updates = len(c.updates)
        delta = np.zeros((n, updates, self.layout.k), dtype=np.int64)
        for i, u in enumerate(c.updates):
            self._update_delta(u, state, keep[:, i], delta[:, i])
        exact = self.exact and num is not None
        if keep.all():  # every update in every row: the branches are the rows' in order
            bstart = np.arange(0, n * updates + 1, updates, dtype=np.int64)
            prob, delta = prob.ravel(), delta.reshape(n * updates, -1)
            if exact:
                num, den = num.ravel(), den.ravel()
        else:
            bstart = group_starts(keep.sum(axis=1))
            prob, delta = prob[keep], delta[keep]
            if exact:
                num, den = num[keep], den[keep]
        return _ChoiceSet(
            rows=state.rows,
            bstart=bstart,
            prob=prob,
            num=num if exact else None,
            den=den if exact else None,
            delta=delta,
            cmds=np.full(n, c.index, dtype=np.int64),
        )

    def _distribution(self, c: CompiledCommand) -> tuple[_Message | None, list[Value]]:
        cached = self._distributions.get(c.index)
        if cached is None:
            cached = self._distributions[c.index] = self._constant_distribution(c)
        total = self._normalised_totals.get(c.index)
        if total is not None:  # warned at every use: a discarded expansion drops its warnings
            self._normalised(c, total)
        return cached

    def _update_delta(
        self, u: CompiledUpdate, state: _Rows, used: np.ndarray, delta: np.ndarray
    ) -> None:
        """How each state's words change under an update, added to delta (n x words; zeros),
        range-checked where the update is used."""
        layout = self.layout
        n = len(state)
        for index, value, vector, a in u.assignments:
            var = self.variables[index]
            if vector is None:
                new = np.full(n, int(value.value), dtype=np.int64)
            else:
                new = np.broadcast_to(self._evaluate(vector, state), (n,)).astype(np.int64)
            outside = ((new < var.low) | (new > var.high)) & used
            if np.any(outside):
                at = int(np.argmax(outside))
                message = self._range_message(var, int(new[at]), a)
                raise self._in_state(message, state.row(at))
            delta[:, layout.word[index]] += (new - state.column(index)) * layout.stride[index]

    def _state_dependent_distribution(
        self, c: CompiledCommand, state: _Rows
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        prob = np.stack([self._update_probability(u, state) for u in c.updates], axis=1)  # n x U
        self._check_distribution(c, prob, state)
        total = prob.sum(axis=1)
        num = den = None
        if self.exact:
            nums: list[np.ndarray] = []
            dens: list[np.ndarray] = []
            for u in c.updates:
                pair = self._exact_probability(u, state)
                if pair is None:
                    self.exact = False
                    break
                nums.append(pair[0])
                dens.append(pair[1])
        if self.exact:
            num, den, off = self._normalise_exact(c, np.stack(nums, axis=1), np.stack(dens, axis=1))
            if np.any(off):
                self._normalised(c, float(total[np.argmax(off)]))
                prob[off] = num[off] / den[off]
            return prob, num, den
        off = np.abs(total - 1) > 1e-12
        if np.any(off):
            if np.any(np.abs(total - 1) > 1e-9):
                self._normalised(c, float(total[np.argmax(off)]))
            prob[off] = prob[off] / total[off, None]
        return prob, None, None

    def _update_probability(self, u: CompiledUpdate, state: _Rows) -> np.ndarray:
        n = len(state)
        if u.vector is None:
            return np.full(n, float(u.constant), dtype=np.float64)
        return np.broadcast_to(self._evaluate(u.vector, state), (n,)).astype(np.float64)

    def _exact_probability(
        self, u: CompiledUpdate, state: _Rows
    ) -> tuple[np.ndarray, np.ndarray] | None:
        n = len(state)
        if u.vector is None:
            value = u.constant
            if not ex.is_exact(value):
                self.inexact.add(NOT_RATIONAL)
                return None
            fraction = Fraction(value)
            if fraction < 0:
                return None
            if fraction.denominator >= WORD_LIMIT or fraction.numerator >= WORD_LIMIT:
                self.inexact.add(BEYOND_INT64)
                return None
            return (
                np.full(n, fraction.numerator, dtype=np.int64),
                np.full(n, fraction.denominator, dtype=np.int64),
            )
        # State-dependent: exact values for each distinct valuation of the variables it reads.
        deps = [self.variable_index[name] for name in u.vector.variables]
        if deps:
            distinct, inverse = unique_rows(np.stack([state.column(i) for i in deps], axis=1))
        else:
            distinct, inverse = np.zeros((1, 0), dtype=np.int64), np.zeros(n, dtype=np.int64)
        if len(distinct) > _EXACT_MEMO_LIMIT:  # too many to remember or evaluate one by one
            arrays = self._rational_values(u, deps, distinct)
        else:
            memo = self._exact_memos.get(id(u))
            if memo is None:
                memo = self._exact_memos[id(u)] = _ExactMemo(deps, self.layout)
            arrays = memo.values(distinct, lambda rows: self._exact_values(u, deps, rows))
        if arrays is None:
            return None
        return arrays[0][inverse], arrays[1][inverse]

    def _rational_values(
        self, u: CompiledUpdate, deps: list[int], rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The values _exact_values gives, by array arithmetic on fractions (None where that
        cannot tell, or a value is negative)."""
        assert u.probability is not None
        where = {self.variables[i].name: j for j, i in enumerate(deps)}

        def column(name: str) -> np.ndarray:
            values = rows[:, where[name]]
            return values.astype(bool) if self._bools[self.variable_index[name]] else values

        arrays = rational_arrays(u.probability, column, len(rows))
        if arrays is None or np.any(arrays[0] < 0):
            return None
        return arrays

    def _exact_values(
        self, u: CompiledUpdate, deps: list[int], rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """A probability's exact values (int64, non-negative) at valuations of the variables it
        reads; None if one is not exact, or does not fit."""
        arrays = self._rational_values(u, deps, rows)
        if arrays is not None:
            return arrays
        fractions: list[Fraction] = []
        for row in rows:
            env = {self.variables[i].name: row[j] for j, i in enumerate(deps)}

            def lookup(node: ast.Ident, env: dict[str, Any] = env) -> Value:
                value = env[node.name]
                var = self.variables[self.variable_index[node.name]]
                return bool(value) if var.is_bool else int(value)

            try:
                value = ex.evaluate(u.probability, lookup)
            except LocatedError:
                return None
            if not ex.is_exact(value):
                self.inexact.add(NOT_RATIONAL)
                return None
            fractions.append(Fraction(value))
        arrays = fraction_arrays(fractions)
        if arrays is None:
            self.inexact.add(BEYOND_INT64)
        if arrays is None or np.any(arrays[0] < 0):
            return None
        return arrays

    def _check_distribution(self, c: CompiledCommand, prob: np.ndarray, state: _Rows) -> None:
        bad = ~np.isfinite(prob)
        if np.any(bad):
            row, col = np.argwhere(bad)[0]
            u = c.updates[col]
            raise LocatedError.at(
                u.node,
                f"the probability of update {u.number} of command {c.number} of module "
                f"{self.module_names[c.module]} is {prob[row, col]} "
                f"in state {self._state_text(state.row(row))}",
            )
        negative = prob < 0
        if np.any(negative):
            row, col = np.argwhere(negative)[0]
            message = self._negative_message(c, c.updates[col], float(prob[row, col]))
            raise self._in_state(message, state.row(row))
        total = prob.sum(axis=1)
        off = np.abs(total - 1) > SUM_TOLERANCE
        if np.any(off):
            row = int(np.argmax(off))
            message = self._sum_message(c, float(total[row]))
            raise self._in_state(message, state.row(row))

    def _normalise_exact(
        self, c: CompiledCommand, num: np.ndarray, den: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact sums of each row's probabilities; rows not summing to one are normalised."""
        n, u = num.shape
        off = np.zeros(n, dtype=bool)
        if u == 1:
            off = num[:, 0] != den[:, 0]
            num = num.copy()
            den = den.copy()
            num[off, 0] = 1
            den[off, 0] = 1
            return num, den, off
        # Most rows sum to one, as int64 over a common multiple of their denominators where
        # that cannot overflow; the others (and any in doubt) by Fractions, once per distinct row.
        common = den[:, 0].copy()
        size = den[:, 0].astype(np.float64)
        for j in range(1, u):
            g = np.gcd(common, den[:, j])
            size = size / g * den[:, j]
            common = common // g * den[:, j]
        safe = size * (2 * u) < _SUM_LIMIT
        common[~safe] = 1
        total = (num * (common[:, None] // np.where(safe[:, None], den, 1))).sum(axis=1)
        doubt = np.flatnonzero(~safe | (total != common))
        if len(doubt) == 0:
            return num, den, off
        distinct, inverse = unique_rows(np.concatenate([num[doubt], den[doubt]], axis=1))
        fixed_num = distinct[:, :u].copy()
        fixed_den = distinct[:, u:].copy()
        bad_rows = np.zeros(len(distinct), dtype=bool)
        for i, row in enumerate(distinct):
            fractions = [Fraction(int(a), int(b)) for a, b in zip(row[:u], row[u:], strict=True)]
            total_exact = sum(fractions, Fraction(0))
            if total_exact != 1:
                bad_rows[i] = True
                scaled = [f / total_exact for f in fractions]
                arrays = fraction_arrays(scaled)
                if arrays is None:
                    self._drop_exact(BEYOND_INT64)
                    return num, den, off
                fixed_num[i], fixed_den[i] = arrays
        if np.any(bad_rows):
            off[doubt] = bad_rows[inverse]
            num = num.copy()
            den = den.copy()
            num[doubt] = fixed_num[inverse]
            den[doubt] = fixed_den[inverse]
        return num, den, off

    # messages ---------------------------------------------------------------------------------

    def _in_state(self, message: _Message, row: np.ndarray) -> LocatedError:
        state = self._state_text(row)
        if message.for_some_states:
            return LocatedError(f"{message} (first found in state {state})", *message.position)
        return LocatedError(f"{message} in state {state}", *message.position)

    def _where(self, c: CompiledCommand) -> str:
        return f'command {c.number} of module "{self.module_names[c.module]}"'

    def _sum_message(self, c: CompiledCommand, total: float) -> _Message:
        more = "more" if total > 1 else "less"
        return _Message(
            f"Probabilities in {self._where(c)} sum to {more} than one (e.g. {total!r}) for some "
            "states. Perhaps some of the updates give out-of-range values. One possible solution "
            "is to strengthen the guard",
            c.node,
            for_some_states=True,
        )

    def _negative_message(self, c: CompiledCommand, u: CompiledUpdate, p: float) -> _Message:
        return _Message(
            f"the probability {p!r} of update {u.number} in {self._where(c)} is negative", u.node
        )

    def _drop_exact(self, reason: str) -> None:
        self.exact = False
        self.inexact.add(reason)

    def _range_message(self, var: StateVariable, value: int, a: ast.Assignment) -> _Message:
        return _Message(
            f"value {value} of {var.name}' is outside {var.name}'s range [{var.low}..{var.high}]", a
        )

    def _normalised(self, c: CompiledCommand, total: float) -> None:
        message = (
            f"probabilities in {self._where(c)} (line {c.node.line}) sum to {total!r}, "
            "not exactly 1, in some states; normalised, so the results are those of the "
            "normalised model (PRISM and Storm compute with the probabilities as written)"
        )
        if message not in self.warnings:
            self.warnings.append(message)

    # one frontier batch -----------------------------------------------------------------------

    def _expand_batch(self, values: np.ndarray) -> list[tuple[_ChoiceSet, int]]:
        """The choices in the states of values: unlabelled ones module by module, then each
        action's, with the action's number (0 for none). None in terminal states."""
        kept: np.ndarray | None = None
        if self.terminal is not None:
            settled = self._label_array(self.terminal, self._columns(values), values)
            if settled.any():
                kept = np.flatnonzero(~settled)
                values = values[kept]
        sets: list[_ChoiceSet] = []
        actions: list[int] = []
        for m in range(len(self.module_names)):
            found = self._instances(m, "", values)
            if len(found.rows):
                sets.append(found)
                actions.append(0)
        for a, action in enumerate(self.synchs, start=1):
            combined: _ChoiceSet | None = None
            for m in range(len(self.module_names)):
                if action not in self.alphabets[m]:
                    continue
                if combined is None:
                    found = self._instances(m, action, values)
                else:
                    found = self._instances_where(m, action, values, combined.rows)
                combined = found if combined is None else self._product(combined, found)
                if len(combined.rows) == 0:
                    break
            if combined is not None and len(combined.rows):
                sets.append(combined)
                actions.append(a)
        if not self.exact:
            for s in sets:
                s.num = s.den = None
        if kept is not None:
            for s in sets:
                s.rows = kept[s.rows]
        # Action by action, each in row order; not merged and sorted by row here: the stable
        # sort by state in _assemble puts each state's choices in PRISM's order.
        return list(zip(sets, actions, strict=True))

    def _instances_where(
        self, m: int, action: str, values: np.ndarray, rows: np.ndarray
    ) -> _ChoiceSet:
        """A module's instances of a synchronised action in the rows (ascending, repeated)
        where the modules before it have some: as Storm does, a state where one module has
        none is not looked at further, so the later modules' commands are not evaluated
        there (nor their errors raised)."""
        first = np.ones(len(rows), dtype=bool)
        np.not_equal(rows[1:], rows[:-1], out=first[1:])
        active = rows[first]
        if len(active) == len(values):
            return self._instances(m, action, values)
        found = self._instances(m, action, values.T[:, active].T)  # column-major, as values
        found.rows = active[found.rows]
        return found

    def _product(self, a: _ChoiceSet, b: _ChoiceSet) -> _ChoiceSet:
        """Every choice of a combined with every command instance of b in the same state."""
        lo = np.searchsorted(b.rows, a.rows, "left")
        hi = np.searchsorted(b.rows, a.rows, "right")
        counts = hi - lo
        pairs = int(counts.sum())
        pa = np.repeat(np.arange(len(a.rows), dtype=np.int64), counts)
        pb = lo[pa] + (np.arange(pairs) - np.repeat(np.cumsum(counts) - counts, counts))
        na, nb = a.bcount[pa], b.bcount[pb]
        sizes = na * nb
        total = int(sizes.sum())
        pair_of = np.repeat(np.arange(pairs, dtype=np.int64), sizes)
        local = np.arange(total) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        ia = a.bstart[:-1][pa][pair_of] + local // nb[pair_of]
        ib = b.bstart[:-1][pb][pair_of] + local % nb[pair_of]
        num = den = None
        if self.exact and a.num is not None and b.num is not None:
            num, den, ok = multiply_exact(a.num[ia], a.den[ia], b.num[ib], b.den[ib])
            if not ok:
                self._drop_exact(BEYOND_INT64)
                num = den = None
        bstart = group_starts(sizes)
        return _ChoiceSet(
            rows=a.rows[pa],
            bstart=bstart,
            prob=a.prob[ia] * b.prob[ib],
            num=num,
            den=den,
            delta=a.delta[ia] + b.delta[ib],
        )

    # the MDP ---------------------------------------------------------------------------------

    def _assemble(
        self,
        keys: np.ndarray,
        init_key: Any,
        chunks: list[_Chunk],
    ) -> tuple[MDP, Rewards]:
        n = len(keys)
        exact = self.exact and all(c.num is not None or len(c.prob) == 0 for c in chunks)
        if self.exact and not exact:  # a sum of repeated targets' probabilities overflowed
            self._drop_exact(BEYOND_INT64)
        index = _StateIndex(keys)
        chunks[:] = [c for c in chunks if len(c.keys)]
        # Each state's choices come from one batch, in one run in each of its chunks: the
        # choices are placed in the chunks' order (PRISM's within a state), their branches
        # as they come (sorted and merged in _Chunk.of), each array written once.
        # A chunk's keys are replaced by their states, then by the places of its choices.
        choices_of = np.zeros(n, dtype=np.int64)
        runs: list[tuple[np.ndarray, np.ndarray]] = []  # per chunk: where runs begin, lengths
        for c in chunks:
            src = c.keys = index.of(c.keys)
            heads = np.flatnonzero(np.concatenate(([True], src[1:] != src[:-1])))
            lengths = np.diff(np.append(heads, len(src)))
            choices_of[src[heads]] += lengths
            runs.append((heads, lengths))
        dead = np.flatnonzero(choices_of == 0)
        choices_of[dead] = 1  # deadlocks: a self-loop, as PRISM does by default
        stuck = dead  # the deadlocks the model has, not terminal states
        if self.terminal is not None and len(dead):
            found = self.layout.decode(self.layout.words(keys[dead]))
            settled = self._label_array(self.terminal, self._columns(found), found)
            stuck = dead[~settled]
            self.terminal_states = int(settled.sum())
        choice_start = group_starts(choices_of)
        del choices_of
        n_choices = int(choice_start[-1])
        act = np.zeros(n_choices, dtype=np.int32)
        counts = np.ones(n_choices, dtype=np.int64)
        free = choice_start[:-1].copy()  # each state's next choice
        runs.reverse()
        for c in chunks:
            heads, lengths = runs.pop()
            src = c.keys
            place = c.keys = free[src] + (np.arange(len(src)) - np.repeat(heads, lengths))
            free[src[heads]] += lengths
            act[place] = c.actions
            counts[place] = c.counts
        del free
        transition_start = group_starts(counts)
        n_transitions = int(transition_start[-1])
        target = np.empty(n_transitions, dtype=np.int64)
        prob = np.empty(n_transitions, dtype=np.float64)
        num = den = None
        if exact:
            num = np.empty(n_transitions, dtype=np.int64)
            den = np.empty(n_transitions, dtype=np.int64)
        chunks.reverse()  # the caller's list, emptied as the chunks are placed to free them
        while chunks:
            self._place_branches(chunks.pop(), transition_start, index, target, prob, num, den)
        if len(dead):
            at = transition_start[choice_start[dead]]
            target[at] = dead
            prob[at] = 1.0
            if num is not None and den is not None:
                num[at] = den[at] = 1
        if len(stuck):
            first_dead = self.layout.decode(self.layout.words(keys[stuck[:3]]))
            shown = ", ".join(self._state_text(row) for row in first_dead)
            more = ", ..." if len(stuck) > 3 else ""
            self.warnings.append(
                f"deadlocks in {len(stuck)} state{'s' if len(stuck) != 1 else ''} "
                f"({shown}{more}), fixed with self-loops as PRISM does"
            )
        del index
        # Exact models: each float is its exact value rounded once (summing rounded products
        # can pass 1 where the exact sum is 1). Others: each choice scaled back to sum to one.
        if num is not None and den is not None:
            np.divide(num, den, out=prob)
        else:
            choice = np.repeat(np.arange(n_choices, dtype=np.int64), counts)
            prob = _sum_to_one(prob, choice, n_choices)
            del choice
        del counts
        used = unique(act)
        remap = np.zeros(len(self.action_names), dtype=np.int32)
        remap[used] = np.arange(len(used), dtype=np.int32)
        values = self.layout.decode(self.layout.words(keys))
        dtype = (
            np.int32
            if all(v.low >= -(2**31) and v.high < 2**31 for v in self.variables)
            else np.int64
        )
        mdp = MDP(
            choice_start=choice_start,
            choice_action=remap[act],
            actions=tuple(self.action_names[i] for i in used),
            transition_start=transition_start,
            transition_target=np.asarray(target, dtype=np.int64),
            transition_probability=np.asarray(prob, dtype=np.float64),
            initial_state=int(np.searchsorted(keys, init_key)[0]),
            variables=tuple(Variable(v.name, v.low, v.high, v.is_bool) for v in self.variables),
            state_values=values.astype(dtype),
            exact=ExactProbabilities(num, den) if exact else None,
            deadlocks=dead.astype(np.int64),
            floating=None if exact else floating_reason(self.inexact),
        )
        columns = self._columns(values)
        for name, expr in self.labels.items():
            mdp.labels[name] = self._label_array(expr, columns, values)
        if len(self.variables) == 1:
            mdp.state_names = state_names_from_comments(self.source.text, mdp.variables[0], values)
        mdp.validate()
        return mdp, self._rewards(mdp, values)

    @staticmethod
    def _place_branches(
        c: _Chunk,
        transition_start: np.ndarray,
        index: _StateIndex,
        target: np.ndarray,
        prob: np.ndarray,
        num: np.ndarray | None,
        den: np.ndarray | None,
    ) -> None:
        """Write a chunk's branches where its choices are placed (its keys replaced by their
        places)."""
        place = c.keys
        if len(place) == 0:
            return
        first = transition_start[place]
        at: slice | np.ndarray
        if np.all(place[1:] - place[:-1] == 1):  # consecutive choices: one run of branches
            at = slice(int(first[0]), int(first[0]) + len(c.targets))
        else:
            at = np.repeat(first - (np.cumsum(c.counts) - c.counts), c.counts)
            at += np.arange(len(c.targets))
        target[at] = index.of(c.targets)
        prob[at] = c.prob
        if num is not None and den is not None:
            num[at] = c.num
            den[at] = c.den

    def _label_array(
        self, expr: Expr, columns: Callable[[str], np.ndarray], values: np.ndarray
    ) -> np.ndarray:
        try:
            result = ex.Vectorized(expr)(columns, len(values))
        except ex.EvaluationError as e:
            raise LocatedError.at(
                e.node, f"{e.message} in state {self._state_text(values[e.row])}"
            ) from None
        return np.array(result, dtype=bool)

    def _rewards(self, mdp: MDP, values: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        result: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        if not self.reward_items:
            return result
        columns = self._columns(values)
        n = mdp.n_states
        action_index = {name: i for i, name in enumerate(mdp.actions)}
        choice_state = mdp.choice_state
        loops = np.zeros(mdp.n_choices, dtype=bool)
        if mdp.deadlocks is not None and len(mdp.deadlocks):
            # The self-loops added for deadlocks are not commands: no action rewards on them.
            loops[mdp.choice_start[mdp.deadlocks]] = True
        for name, items in self.reward_items.items():
            state = np.zeros(n, dtype=np.float64)
            per_choice = np.zeros(mdp.n_choices, dtype=np.float64)
            # per item: the reward it adds in each state (state items) or choice (action items)
            added: list[tuple[ast.RewardItem, bool, np.ndarray]] = []
            for action, guard, value, item in items:
                holds = self._label_array(guard.root, columns, values)
                try:
                    amount = np.broadcast_to(value(columns, n), (n,)).astype(np.float64)
                except ex.EvaluationError as e:
                    raise LocatedError.at(
                        e.node, f"{e.message} in state {self._state_text(values[e.row])}"
                    ) from None
                bad = holds & ~np.isfinite(amount)
                if np.any(bad):
                    row = int(np.argmax(bad))
                    raise LocatedError.at(
                        item,
                        f"the reward is {amount[row]} in state {self._state_text(values[row])}",
                    )
                if action is None:
                    added.append((item, True, np.where(holds, amount, 0.0)))
                    state += added[-1][2]
                    continue
                a = action_index.get(action)
                if a is None:
                    continue
                applies = (mdp.choice_action == a) & holds[choice_state] & ~loops
                added.append((item, False, np.where(applies, amount[choice_state], 0.0)))
                per_choice += added[-1][2]
            result[name] = (state, per_choice)
            negative = self._negative_reward(mdp, name, state, per_choice, added)
            if negative is not None:
                self.negative_rewards[name] = negative
        return result

    def _negative_reward(
        self,
        mdp: MDP,
        name: str,
        state: np.ndarray,
        per_choice: np.ndarray,
        added: list[tuple[ast.RewardItem, bool, np.ndarray]],
    ) -> LocatedError | None:
        """The first negative reward (the checker's order: state rewards, then choices), at
        the first reward item that adds a negative amount there: the user has to find it."""
        negative_states = np.flatnonzero(state < 0)
        negative_choices = np.flatnonzero(per_choice < 0)
        if negative_states.size:
            at, of_state = int(negative_states[0]), True
            where = at
            what = f"the state reward {state[at]:g}"
        elif negative_choices.size:
            at, of_state = int(negative_choices[0]), False
            where = int(mdp.choice_state[at])
            what = f"the reward {per_choice[at]:g} for action {mdp.action_of(at) or '(unlabelled)'}"
        else:
            return None
        item = next(i for i, is_state, amounts in added if is_state == of_state and amounts[at] < 0)
        structure = f'reward structure "{name}"' if name else "the reward structure"
        return LocatedError.at(
            ex.start_of(item.value),
            f"negative rewards are not supported: {structure} gives {what} in state "
            f"{mdp.state_name(where)}",
            "ridegen, like PRISM's default engines, needs rewards >= 0",
        )


def state_names_from_comments(text: str, var: Variable, values: np.ndarray) -> list[str] | None:
    """Names from ridegen's ``// state N: NAME`` comments, for a one-variable model.

    The first comment for a value in the variable's range names it. Whole-list operations, as
    a 10^6-state export has as many comments.
    """
    pieces = _STATE_NAME_AFTER_NEWLINE.split(text)  # strings, not a tuple per comment
    values_named, named = pieces[1::3], pieces[2::3]
    first = _STATE_NAME.match(text)
    if first is not None:
        values_named.insert(0, first.group(1))
        named.insert(0, first.group(2))
    keys = list(map(int, values_named))
    # Built backwards, so that the first comment for a value is written last and stays.
    names = dict(zip(reversed(keys), reversed(named), strict=True))
    if names and (min(names) < var.low or max(names) > var.high):
        names = {value: name for value, name in names.items() if var.low <= value <= var.high}
    if not names:
        return None
    column = values[:, 0].tolist()
    for x in set(column).difference(names):
        names[x] = f"({var.name}={var.show(int(x))})"
    return list(map(names.__getitem__, column))


def _sum_to_one(prob: np.ndarray, choice: np.ndarray, n_choices: int) -> np.ndarray:
    """Floating-point distributions scaled to sum to one where rounding moved their sums.

    Each command's distribution was checked and normalised on its own, but the products of
    synchronised commands and the sums of merged targets are rounded again: 0.2 and 0.8 in
    two modules give 0.04 + 0.16 + 0.16 + 0.64, which is above 1 in doubles.
    """
    sums = np.bincount(choice, weights=prob, minlength=n_choices)
    off = sums != 1.0
    if not np.any(off):
        return prob
    return np.where(off[choice], prob / sums[choice], prob)


def _check_constant_distribution(
    probabilities: list[Value],
) -> tuple[str | None, list[Value], float]:
    """('invalid' | 'negative' | 'sum' | 'normalised' | None, the probabilities to use, the sum)."""
    if any(isinstance(p, float) and not math.isfinite(p) for p in probabilities):
        return "invalid", probabilities, math.nan
    if any(p < 0 for p in probabilities):
        return "negative", probabilities, 0.0
    exact = all(ex.is_exact(p) for p in probabilities)
    if exact:
        total: Value = sum((Fraction(p) for p in probabilities), Fraction(0))
    else:
        total = sum(float(p) for p in probabilities)
    if abs(float(total) - 1) > SUM_TOLERANCE:
        return "sum", probabilities, float(total)
    if total == 1 or (not exact and abs(float(total) - 1) <= 1e-12):
        return None, probabilities, float(total)
    scaled = [(Fraction(p) if exact else float(p)) / total for p in probabilities]
    return "normalised", scaled, float(total)


class _Message(str):
    """An error message that remembers where it points."""

    position: tuple[int | None, int | None]
    for_some_states: bool  # PRISM's wording says "for some states": name one in parentheses

    def __new__(cls, text: str, node: ast.Node, for_some_states: bool = False) -> _Message:
        self = super().__new__(cls, text)
        self.position = (node.line or None, node.column or None)
        self.for_some_states = for_some_states
        return self
