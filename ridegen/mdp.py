"""The MDP type where export and check meet.

A Markov decision process M = (Q, q0, Act, Steps, L) in the paper's words (Def. 1), stored as
sparse arrays so that models of millions of states fit:

- states 0..n-1, each with a name (a region pair such as ``R1-I2``) or a variable valuation;
- choices in CSR form: the choices of state s are ``choice_start[s]:choice_start[s+1]``, each
  with an action label (``actions[choice_action[c]]``);
- transitions in CSR form per choice: the targets and probabilities of choice c are
  ``transition_start[c]:transition_start[c+1]`` (targets sorted, no repeats);
- labels as boolean arrays over states.

Where the input is exact (trial counts, decimal or fractional probabilities) the exact
probabilities travel beside the floats as int64 numerators and denominators.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ridegen.arrays import group_starts

INT64_MAX = np.iinfo(np.int64).max


@dataclass(frozen=True)
class Variable:
    """A state variable: an integer range or a Boolean (stored as 0/1)."""

    name: str
    low: int
    high: int
    is_bool: bool = False

    def show(self, value: int) -> str:
        if self.is_bool:
            return "true" if value else "false"
        return str(int(value))


@dataclass(frozen=True)
class ExactProbabilities:
    """Exact transition probabilities numerator[k] / denominator[k] (reduced, positive):
    int64 arrays, or arrays of Python integers where some part does not fit in int64 (a
    decimal of 19 or more digits)."""

    numerator: np.ndarray
    denominator: np.ndarray

    def fraction(self, k: int) -> Fraction:
        return Fraction(int(self.numerator[k]), int(self.denominator[k]))

    @staticmethod
    def from_fractions(values: Sequence[Fraction]) -> ExactProbabilities:
        """Pack fractions into arrays: int64 where every part fits, else Python integers."""
        numerators = [value.numerator for value in values]
        denominators = [value.denominator for value in values]
        fits = all(d <= INT64_MAX for d in denominators) and all(
            abs(n) <= INT64_MAX for n in numerators
        )
        dtype = np.int64 if fits else object
        return ExactProbabilities(
            np.array(numerators, dtype=dtype), np.array(denominators, dtype=dtype)
        )


NOT_RATIONAL = "some probability is not a rational number"
BEYOND_INT64 = (
    "exact ones would need integers beyond 64 bits, which ridegen's builder does not hold"
)
"""Why a built model's probabilities are floating-point (:attr:`MDP.floating`)."""

UNBOUNDED_EXACT = "Storm's exact engine (storm --exact), whose integers are unbounded"
"""Where to turn when the exact numbers are :data:`BEYOND_INT64` (the hints that say so)."""


@dataclass(eq=False)
class MDP:
    """A finite MDP with one initial state, in sparse form (see the module docstring)."""

    choice_start: np.ndarray
    choice_action: np.ndarray
    actions: tuple[str, ...]
    transition_start: np.ndarray
    transition_target: np.ndarray
    transition_probability: np.ndarray
    initial_state: int
    labels: dict[str, np.ndarray] = field(default_factory=dict)
    state_names: list[str] | None = None
    variables: tuple[Variable, ...] = ()
    state_values: np.ndarray | None = None
    exact: ExactProbabilities | None = None
    deadlocks: np.ndarray | None = None
    floating: str | None = None
    """Why the probabilities are floating-point where the builder knows (see ``exact``)."""

    # sizes -----------------------------------------------------------------------------

    @property
    def n_states(self) -> int:
        return len(self.choice_start) - 1

    @property
    def n_choices(self) -> int:
        return len(self.choice_action)

    @property
    def n_transitions(self) -> int:
        return len(self.transition_target)

    # derived arrays ----------------------------------------------------------------------

    @cached_property
    def matrix(self) -> sp.csr_array:
        """The choice-by-state transition matrix: row c is the distribution of choice c."""
        return sp.csr_array(
            (self.transition_probability, self.transition_target, self.transition_start),
            shape=(self.n_choices, self.n_states),
        )

    @cached_property
    def choice_state(self) -> np.ndarray:
        """For each choice, the state it belongs to."""
        return np.repeat(np.arange(self.n_states, dtype=np.int64), np.diff(self.choice_start))

    @cached_property
    def transition_choice(self) -> np.ndarray:
        """For each transition entry, the choice it belongs to."""
        return np.repeat(np.arange(self.n_choices, dtype=np.int64), np.diff(self.transition_start))

    @cached_property
    def dyadic_probabilities(self) -> bool:
        """Whether every probability is exactly a fraction k / 2^m with m <= 53 and its double
        is that fraction: then the doubles are the model's exact numbers, and so are the sums
        of any of them within one distribution (used by error bounds)."""
        exact = self.exact
        if exact is None or exact.denominator.dtype != np.int64:
            return False
        denominator = exact.denominator
        if np.any((denominator & (denominator - 1)) != 0) or np.any(denominator > 2**53):
            return False
        scaled = self.transition_probability * denominator.astype(np.float64)
        return bool(np.array_equal(scaled, exact.numerator.astype(np.float64)))

    def choices_of(self, state: int) -> range:
        return range(int(self.choice_start[state]), int(self.choice_start[state + 1]))

    def action_of(self, choice: int) -> str:
        return self.actions[int(self.choice_action[choice])]

    def distribution(self, choice: int) -> dict[int, float]:
        lo, hi = int(self.transition_start[choice]), int(self.transition_start[choice + 1])
        return {
            int(t): float(p)
            for t, p in zip(
                self.transition_target[lo:hi], self.transition_probability[lo:hi], strict=True
            )
        }

    def exact_distribution(self, choice: int) -> dict[int, Fraction] | None:
        if self.exact is None:
            return None
        lo, hi = int(self.transition_start[choice]), int(self.transition_start[choice + 1])
        return {int(self.transition_target[k]): self.exact.fraction(k) for k in range(lo, hi)}

    # naming ---------------------------------------------------------------------------

    def state_name(self, state: int) -> str:
        """A state's name: its region pair, its variable values, or its number."""
        if self.state_names is not None:
            return self.state_names[state]
        if self.state_values is not None and self.variables:
            values = self.state_values[state]
            return (
                "("
                + ",".join(
                    f"{v.name}={v.show(x)}" for v, x in zip(self.variables, values, strict=True)
                )
                + ")"
            )
        return str(state)

    def state_names_of(self, states: np.ndarray | None = None) -> list[str]:
        """The :meth:`state_name` of each of ``states`` (every state by default), in that
        order: each variable's distinct values are shown once (a state at a time took 3 us a
        variable)."""
        chosen = np.arange(self.n_states) if states is None else np.asarray(states)
        if self.state_names is not None:
            return [self.state_names[s] for s in chosen.tolist()]
        if self.state_values is None or not self.variables:
            return [str(s) for s in chosen.tolist()]
        columns = []
        for v, column in zip(self.variables, self.state_values[chosen].T, strict=True):
            distinct, index = np.unique(column, return_inverse=True)
            shown = np.array([f"{v.name}={v.show(x)}" for x in distinct.tolist()], dtype=object)
            columns.append(shown[index].tolist())
        return ["(" + ",".join(parts) + ")" for parts in zip(*columns, strict=True)]

    def state_tuple(self, state: int) -> str:
        """PRISM's form of a state in .sta and strategy files: ``(1,0,true)``."""
        if self.state_values is not None and self.variables:
            values = self.state_values[state]
            return (
                "(" + ",".join(v.show(x) for v, x in zip(self.variables, values, strict=True)) + ")"
            )
        return f"({state})"

    # construction -----------------------------------------------------------------------

    @staticmethod
    def from_choices(
        n_states: int,
        choices: Iterable[tuple[int, str, Mapping[int, Fraction | float]]],
        initial_state: int,
        labels: Mapping[str, Iterable[int]] | None = None,
        state_names: list[str] | None = None,
        variables: tuple[Variable, ...] = (),
        state_values: np.ndarray | None = None,
    ) -> MDP:
        """Build from (state, action, {target: probability}) triples, grouped by state.

        Choices must come in state order; within a state they keep the given order.
        Probabilities given as Fractions are kept exactly.
        """
        action_index: dict[str, int] = {}
        counts = np.zeros(n_states, dtype=np.int64)
        choice_action: list[int] = []
        transition_start = [0]
        targets: list[int] = []
        probabilities: list[float] = []
        fractions: list[Fraction] = []
        all_exact = True
        previous = -1
        for state, action, distribution in choices:
            if state < previous:
                raise ValueError("choices must be grouped by state in increasing order")
            previous = state
            counts[state] += 1
            choice_action.append(action_index.setdefault(action, len(action_index)))
            for target in sorted(distribution):
                p = distribution[target]
                targets.append(target)
                probabilities.append(float(p))
                if isinstance(p, Fraction | int):
                    fractions.append(Fraction(p))
                else:
                    all_exact = False
            transition_start.append(len(targets))
        choice_start = group_starts(counts)
        label_arrays: dict[str, np.ndarray] = {}
        for name, members in (labels or {}).items():
            array = np.zeros(n_states, dtype=bool)
            array[list(members)] = True
            label_arrays[name] = array
        mdp = MDP(
            choice_start=choice_start,
            choice_action=np.asarray(choice_action, dtype=np.int32),
            actions=tuple(action_index),
            transition_start=np.asarray(transition_start, dtype=np.int64),
            transition_target=np.asarray(targets, dtype=np.int64),
            transition_probability=np.asarray(probabilities, dtype=np.float64),
            initial_state=initial_state,
            labels=label_arrays,
            state_names=state_names,
            variables=variables,
            state_values=state_values,
            exact=ExactProbabilities.from_fractions(fractions) if all_exact else None,
        )
        mdp.validate()
        return mdp

    # invariants ------------------------------------------------------------------------

    def validate(self) -> None:
        """Check the structural invariants; raise ValueError (an internal error) if broken.

        A few whole-array passes and nothing kept: the builders check every model they make,
        tens of millions of transitions at a time.
        """
        n, m, k = self.n_states, self.n_choices, self.n_transitions
        if n < 1:
            raise ValueError("an MDP needs at least one state")
        if not 0 <= self.initial_state < n:
            raise ValueError(f"initial state {self.initial_state} out of range")
        if self.choice_start[0] != 0 or self.choice_start[-1] != m:
            raise ValueError("choice_start does not cover the choices")
        choices = np.diff(self.choice_start)
        if choices.min() < 1:
            state = int(np.argmax(choices < 1))
            raise ValueError(f"state {self.state_name(state)} has no choice")
        starts = self.transition_start
        if len(starts) != m + 1 or starts[0] != 0 or starts[-1] != k:
            raise ValueError("transition_start does not cover the transitions")
        if np.diff(starts).min() < 1:
            raise ValueError("a choice has an empty distribution")
        if len(self.transition_probability) != k:
            raise ValueError("transition arrays differ in length")
        target = self.transition_target
        if target.min() < 0 or target.max() >= n:
            raise ValueError("a transition target is out of range")
        if self.choice_action.min() < 0 or self.choice_action.max() >= len(self.actions):
            raise ValueError("a choice action is out of range")
        # Targets rise within a choice: they may fall (or repeat) only where a choice begins.
        falls = target[1:] <= target[:-1]
        falls[starts[1:-1] - 1] = False
        if falls.any():
            raise ValueError("targets of a choice must be sorted and distinct")
        p = self.transition_probability
        if not (p.min() > 0 and p.max() <= 1):  # NaN fails both
            raise ValueError("a transition probability is outside (0, 1]")
        sums = np.add.reduceat(p, starts[:-1])
        off = np.abs(sums - 1.0)
        c = int(np.argmax(off))
        if off[c] > 1e-9:
            raise ValueError(f"choice {c} sums to {float(sums[c])!r}, not 1")
        if self.exact is not None:
            self._validate_exact()
        for name, array in self.labels.items():
            if array.shape != (n,) or array.dtype != bool:
                raise ValueError(f"label {name!r} is not a boolean array over the states")
        if self.state_names is not None and len(self.state_names) != n:
            raise ValueError("state_names has the wrong length")
        if self.state_values is not None and self.state_values.shape != (n, len(self.variables)):
            raise ValueError("state_values has the wrong shape")

    def _validate_exact(self) -> None:
        exact = self.exact
        assert exact is not None
        num, den = exact.numerator, exact.denominator
        shape = self.transition_probability.shape
        if num.shape != shape or den.shape != shape:
            raise ValueError("exact probabilities differ in length from the floats")
        if num.min() <= 0 or den.min() <= 0:
            raise ValueError("an exact probability is not positive")
        starts = self.transition_start
        skip = np.zeros(self.n_choices, dtype=bool)
        if num.dtype == object or den.dtype == object:
            fits = ((num <= INT64_MAX) & (den <= INT64_MAX)).astype(bool)
            skip = ~np.logical_and.reduceat(fits, starts[:-1])
            num = np.where(fits, num, 1).astype(np.int64)
            den = np.where(fits, den, 1).astype(np.int64)
        for c in np.flatnonzero(_undecided_exact_sums(num, den, starts, skip)):
            total = _fraction_sum(exact.numerator, exact.denominator, starts, int(c))
            if total != 1:
                raise ValueError(f"choice {c} sums to {total}, not exactly 1")

    def summary(self) -> str:
        return f"{self.n_states} states, {self.n_choices} choices, {self.n_transitions} transitions"


_DENOMINATOR_TABLE = 1 << 20
"""Models whose denominators are all at most this are summed over one common multiple."""


def _undecided_exact_sums(
    num: np.ndarray, den: np.ndarray, starts: np.ndarray, skip: np.ndarray
) -> np.ndarray:
    """Check in int64 that each choice's exact probabilities (positive) sum to 1, scaled to
    a common multiple of their denominators; raise ValueError for a choice that does not.

    The few distinct denominators of most models have one small common multiple; otherwise
    each choice is scaled to the lcm of its own. The choices skipped, and those whose sums
    could overflow int64, are returned undecided.
    """
    sizes = np.diff(starts)
    largest = int(num.max())
    common = _common_multiple(den, largest * int(sizes.max()))
    multiple: np.ndarray | int
    if common is not None:
        multiple, scale = common
        terms = np.take(scale, den)
        np.multiply(terms, num, out=terms)
        total = np.add.reduceat(terms, starts[:-1])
        undecided = skip
    else:
        # lcm.reduceat wraps around on overflow: a choice's result serves where it is a common
        # multiple of its denominators after all, and the sum stays clear of overflow.
        multiple = np.lcm.reduceat(den, starts[:-1])
        spread = np.repeat(multiple, sizes)
        scale = spread // den
        divides = np.logical_and.reduceat(scale * den == spread, starts[:-1])
        undecided = (
            skip
            | ~divides
            | (multiple == 0)
            | (np.abs(multiple.astype(np.float64)) * largest * sizes >= float(1 << 62))
        )
        total = np.add.reduceat(num * scale, starts[:-1])
    bad = (total != multiple) & ~undecided
    if bad.any():
        c = int(np.argmax(bad))
        raise ValueError(f"choice {c} sums to {_fraction_sum(num, den, starts, c)}, not exactly 1")
    return undecided


def _common_multiple(den: np.ndarray, factor: int) -> tuple[int, np.ndarray] | None:
    """The lcm of the denominators and, indexed by denominator, the scale of each up to it:
    where the denominators are small enough for a table, and factor times the lcm fits in
    int64."""
    top = int(den.max())
    if top > _DENOMINATOR_TABLE:
        return None
    present = np.flatnonzero(np.bincount(den))
    common = math.lcm(*present.tolist())
    if common * factor > INT64_MAX:
        return None
    scale = np.zeros(top + 1, dtype=np.int64)
    scale[present] = [common // int(d) for d in present]
    return common, scale


def _fraction_sum(num: np.ndarray, den: np.ndarray, starts: np.ndarray, choice: int) -> Fraction:
    lo, hi = int(starts[choice]), int(starts[choice + 1])
    return sum((Fraction(int(num[t]), int(den[t])) for t in range(lo, hi)), Fraction(0))
