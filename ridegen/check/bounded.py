"""Step-bounded properties by backward induction: P[ phi U<=k psi ], P[ X psi ], R[ C<=k ],
R[ I=k ].

All are one recursion over the steps left: ``x_0`` is given (psi's indicator; no reward;
the state rewards), and ``x_{i+1} = opt_a (c_a + P_a x_i)`` at the states that step (phi and
not psi; everywhere; for X, one step everywhere), while the others keep ``x_0``; ``c_a`` is
the choice's reward (0 for probabilities). A lower step bound k1 (``U[k1,k2]``, ``U>=k1``)
starts from the until after it and takes k1 steps through phi, where the others are 0. The
optimal policy depends on the steps left, so the result gives the first choice, with all k
steps to go. A step that leaves the values unchanged has reached a fixed
point, which every further step repeats: a bound of 10^9 steps stops there.

Where the model's probabilities are exact (and rewards short decimals), small models get exact
values, as unbounded properties do: the recursion runs on integers, ``x_i = N_i / (R L^i)``
with L the least common multiple of the probabilities' denominators and R that of the
rewards', so each step is integer products and sums, and exact ties choose the first choice.
Its cost grows with the square of the steps (the numerators gain log2 L bits a step), so the
default gives up at the exact solver's budget and keeps the floats.

In floating point, the error is bounded as the recursion runs. Min and max do not expand
distances, and an exact distribution keeps at most its mass among the stepping states (at most
1; the other states' values are exact), so the distance from the exact values is at most that
mass times the last step's distance plus the step's own rounding. Values and rewards are
non-negative, so that rounding (the sum's, and the doubles' distance from the model's numbers)
is bounded relative to the row's value: :func:`~ridegen.check.policy.relative_rounding`. A
fixed point repeats its last step's rounding for every step left; where every choice leaves
the stepping states with some probability (until), those errors fade.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Protocol

import numpy as np

from ridegen.arrays import GroupReduction, first_in_groups
from ridegen.check import exact as exact_solver
from ridegen.check.graph import check_sets
from ridegen.check.iterate import Precision
from ridegen.check.policy import ROUNDING, DataError, model_data_error, relative_rounding
from ridegen.check.rewards import choice_rewards, decimal_rewards, refuse_negative
from ridegen.errors import RidegenError
from ridegen.mdp import MDP

REWARD_ERROR = 3 * ROUNDING
"""How far a reward's double may lie from the model's number (a state's and an action's
reward added), relative to it."""


@dataclass
class BoundedResult:
    """A step-bounded property: values over all states and the optimal first choice.

    ``first_choice`` is the optimal choice with all ``steps`` to go (global choice index; -1
    where no choice is taken: psi states and states outside phi for until, and everywhere when
    steps = 0). ``exact_values`` are Fractions where the recursion ran exactly.
    """

    values: np.ndarray
    first_choice: np.ndarray
    steps: int
    precision: Precision
    exact_values: list[Fraction] | None = None
    method: str = "backward induction"
    stats: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Induction:
    """The recursion of the module docstring: ``start`` is x_0, ``constants`` c per choice,
    ``stepping`` the states that step; ``start_error`` and ``constant_error`` how far the
    doubles of x_0 and c may lie from the model's numbers, relative to them, and
    ``start_bound`` how far x_0 may lie from its exact value (it was computed). ``resting``:
    the values of the states that do not step after the first step (default: x_0's)."""

    mdp: MDP
    start: np.ndarray
    constants: np.ndarray
    stepping: np.ndarray
    steps: int
    maximize: bool
    start_error: float = 0.0
    constant_error: float = 0.0
    start_bound: float = 0.0
    resting: np.ndarray | None = None


def bounded_until(
    mdp: MDP,
    phi: np.ndarray,
    psi: np.ndarray,
    steps: int,
    maximize: bool,
    exact: bool | None = None,
) -> BoundedResult:
    """P{max,min}=? [ phi U<=steps psi ]. ``exact`` as for :func:`ridegen.check.reach.until`:
    None tries exact values on small models with exact probabilities, True insists, False
    keeps to floats."""
    phi, psi = check_sets(mdp, phi, psi)
    _check_steps(steps)
    induction = Induction(
        mdp, psi.astype(np.float64), np.zeros(mdp.n_choices), phi & ~psi, int(steps), maximize
    )
    exact_start = [Fraction(int(v)) for v in psi.tolist()]
    return _solve(induction, exact, exact_start, [Fraction(0)] * mdp.n_choices)


class Solved(Protocol):
    """What :func:`delayed_until` takes from the until after the lower bound (a bounded or a
    reachability result)."""

    values: np.ndarray
    exact_values: list[Fraction] | None
    precision: Precision
    stats: dict


def delayed_until(
    mdp: MDP,
    phi: np.ndarray,
    low: int,
    later: Solved,
    maximize: bool,
    exact: bool | None = None,
) -> BoundedResult:
    """P{max,min}=? [ phi U[low,high] psi ] (or ``U>=low``) from ``later``, the values of
    ``phi U<=high-low psi`` (or of the unbounded until): psi counts only from step low on, so
    the first low steps stay in phi (elsewhere the value is 0) and then the until starts."""
    _check_steps(low)
    phi, _ = check_sets(mdp, phi, phi)
    claimed = later.precision
    induction = Induction(
        mdp, later.values, np.zeros(mdp.n_choices), phi, int(low), maximize,
        start_error=ROUNDING, resting=np.zeros(mdp.n_states),
        start_bound=claimed.bound if claimed.bound is not None else math.inf,
    )  # fmt: skip
    if later.exact_values is None:
        result = floating_induction(induction)
        reason = later.stats.get("exact_skipped")
        if reason is not None:
            result.stats["exact_skipped"] = reason
    else:
        result = _solve(induction, exact, list(later.exact_values), [Fraction(0)] * mdp.n_choices)
    if result.precision.kind != "exact":
        kind = claimed.kind if claimed.kind in ("estimated", "policy", "none") else "sound"
        result.precision = Precision(
            kind, result.precision.bound, f"{result.precision}; after them: {claimed}"
        )
    result.stats["low"] = low
    return result


def next_step(
    mdp: MDP, psi: np.ndarray, maximize: bool, exact: bool | None = None
) -> BoundedResult:
    """P{max,min}=? [ X psi ]: one step of the recursion from psi's indicator, taken in every
    state (psi states too: X looks past them)."""
    _, psi = check_sets(mdp, np.ones(mdp.n_states, dtype=bool), psi)
    everywhere = np.ones(mdp.n_states, dtype=bool)
    induction = Induction(mdp, psi.astype(np.float64), np.zeros(mdp.n_choices), everywhere, 1,
                          maximize)  # fmt: skip
    exact_start = [Fraction(int(v)) for v in psi.tolist()]
    return _solve(induction, exact, exact_start, [Fraction(0)] * mdp.n_choices)


def cumulative_reward(
    mdp: MDP,
    state_rewards: np.ndarray,
    action_rewards: np.ndarray,
    steps: int,
    maximize: bool,
    exact: bool | None = None,
) -> BoundedResult:
    """R[ C<=k ]: the reward accumulated in the first k steps."""
    _check_steps(steps)
    rewards = choice_rewards(mdp, state_rewards, action_rewards)
    everywhere = np.ones(mdp.n_states, dtype=bool)
    induction = Induction(
        mdp, np.zeros(mdp.n_states), rewards, everywhere, int(steps), maximize,
        constant_error=REWARD_ERROR,
    )  # fmt: skip
    constants = decimal_rewards(rewards) if exact is not False else None
    return _solve(induction, exact, [Fraction(0)] * mdp.n_states, constants)


def instantaneous_reward(
    mdp: MDP, state_rewards: np.ndarray, steps: int, maximize: bool, exact: bool | None = None
) -> BoundedResult:
    """R[ I=k ]: the state reward expected at step k."""
    _check_steps(steps)
    refuse_negative(mdp, state_rewards, np.zeros(mdp.n_choices))
    start = state_rewards.astype(np.float64)
    everywhere = np.ones(mdp.n_states, dtype=bool)
    induction = Induction(
        mdp, start, np.zeros(mdp.n_choices), everywhere, int(steps), maximize,
        start_error=REWARD_ERROR,
    )  # fmt: skip
    exact_start = decimal_rewards(start) if exact is not False else None
    return _solve(induction, exact, exact_start, [Fraction(0)] * mdp.n_choices)


def _check_steps(steps: int) -> None:
    if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 0:
        raise RidegenError(f"the step bound must be a non-negative integer, got {steps!r}")


def _solve(
    induction: Induction,
    exact: bool | None,
    exact_start: list[Fraction] | None,
    exact_constants: list[Fraction] | None,
) -> BoundedResult:
    """Exact values where asked (``exact``) or worth trying (None: a small exact model, within
    the exact solver's budget), else the floats."""
    mdp = induction.mdp
    if exact:
        exact_solver.require_exact_probabilities(mdp)
        if exact_start is None or exact_constants is None:
            raise RidegenError(
                "exact values need rewards that are decimals of at most six places",
                hint="drop --exact to compute in floating point",
            )
        everything = exact_solver.Budget(None)
        progress = exact_solver.Progress(True)
        return exact_induction(induction, exact_start, exact_constants, everything, progress)
    result = floating_induction(induction)
    if exact is False or mdp.exact is None:
        return result
    if exact_start is None or exact_constants is None:
        result.stats["exact_skipped"] = "a reward is not a short decimal"
        return result
    if mdp.n_states > exact_solver.AUTO_EXACT_STATES:
        result.stats["exact_skipped"] = (
            f"{mdp.n_states} states, more than the {exact_solver.AUTO_EXACT_STATES} the "
            "default tries exactly (--exact computes them anyway)"
        )
        return result
    try:
        budget = exact_solver.Budget(exact_solver.AUTO_EXACT_BUDGET)
        return exact_induction(induction, exact_start, exact_constants, budget)
    except exact_solver.ExactTooCostly as e:
        result.stats["exact_skipped"] = f"{e} (--exact computes them anyway)"
        return result


def floating_induction(induction: Induction) -> BoundedResult:
    """The recursion in doubles, with the error bound of the module docstring."""
    mdp, steps, stepping = induction.mdp, induction.steps, induction.stepping
    reduce = np.maximum if induction.maximize else np.minimum
    choices_of_states = GroupReduction(mdp.choice_start)
    constants = induction.constants
    data = model_data_error(mdp, np.arange(mdp.n_choices))
    # per choice, relative to its value: the rounding of its sum, and the doubles' distance
    # from the model's numbers (of the rewards: their decimals')
    relative = relative_rounding(
        np.diff(mdp.transition_start), DataError(data.matrix, induction.constant_error)
    )
    stepping_choice = stepping[mdp.choice_state]
    kept = _kept_mass(mdp, stepping, stepping_choice, data.matrix)
    x = induction.start.copy()
    resting = induction.start if induction.resting is None else induction.resting
    error = induction.start_error * float(np.max(np.abs(x), initial=0.0)) + induction.start_bound
    first = np.full(mdp.n_states, -1, dtype=np.int64)
    fixed_after: int | None = None
    progress = exact_solver.Progress(True, "backward induction in floating point")
    # Where the states that do not step rest at other values than x_0's (a lower bound's
    # first steps), x_0's error reaches the first step through all of its mass.
    first_carry = kept if induction.resting is None else 1.0
    for step in range(steps):
        carry = first_carry if step == 0 else kept
        progress.report(f"step {step + 1} of {steps}")
        q = constants + mdp.matrix @ x
        best = choices_of_states.reduce(reduce, q)
        following = np.where(stepping, best, resting)
        rounding = relative[stepping_choice] * q[stepping_choice]
        step_error = float(np.max(rounding, initial=0.0)) * (1 + 8 * ROUNDING)
        last = step == steps - 1 or np.array_equal(following, x)
        x = following
        if last:  # this step and every one after it repeat this rounding
            if carry != kept:
                error = _after(carry * error + step_error, step_error, kept, steps - step - 1)
            else:
                error = _after(error, step_error, kept, steps - step)
            attaining = first_in_groups(q == best[mdp.choice_state], mdp.choice_start)
            first = np.where(stepping, attaining, -1)
            if step < steps - 1:
                fixed_after = step
            break
        error = carry * error + step_error
    statement = f"{_count(steps)} in floating point{_fixed(fixed_after)}"
    statement += (
        f"; error <= {error:.1e} (each step's rounding and the doubles' distance from the "
        "model's numbers, added up over the steps)"
    )
    precision = Precision("sound", error, statement)
    stats = {"steps": steps, "fixed_after": fixed_after}
    return BoundedResult(x, first, steps, precision, stats=stats)


def _kept_mass(
    mdp: MDP, stepping: np.ndarray, stepping_choice: np.ndarray, data_error: float
) -> float:
    """The most probability any choice of a stepping state keeps among the stepping states,
    in the model's exact numbers: the factor by which an error there can carry over to the
    next step (the other states' values are exact). Below 1 the error stays bounded."""
    if not stepping_choice.any():
        return 0.0
    staying = np.where(stepping[mdp.transition_target], mdp.transition_probability, 0.0)
    inside = np.add.reduceat(np.append(staying, 0.0), mdp.transition_start[:-1])
    most = float(inside[stepping_choice].max()) * (1 + data_error) * (1 + 8 * ROUNDING)
    return min(most, 1.0)


def _after(error: float, step_error: float, kept: float, steps: int) -> float:
    """The error after ``steps`` more steps, each adding ``step_error`` to ``kept`` times the
    one before."""
    if kept >= 1.0:
        return error + steps * step_error
    carried = kept**steps
    return carried * error + step_error * (1.0 - carried) / (1.0 - kept) * (1 + 8 * ROUNDING)


def exact_induction(
    induction: Induction,
    start: list[Fraction],
    constants: list[Fraction],
    budget: exact_solver.Budget,
    progress: exact_solver.Progress | None = None,
) -> BoundedResult:
    """The recursion on integers (module docstring), charging ``budget`` for its work and
    telling ``progress`` how far it is."""
    mdp, steps, stepping = induction.mdp, induction.steps, induction.stepping
    exact = mdp.exact
    assert exact is not None
    denominators = {int(d) for d in np.unique(exact.denominator).tolist()}
    scale = math.lcm(*denominators) if denominators else 1  # L
    unit = math.lcm(*(v.denominator for v in [*start, *constants]))  # R
    weights = np.array(
        [int(n) * (scale // int(d)) for n, d in zip(exact.numerator.tolist(),
                                                     exact.denominator.tolist(), strict=True)],
        dtype=object,
    )  # fmt: skip
    numerators = np.array([v.numerator * (unit // v.denominator) for v in start], dtype=object)
    gamma = np.array([v.numerator * (unit // v.denominator) for v in constants], dtype=object)
    fixed = numerators.copy()  # the states that do not step keep x_0: N_0 L^i
    if induction.resting is not None:
        assert not induction.resting.any(), "exact resting values other than 0"
        fixed[:] = 0
    reduce = np.maximum if induction.maximize else np.minimum
    choices_of_states = GroupReduction(mdp.choice_start)
    targets = mdp.transition_target
    n = numerators
    power = 1  # L^i
    first = np.full(mdp.n_states, -1, dtype=np.int64)
    fixed_after: int | None = None
    budget.activity = f"{steps} steps of exact backward induction"
    for step in range(steps):
        bits = max(int(v).bit_length() for v in n.tolist()) if n.size else 0
        budget.charge_entries(len(targets), bits + scale.bit_length())
        if progress is not None:
            progress.report(f"step {step + 1} of {steps} (numerators of {bits} bits)")
        power *= scale
        q = gamma * power + exact_solver.integer_row_sums(mdp.transition_start, targets, weights, n)
        best = choices_of_states.reduce(reduce, q)
        following = np.where(stepping, best, fixed * power)
        last = step == steps - 1 or bool(np.all(following == n * scale))
        n = following
        if last:
            attaining = first_in_groups(q == best[mdp.choice_state], mdp.choice_start)
            first = np.where(stepping, attaining, -1)
            if step < steps - 1:
                fixed_after = step
            break
    values = [Fraction(int(v), unit * power) for v in n.tolist()]
    statement = f"exact: rational arithmetic over {_count(steps)}"
    precision = Precision("exact", 0.0, statement + _fixed(fixed_after))
    floats = np.array([float(v) for v in values])
    stats = {"steps": steps, "fixed_after": fixed_after}
    return BoundedResult(floats, first, steps, precision, values, stats=stats)


def _count(steps: int) -> str:
    return "1 step" if steps == 1 else f"{steps} steps"


def _fixed(fixed_after: int | None) -> str:
    if fixed_after is None:
        return ""
    if fixed_after == 0:
        return " (no step changes a value)"
    step = "step" if fixed_after == 1 else "steps"
    return f" (no value changes after {fixed_after} {step})"
