"""LTL path formulas in P[ ]: negation normal form, and a deterministic automaton by progression.

PRISM reads any LTL formula over state formulas inside P[ ], e.g. ``Pmax=? [ F ("a" & (F
"b")) ]`` (a, then b). ridegen checks two fragments, in negation normal form:

- co-safe: no G, R or W, so that a path satisfies the formula exactly when one of its finite
  prefixes already does (a good prefix; reach-avoid and sequencing tasks);
- safe: no F or U, so that its negation is co-safe, and its probability is 1 minus that of
  the negation under the opposite optimum;
- omega: combinations by & and | of those, of ``G F b`` (again and again; b co-safe), ``F G
  b`` (from some step on; b safe) and ``G (a | F b)`` (responses; a and b propositional):
  their automaton runs the parts' side by side, and conditions on the product's end
  components say where the formula holds (:func:`omega_automaton`).

The good prefixes of a co-safe formula form a regular language. Its automaton is built by
progression: reading a state's atoms, a formula becomes what the rest of the path must
satisfy. Each automaton state is a formula in minimal disjunctive form over its literals
(atoms, X, U and R subformulas), which is unique for the monotone function it denotes, so that
finitely many states arise and equal obligations are one state. Accepting is the formula true,
rejecting (a sink) the formula false. A step-bounded until or release is a literal with its
step window, which progression narrows; nested windows absorb each other (``F<=2 b | F<=5 b``
is ``F<=5 b``), so that the countdowns of ``F (a & (F<=k b))`` make k + 3 states, not 2^k.

Formulas are hash-consed in a :class:`Formulas` table, each one an int.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ridegen.errors import RidegenError
from ridegen.prism import ast
from ridegen.prism import expressions as ex
from ridegen.prism.ast import Expr, LocatedError

Clause = frozenset[int]
Dnf = frozenset[Clause]
TRUE_DNF: Dnf = frozenset({frozenset()})
FALSE_DNF: Dnf = frozenset()

DEFAULT_AUTOMATON_LIMIT = 100_000
"""More automaton states than this is refused (a formula whose obligations blow up)."""


class Formulas:
    """A table of LTL formulas in negation normal form; a formula is an index into it.

    Nodes: ``("true",)``, ``("false",)``, ``("atom", i, positive)``, ``("X", f)``, ``("U", a,
    b)``, ``("R", a, b)`` (release: b until and including a, or b forever), ``("and",
    parts)``, ``("or", parts)`` with parts a frozenset. The constructors simplify (F true is
    true, a U false is false, a & !a is false, ...)."""

    def __init__(self) -> None:
        self.nodes: list[tuple] = []
        self._ids: dict[tuple, int] = {}
        self.true = self._node(("true",))
        self.false = self._node(("false",))
        self._dnf: dict[int, Dnf] = {}
        self._after: dict[tuple[int, int], Dnf] = {}

    def _node(self, node: tuple) -> int:
        found = self._ids.get(node)
        if found is None:
            found = self._ids[node] = len(self.nodes)
            self.nodes.append(node)
        return found

    def kind(self, f: int) -> str:
        return self.nodes[f][0]

    # constructors ------------------------------------------------------------------------

    def atom(self, index: int, positive: bool = True) -> int:
        return self._node(("atom", index, positive))

    def next(self, f: int) -> int:
        return f if f in (self.true, self.false) else self._node(("X", f))

    def until(self, a: int, b: int) -> int:
        if b in (self.true, self.false) or a == self.false:
            return b
        return self._node(("U", a, b))

    def release(self, a: int, b: int) -> int:
        if b in (self.true, self.false) or a == self.true:
            return b
        return self._node(("R", a, b))

    def bounded_until(self, a: int, b: int, low: int, high: int | None) -> int:
        """``a U[low,high] b``: b at some step from low to high (None: any later step), a at
        every step before it."""
        if high is None and low == 0:
            return self.until(a, b)
        if high is not None and high < low:
            return self.false
        if high == 0:
            return b
        return self._node(("BU", a, b, low, high))

    def bounded_release(self, a: int, b: int, low: int, high: int | None) -> int:
        """``!(!a U[low,high] !b)``: b at every step from low to high (None: from low on),
        unless a held at a step before."""
        if high is None and low == 0:
            return self.release(a, b)
        if high is not None and high < low:
            return self.true
        if high == 0:
            return b
        return self._node(("BR", a, b, low, high))

    def conj(self, parts: Iterable[int]) -> int:
        return self._junction("and", parts, self.true, self.false)

    def disj(self, parts: Iterable[int]) -> int:
        return self._junction("or", parts, self.false, self.true)

    def _junction(self, kind: str, parts: Iterable[int], unit: int, zero: int) -> int:
        flat: set[int] = set()
        for part in parts:
            if part == zero:
                return zero
            if part == unit:
                continue
            node = self.nodes[part]
            if node[0] == kind:
                flat.update(node[1])
            else:
                flat.add(part)
        for part in flat:
            node = self.nodes[part]
            if node[0] == "atom" and self._ids.get(("atom", node[1], not node[2])) in flat:
                return zero  # a & !a, a | !a
        if not flat:
            return unit
        if len(flat) == 1:
            return next(iter(flat))
        return self._node((kind, frozenset(flat)))

    # fragments ---------------------------------------------------------------------------

    def operators(self, f: int) -> set[str]:
        """The temporal operators (X, U, R) occurring in f; a bounded until or release counts
        as X (it looks a bounded number of steps ahead), or as U or R without a last step."""
        found: set[str] = set()
        stack, seen = [f], set()
        while stack:
            g = stack.pop()
            if g in seen:
                continue
            seen.add(g)
            node = self.nodes[g]
            if node[0] in ("X", "U", "R"):
                found.add(node[0])
                stack.extend(node[1:])
            elif node[0] in ("BU", "BR"):
                found.add("X" if node[4] is not None else node[0][1])
                stack.extend(node[1:3])
            elif node[0] in ("and", "or"):
                stack.extend(node[1])
        return found

    def co_safe(self, f: int) -> bool:
        return "R" not in self.operators(f)

    def safe(self, f: int) -> bool:
        return "U" not in self.operators(f)

    def negate(self, f: int) -> int:
        """!f in negation normal form (the duals: !X a is X !a, !(a U b) is !a R !b)."""
        node = self.nodes[f]
        kind = node[0]
        if kind == "true":
            return self.false
        if kind == "false":
            return self.true
        if kind == "atom":
            return self.atom(node[1], not node[2])
        if kind == "X":
            return self.next(self.negate(node[1]))
        if kind == "U":
            return self.release(self.negate(node[1]), self.negate(node[2]))
        if kind == "R":
            return self.until(self.negate(node[1]), self.negate(node[2]))
        if kind in ("BU", "BR"):
            dual = self.bounded_release if kind == "BU" else self.bounded_until
            return dual(self.negate(node[1]), self.negate(node[2]), node[3], node[4])
        parts = [self.negate(part) for part in node[1]]
        return self.disj(parts) if kind == "and" else self.conj(parts)

    # the omega fragment -------------------------------------------------------------------

    def propositional(self, f: int) -> bool:
        return not self.operators(f)

    def item(self, f: int) -> tuple | None:
        """What f is as a part of an omega formula (see :meth:`items`), or None: ("obligation",
        f) for a co-safe or safe f; ("GF", b) for ``G F b`` with b co-safe, ("FG", b) for ``F G
        b`` with b safe, and ("response", a, b) for ``G (a | F b)`` (``G (!a => F b)``) with a
        and b propositional."""
        if self.co_safe(f) or self.safe(f):
            return ("obligation", f)
        node = self.nodes[f]
        if node[0] == "R" and node[1] == self.false:
            body = self.nodes[node[2]]
            if body[0] == "U" and body[1] == self.true and self.co_safe(body[2]):
                return ("GF", body[2])
            if body[0] == "or":
                temporal = [p for p in body[1] if not self.propositional(p)]
                if len(temporal) == 1:
                    inner = self.nodes[temporal[0]]
                    if inner[0] == "U" and inner[1] == self.true and self.propositional(inner[2]):
                        rest = self.disj(p for p in body[1] if p != temporal[0])
                        return ("response", rest, inner[2])
        if node[0] == "U" and node[1] == self.true:
            body = self.nodes[node[2]]
            if body[0] == "R" and body[1] == self.false and self.safe(body[2]):
                return ("FG", body[2])
        return None

    def items(self, f: int) -> list[int] | None:
        """f as a combination by & and | of items (:meth:`item`): those formulas, or None if
        f is not one."""
        if self.item(f) is not None:
            return [f]
        node = self.nodes[f]
        if node[0] not in ("and", "or"):
            return None
        found: list[int] = []
        for part in sorted(node[1]):
            inner = self.items(part)
            if inner is None:
                return None
            found += [g for g in inner if g not in found]
        return found

    def clauses(
        self, f: int, items: list[int], positive: bool = True
    ) -> list[list[tuple[int, bool]]]:
        """f (or !f) in disjunctive form over its items: each clause a list of (item, holds)."""
        if f in items:
            return [[(f, positive)]]
        node = self.nodes[f]
        parts = [self.clauses(part, items, positive) for part in sorted(node[1])]
        if (node[0] == "and") == positive:
            found: list[list[tuple[int, bool]]] = [[]]
            for part in parts:
                found = [x + [y for y in c if y not in x] for x in found for c in part]
            return found
        return [c for part in parts for c in part]

    def letter_truth(self, f: int, letters: np.ndarray) -> np.ndarray:
        """A propositional f's truth under each letter."""
        return np.array([self.after(self.dnf(f), int(j)) == TRUE_DNF for j in letters], dtype=bool)

    # progression -------------------------------------------------------------------------

    def dnf(self, f: int) -> Dnf:
        """f in minimal disjunctive form over its literals (atoms, X, U, R)."""
        found = self._dnf.get(f)
        if found is not None:
            return found
        node = self.nodes[f]
        kind = node[0]
        if kind == "true":
            found = TRUE_DNF
        elif kind == "false":
            found = FALSE_DNF
        elif kind == "and":
            found = TRUE_DNF
            for part in node[1]:
                found = self._and(found, self.dnf(part))
        elif kind == "or":
            found = FALSE_DNF
            for part in node[1]:
                found = self._or(found, self.dnf(part))
        else:
            found = frozenset({frozenset({f})})
        self._dnf[f] = found
        return found

    def _and(self, a: Dnf, b: Dnf) -> Dnf:
        if a == TRUE_DNF:
            return b
        if b == TRUE_DNF:
            return a
        return self._minimal(self._consistent(x | y) for x in a for y in b)

    def _consistent(self, clause: Clause) -> Clause | None:
        for literal in clause:
            node = self.nodes[literal]
            if node[0] == "atom" and self._ids.get(("atom", node[1], not node[2])) in clause:
                return None
        return clause

    def _or(self, a: Dnf, b: Dnf) -> Dnf:
        return self._minimal([*a, *b])

    def _window(self, literal: int) -> tuple[str, int, int, int, float] | None:
        """A until's or release's operands and step window, bounded or not."""
        node = self.nodes[literal]
        if node[0] in ("U", "R"):
            return node[0], node[1], node[2], 0, np.inf
        if node[0] in ("BU", "BR"):
            high = np.inf if node[4] is None else node[4]
            return node[0][1], node[1], node[2], node[3], high
        return None

    def _implies(self, x: int, y: int) -> bool:
        """Whether literal x implies literal y: equal, or untils of the same operands whose
        windows nest (a wider window is weaker), or releases likewise (a wider one stronger)."""
        if x == y:
            return True
        wx, wy = self._window(x), self._window(y)
        if wx is None or wy is None or wx[:3] != wy[:3]:
            return False
        if wx[0] == "U":
            return wy[3] <= wx[3] and wx[4] <= wy[4]
        return wx[3] <= wy[3] and wy[4] <= wx[4]

    def _minimal(self, clauses: Iterable[Clause | None]) -> Dnf:
        """The disjunction without redundant parts: in each clause the literals no other one
        of it implies, and the clauses that imply no other clause (absorption: a | a&b is a,
        F<=2 a | F<=5 a is F<=5 a)."""
        simplified = set()
        for clause in clauses:
            if clause is None:
                continue
            if any(self._window(x) for x in clause):
                clause = frozenset(
                    x for x in clause if not any(y != x and self._implies(y, x) for y in clause)
                )
            simplified.add(clause)
        kept: list[Clause] = []
        for clause in sorted(simplified, key=lambda c: (len(c), sorted(c))):
            if any(self._clause_implies(clause, k) for k in kept):
                continue
            kept = [k for k in kept if not self._clause_implies(k, clause)]
            kept.append(clause)
        return frozenset(kept)

    def _clause_implies(self, x: Clause, y: Clause) -> bool:
        if y <= x:
            return True
        return all(any(self._implies(a, b) for a in x) for b in y)

    def after(self, state: Dnf, letter: int) -> Dnf:
        """What the rest of the path must satisfy, given that the current state's atoms are
        the bits of letter (bit i: atom i holds)."""
        result = FALSE_DNF
        for clause in state:
            term = TRUE_DNF
            for literal in clause:
                term = self._and(term, self._after_literal(literal, letter))
                if not term:
                    break
            result = self._or(result, term)
            if result == TRUE_DNF:
                break
        return result

    def _after_literal(self, literal: int, letter: int) -> Dnf:
        key = (literal, letter)
        found = self._after.get(key)
        if found is not None:
            return found
        node = self.nodes[literal]
        kind = node[0]
        if kind == "atom":
            found = TRUE_DNF if bool((letter >> node[1]) & 1) == node[2] else FALSE_DNF
        elif kind == "X":
            found = self.dnf(node[1])
        elif kind in ("BU", "BR"):
            a, b, low, high = node[1:]
            rest = None if high is None else high - 1
            left = self.after(self.dnf(a), letter)
            if kind == "BU":
                later = self.dnf(self.bounded_until(a, b, max(low - 1, 0), rest))
                found = self._and(left, later)
                if low == 0:
                    found = self._or(self.after(self.dnf(b), letter), found)
            else:
                later = self.dnf(self.bounded_release(a, b, max(low - 1, 0), rest))
                found = self._or(left, later)
                if low == 0:
                    found = self._and(self.after(self.dnf(b), letter), found)
        else:
            left = self.after(self.dnf(node[1]), letter)
            right = self.after(self.dnf(node[2]), letter)
            again = frozenset({frozenset({literal})})
            if kind == "U":
                found = self._or(right, self._and(left, again))
            else:
                found = self._and(right, self._or(left, again))
        self._after[key] = found
        return found


@dataclass(frozen=True)
class Automaton:
    """A deterministic automaton over the letters the model's states show: ``delta[q, j]`` is
    the state after reading letter j in state q; state ``start`` is before any state is read.

    Of a co-safe formula's good prefixes: ``accepting`` (the formula true) and ``rejecting``
    (false) are sinks. Of an omega formula (:func:`omega_automaton`): a state is a state of
    each part's automaton, and neither is set."""

    delta: np.ndarray
    accepting: np.ndarray
    rejecting: np.ndarray
    start: int

    @property
    def n_states(self) -> int:
        return len(self.accepting)


def automaton(
    formulas: Formulas, root: int, letters: np.ndarray, limit: int = DEFAULT_AUTOMATON_LIMIT
) -> Automaton:
    """The progression automaton of root over letters (atom bit masks), breadth first."""
    shown = [int(letter) for letter in letters]
    states, delta = _explore(formulas.dnf(root), lambda state, j: formulas.after(state, shown[j]),
                             len(shown), limit)  # fmt: skip
    accepting = np.array([s == TRUE_DNF for s in states], dtype=bool)
    rejecting = np.array([s == FALSE_DNF for s in states], dtype=bool)
    return Automaton(delta, accepting, rejecting, 0)


def joint_automaton(
    automata: list[Automaton], letters: np.ndarray, limit: int = DEFAULT_AUTOMATON_LIMIT
) -> tuple[Automaton, np.ndarray]:
    """The automata run side by side, over joint letters (``letters[j, i]``: automaton i's
    letter within joint letter j), breadth first from their starts: the joint automaton and,
    per joint state, each automaton's state. A joint state is accepting (a sink, where the
    product stops exploring) once every automaton has accepted or rejected."""
    decided = [a.accepting | a.rejecting for a in automata]
    table = letters.tolist()

    def step(state: tuple[int, ...], j: int) -> tuple[int, ...]:
        row = table[j]
        return tuple(
            int(a.delta[q, row[i]]) for i, (a, q) in enumerate(zip(automata, state, strict=True))
        )

    start = tuple(a.start for a in automata)
    states, delta = _explore(start, step, len(table), limit)
    parts = np.array(states, dtype=np.int64).reshape(len(states), len(automata))
    done = np.ones(len(states), dtype=bool)
    for i, d in enumerate(decided):
        done &= d[parts[:, i]]
    return Automaton(delta, done, np.zeros(len(states), dtype=bool), 0), parts


def _explore(
    start: Hashable, step: Callable[[Any, int], Hashable], n_letters: int, limit: int
) -> tuple[list, np.ndarray]:
    """The automaton states reachable from start by step (state, letter index), breadth
    first, and the transition table over them."""
    states = [start]
    index = {start: 0}
    rows: list[list[int]] = []
    while len(rows) < len(states):
        state = states[len(rows)]
        row = []
        for j in range(n_letters):
            target = step(state, j)
            found = index.get(target)
            if found is None:
                if len(states) >= limit:
                    raise RidegenError(
                        f"the LTL formula's automaton has more than {limit} states",
                        hint="a formula with fewer or shorter step bounds, or fewer nested "
                        "operators",
                    )
                found = index[target] = len(states)
                states.append(target)
            row.append(found)
        rows.append(row)
    return states, np.array(rows, dtype=np.int64).reshape(len(states), n_letters)


Predicate = tuple
"""("letter", truth per letter) or ("state", truth per automaton state): a condition on a
product state, through its model state's letter or its automaton state."""


@dataclass(frozen=True)
class Condition:
    """One way for runs ending in an end component of the product to satisfy an omega
    formula: the component lies where every ``stay`` predicate holds, and holds a state where
    ``visit`` does (None: nothing to visit), which the runs then visit again and again."""

    stay: tuple[Predicate, ...]
    visit: Predicate | None


def omega_automaton(
    formulas: Formulas,
    root: int,
    items: list[int],
    letters: np.ndarray,
    negated: bool = False,
    limit: int = DEFAULT_AUTOMATON_LIMIT,
) -> tuple[Automaton, list[Condition]]:
    """The automaton of an omega formula (``negated``: of its negation), with the conditions
    on the product's end components under which it holds.

    Side by side run: each co-safe item's good-prefix automaton (true once it accepts), each
    safe item's negation's (true until that accepts), a two-state automaton per response ``G
    (a | F b)`` (pending: a failed and no b since), and per clause of the disjunctive form
    that asks for several visits a counter of the visit awaited next (which wraps once all
    were made). ``G F b`` with b temporal runs ``F b``'s automaton, restarted each time it
    accepts: b holds from infinitely many steps exactly when it accepts infinitely often (``F
    G b``: ``F !b``'s, finitely often). Each item's truth is constant on an end component where
    it depends on the automata alone, since each changes at most once along a path; ``G F``,
    ``F G`` and the responses are conditions on the component's states."""
    kinds = {f: formulas.item(f) for f in items}
    # ("automaton", (Automaton, safe)) | ("response", (a, b per letter)) | ("recurrence",
    # Automaton of F b) | ("counter", the clause's visits)
    parts: list[tuple[str, object]] = []
    part_of: dict[int, int] = {}
    for f in items:
        kind = kinds[f]
        assert kind is not None
        if kind[0] == "obligation":
            safe = not formulas.co_safe(f)
            target = formulas.negate(f) if safe else f
            part_of[f] = len(parts)
            parts.append(("automaton", (automaton(formulas, target, letters, limit), safe)))
        elif kind[0] == "response":
            part_of[f] = len(parts)
            parts.append(("response", (formulas.letter_truth(kind[1], letters),
                                       formulas.letter_truth(kind[2], letters))))  # fmt: skip
        elif not formulas.propositional(kind[1]):  # G F b, F G b of a temporal b
            b = kind[1] if kind[0] == "GF" else formulas.negate(kind[1])
            part_of[f] = len(parts)
            eventually = automaton(formulas, formulas.until(formulas.true, b), letters, limit)
            parts.append(("recurrence", eventually))

    def literal(f: int, holds: bool) -> tuple[str, Predicate]:
        """("stay" | "visit", predicate): on the letter, ("letter", truth per letter), or on a
        part's state, ("flag" | "pending" | "accepted", part index, the truth asked for)."""
        kind = kinds[f]
        assert kind is not None
        if kind[0] == "obligation":
            return "stay", ("flag", part_of[f], holds)
        if kind[0] == "response":
            return ("visit", ("pending", part_of[f], False)) if holds else \
                ("stay", ("pending", part_of[f], True))  # fmt: skip
        if f in part_of:  # G F b: F b accepts again and again; F G b: F !b does not
            accepts = ("accepted", part_of[f], True)
            never = ("accepted", part_of[f], False)
            if kind[0] == "GF":
                return ("visit", accepts) if holds else ("stay", never)
            return ("stay", never) if holds else ("visit", accepts)
        truth = formulas.letter_truth(kind[1], letters)
        if kind[0] == "GF":
            return ("visit", ("letter", truth)) if holds else ("stay", ("letter", ~truth))
        return ("stay", ("letter", truth)) if holds else ("visit", ("letter", ~truth))

    specs: list[tuple[list[Predicate], list[Predicate]]] = []
    for clause in formulas.clauses(root, items, not negated):
        stays, visits = [], []
        for f, holds in clause:
            role, predicate = literal(f, holds)
            (stays if role == "stay" else visits).append(predicate)
        specs.append((stays, visits))
    counters = {}
    for i, (_, visits) in enumerate(specs):
        if len(visits) > 1:
            counters[i] = len(parts)
            parts.append(("counter", visits))

    def part_truth(predicate: Predicate, state: tuple[int, ...], j: int) -> bool:
        kind = predicate[0]
        if kind == "letter":
            return bool(predicate[1][j])
        q = state[predicate[1]]
        if kind == "pending":
            return (q == 1) == predicate[2]
        if kind == "accepted":
            return (q % 2 == 1) == predicate[2]
        automaton_part, safe = parts[predicate[1]][1]  # type: ignore[misc]
        return (bool(automaton_part.accepting[q]) != safe) == predicate[2]

    def step(state: tuple[int, ...], j: int) -> tuple[int, ...]:
        new = list(state)
        for i, (kind, data) in enumerate(parts):
            if kind == "automaton":
                new[i] = int(data[0].delta[state[i], j])  # type: ignore[index]
            elif kind == "response":
                p, q = data  # type: ignore[misc]
                new[i] = int((state[i] == 1 or not p[j]) and not q[j])
            elif kind == "recurrence":  # (state, just accepted); restart after accepting
                after = int(data.delta[state[i] // 2, j])  # type: ignore[attr-defined]
                accepted = bool(data.accepting[after])  # type: ignore[attr-defined]
                new[i] = 2 * data.start + 1 if accepted else 2 * after  # type: ignore[attr-defined]
        done = tuple(new)
        for i, (kind, data) in enumerate(parts):
            if kind == "counter":
                awaited = state[i] // 2
                if part_truth(data[awaited], done, j):  # type: ignore[index]
                    following = (awaited + 1) % len(data)  # type: ignore[arg-type]
                    new[i] = following * 2 + (following == 0)
                else:
                    new[i] = awaited * 2
        return tuple(new)

    def first(kind: str, data: object) -> int:
        if kind == "automaton":
            return int(data[0].start)  # type: ignore[index]
        return 2 * int(data.start) if kind == "recurrence" else 0  # type: ignore[attr-defined]

    start = tuple(first(kind, data) for kind, data in parts)
    states, delta = _explore(start, step, len(letters), limit)

    def on_states(predicate: Predicate) -> Predicate:
        if predicate[0] == "letter":
            return predicate
        return ("state", np.array([part_truth(predicate, s, 0) for s in states], dtype=bool))

    conditions = []
    for i, (stays, visits) in enumerate(specs):
        if i in counters:
            k = counters[i]
            visit: Predicate | None = ("state", np.array([s[k] == 1 for s in states], dtype=bool))
        else:
            visit = on_states(visits[0]) if visits else None
        conditions.append(Condition(tuple(on_states(p) for p in stays), visit))
    nowhere = np.zeros(len(states), dtype=bool)
    return Automaton(delta, nowhere, nowhere.copy(), 0), conditions


# from the PRISM syntax -----------------------------------------------------------------------

TEMPORAL = (ast.TemporalUnary, ast.TemporalBinary)


def is_temporal(expr: Expr) -> bool:
    """Whether a temporal operator occurs in expr (outside nested P and R operators)."""
    stack = [expr]
    while stack:
        node = stack.pop()
        if isinstance(node, TEMPORAL):
            return True
        if isinstance(node, ast.ProbabilityOp | ast.RewardOp):
            continue
        stack.extend(ex.children(node))
    return False


@dataclass
class Translation:
    """An LTL path formula read from PRISM syntax: the table, the formula, and its atoms (the
    maximal state subformulas, as written)."""

    formulas: Formulas
    root: int
    negation: int
    atoms: list[Expr]


StepBound = Callable[[ast.TimeBound | None], tuple[int, int | None]]


def translate(path: Expr, step_bound: StepBound) -> Translation:
    """The formula (and its negation) in negation normal form. step_bound reads a temporal
    operator's bound as (first step, last step or None), with the resolver's checks."""
    formulas = Formulas()
    atoms: list[Expr] = []
    atom_index: dict[str, int] = {}

    def atom(expr: Expr, positive: bool) -> int:
        key = ex.to_prism(expr)
        found = atom_index.get(key)
        if found is None:
            found = atom_index[key] = len(atoms)
            atoms.append(expr)
        return formulas.atom(found, positive)

    converted: dict[tuple[int, bool], int] = {}

    def convert(expr: Expr, positive: bool) -> int:
        key = (id(expr), positive)
        found = converted.get(key)
        if found is None:
            found = converted[key] = _convert(ex.strip_parens(expr), positive)
        return found

    def _convert(expr: Expr, positive: bool) -> int:
        if not is_temporal(expr):
            return atom(expr, positive)
        kind = type(expr)
        if kind is ast.Unary and expr.op == "!":
            return convert(expr.operand, not positive)
        if kind is ast.Binary and expr.op in ("&", "|"):
            parts = [convert(expr.left, positive), convert(expr.right, positive)]
            conjunction = (expr.op == "&") == positive
            return formulas.conj(parts) if conjunction else formulas.disj(parts)
        if kind is ast.Binary and expr.op == "=>":
            if positive:
                return formulas.disj([convert(expr.left, False), convert(expr.right, True)])
            return formulas.conj([convert(expr.left, True), convert(expr.right, False)])
        if kind is ast.Binary and expr.op == "<=>":
            both = formulas.conj([convert(expr.left, True), convert(expr.right, positive)])
            neither = formulas.conj([convert(expr.left, False), convert(expr.right, not positive)])
            return formulas.disj([both, neither])
        if kind is ast.Ite:
            then = formulas.conj([convert(expr.condition, True), convert(expr.then, positive)])
            otherwise = formulas.conj(
                [convert(expr.condition, False), convert(expr.otherwise, positive)]
            )
            return formulas.disj([then, otherwise])
        if kind is ast.TemporalUnary and expr.op == "X":
            if expr.bound is not None:
                raise LocatedError.at(expr.bound, "a step bound is not allowed on X")
            return formulas.next(convert(expr.operand, positive))
        if kind in TEMPORAL:
            low, high = step_bound(expr.bound)
            if low and expr.op in ("W", "R"):
                assert expr.bound is not None
                raise LocatedError.at(
                    expr.bound,
                    f"lower step bounds on {expr.op} are not supported",
                    "only U, F and G take them (U>=k, F[k1,k2], G>=k)",
                )
            left, right, negated = _as_until(formulas, expr, convert)
            return _bounded(formulas, left, right, low, high, positive != negated)
        raise LocatedError.at(
            expr,
            "temporal operators can be combined with !, &, |, => and <=> here, not inside "
            f"{ex.to_prism(expr)!r}'s operator",
        )

    root = convert(path, True)
    negation = convert(path, False)
    return Translation(formulas, root, negation, atoms)


def _as_until(
    formulas: Formulas, expr: ast.TemporalUnary | ast.TemporalBinary, convert: Callable
) -> tuple[tuple[int, int], tuple[int, int], bool]:
    """F, G, U, W or R as an until, PRISM's way: its operands, each (as is, negated), and
    whether the operator is the until's negation (``G b`` is ``!(true U !b)``, ``a W b`` is
    ``!(!b U !a&!b)``, ``a R b`` is ``!(!a U !b)``)."""
    f = formulas
    if isinstance(expr, ast.TemporalUnary):
        b = convert(expr.operand, True), convert(expr.operand, False)
        if expr.op == "F":
            return (f.true, f.false), b, False
        return (f.true, f.false), (b[1], b[0]), True
    a = convert(expr.left, True), convert(expr.left, False)
    b = convert(expr.right, True), convert(expr.right, False)
    if expr.op == "U":
        return a, b, False
    if expr.op == "W":
        return (b[1], b[0]), (f.conj([a[1], b[1]]), f.disj([a[0], b[0]])), True
    assert expr.op == "R", expr.op
    return (a[1], a[0]), (b[1], b[0]), True


def _bounded(
    formulas: Formulas,
    left: tuple[int, int],
    right: tuple[int, int],
    low: int,
    high: int | None,
    positive: bool,
) -> int:
    """``a U[low,high] b`` (positive) or its negation ``!a R[low,high] !b``, from the operands
    (each as is, negated)."""
    (a, not_a), (b, not_b) = left, right
    if positive:
        return formulas.bounded_until(a, b, low, high)
    return formulas.bounded_release(not_a, not_b, low, high)
