"""Total expected rewards: R{r}{max,min}=? [ C ], the reward accumulated along the whole path.

A run ends, almost surely, in an end component that it never leaves, so its total reward is
finite only where it takes choices of reward 0 from some step on, inside such a component.
Both optima reduce to reachability rewards (:mod:`ridegen.check.rewards`), through maximal end
components (:func:`ridegen.check.policy.end_components`), as in PRISM and Storm:

- Rmin: Z, the states of the maximal end components of the choices of reward 0. The total is
  the reward until Z (``Rmin [ F Z ]``, infinite where no policy reaches Z surely); in Z the
  policy stays in its component by choices of reward 0.
- Rmax: infinite wherever a maximal end component with a choice of positive reward that stays
  inside it can be reached: the policy goes there and takes that choice again and again.
  Elsewhere every end component has reward 0, and the total is ``Rmax [ F stop ]`` on a model
  where each component's states lead surely, with reward 0, to one of them, which may stop or
  take any choice that can leave the component. That model has no end component besides
  ``stop``, so its values are finite. Its policy, lifted, moves within each component
  (choices that stay in it) to the state of the chosen way out, or stays for good where the
  choice is to stop.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ridegen.arrays import concatenated_ranges, first_in_groups, group_starts
from ridegen.check.graph import backward_reachable
from ridegen.check.policy import MaybeSystem, attractor, end_components, maybe_system
from ridegen.check.rewards import RewardResult, choice_rewards, reachability_reward
from ridegen.mdp import MDP, ExactProbabilities


def total_reward(
    mdp: MDP,
    state_rewards: np.ndarray,
    action_rewards: np.ndarray,
    maximize: bool,
    exact: bool | None = None,
) -> RewardResult:
    """R{max,min}=? [ C ] in every state, with a policy attaining it (module docstring).

    ``target`` of the result holds the states where the policy may stay for good (Rmin: Z;
    Rmax: the end components' states of finite value). ``exact`` as for
    :func:`ridegen.check.reach.until`.
    """
    rewards = choice_rewards(mdp, state_rewards, action_rewards)
    system = maybe_system(mdp, np.zeros(mdp.n_states, dtype=bool), np.ones(mdp.n_states, bool))
    if not maximize:
        free = rewards == 0
        component = end_components(replace(system, closed=system.closed & free))
        settled = component >= 0
        result = reachability_reward(mdp, state_rewards, action_rewards, settled, False, exact)
        staying = first_in_groups(internal_choices(mdp, component) & free, mdp.choice_start)
        result.policy[settled] = staying[settled]
        result.method = f"{result.method}, until the end components of reward 0"
        return result
    component = end_components(system)
    internal = internal_choices(mdp, component)
    infinite, infinite_policy = _infinite(mdp, system, component, internal, rewards > 0)
    quotient, row_origin, stops = stopping_model(mdp, component, internal, infinite)
    quotient_rewards = np.where(row_origin >= 0, rewards[np.maximum(row_origin, 0)], 0.0)
    stop_state = np.zeros(quotient.n_states, dtype=bool)
    stop_state[-1] = True
    solved = reachability_reward(
        quotient, np.zeros(quotient.n_states), quotient_rewards, stop_state, True, exact
    )
    n = mdp.n_states
    values = np.where(infinite, np.inf, solved.values[:n])
    exact_values = None
    if solved.exact_values is not None:
        exact_values = [
            float("inf") if infinite[s] else v for s, v in enumerate(solved.exact_values[:n])
        ]
    chosen = solved.policy[:n]
    policy = lifted_policy(mdp, system, component, internal, row_origin, chosen, stops)
    policy[infinite] = infinite_policy[infinite]
    kept = (component >= 0) & ~infinite
    stats = dict(solved.stats)
    stats["end_components"] = int(component.max(initial=-1)) + 1
    return RewardResult(
        values=values,
        exact_values=exact_values,
        policy=policy,
        target=kept,
        infinite=infinite,
        maybe=~kept & ~infinite,
        maximize=True,
        method=f"{solved.method}, on the end components' quotient",
        precision=solved.precision,
        stats=stats,
    )


def internal_choices(mdp: MDP, component: np.ndarray) -> np.ndarray:
    """The choices of end-component states whose successors all lie in that component."""
    own = component[mdp.choice_state]
    entry_choice = np.repeat(np.arange(mdp.n_choices), np.diff(mdp.transition_start))
    outside = component[mdp.transition_target] != own[entry_choice]
    leaves = np.bincount(entry_choice[outside], minlength=mdp.n_choices) > 0
    return (own >= 0) & ~leaves


def _infinite(
    mdp: MDP,
    system: MaybeSystem,
    component: np.ndarray,
    internal: np.ndarray,
    positive: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Where Rmax [ C ] is infinite, and a policy attaining infinity there (-1 elsewhere):
    in the components with a rewarding choice that stays inside, move to its state and take
    it; from the states that can reach them, move towards them. ``system`` holds every state;
    ``positive`` marks the choices of positive reward."""
    n = mdp.n_states
    rewarding = internal & positive
    policy = np.full(n, -1, dtype=np.int64)
    marked = np.unique(component[mdp.choice_state[rewarding]])
    looping = np.isin(component, marked) & (component >= 0)
    if not looping.any():
        return np.zeros(n, dtype=bool), policy
    infinite = backward_reachable(mdp, np.ones(n, dtype=bool), looping)
    # one rewarding choice per marked component, at the first state that has one
    first = first_in_groups(rewarding, mdp.choice_start)
    holders = np.flatnonzero(first >= 0)
    _, one_each = np.unique(component[holders], return_index=True)
    holders = holders[one_each]
    inside = attractor(system, internal, seeded=_mask(n, holders))
    policy[looping] = system.choices[inside[looping]]
    policy[holders] = first[holders]
    towards = attractor(system, np.ones(system.n_rows, dtype=bool), seeded=looping)
    outside = infinite & ~looping
    policy[outside] = system.choices[towards[outside]]
    return infinite, policy


def stopping_model(
    mdp: MDP, component: np.ndarray, internal: np.ndarray, infinite: np.ndarray
) -> tuple[MDP, np.ndarray, np.ndarray]:
    """The model of the module docstring, with one extra state (the last), ``stop``; and per
    row, the choice of ``mdp`` it copies (-1 for the added rows), and per state, its stop row
    (-1 if none). States of infinite value, which no other state reaches, just stop."""
    n = mdp.n_states
    in_component = (component >= 0) & ~infinite
    states = np.flatnonzero(in_component)
    n_components = int(component.max(initial=-1)) + 1
    representative = np.full(n_components, n, dtype=np.int64)
    np.minimum.at(representative, component[states], states)  # the first state of each
    owner = mdp.choice_state
    free = component[owner] < 0
    copied = np.flatnonzero(free & ~infinite[owner])
    leaving = np.flatnonzero(in_component[owner] & ~internal)
    heads = representative[component[states]] == states
    # rows: (state, kind, choice or -1, target of an added row); kind orders a state's rows
    row_state = np.concatenate([
        owner[copied],
        representative[component[owner[leaving]]],
        states[heads],
        states[~heads],
        np.flatnonzero(infinite),
        [n],
    ])  # fmt: skip
    kind = np.concatenate([
        np.zeros(len(copied)), np.zeros(len(leaving)), np.ones(int(heads.sum())),
        np.zeros(int((~heads).sum())), np.zeros(int(infinite.sum())), [0],
    ])  # fmt: skip
    added = len(row_state) - len(copied) - len(leaving)
    origin = np.concatenate([copied, leaving, np.full(added, -1)]).astype(np.int64)
    added_target = np.concatenate([
        np.full(len(copied) + len(leaving), -1),
        np.full(int(heads.sum()), n),
        representative[component[states[~heads]]],
        np.full(int(infinite.sum()), n),
        [n],
    ]).astype(np.int64)  # fmt: skip
    order = np.lexsort((kind, row_state))
    row_state, origin, added_target = row_state[order], origin[order], added_target[order]
    choice_start = group_starts(np.bincount(row_state, minlength=n + 1))
    copies = origin >= 0
    lengths = np.where(copies, np.diff(mdp.transition_start)[np.maximum(origin, 0)], 1)
    transition_start = group_starts(lengths)
    entries = concatenated_ranges(
        mdp.transition_start[origin[copies]], mdp.transition_start[origin[copies] + 1]
    )
    copied_entry = np.repeat(copies, lengths)
    target = np.empty(int(transition_start[-1]), dtype=np.int64)
    probability = np.ones(len(target))
    target[copied_entry] = mdp.transition_target[entries]
    target[~copied_entry] = added_target[~copies]
    probability[copied_entry] = mdp.transition_probability[entries]
    exact = None
    if mdp.exact is not None:
        numerator = np.ones(len(target), dtype=mdp.exact.numerator.dtype)
        denominator = np.ones(len(target), dtype=mdp.exact.denominator.dtype)
        numerator[copied_entry] = mdp.exact.numerator[entries]
        denominator[copied_entry] = mdp.exact.denominator[entries]
        exact = ExactProbabilities(numerator, denominator)
    stop_action = len(mdp.actions)
    actions = np.where(copies, mdp.choice_action[np.maximum(origin, 0)], stop_action)
    quotient = MDP(
        choice_start=choice_start,
        choice_action=actions.astype(mdp.choice_action.dtype),
        actions=(*mdp.actions, "stop"),
        transition_start=transition_start,
        transition_target=target,
        transition_probability=probability,
        initial_state=mdp.initial_state,
        exact=exact,
    )
    stops = np.full(n, -1, dtype=np.int64)
    stop_rows = np.flatnonzero((added_target == n) & (row_state < n))
    stops[row_state[stop_rows]] = stop_rows
    return quotient, origin, stops


def lifted_policy(
    mdp: MDP,
    system: MaybeSystem,
    component: np.ndarray,
    internal: np.ndarray,
    row_origin: np.ndarray,
    chosen: np.ndarray,
    stops: np.ndarray,
) -> np.ndarray:
    """The quotient's policy on ``mdp``: copied rows as they are; in each component, the
    chosen way out at its state and moves towards it elsewhere, or, where the component's
    state stops, a choice staying inside at every state."""
    n = mdp.n_states
    policy = np.full(n, -1, dtype=np.int64)
    free = component < 0
    picked = chosen >= 0
    plain = free & picked
    policy[plain] = row_origin[chosen[plain]]
    heads = np.flatnonzero((component >= 0) & picked & (stops >= 0))
    stopping = np.zeros(int(component.max(initial=-1)) + 1, dtype=bool)
    exit_state = np.full(len(stopping), -1, dtype=np.int64)
    way_out = np.full(len(stopping), -1, dtype=np.int64)
    rows = chosen[heads]
    stop = rows == stops[heads]
    stopping[component[heads[stop]]] = True
    out = component[heads[~stop]]
    way_out[out] = row_origin[rows[~stop]]
    exit_state[out] = mdp.choice_state[way_out[out]]
    members = component >= 0
    staying = first_in_groups(internal, mdp.choice_start)
    stay = members & stopping[np.maximum(component, 0)]
    policy[stay] = staying[stay]
    exits = exit_state[exit_state >= 0]
    if exits.size:
        steering = attractor(system, internal, seeded=_mask(n, exits))
        moving = members & ~stay & (exit_state[np.maximum(component, 0)] >= 0)
        policy[moving] = system.choices[steering[moving]]
        policy[exits] = way_out[component[exits]]
    return policy


def _mask(n: int, states: np.ndarray) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    mask[states] = True
    return mask


def policy_total_values(
    mdp: MDP, state_rewards: np.ndarray, action_rewards: np.ndarray, policy: np.ndarray
) -> np.ndarray:
    """The expected total reward of each state in the policy's induced Markov chain (every
    state needs one of its own choices): the same analysis, of the model that offers only the
    policy's choices."""
    if not (
        (policy >= 0) & (mdp.choice_state[np.maximum(policy, 0)] == np.arange(mdp.n_states))
    ).all():
        raise ValueError("the policy must choose one of each state's own choices")
    chain = restricted_model(mdp, policy)
    return total_reward(chain, state_rewards, action_rewards[policy], True, exact=False).values


def restricted_model(mdp: MDP, policy: np.ndarray) -> MDP:
    """The model with only the chosen choice of each state."""
    lengths = np.diff(mdp.transition_start)[policy]
    transition_start = group_starts(lengths)
    entries = concatenated_ranges(mdp.transition_start[policy], mdp.transition_start[policy + 1])
    exact = None
    if mdp.exact is not None:
        exact = ExactProbabilities(mdp.exact.numerator[entries], mdp.exact.denominator[entries])
    return MDP(
        choice_start=np.arange(mdp.n_states + 1, dtype=np.int64),
        choice_action=mdp.choice_action[policy],
        actions=mdp.actions,
        transition_start=transition_start,
        transition_target=mdp.transition_target[entries],
        transition_probability=mdp.transition_probability[entries],
        initial_state=mdp.initial_state,
        exact=exact,
    )
