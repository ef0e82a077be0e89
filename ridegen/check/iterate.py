"""Iterative solvers over Q?: value iteration, interval iteration, policy iteration.

All three work on a :class:`~ridegen.check.policy.MaybeSystem` and return a :class:`Solution`:
values over the maybe states, a policy (one row per maybe state) and an honest
:class:`Precision`. Each iteration is a sparse matrix-vector product and a reduction over
the rows of each state, so the cost per iteration is linear in the transitions.

- Value iteration (Jacobi, from 0) gives lower bounds; its stopping rule estimates the error
  from the observed rate of convergence, which is not a guarantee (PRISM's default is the same
  kind of estimate, on the change alone).
- Interval iteration (Haddad & Monmege 2018; Baier et al., CAV 2017) iterates a lower bound
  from 0 and an upper bound from 1. For Pmax the upper bound would get stuck in end components
  of Q?, so the maximal end components of Q? are collapsed first (de Alfaro's quotient): in the
  quotient every choice leaves its component with positive probability, there is no end
  component left, and both bounds converge to the one fixpoint. For Pmin nothing is needed:
  Q? has no end component after Prob0E. Upper bounds are also guessed and verified
  (optimistic value iteration) so that slow upper bounds do not dominate. The final interval
  is sound (up to rounding).
- Policy iteration starts from a proper policy, evaluates it with a sparse linear solve and
  improves it with a look-ahead of a few Bellman steps (modified policy iteration), keeping
  it proper; rounds end when no choice improves by more than a tolerance.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace

import numpy as np

from ridegen.check.optimality import Optimality, certify_optimality
from ridegen.check.policy import (
    EXACT_DATA,
    ChainSolver,
    Factoring,
    MaybeSystem,
    attractor,
    collapse_end_components,
    ill_conditioned,
    max_policy,
    min_policy,
    most_probable_policy,
    reaching_yes,
    sum_rounding,
)

BELLMAN_TOLERANCE = 1e-12
"""A choice counts as an improvement only if it beats the current one by more than this,
relative to the state's value (probabilities and expected rewards alike)."""

NEGLIGIBLE_GAIN = 1e-16
"""Nor if it beats it by no more than this, absolutely (times the state's value, where that is
above 1): no claimed precision is that fine. A map whose states far from a costly region are
worth 1e-30 to 1e-74 (the chance of ever slipping into it) made Rmin chase such gains, real
ones, one state further a round for 60 rounds, into policies that dawdle for 10^17 steps to
avoid it, whose values' error could then no longer be bounded. Not relative to the largest
value: a gain of 1e-5 at a state worth 10 beside one worth 10^12 is a real choice."""

LOOKAHEAD = 30
"""Bellman steps taken from a policy's values before choosing the next policy."""

TIE_TOLERANCE = 1e-13
"""Look-ahead values of a state's rows this close to its best count as ties (solve rounding)."""

DECREASE_SLACK = 1e-9
"""A look-ahead round whose policy loses more than this anywhere hands the next round to the
classic switch."""

MONOTONE_SLACK = 1e-13
"""Rounding slack when checking that a choice does not decrease a bound."""


@dataclass(frozen=True)
class Precision:
    """What is claimed about the computed values.

    ``kind`` is one of ``exact`` (rational arithmetic, verified), ``sound`` (a proven interval:
    ``bound`` bounds |value - true value| up to floating-point rounding), ``verified`` (the
    values are those of the returned policy, from its own linear solve; ``bound`` covers both
    their distance from that policy's exact values and from the optimum, see
    :mod:`ridegen.check.optimality`), ``policy`` (as ``verified``, but ``bound`` covers the
    policy's values only: no certificate of optimality was found), ``estimated`` (no guarantee;
    ``bound`` is an estimate) or ``none`` (the method did not converge).
    """

    kind: str
    bound: float | None
    statement: str

    def __str__(self) -> str:
        return self.statement


@dataclass
class Solution:
    """Values over the maybe states, the policy (local row per maybe state) and what is known.

    ``lower`` and ``upper`` are the final bounds of interval iteration (None for the others).
    """

    values: np.ndarray
    rows: np.ndarray
    method: str
    converged: bool
    precision: Precision
    stats: dict = field(default_factory=dict)
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None


# ----------------------------------------------------------------------------------------------
# Value iteration


class _Rate:
    """The estimated distance to the limit of a converging sequence, from its changes."""

    def __init__(self) -> None:
        self.ratios: list[float] = []
        self.previous: float | None = None

    def update(self, change: float) -> float:
        estimate = float("inf")
        if change == 0.0:
            estimate = 0.0
        elif self.previous:
            self.ratios = [*self.ratios[-9:], change / self.previous]
            rate = max(self.ratios)
            if len(self.ratios) >= 3 and rate < 1.0:
                estimate = change * rate / (1.0 - rate)
        self.previous = change
        return estimate


def monotone_policy(system: MaybeSystem, x: np.ndarray, maximize: bool) -> tuple[np.ndarray, bool]:
    """A policy certified by a bound ``x`` on the optimal values, without a linear solve.

    Pmax, x a lower bound with T x >= x (value iteration from 0 and the lower bound of
    interval iteration only grow): among the rows with ``T_row x >= x``, the most probable way
    towards Qyes (:func:`most_probable_policy`; a breadth-first attractor may take a row that
    makes progress only by a slip of probability 0.1, at each of many states in a row: a
    chain that takes 10^k steps, and badly conditioned); the policy is proper and
    T_policy x >= x, so its value is at least x.
    Pmin, x an upper bound with T x <= x (the upper bound from 1 only shrinks): rows attaining
    the minimum at x give T_policy x <= x, and every policy is proper, so its value is at most
    x. Comparisons allow :data:`MONOTONE_SLACK` for rounding. Returns the rows and whether the
    Pmax fallback (progress by any row) was needed, which voids the certificate.
    """
    if not maximize:
        return min_policy(system, x, MONOTONE_SLACK), False
    monotone = system.q(x) >= x[system.row_state] - MONOTONE_SLACK
    rows = most_probable_policy(system, monotone)
    if np.all(rows >= 0):
        return rows, False
    rows, _ = max_policy(system, x, MONOTONE_SLACK)
    return rows, True


def value_iteration(
    system: MaybeSystem,
    maximize: bool,
    epsilon: float,
    max_iterations: int = 100_000,
) -> Solution:
    """Jacobi value iteration from 0, stopping when the *estimated* error is at most epsilon.

    With contraction rate r (estimated as the largest ratio of successive changes over the last
    few iterations), the distance to the limit after a change d is about d * r / (1 - r). This
    keeps going on the slowly converging models where "stop when the change is small" stops
    far from the answer; it is still an estimate, so the precision says so. Iterating from 0
    the values only grow and stay below the true values: they are lower bounds.
    """
    x = np.zeros(system.n_states)
    rate = _Rate()
    estimate = float("inf")
    change = 0.0
    converged = False
    iterations = 0
    while iterations < max_iterations:
        iterations += 1
        new = system.best(system.q(x), maximize)
        change = float(np.abs(new - x).max(initial=0.0))
        x = new
        estimate = rate.update(change)
        if estimate <= epsilon:
            converged = True
            break
    rows, fallback = monotone_policy(system, x, maximize)
    if converged:
        precision = Precision(
            "estimated",
            estimate,
            f"value iteration: lower bounds, estimated error {estimate:.1e} from the rate of "
            "convergence (not guaranteed)",
        )
    else:
        precision = Precision(
            "none",
            None,
            f"value iteration did NOT converge within {max_iterations} iterations (last "
            f"change {change:.1e}); the values are lower bounds only",
        )
    stats = {"iterations": iterations, "estimated_error": estimate, "policy_fallback": fallback}
    return Solution(x, rows, "vi", converged, precision, stats)


# ----------------------------------------------------------------------------------------------
# Interval iteration


def _verified_guess(
    work: MaybeSystem, lower: np.ndarray, slack: float, maximize: bool, budget: int
) -> tuple[np.ndarray | None, int]:
    """Iterate the guess ``lower + slack`` downwards until it is inductive (T g <= g).

    Returns the verified upper bound (or None when the guess proves wrong -- it falls below
    the lower bound -- or the budget runs out) and the iterations used.
    """
    guess = np.minimum(lower + slack, 1.0)
    for used in range(1, budget + 1):
        step = work.best(work.q(guess), maximize)
        if np.all(step <= guess):
            return step, used
        if np.any(step < lower):
            return None, used
        guess = step
    return None, budget


def interval_iteration(
    system: MaybeSystem,
    maximize: bool,
    epsilon: float,
    max_iterations: int = 1_000_000,
) -> Solution:
    """Lower bounds from 0 and upper bounds from 1 until they are epsilon apart everywhere.

    Reports the midpoints, so |value - true value| <= gap / 2. The upper bound from 1 can
    converge far more slowly than the lower one (near-end-components: cycles left with small
    probability), so whenever the lower bound seems settled the upper bound is also *guessed*
    as lower + epsilon/2 and iterated a little (optimistic value iteration, Hartmanns &
    Kaminski, CAV 2020); a guess g is accepted only once T g <= g, which proves g >= the true
    values in a model without end components. The interval stays sound either way.

    The policy is certified without a linear solve (see :func:`monotone_policy`): its value lies
    in [lower, upper] (up to rounding).
    """
    quotient = collapse_end_components(system) if maximize else None
    work = quotient.system if quotient is not None else system
    k = work.n_states
    bounds = np.zeros((k, 2))
    bounds[:, 1] = 1.0
    gap = 1.0 if k else 0.0
    iterations = 0
    constant = work.to_yes[:, None]
    rate = _Rate()
    target = epsilon / 4
    guesses = 0
    while gap > epsilon and iterations < max_iterations:
        iterations += 1
        step = work.best(work.matrix @ bounds + constant, maximize)
        change = float((step[:, 0] - bounds[:, 0]).max(initial=0.0))
        np.maximum(bounds[:, 0], step[:, 0], out=bounds[:, 0])
        np.minimum(bounds[:, 1], step[:, 1], out=bounds[:, 1])
        gap = float((bounds[:, 1] - bounds[:, 0]).max(initial=0.0))
        if gap > epsilon and rate.update(change) <= target:
            guesses += 1
            budget = min(max(20, iterations // 2), max_iterations - iterations)
            upper, used = _verified_guess(work, bounds[:, 0], epsilon / 2, maximize, budget)
            iterations += used
            if upper is not None:
                np.minimum(bounds[:, 1], upper, out=bounds[:, 1])
                gap = float((bounds[:, 1] - bounds[:, 0]).max(initial=0.0))
            else:
                target /= 4
    # Each step's rounding moves a bound by at most a row's rounding, and T moves no state by
    # more than the largest move of its argument: k steps carry at most k times that.
    entries = np.diff(work.matrix.indptr)
    moved = work.matrix @ bounds[:, 1]  # the bounds are non-negative
    per_row = sum_rounding(entries, moved, work.to_yes, EXACT_DATA)
    rounding = iterations * float(per_row.max(initial=0.0))
    if quotient is not None:
        bounds = bounds[quotient.state_of]
    lower, upper = bounds[:, 0].copy(), bounds[:, 1].copy()
    rows, fallback = monotone_policy(system, lower if maximize else upper, maximize)
    values = 0.5 * (lower + upper)
    converged = gap <= epsilon
    bound = gap / 2 + rounding
    statement = (
        f"interval iteration: true values lie within {bound:.1e} of the reported midpoints "
        f"(lower and upper bounds of width {gap:.1e} for the model's numbers as doubles, "
        f"verified in doubles, plus the rounding of {iterations} "
        f"step{'s' if iterations != 1 else ''})"
    )
    if not converged:
        statement += f"; did NOT reach {epsilon:g} within {max_iterations} iterations"
    stats = {
        "iterations": iterations,
        "gap": gap,
        "end_components": quotient.n_components if quotient is not None else 0,
        "guesses": guesses,
        "policy_fallback": fallback,
    }
    precision = Precision("sound", bound, statement)
    return Solution(values, rows, "ii", converged, precision, stats, lower, upper)


# ----------------------------------------------------------------------------------------------
# Policy iteration


def initial_policy(system: MaybeSystem, maximize: bool) -> np.ndarray:
    """A proper starting policy: Pmax the most probable way to Qyes; Pmin any (all are proper)."""
    if maximize:
        return most_probable_policy(system)
    return min_policy(system, np.zeros(system.n_states), 0.0)


def _improved(
    system: MaybeSystem,
    rows: np.ndarray,
    x: np.ndarray,
    q: np.ndarray,
    best: np.ndarray,
    improve: np.ndarray,
    maximize: bool,
    look_ahead: bool = True,
    rewards: bool = False,
) -> np.ndarray:
    """The next policy of :func:`policy_iteration`: after a look-ahead, or the classic switch.

    After the look-ahead a state keeps its row while that row is within
    :data:`TIE_TOLERANCE` (relative to values above 1) of the best there, and takes the best
    row otherwise. Exact ties are common (a plateau of states that all reach Qyes with the same
    probability, where a retry loop makes every choice equally good), and the solve's rounding
    breaks them at random: taking the rounding-best rows there makes them chase each other in
    circles. Where a policy may miss the target (Pmax; Rmin through loops of zero reward),
    states from which those rows would not reach it take rows within the tolerance that
    progress towards it or towards the states that do (an attractor).
    """
    reduce = np.maximum if maximize else np.minimum
    sign = 1.0 if maximize else -1.0
    if look_ahead:
        ahead = reduce(x, best)
        for _ in range(LOOKAHEAD - 1):
            ahead = reduce(ahead, system.best(system.q(ahead), maximize))
        with np.errstate(invalid="ignore"):  # rows of infinite reward
            q_ahead = system.q(ahead)
            best_ahead = system.best(q_ahead, maximize)[system.row_state]
            slack = TIE_TOLERANCE * np.maximum(np.abs(best_ahead), 1.0)
            tied = sign * (q_ahead - best_ahead) >= -slack
        candidate = np.where(tied[rows], rows, system.first_row(q_ahead == best_ahead))
        if maximize != rewards:
            reaching = _reaching(system, rewards)
            proper = reaching_yes(reaching, candidate)
            if not proper.all():
                candidate = np.where(proper, candidate, attractor(reaching, tied, proper))
        if np.all(candidate >= 0) and not np.array_equal(candidate, rows):
            return candidate
    attaining = sign * (q - best[system.row_state]) >= 0.0
    switched = rows.copy()
    switched[improve] = system.first_row(attaining)[improve]
    if maximize != rewards:
        # A gain within the solve's rounding (values of 1e-15 where the truth is 0) may switch
        # into a loop that misses the target. The states that would no longer reach it keep
        # their rows: the previous policy reached it from them, and the other states' paths
        # never pass through them, so the policy stays proper.
        switched = np.where(reaching_yes(_reaching(system, rewards), switched), switched, rows)
    return switched


def _reaching(system: MaybeSystem, rewards: bool) -> MaybeSystem:
    """The system whose rows reach "yes" where they may leave Q?: for rewards a row leaves for
    the target or for infinity (never a minimum's choice)."""
    if not rewards:
        return system
    return replace(system, to_yes=(~system.closed).astype(np.float64))


def _impossible(x: np.ndarray, rewards: bool) -> bool:
    """Values that no chain has (a negative expected reward, a probability beyond [0, 1]): a
    solve whose error could not be bounded gave noise (a queue model: -5.6e17)."""
    if rewards:
        return bool(np.any(x < -1e-9 * np.max(np.abs(x), initial=1.0)))
    return bool(np.any((x < -1e-6) | (x > 1.0 + 1e-6)))


def policy_iteration_statement(
    solver: str, error_bound: float, residual: float, converged: bool, rounds: int
) -> str:
    """What policy iteration claims about its values, in the words the report prints."""
    statement = (
        f"policy iteration: values of the returned policy by its own linear solve "
        f"({solver}, error <= {error_bound:.1e}); no choice improves any state by "
        f"more than {residual:.1e}"
    )
    if not converged:
        statement += f"; stopped after {rounds} rounds still improving"
    return statement


def policy_iteration(
    system: MaybeSystem,
    maximize: bool,
    rows: np.ndarray | None = None,
    tolerance: float = BELLMAN_TOLERANCE,
    max_iterations: int = 10_000,
    rewards: bool = False,
    look_ahead: bool = True,
) -> Solution:
    """Policy iteration from ``rows`` (a proper policy; by default :func:`initial_policy`).

    With ``rewards`` the constants are expected rewards (inf on rows that risk an infinite
    reward, which no minimising policy takes) and the values are not clipped to [0, 1]; the
    rest is the same (see :mod:`ridegen.check.rewards`).

    Each round solves the current policy's chain (values v) and stops when no choice beats the
    current one by more than ``tolerance`` times the state's value: a small value may hide a
    large gain (Pmin 1e-7 by waiting where the current choice gives 1e-3: a choice that keeps
    its state for 10^9 steps beats it by 1e-12 a step). Otherwise it looks :data:`LOOKAHEAD`
    Bellman steps ahead (modified policy iteration, Puterman Sec. 6.5): y = T^m v, which only
    grows (Pmax) or shrinks (Pmin) from v, and takes a policy that attains T y at y, up to ties
    (see :func:`_improved`) -- for Pmax one that reaches Qyes, so the policy stays proper. Its
    value is at least y (Pmax; at most y for Pmin) up to the ties, so every state that could
    improve does, by more than the tolerance: the rounds end. On long roads the look-ahead
    carries an improvement m states further per round, which saves most of the (expensive)
    linear solves. Should the look-ahead leave the policy unchanged, or find no proper policy
    (both only through rounding), the round falls back to the classic switch -- a state
    changes only to a strictly better choice, which never creates an end component missing
    Qyes (a bottom component of the new chain would consist of unchanged states, hence be one
    of the old proper chain). Should a look-ahead policy lose value anywhere (by more than
    :data:`DECREASE_SLACK`: ties within a badly conditioned chain), the classic switch, which
    never loses, takes the next round, and the look-ahead the one after (given up for good, a
    grid with obstacles took 92 rounds instead of 43, the classic switch carrying its gains
    one state further a round); a policy met again leaves only sure gains, so the rounds
    cannot cycle.

    A proper policy whose values satisfy the Bellman equation is optimal. Without
    ``look_ahead`` every round is the classic switch (from a policy already near the optimum).
    """
    rows = initial_policy(system, maximize) if rows is None else rows.copy()
    sign = 1.0 if maximize else -1.0
    iterations = 0
    factoring: Factoring | None = None
    looks_ahead = look_ahead
    previous: np.ndarray | None = None
    solved_rows: np.ndarray | None = None
    optimality: Optimality | None = None
    cycles = CycleGuard()
    while True:
        iterations += 1
        sure_only = cycles.visit(rows)
        matrix, rhs = system.chain(rows)
        changed = None if solved_rows is None else rows != solved_rows
        solver = None  # the previous LU goes before the next is made (10^6 states: 0.4 GB)
        solver = ChainSolver(
            matrix, previous=factoring, changed=changed, data_error=system.data_error
        )
        solved_rows = rows
        factoring = solver.factoring
        x, solve_residual = solver.solve(rhs)
        x = x if rewards else np.clip(x, 0.0, 1.0)
        q, best, improve = _improvement(system, x, rows, maximize, tolerance)
        if sure_only or not improve.any() or iterations >= max_iterations:
            # the values refined in extended precision have the last word
            x, error_bound = solver.certify(x, rhs)
            if not np.isfinite(error_bound) and _impossible(x, rewards):
                raise ill_conditioned()
            x = x if rewards else np.clip(x, 0.0, 1.0)
            solve_residual = solver.residual(x, rhs)
            q, best, improve = _improvement(system, x, rows, maximize, tolerance)
            if iterations >= max_iterations:
                break
            if sure_only or not improve.any():
                optimality, switched = sure_gains(
                    system, x, q, rows, maximize, error_bound, solver, iterations, rewards
                )
                if switched is None:
                    improve[:] = False
                    break
                rows, previous = switched, None
                continue
        looks_ahead = look_ahead
        if previous is not None:
            slack = DECREASE_SLACK * np.maximum(np.abs(previous), 1.0)
            if np.any(sign * (x - previous) < -slack):
                looks_ahead = False
        previous = x
        rows = _improved(system, rows, x, q, best, improve, maximize, looks_ahead, rewards)
    residual = float(np.maximum(sign * (best - x), 0.0).max(initial=0.0))
    converged = not improve.any()
    statement = policy_iteration_statement(
        solver.name, error_bound, residual, converged, iterations
    )
    stats = {
        "iterations": iterations,
        "bellman_residual": residual,
        "solve_residual": solve_residual,
        "solver": solver.name,
    }
    if not converged or optimality is None:
        precision = Precision("none", error_bound, statement)
    else:
        precision = optimality_precision(statement, error_bound, optimality)
        stats.update(
            optimality_gain=optimality.gain,
            optimality_steps=optimality.steps,
            optimality_sweeps=optimality.sweeps,
        )
    return Solution(x, rows, "pi", converged, precision, stats)


def quotient_policy_iteration(system: MaybeSystem) -> Solution:
    """Pmax by policy iteration on the quotient by end components, then on the system itself.

    Every state of an end component reaches every other surely, so they share one value: the
    best way out of the component. Policy iteration on the system itself finds that way for
    each state a look-ahead's reach at a time (a grid with obstacles, where the robot may
    wander anywhere between them: 20 rounds at 90,601 states, 43 at 491,401). On the quotient,
    each component is one state whose rows are its ways out. Its values, lifted, give a proper
    policy that attains them (:func:`monotone_policy`: among the rows at least as good as the
    values, the most probable way towards Qyes), from which policy iteration on the system
    solves, verifies and certifies as always, usually in one round. Where no such policy is
    found (rounding), policy iteration on the system alone.
    """
    quotient = collapse_end_components(system)
    if quotient.n_components == 0:
        return policy_iteration(system, True)
    inner = policy_iteration(quotient.system, True)
    rows, fallback = monotone_policy(system, inner.values[quotient.state_of], True)
    if fallback:
        return policy_iteration(system, True)
    # Only strictly better choices from here: a look-ahead would take any of the rows tied
    # within a component, and may leave it only by events of probability 1e-14.
    solution = policy_iteration(system, True, rows=rows, look_ahead=False)
    solution.stats.update(
        end_components=quotient.n_components,
        quotient_states=quotient.system.n_states,
        quotient_iterations=inner.stats["iterations"],
    )
    return solution


def _improvement(
    system: MaybeSystem, x: np.ndarray, rows: np.ndarray, maximize: bool, tolerance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each row's Bellman step from ``x``, each state's best, and the states whose best beats
    their policy's row by more than ``tolerance`` times their own value (a tolerance relative
    to the largest value would hide gains of 1e-6 at states worth 10 behind values of 10^6
    elsewhere) and by more than :data:`NEGLIGIBLE_GAIN`."""
    with np.errstate(invalid="ignore"):  # rows of infinite reward
        q = system.q(x)
        best = system.best(q, maximize)
        sign = 1.0 if maximize else -1.0
        gain = sign * (best - q[rows])
        scale = np.maximum(np.abs(x), np.abs(best))
        improve = (gain > tolerance * scale) & (gain > NEGLIGIBLE_GAIN * np.maximum(scale, 1.0))
    return q, best, improve


class CycleGuard:
    """The policies a policy iteration has solved (a 16-byte hash each). One seen again means
    the solves' errors exceed the gains; from then on only sure gains are taken (classic
    switches to choices better in the model's exact numbers), which cannot cycle."""

    def __init__(self) -> None:
        self.seen: set[bytes] = set()
        self.sure_only = False

    def visit(self, rows: np.ndarray) -> bool:
        """Record ``rows``; whether only sure gains may be taken from now on."""
        key = hashlib.blake2b(rows.tobytes(), digest_size=16).digest()
        self.sure_only = self.sure_only or key in self.seen
        self.seen.add(key)
        return self.sure_only


def sure_gains(
    system: MaybeSystem,
    x: np.ndarray,
    q: np.ndarray,
    rows: np.ndarray,
    maximize: bool,
    values_error: float,
    solver: ChainSolver,
    rounds: int,
    rewards: bool = False,
) -> tuple[Optimality, np.ndarray | None]:
    """The last word of a policy iteration whose gains are below its tolerance (they may add
    up) or that has met a policy again: the certificate of optimality for ``rows`` and its
    refined values ``x``, and the policy switched to the sure gains, if there are any (None
    otherwise). The certificate may solve as many chains as the iteration did, plus two."""
    optimality = certify_optimality(
        system, x, rows, maximize, values_error, solver, rounds + 2, rewards=rewards
    )
    if not optimality.improving.any():
        return optimality, None
    return optimality, sure_switch(system, rows, q, optimality.improving, maximize)


def sure_switch(
    system: MaybeSystem, rows: np.ndarray, q: np.ndarray, improving: np.ndarray, maximize: bool
) -> np.ndarray:
    """Each state with a surely improving row takes its best such row (a classic switch)."""
    sign = 1.0 if maximize else -1.0
    score = np.where(improving, sign * q, -np.inf)
    best = system.best(score, True)
    states = best > -np.inf
    chosen = system.first_row(improving & (score == best[system.row_state]))
    return np.where(states, chosen, rows)


def optimality_precision(statement: str, error_bound: float, optimality: Optimality) -> Precision:
    """``verified`` with a bound on the distance to the optimum, or ``policy`` (the bound holds
    for the policy's values only) where no certificate was found or the values' own error is
    not bounded (a bound on the optimum's distance from them would say nothing)."""
    if not np.isfinite(error_bound):
        statement += (
            "; the values' own error is not bounded (their chain's expected steps are beyond "
            "what doubles can bound): use an exact mode (--exact, where the model line says "
            "its probabilities are exact; else storm --exact)"
        )
        return Precision("policy", error_bound, statement)
    if np.isfinite(optimality.bound):
        if optimality.sweeps:
            if optimality.guess is not None:
                side, kind = ("below", "a lower") if optimality.below else ("above", "an upper")
                how = (
                    f"by a guess {optimality.guess:.0e} {side} the values, which "
                    f"{optimality.sweeps} sweeps of value iteration proved {kind} bound, "
                    "rounded safely"
                )
            else:
                how = (
                    f"by {optimality.sweeps} sweeps of value iteration bounding it, rounded safely"
                )
            if optimality.reason:
                how += f"; the expected steps are not bounded: {optimality.reason}"
        else:
            how = (
                f"no choice gains more than {optimality.gain:.1e} a step, over at most "
                f"{optimality.steps:.3g} expected steps"
            )
        statement += f"; within {optimality.bound:.1e} of the optimum ({how})"
        return Precision("verified", max(error_bound, optimality.bound), statement)
    statement += f"; the distance to the optimum is not bounded: {optimality.reason}"
    return Precision("policy", error_bound, statement)
