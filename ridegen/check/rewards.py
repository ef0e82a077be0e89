"""Expected rewards: R{r}max=? / R{r}min=? [ F b ] on an MDP (C<=k and I=k: :mod:`bounded`).

Reachability rewards follow PRISM's semantics: the reward accumulated until b is reached
(state rewards of the states left, action rewards of the choices taken), infinite from a state
where the policy may miss b. The precomputation gives the states of infinite reward --
Rmax: where some policy misses b with positive probability (not Prob1A); Rmin: where every
policy does (not Prob1E) -- and the rest is a stochastic shortest-path problem solved by policy
iteration with sparse linear solves:

- Rmax: every policy reaches b with probability 1 from the remaining states, so every policy
  is proper and policy iteration converges;
- Rmin: choices that may lead to infinite reward are excluded, the iteration starts from a
  policy that reaches b (along the most probable paths to b: a breadth-first attractor may
  take a choice that leaves with probability 7e-10, whose chain needs more expected steps
  than doubles can solve), and every next policy reaches b too. A classic switch (a state
  only takes a strictly better choice) keeps it so with non-negative rewards: a closed class
  of the new chain away from b would have to contain a switched state, and summing its
  Bellman inequalities over the class's stationary distribution gives
  0 > (expected reward) >= 0. The look-ahead's policy, which takes ties, is checked, and
  where it would not reach b, tied choices that get closer to b stand in (see
  :func:`ridegen.check.iterate.policy_iteration`, the same iteration as for probabilities).
  So zero-reward loops, which make PRISM warn "hasn't checked for zero-reward loops", cannot
  trap the result.

The policy is given at every state but the targets: where Rmax is infinite it misses b
with positive probability (:func:`ridegen.check.policy.missing_policy`), where Rmin is, any
choice does and the first is taken.

The values reported are those of the returned policy, from its own linear solve, with the
solve's error bound, the largest Bellman residual and a bound on the distance to the optimum
(:mod:`ridegen.check.optimality`), as for probabilities; as there, a policy seen again (solve
errors beyond the gains) leaves only sure gains to take. Where the
probabilities are exact and every reward is a short decimal (integers, 0.5, 2.25: what reward
expressions usually give), small models get exact values, certified optimal by exact policy
iteration as in :mod:`ridegen.check.exact`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from fractions import Fraction

import numpy as np

from ridegen.check import exact as exact_solver
from ridegen.check.graph import backward_reachable, prob0e, prob1a, prob1e
from ridegen.check.iterate import Precision, policy_iteration
from ridegen.check.policy import (
    ROUNDING,
    ChainSolver,
    DataError,
    MaybeSystem,
    SingularChain,
    attractor,
    chain_backward,
    induced_chain,
    maybe_system,
    missing_policy,
    most_probable_policy,
)
from ridegen.errors import RidegenError
from ridegen.mdp import MDP

DECIMAL_DENOMINATOR = 10**6
"""A reward is taken as the decimal it prints as when that has at most six decimals; a
computed 1/3 (0.3333333333333333) is not, and keeps the result in floating point."""


@dataclass
class RewardResult:
    """R{r}{max,min}=? [ F b ] in every state, and the policy attaining it."""

    values: np.ndarray  # inf where the reward is infinite
    exact_values: list[Fraction | float] | None  # Fractions, inf where infinite
    policy: np.ndarray  # a global choice index per state (attaining infinity too); -1 at targets
    target: np.ndarray
    infinite: np.ndarray
    maybe: np.ndarray
    maximize: bool
    method: str
    precision: Precision
    stats: dict = field(default_factory=dict)
    zero: np.ndarray | None = None  # maybe states of value 0 by the graph alone, not solved


def choice_rewards(mdp: MDP, state_rewards: np.ndarray, action_rewards: np.ndarray) -> np.ndarray:
    """The reward of taking each choice: its state's reward plus its action's."""
    refuse_negative(mdp, state_rewards, action_rewards)
    return state_rewards[mdp.choice_state] + action_rewards


def refuse_negative(
    mdp: MDP, state_rewards: np.ndarray, action_rewards: np.ndarray, name: str | None = None
) -> None:
    """Refuse negative rewards, naming the first state that has one: the user has to find
    the reward item."""
    negative_states = np.flatnonzero(state_rewards < 0)
    negative_choices = np.flatnonzero(action_rewards < 0)
    if negative_states.size:
        state = int(negative_states[0])
        what = f"the state reward {state_rewards[state]:g}"
    elif negative_choices.size:
        choice = int(negative_choices[0])
        state = int(mdp.choice_state[choice])
        action = mdp.action_of(choice) or "(unlabelled)"
        what = f"the reward {action_rewards[choice]:g} for action {action}"
    else:
        return
    structure = f'reward structure "{name}"' if name else "the reward structure"
    raise RidegenError(
        f"negative rewards are not supported: {structure} gives {what} in state "
        f"{mdp.state_name(state)}",
        hint="ridegen, like PRISM's default engines, needs rewards >= 0",
    )


def reachability_reward(
    mdp: MDP,
    state_rewards: np.ndarray,
    action_rewards: np.ndarray,
    target: np.ndarray,
    maximize: bool,
    exact: bool | None = None,
) -> RewardResult:
    """The extremal expected reward accumulated until reaching ``target``.

    ``exact`` as for :func:`ridegen.check.reach.until`: None tries exact values on small models
    with exact probabilities and decimal rewards, True insists, False keeps to floats.
    """
    if exact:
        exact_solver.require_exact_probabilities(mdp)
    clock = time.perf_counter()
    rewards = choice_rewards(mdp, state_rewards, action_rewards)
    everywhere = np.ones(mdp.n_states, dtype=bool)
    if maximize:
        zero = prob0e(mdp, everywhere, target)
        certain = prob1a(mdp, everywhere, target, zero)
    else:
        certain = prob1e(mdp, everywhere, target)
    infinite = ~certain
    maybe = certain & ~target
    values = np.where(infinite, np.inf, 0.0)
    if maximize:
        policy = missing_policy(mdp, target, zero, infinite)
    else:  # every policy misses the target from there: the first choice attains infinity
        policy = np.where(infinite, mdp.choice_start[:-1], -1).astype(np.int64)
    free = zero_reward_states(mdp, rewards, target, maybe, maximize)
    if maximize:  # every choice gives 0 there
        policy[free] = mdp.choice_start[:-1][free]
    else:
        policy[free] = free_policy(mdp, rewards, target, free)[free]
    stats: dict = {
        "target": int(target.sum()),
        "infinite": int(infinite.sum()),
        "maybe": int(maybe.sum()),
        "zero": int(free.sum()),
        "precomputation_seconds": time.perf_counter() - clock,
    }
    solved = maybe & ~free
    if not solved.any():
        precision = Precision("exact", 0.0, "graph analysis alone: no state left to solve")
        exact_values = [float("inf") if v else Fraction(0) for v in infinite.tolist()]
        return RewardResult(values, exact_values, policy, target, infinite, maybe, maximize,
                            "graph", precision, stats, free)  # fmt: skip
    system = maybe_system(mdp, target | free, solved)
    starts = mdp.transition_start[:-1]
    risky = np.logical_or.reduceat(infinite[mdp.transition_target], starts)[system.choices]
    rows = most_probable_policy(system, ~risky)
    if np.any(rows < 0):
        raise AssertionError("a state of Prob1 cannot reach the target")
    costs = np.where(risky, np.inf, rewards[system.choices])
    # rewards are doubles near the model's numbers, a state's and an action's added
    assert system.data_error is not None
    system = replace(
        system, to_yes=costs, data_error=DataError(system.data_error.matrix, 3 * ROUNDING)
    )
    singular: SingularChain | None = None
    try:
        solution = policy_iteration(system, maximize, rows, rewards=True)
    except SingularChain as e:
        decimal = decimal_rewards(rewards[system.choices][~risky]) is not None
        if not (exact_solver.may_take_over(mdp, exact) and decimal):
            raise e.for_model(mdp) from None
        # exact policy iteration from the (proper) starting policy has the last word, within
        # the default's budget unless --exact
        singular = e
        stats["singular_in_doubles"] = "pi"
        stats["singular_reason"] = e.reason
        precision = Precision("none", None, "no floating values: the chain is singular")
    else:
        rows = solution.rows
        precision = solution.precision
        values[system.states] = solution.values
        stats.update(solution.stats, solve_seconds=time.perf_counter() - clock)
    exact_values: list[Fraction | float] | None = None
    if exact or singular is not None or (exact is None and exact_solver.worth_trying(mdp, system)):
        clock = time.perf_counter()
        certified = _exact(mdp, target, system, risky, rewards, rows, maximize, exact, stats)
        stats["exact_seconds"] = time.perf_counter() - clock
        if certified is not None:
            rows = certified.rows
            outside = [float("inf") if v else Fraction(0) for v in infinite.tolist()]
            exact_values = exact_solver.all_values(certified, system, outside)
            values = np.array([float(v) for v in exact_values])
            precision = exact_solver.precision(certified)
        elif singular is not None:  # beyond the default's budget: no values at all
            raise singular.after_exact(stats)
    elif exact is None and mdp.exact is not None:
        stats["exact_skipped"] = exact_solver.skipped_by_size(system)
    policy[system.states] = system.choices[rows]
    return RewardResult(values, exact_values, policy, target, infinite, maybe, maximize, "pi",
                        precision, stats, free)  # fmt: skip


def zero_reward_states(
    mdp: MDP, rewards: np.ndarray, target: np.ndarray, maybe: np.ndarray, maximize: bool
) -> np.ndarray:
    """The ``maybe`` states whose extremal expected reward the graph shows to be 0.

    Rmin: some policy reaches the target with probability 1 by choices of reward 0 (Prob1E
    over those choices, as in Storm's precomputation). Rmax: no policy can reach a choice of
    positive reward before the target. Left to policy iteration, such states come out as
    rounding noise around 0, with whatever choices the noise prefers; decided here, they are
    exactly 0 (and not solved), with choices that attain it.
    """
    everywhere = np.ones(mdp.n_states, dtype=bool)
    if maximize:
        earning = np.zeros(mdp.n_states, dtype=bool)
        earning[mdp.choice_state[rewards > 0]] = True
        return maybe & ~backward_reachable(mdp, ~target, earning & ~target)
    return maybe & prob1e(mdp, everywhere, target, allowed=rewards == 0)


def free_policy(mdp: MDP, rewards: np.ndarray, target: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Rmin's choices in the ``free`` states of :func:`zero_reward_states` (global choice
    indices there, else -1): choices of reward 0 that stay among them and make progress to
    the target, so that the policy reaches it with probability 1 and collects nothing."""
    policy = np.full(mdp.n_states, -1, dtype=np.int64)
    if not free.any():
        return policy
    inside = free | target
    starts = mdp.transition_start[:-1]
    staying = np.logical_and.reduceat(inside[mdp.transition_target], starts) & (rewards == 0)
    system = maybe_system(mdp, target, free)
    rows = attractor(system, staying[system.choices])
    if np.any(rows < 0):
        raise AssertionError("a state of Rmin 0 cannot reach the target by choices of reward 0")
    policy[system.states] = system.choices[rows]
    return policy


def policy_reward_values(
    mdp: MDP,
    state_rewards: np.ndarray,
    action_rewards: np.ndarray,
    target: np.ndarray,
    policy: np.ndarray,
) -> np.ndarray:
    """The expected reward until ``target`` in the policy's induced Markov chain, solved on its
    own: infinite where the chain may miss the target (from its graph), a sparse linear solve
    elsewhere. Every state but the targets needs one of its own choices (ValueError
    otherwise): an infinite value, too, is only attained by the choices that miss the target."""
    rewards = choice_rewards(mdp, state_rewards, action_rewards)
    open_states = ~target
    index = np.flatnonzero(open_states)
    chosen = policy[index]
    valid = (chosen >= 0) & (chosen < mdp.n_choices)
    valid[valid] = mdp.choice_state[chosen[valid]] == index[valid]
    if not valid.all():
        state = int(index[np.argmin(valid)])
        raise ValueError(
            f"the policy gives no choice of state {mdp.state_name(state)} there "
            f"({int(policy[state])}), which is not a target"
        )
    chain = induced_chain(mdp, policy, open_states)
    stuck = open_states & ~chain_backward(chain, open_states, target)
    may_miss = chain_backward(chain, open_states, stuck)
    values = np.where(may_miss, np.inf, 0.0)
    finite = np.flatnonzero(open_states & ~may_miss)
    if finite.size:
        part = chain[finite]
        solver = ChainSolver(part[:, finite])
        values[finite], _ = solver.solve(rewards[policy[finite]])
    return values


def decimal_rewards(rewards: np.ndarray) -> list[Fraction] | None:
    """The rewards as the short decimals they print as, or None if one is not."""
    as_fraction: dict[float, Fraction] = {}
    for value in np.unique(rewards).tolist():
        fraction = Fraction(repr(value))
        if DECIMAL_DENOMINATOR % fraction.denominator:
            return None
        as_fraction[value] = fraction
    return [as_fraction[value] for value in rewards.tolist()]


def _exact(
    mdp: MDP,
    target: np.ndarray,
    system: MaybeSystem,
    risky: np.ndarray,
    rewards: np.ndarray,
    rows: np.ndarray,
    maximize: bool,
    exact: bool | None,
    stats: dict,
) -> exact_solver.ExactSolution | None:
    costs = decimal_rewards(rewards[system.choices][~risky])
    if costs is None:
        if exact:
            raise RidegenError(
                "exact values need rewards that are decimals of at most six places",
                hint="drop --exact to compute in floating point",
            )
        stats["exact_skipped"] = "a reward is not a short decimal"
        return None
    cost = iter(costs)
    constants = [Fraction(0) if excluded else next(cost) for excluded in risky.tolist()]
    exact_rows = exact_solver.integer_rows(mdp, target, system, constants, allowed=~risky)
    budget = None if exact else exact_solver.AUTO_EXACT_BUDGET
    try:
        return exact_solver.improve_exact(exact_rows, system, rows, maximize, budget)
    except exact_solver.ExactTooCostly as e:
        stats["exact_skipped"] = f"{e} (--exact computes them anyway)"
        return None
