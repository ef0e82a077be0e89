"""Exact rational values for small models, certified optimal.

The floating-point solvers propose a policy. Here its chain over Q? is solved in Fractions by
sparse Gaussian elimination, and optimality is checked exactly: for Pmax no choice may exceed
the value (sum_j p_j x_j + p_yes <= x_i for every choice), for Pmin none may fall below it.
A proper policy whose values pass this check is optimal (its values are a fixpoint of the
Bellman operator, hence at least the least fixpoint, and as a policy's values at most the
optimum -- for Pmin the fixpoint is unique). If the check fails, exact policy iteration improves
the policy until it passes, so the result never depends on the floats being right.
The same improvement, with choice rewards as the constants, makes expected rewards exact.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ridegen.check.iterate import Precision
from ridegen.check.policy import MaybeSystem
from ridegen.errors import RidegenError
from ridegen.mdp import MDP

AUTO_EXACT_STATES = 5_000
"""exact=None tries exact values only up to this many maybe states (the rows are built in
Python) ..."""

AUTO_EXACT_BUDGET = 50_000_000
"""... and gives up once the numbers it has produced total this many bits. The size of the
numbers, not the number of states, decides the cost: consensus (486 maybe states, values like
251/4080) needs 3e6 bits and 0.1 s, while on road grids with trial counts out of 500 the
values of 273 maybe states need 2e7 bits (0.25 s), of 479 states 1e8 (1.6 s), of 681 states
5e8 (9 s, denominators of 3,300 bits). The budget (about half a second of work) is counted,
not timed, so the same model always gets the same answer; a solve on course for many times the
budget stops after a few pivots (:meth:`Budget.extrapolate`)."""


HOPELESS = 4
"""The exact solve stops early once it is predicted to spend this many times its budget."""


class ExactTooCostly(Exception):
    """The exact solve ran over its budget (exact=None only); the floats stand."""


class Budget:
    """Bits of the Fractions produced so far, against an optional limit."""

    def __init__(self, limit: int | None) -> None:
        self.limit = limit
        self.spent = 0
        self._checkpoint = 0

    def extrapolate(self, done: int, total: int) -> None:
        """Give up early on an elimination that is on course for many times the limit.

        At ``done`` = 32, 64, 128, ... pivots the work so far is compared with that at half as
        many: their ratio gives the growth exponent (at least 1), and the work of all ``total``
        pivots is predicted from it. Later pivots cost more, not less, as the fractions grow
        (on a road grid the exponent is about 2.5), so a prediction of :data:`HOPELESS` times
        the limit is a safe reason to stop.
        """
        if self.limit is None or done < 32 or done & (done - 1):
            return
        earlier = self._checkpoint
        self._checkpoint = self.spent
        if not earlier or not self.spent:
            return
        exponent = max(1.0, math.log2(self.spent / earlier))
        predicted = self.spent * (total / done) ** exponent
        if predicted > HOPELESS * self.limit:
            raise ExactTooCostly(
                f"exact values would need more than {self.limit} bits of work (about "
                f"{predicted:.0e} predicted after {done} of {total} pivots)"
            )

    def charge(self, value: Fraction) -> None:
        if self.limit is not None:
            self.spent += value.numerator.bit_length() + value.denominator.bit_length()
            if self.spent > self.limit:
                raise ExactTooCostly(f"exact values would need more than {self.limit} bits of work")


Row = tuple[dict[int, Fraction], Fraction]


@dataclass(frozen=True)
class ExactSolution:
    """Exact values over the maybe states, the (possibly improved) rows, and the rounds used."""

    values: list[Fraction]
    rows: np.ndarray
    improvements: int


def precision(solution: ExactSolution) -> Precision:
    rounds = solution.improvements
    return Precision(
        "exact",
        0.0,
        "exact: rational arithmetic, optimality verified exactly"
        + (f" (after {rounds} exact improvement rounds)" if rounds else ""),
    )


def all_values(solution: ExactSolution, system: MaybeSystem, outside: list) -> list:
    """Every state's exact value: ``outside`` (one per state) with Q? filled in."""
    values = list(outside)
    for i, s in enumerate(system.states.tolist()):
        values[s] = solution.values[i]
    return values


def require_exact_probabilities(mdp: MDP) -> None:
    """exact=True on a model with floating-point probabilities is the user's error."""
    if mdp.exact is None:
        raise RidegenError(
            "exact values need exact transition probabilities, and this model has none",
            hint="probabilities given as decimals, fractions or trial counts are exact; "
            "drop --exact to compute in floating point",
        )


def worth_trying(mdp: MDP, system: MaybeSystem) -> bool:
    """Whether exact=None should attempt exact values (within :data:`AUTO_EXACT_BUDGET`)."""
    return mdp.exact is not None and system.n_states <= AUTO_EXACT_STATES


def exact_rows(mdp: MDP, yes: np.ndarray, system: MaybeSystem) -> list[Row]:
    """Each row of the system in Fractions: coefficients over the maybe states, mass into Qyes."""
    exact = mdp.exact
    if exact is None:
        raise ValueError("the model has no exact probabilities")
    local = {int(s): i for i, s in enumerate(system.states)}
    numerator = exact.numerator.tolist()
    denominator = exact.denominator.tolist()
    targets = mdp.transition_target.tolist()
    starts = mdp.transition_start.tolist()
    rows: list[Row] = []
    for choice in system.choices.tolist():
        coefficients: dict[int, Fraction] = {}
        to_yes = Fraction(0)
        for k in range(starts[choice], starts[choice + 1]):
            t = targets[k]
            p = Fraction(numerator[k], denominator[k])
            j = local.get(t)
            if j is not None:
                coefficients[j] = p
            elif yes[t]:
                to_yes += p
        rows.append((coefficients, to_yes))
    return rows


def solve_chain_exact(
    rows: Sequence[Row | None], chosen: list[int], k: int, budget: Budget | None = None
) -> list[Fraction]:
    """Solve ``x = P x + b`` over the k maybe states exactly, P and b from the chosen rows.

    Gaussian elimination on the sparse rows of ``I - P`` in reverse Cuthill-McKee order (which
    keeps the fill near the band). A zero pivot means the chain has a closed class inside Q?:
    the policy is not proper, an internal error.
    """
    budget = budget if budget is not None else Budget(None)
    if k == 0:
        return []
    equations: list[dict[int, Fraction]] = []
    rhs: list[Fraction] = []
    for i in range(k):
        row = rows[chosen[i]]
        if row is None:
            raise ValueError("the policy takes an excluded choice")
        coefficients, to_yes = row
        equation = {j: -p for j, p in coefficients.items()}
        equation[i] = equation.get(i, Fraction(0)) + 1
        equations.append(equation)
        rhs.append(to_yes)
    order = _order(equations, k)
    position = [0] * k
    for place, i in enumerate(order):
        position[i] = place
    holders: list[set[int]] = [set() for _ in range(k)]
    for i, equation in enumerate(equations):
        for j in equation:
            if j != i:
                holders[j].add(i)
    for done, i in enumerate(order):
        budget.extrapolate(done, k)
        pivot_row = equations[i]
        pivot = pivot_row.get(i, Fraction(0))
        if pivot == 0:
            raise ValueError("the policy's chain does not leave Q? with probability 1")
        later = [r for r in holders[i] if position[r] > position[i]]
        for r in later:
            row = equations[r]
            factor = row.pop(i) / pivot
            for j, value in pivot_row.items():
                if j == i:
                    continue
                updated = row.get(j, Fraction(0)) - factor * value
                budget.charge(updated)
                if updated:
                    row[j] = updated
                    if j != r:
                        holders[j].add(r)
                else:
                    row.pop(j, None)
                    holders[j].discard(r)
            rhs[r] -= factor * rhs[i]
            budget.charge(rhs[r])
            holders[i].discard(r)
    x = [Fraction(0)] * k
    for i in reversed(order):
        row = equations[i]
        total = rhs[i]
        for j, value in row.items():
            if j != i:
                total -= value * x[j]
        x[i] = total / row[i]
        budget.charge(x[i])
    return x


def _order(equations: list[dict[int, Fraction]], k: int) -> list[int]:
    rows = [i for i, equation in enumerate(equations) for _ in equation]
    cols = [j for equation in equations for j in equation]
    pattern = sp.csr_array((np.ones(len(rows)), (rows, cols)), shape=(k, k))
    symmetric = sp.csr_array(pattern + pattern.T)
    return reverse_cuthill_mckee(symmetric, symmetric_mode=True).tolist()


def solve_exact(
    mdp: MDP,
    yes: np.ndarray,
    system: MaybeSystem,
    rows: np.ndarray,
    maximize: bool,
    budget: int | None = None,
) -> ExactSolution:
    """Exact values of the policy ``rows``, improved exactly until no choice is better.

    With a ``budget`` (bits, see :data:`AUTO_EXACT_BUDGET`) it raises :class:`ExactTooCostly`
    instead of running long.
    """
    return improve_exact(exact_rows(mdp, yes, system), system, rows, maximize, budget)


def improve_exact(
    exact: Sequence[Row | None],
    system: MaybeSystem,
    rows: np.ndarray,
    maximize: bool,
    budget: int | None = None,
) -> ExactSolution:
    """Policy iteration in Fractions from the proper policy ``rows``, switching a state only
    to a strictly better choice; rows given as None are never chosen."""
    spent = Budget(budget)
    k = system.n_states
    chosen = [int(r) for r in rows]
    row_start = system.row_start.tolist()
    improvements = 0
    while True:
        x = solve_chain_exact(exact, chosen, k, spent)
        switched = False
        for i in range(k):
            best_row, best = chosen[i], x[i]
            for r in range(row_start[i], row_start[i + 1]):
                row = exact[r]
                if row is None:
                    continue
                coefficients, constant = row
                value = constant + sum((p * x[j] for j, p in coefficients.items()), Fraction(0))
                spent.charge(value)
                if (value > best) if maximize else (value < best):
                    best_row, best = r, value
            if best_row != chosen[i]:
                chosen[i] = best_row
                switched = True
        if not switched:
            return ExactSolution(x, np.asarray(chosen, dtype=np.int64), improvements)
        improvements += 1
