"""How far floating values may lie from the optimum, not only from the returned policy's values.

Policy iteration (and the LP, which it polishes) stops when no choice beats the policy's values
by more than a tolerance, and the policy's own linear solve bounds how far the values are from
that policy's exact ones. Neither bounds the distance to the optimum: a choice that stays put
with probability 1 - 1e-6 before reaching a state better by 1e-7 gains only 1e-13 a step, yet
1e-7 in all (Pmax reported as 0.5 where it is 0.5000001).

The certificate, in the model's exact numbers: let c bound every row's gain over the values v
(its Bellman residual, computed in extended precision with its rounding and the doubles'
distance from the model's numbers) and let W bound the expected steps (``W_s >= 1 + P_a W``).
Then u = v + c W satisfies ``T u <= u``, since ``P_a u + b_a <= v_s + c + c (W_s - 1)``. On a
system without end components every policy leaves Q? with probability 1, the Bellman operator
has one fixed point, the optimum, and a super-solution lies above it (Pmax); for Pmin,
v - c W lies below it. Pmin's Q? has no end component after Prob0E; Pmax's are collapsed first,
each taking the largest value of its states. For expected rewards, Rmax's Q? (Prob1A) has none;
for Rmin a sub-solution lies below the value of every proper policy, hence below the optimum,
and its loops of zero reward, where W would be infinite, are collapsed, each taking the
smallest value of its states.

W need only hold on the rows that compete: a row whose gain is below -c (P_a W - W_s) keeps the
inequality anyway. So W starts as the policy's own expected steps, a row that breaks its
inequality is taken in, and W becomes the largest expected steps over the rows taken in
(policy iteration for the maximum), until every row passes. Bad choices that dawdle (a road
left with probability 1e-9) then do not inflate the bound of a policy that never takes them;
on road maps the policy's own steps usually suffice, at the cost of one more solve.

Value iteration bounds the optimum too, from below for minima (from 0) and from above for
Pmax (from 1, on the quotient), each sweep rounded towards safety: the iterate minus (or
less) the values bounds the distance. For minima it is tried first, being cheap where ties
make W expensive (Pmin on road maps); for Pmax it is the fallback where W is not found. So are
guesses a little beyond the values (optimistic value iteration, :func:`_guessed_bound`), for
both: for Pmax before iterating from 1, for minima after W.

The bound v + c W (v - c W for minima) is clipped at 1 (at 0), which no optimum crosses, so W
need not hold at the states where it would cross: on Rmin through a region whose states are
worth 1e-30 and less, every choice there is within rounding of the best.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ridegen.arrays import group_starts
from ridegen.check.policy import (
    EXTENDED,
    EXTENDED_ROUNDING,
    ROUNDING,
    ChainSolver,
    DataError,
    Factoring,
    MaybeSystem,
    SingularChain,
    assumed_data_error,
    attractor,
    collapse_end_components,
    relative_rounding,
    sum_rounding,
)

STEPS_SLACK = 0.5
"""The steps are accepted once every competitive row has ``W_s - P_a W`` at least this."""

SWEEPS_PER_SOLVE = 100
"""Sweeps of value iteration the fallback bound may take for each chain solve the steps
could: a sweep costs about a hundredth of an LU on road maps."""

SWEEPS_PER_CHECK = 25
"""Sweeps between two looks at the iterated bound."""

ADMISSION_ROUNDS = 20
"""Times rows may be taken into the steps before the certificate gives up."""


@dataclass(frozen=True)
class Optimality:
    """How far the optimum may lie beyond ``values`` (above for max, below for min).

    ``bound`` is that distance over all maybe states (inf when no certificate was found:
    ``reason`` says why); ``gain`` is c, ``steps`` the largest W; where W was not found and
    value iteration bounded the optimum instead (:func:`_iterated_bound`), ``sweeps`` says how
    many sweeps it took (``guess``: from how far beyond the values, if from a guess; ``below``:
    below them, for minima) and
    ``reason`` why W was not found. ``improving`` marks the rows
    that beat their state's values by more than their rounding and ``values_error`` (the
    distance of the values from the policy's exact ones): switching to them is a sure gain.
    """

    bound: float
    gain: float
    steps: float
    improving: np.ndarray
    reason: str = ""
    sweeps: int = 0
    guess: float | None = None
    below: bool = False  # the guess lies below the values (a minimum), not above


def _data_error(system: MaybeSystem) -> DataError:
    if system.data_error is not None:
        return system.data_error
    return assumed_data_error(system.matrix)


def row_gains(
    system: MaybeSystem, values: np.ndarray, maximize: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Per row, its gain over its state's value, ``+-(P_a v + b_a - v_s)``, computed in
    extended precision, and a bound on how far that may be from the gain in the model's exact
    numbers (the rounding of the sum, and the doubles' distance from the model's numbers)."""
    constant = system.to_yes
    extended = system.matrix.astype(EXTENDED)
    v = values.astype(EXTENDED)
    q = extended @ v + constant.astype(EXTENDED)
    sign = 1.0 if maximize else -1.0
    gain = (sign * (q - v[system.row_state])).astype(np.float64)
    entries = np.diff(system.matrix.indptr)
    magnitude = np.abs(values).astype(np.float64) * (1.0 + 2.0 * ROUNDING)
    moved = abs(system.matrix) @ magnitude
    own = magnitude[system.row_state]
    summing = sum_rounding(entries, moved, constant, _data_error(system), EXTENDED_ROUNDING, own)
    rounding = (summing + ROUNDING * np.abs(gain)) * (1.0 + 8.0 * ROUNDING)  # gain to a double
    return gain, rounding


def _steps_slack(system: MaybeSystem, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``W_s - P_a W`` per row, in extended precision, and its rounding as in
    :func:`row_gains` (in the model's exact numbers, not the doubles')."""
    w = steps.astype(EXTENDED)
    slack = (w[system.row_state] - system.matrix.astype(EXTENDED) @ w).astype(np.float64)
    entries = np.diff(system.matrix.indptr)
    moved = abs(system.matrix) @ np.abs(steps)
    own = steps[system.row_state]
    summing = sum_rounding(entries, moved, 0.0, _data_error(system), EXTENDED_ROUNDING, own)
    rounding = (summing + ROUNDING * np.abs(slack)) * (1.0 + 8.0 * ROUNDING)
    return slack, rounding


def certify_optimality(
    system: MaybeSystem,
    values: np.ndarray,
    rows: np.ndarray,
    maximize: bool,
    values_error: float,
    solver: ChainSolver | None = None,
    max_solves: int = 10,
    rewards: bool = False,
) -> Optimality:
    """The certificate of the module docstring for the policy ``rows`` and its ``values``.

    ``solver`` holds ``rows``' chain (its steps are the first W where Q? has no end component);
    ``max_solves`` caps the further chains solved for W (policy iteration passes its own rounds:
    the certificate may at most double the work), and a hundred times it the sweeps of value
    iteration;
    where it has certified the values, the certificate starts from them in extended precision
    (the doubles' own rounding, up to 1e-16 a state, would be a gain of that size a step), and
    the bound adds their rounding to doubles. Where some rows surely improve (``improving``:
    better than their state's value by more than their rounding and twice ``values_error``, the
    values' distance from the policy's exact ones, hence better in the model's exact numbers),
    no certificate is made: the caller switches to them, which cannot cycle. With ``rewards``
    the constants are expected rewards (inf on the rows that risk an infinite reward, which the
    certificate leaves out: no policy that minimises takes them). End components are collapsed
    where they would make the steps infinite: Pmax's, and Rmin's loops of zero reward (moving
    inside one is free, so the optimum is one value over it); a proper policy of the quotient
    starts the steps, from each component's best rows where they lead to the target.
    """
    final = 0.0
    if solver is not None and solver.refined is not None:
        final = ROUNDING * float(np.abs(values).max(initial=0.0))
        values = solver.refined
    finite = np.isfinite(system.to_yes)
    if not finite.all():
        improving = np.zeros(system.n_rows, dtype=bool)
        kept = _restrict(system, finite)
        rows = (np.cumsum(finite) - 1)[rows]
        certificate = certify_optimality(
            kept, values, rows, maximize, values_error, solver, max_solves, rewards
        )
        improving[finite] = certificate.improving
        return replace(certificate, improving=improving)
    gain, rounding = row_gains(system, values, maximize)
    improving = gain > rounding + 2.0 * values_error
    if improving.any():
        return Optimality(np.inf, 0.0, np.inf, improving, "some choices surely gain")
    work, state_of, v = system, np.arange(system.n_states), values
    # Pmax: the end components of Q?; Rmin: those of zero reward (Pmin, Rmax have none)
    collapsible = system.closed & (system.to_yes == 0.0) if rewards else system.closed
    if maximize != rewards and collapsible.any():
        quotient = collapse_end_components(replace(system, closed=collapsible))
        if quotient.n_components:
            work = replace(quotient.system, closed=system.closed[quotient.kept])
            state_of = quotient.state_of
            v = np.full(work.n_states, -np.inf if maximize else np.inf, dtype=values.dtype)
            (np.maximum if maximize else np.minimum).at(v, state_of, values)
            gain, rounding = row_gains(work, v, maximize)
            rows = _proper_start(work, gain)
            solver = None
    spread = 0.0
    if work is not system:  # how far the states' values lie from their component's
        spread = float(np.max(np.abs(v[state_of] - values), initial=0.0))
    c = max(float(np.max(gain + rounding, initial=0.0)), 0.0)

    budget = SWEEPS_PER_SOLVE * max(max_solves, 1)

    def iterated() -> Optimality:
        bound, taken, guess = _iterated_bound(work, state_of, values, maximize, budget)
        return Optimality(bound + final, c, np.inf, improving, "", taken, guess, not maximize)

    # how far the optimum can lie beyond a state's value at all: a bound from the steps that
    # would go further is clipped there (minima: at 0; Pmax: at 1), and holds without them
    v_float = np.asarray(v, dtype=np.float64)
    if not maximize:
        room = np.maximum(v_float, 0.0)
    elif not rewards:
        room = np.maximum(1.0 - v_float, 0.0)
    else:
        room = np.full(work.n_states, np.inf)

    def bounded_by(steps: np.ndarray) -> Optimality:
        most = float(steps.max(initial=0.0))
        reach = float(np.max(np.minimum(c * steps, room), initial=0.0))
        bound = (spread + reach) * (1.0 + 4.0 * ROUNDING) + final
        return Optimality(bound, c, most, improving)

    # minima: value iteration from 0 first (on road maps a tenth of one solve, and as tight
    # as the values' own error); Rmax: the values as steps first (one product); Pmax: the
    # steps first (usually the policy's own)
    below = None if maximize else iterated()
    if rewards and maximize:
        found = _steps_of_rewards(work, values)
        below = bounded_by(found) if found is not None else None
    if below is not None and below.bound <= values_error:
        return below
    steps = _most_steps(work, gain + rounding, c, rows, solver, max_solves, room)
    if isinstance(steps, str):
        if rewards and maximize:  # Rmax: no start above the optimum to iterate from
            if below is not None:
                return replace(below, reason=steps)
            return Optimality(np.inf, c, np.inf, improving, steps)
        v_values = values.astype(np.float64)
        scale = max(float(np.max(np.abs(v_values), initial=0.0)), 1.0)
        if below is not None and below.bound - final > GUESSES[0] * scale:
            # minima: the guesses, dearer than the steps, come last
            guessed, guess, taken = _guessed_bound(
                work, state_of, v_values, _safe_factor(work, False), budget - below.sweeps,
                False, np.inf if rewards else 1.0,
            )  # fmt: skip
            if guessed is not None and guessed + final < below.bound:
                below = Optimality(guessed + final, c, np.inf, improving, "", taken, guess, True)
        return replace(below if below is not None else iterated(), reason=steps)
    certificate = bounded_by(steps)
    if below is not None and below.bound < certificate.bound:
        return below
    return certificate


def _steps_of_rewards(system: MaybeSystem, values: np.ndarray) -> np.ndarray | None:
    """Rmax: where every row's reward exceeds its gain, the values divided by the least
    excess are expected steps W of every row (``W_s >= 1 + P_a W``), since
    ``v_s - P_a v = r_a - gain_a``: no solve needed. None where some reward is too small."""
    v = values.astype(np.float64)
    slack, rounding = _steps_slack(system, v)
    least = float((slack - rounding).min(initial=1.0))
    if least <= 0.0:
        return None
    return v / least * (1.0 + 4.0 * ROUNDING)


def _iterated_bound(
    system: MaybeSystem,
    state_of: np.ndarray,
    values: np.ndarray,
    maximize: bool,
    max_sweeps: int,
) -> tuple[float, int, float | None]:
    """How far the optimum may lie beyond ``values`` by value iteration, the sweeps taken, and
    for Pmax the guess it started from (None: from 1; see :func:`_guessed_bound`).

    For minima, iteration from 0 stays below the optimum (``T^k 0 <= T^k opt = opt``); for
    Pmax, from 1 above it, on a system without end components. Each row is rounded towards
    safety by its own rounding and the doubles' distance from the model's numbers (values and
    constants are non-negative, so relative to the row's value), so the bound holds in the
    model's exact numbers. Where the expected steps cannot be had (ties everywhere: Pmin on
    the road maps, whose values span 10^-89 to 1), a hundred sweeps bring it to 1e-16, since
    values far from the target are tiny and those near it converge quickly. The sweeps stop
    when the bound no longer halves in :data:`SWEEPS_PER_CHECK` of them.
    """
    factor = _safe_factor(system, maximize)
    v = values.astype(np.float64)
    sweeps = 0
    if maximize:
        guessed, guess, sweeps = _guessed_bound(system, state_of, v, factor, max_sweeps, True)
        if guessed is not None:
            return guessed, sweeps, guess
    x = np.full(system.n_states, 1.0 if maximize else 0.0)
    sign = 1.0 if maximize else -1.0
    bound = np.inf
    while sweeps < max_sweeps:
        for _ in range(min(SWEEPS_PER_CHECK, max_sweeps - sweeps)):
            q = system.q(x) * factor
            best = system.best(q, maximize)
            x = np.minimum(best, 1.0) if maximize else np.maximum(best, 0.0)
            sweeps += 1
        gap = float(np.max(sign * (x[state_of] - v), initial=0.0))
        gap = gap * (1.0 + 2.0 * ROUNDING) + ROUNDING * float(np.max(np.abs(v), initial=0.0))
        if gap > bound / 2:
            return min(gap, bound), sweeps, None
        bound = gap
    return bound, sweeps, None


def _safe_factor(system: MaybeSystem, maximize: bool, unit: float = ROUNDING) -> np.ndarray:
    """Per row, the factor that rounds its Bellman step towards safety (up for Pmax, down for
    minima): its own rounding in arithmetic of unit roundoff ``unit`` and the doubles'
    distance from the model's numbers, relative to the row's value (values and constants are
    non-negative)."""
    slack = relative_rounding(np.diff(system.matrix.indptr), _data_error(system), unit)
    return 1.0 + slack + 2.0 * unit if maximize else 1.0 - slack - 2.0 * unit


GUESSES = (1e-14, 1e-12, 1e-10, 1e-8, 1e-6)
"""How far beyond the values (above for Pmax, below for minima) :func:`_guessed_bound` guesses
the optimum lies, relative to the largest value (1 for probabilities)."""

EXTENDED_GUESS = 4e-16
"""The first guess where the doubles are the model's numbers (dyadic probabilities), swept in
:data:`EXTENDED`: a few units of the values' last digit."""

GUESS_SWEEPS = 20
"""Sweeps a guess may take to prove itself (each only moves it towards the values)."""


def _guessed_bound(
    system: MaybeSystem,
    state_of: np.ndarray,
    v: np.ndarray,
    factor: np.ndarray,
    budget: int,
    maximize: bool,
    ceiling: float = 1.0,
) -> tuple[float | None, float, int]:
    """The optimum guessed a little beyond the values and proved by its Bellman step
    (optimistic value iteration, Hartmanns & Kaminski, CAV 2020). Pmax: a guess u with
    ``T u <= u``, each row rounded upwards, lies above the optimum of a system without end
    components. Minima: a guess l >= 0 with ``T l >= l``, rounded downwards, lies below it
    (``l <= T^k l``, which tends to the optimum). A guess is clipped to [0, 1] (probabilities)
    or at 0 (rewards), so states worth less than the guess's distance prove themselves: Rmin
    on a map whose states far from a costly region are worth 1e-30 and less, where every
    choice there is within rounding of the best and the expected steps cannot be had. From 1
    (Pmax) or 0 (minima), value iteration may need millions of sweeps where a state stays put
    with probability 1 - 1e-6, or where rewards accrue over hundreds of steps; a guess needs a
    few. Returns the bound (None if no guess held), the guess's distance from the values and
    the sweeps."""
    sign = 1.0 if maximize else -1.0
    start = np.full(system.n_states, -np.inf if maximize else np.inf)
    (np.maximum if maximize else np.minimum).at(start, state_of, v)
    start = np.clip(start, 0.0, ceiling)
    scale = max(float(np.max(start, initial=0.0)), 1.0)
    sweeps = 0
    guesses, q = GUESSES, system.q
    data = _data_error(system)
    if max(data.matrix, data.constant) == 0.0 and EXTENDED_ROUNDING < ROUNDING:
        # the doubles are the model's numbers: sweeps in extended precision round so little
        # that a guess at the values' own last digits can prove itself
        matrix, to_yes = system.matrix.astype(EXTENDED), system.to_yes.astype(EXTENDED)
        factor = _safe_factor(system, maximize, EXTENDED_ROUNDING).astype(EXTENDED)
        start = start.astype(EXTENDED)
        guesses = (EXTENDED_GUESS, *GUESSES)

        def q(x: np.ndarray) -> np.ndarray:
            return matrix @ x + to_yes

    # minima come here after value iteration from 0 and the steps: the budget left is theirs
    per_guess = GUESS_SWEEPS if maximize else max(GUESS_SWEEPS, budget // len(guesses))
    for slack in guesses:
        guess = np.clip(start + sign * slack * scale, 0.0, ceiling)
        for _ in range(per_guess):
            if sweeps >= budget:
                return None, slack * scale, sweeps
            step = np.clip(system.best(q(guess) * factor, maximize), 0.0, ceiling)
            sweeps += 1
            if np.all(sign * (guess - step) >= 0.0):
                gap = float(np.max(sign * (step[state_of] - v), initial=0.0))
                gap = gap * (1.0 + 2.0 * ROUNDING) + ROUNDING * float(np.max(v, initial=0.0))
                return gap, slack * scale, sweeps
            # beyond the values on the far side: the guess cannot hold
            if np.any(sign * (step - start) < -slack * scale):
                break
            guess = np.minimum(step, guess) if maximize else np.maximum(step, guess)
    return None, GUESSES[-1] * scale, sweeps


def _proper_start(system: MaybeSystem, gain: np.ndarray) -> np.ndarray:
    """A proper policy of a quotient: each state's row of best gain where those rows lead to
    the target, elsewhere rows that get closer to where they do (an attractor)."""
    reaching = replace(system, to_yes=(~system.closed).astype(np.float64))
    rows = attractor(reaching, gain == system.best(gain, True)[system.row_state])
    undecided = rows < 0
    if undecided.any():
        everywhere = np.ones(system.n_rows, dtype=bool)
        rows = np.where(undecided, attractor(reaching, everywhere, seeded=~undecided), rows)
    return rows


def _most_steps(
    system: MaybeSystem,
    excess: np.ndarray,
    c: float,
    rows: np.ndarray,
    solver: ChainSolver | None,
    max_solves: int,
    room: np.ndarray | None = None,
) -> np.ndarray | str:
    """Expected steps W with ``excess_a <= c (W_s - P_a W)`` for every row and ``W_s >= 1 +
    P_a W`` for the rows that compete, in the model's exact numbers; else why not found.

    The rows of a state with ``c W_s >= room_s`` need not hold: the bound v -+ c W is clipped
    there, to 0 for minima (no value lies below it: ``T 0 >= 0``) and to 1 for Pmax, and the
    clipped bound still solves its inequality (the Bellman step only sees the successors'
    bounds, which clipping moves towards safety). Rmin on a map whose states far from a costly
    region are worth 1e-30 and less: every choice there is within rounding of the best, and
    taking them in made W infinite.

    ``excess`` is each row's gain plus its rounding (at most c). The rows that compete start
    as the policy ``rows`` alone (W its expected steps, from ``solver`` if given); a row that
    breaks its inequality is taken in, and W becomes the largest expected steps over the rows
    taken in, by policy iteration (a row switches when it adds :data:`STEPS_SLACK` steps).
    """
    k = system.n_states
    ones = np.ones(k)
    allowed = np.zeros(system.n_rows, dtype=bool)
    allowed[rows] = True
    factoring: Factoring | None = None
    solved: np.ndarray | None = None
    steps_system = replace(system, to_yes=np.ones(system.n_rows))
    admissions = 0
    solves = 0
    while True:
        if solver is None:
            solves += 1
            if solves > max_solves:
                return (
                    f"the expected steps of the choices within rounding of the best took more "
                    f"than {max_solves} further solves"
                )
            matrix, _ = system.chain(rows)
            changed = None if solved is None else rows != solved
            try:
                solver = ChainSolver(matrix, previous=factoring, changed=changed)
            except SingularChain:
                return "a chain of the expected steps is singular in doubles"
        w, _ = solver.solve(ones)
        if not np.all(np.isfinite(w)) or np.any(w < 1.0 - 1e-6):
            return "the expected steps are beyond double precision"
        factoring, solved = solver.factoring, rows
        while True:
            q = np.where(allowed, steps_system.q(w), -np.inf)
            best = steps_system.best(q, True)
            late = best > w + (1.0 - STEPS_SLACK)
            if late.any():
                break
            slack, rounding = _steps_slack(system, w)
            least = float((slack - rounding)[allowed].min(initial=1.0))
            if least <= 0.0:
                return "the expected steps are beyond double precision"
            scaled = (slack - rounding) / least
            failing = ~allowed & (excess > c * scaled)
            if room is not None:
                failing &= (c * w / least < room)[system.row_state]
            if not failing.any():
                return w / least * (1.0 + 4.0 * ROUNDING)
            admissions += 1
            if admissions > ADMISSION_ROUNDS:
                return "the choices within rounding of the best do not settle"
            allowed |= failing
        better = system.first_row(q == best[system.row_state])
        rows = np.where(late, better, rows)
        solver = None


def _restrict(system: MaybeSystem, keep: np.ndarray) -> MaybeSystem:
    """``system`` with only the rows in ``keep`` (each state keeps at least one)."""
    index = np.flatnonzero(keep)
    counts = np.bincount(system.row_state[index], minlength=system.n_states)
    row_start = group_starts(counts)
    return replace(
        system,
        row_start=row_start,
        choices=system.choices[index],
        row_state=system.row_state[index],
        matrix=system.matrix[index],
        to_yes=system.to_yes[index],
        closed=system.closed[index],
    )
