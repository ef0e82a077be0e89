"""Long-run average rewards: R{r}{max,min}=? [ S ], the reward per step in the long run.

A run ends, almost surely, in an end component it never leaves, and there its reward per step
is at best (or at worst) the component's optimal gain. As in PRISM and Storm:

1. the maximal end components (:func:`ridegen.check.policy.end_components`) and, for each, its
   optimal gain: one linear program over the choices that stay inside the components (HiGHS;
   variables the long-run frequencies of the choices, which balance at every state and sum to 1
   in each component, independent blocks). Its basic solution takes one choice per state of a
   closed set; one closed class of it is kept and the component's other states move towards it;
2. that policy's gain g and bias h on each component, from the linear system
   ``g + h(s) = r(s) + P h(s)`` (``h`` is 0 at one state of the class), and the largest amount
   by which any choice inside the component beats it, ``r + P h - h - g``: no policy's gain
   exceeds g by more (the optimality equation), so the gain is certified within that amount
   (for Rmin, the amount by which any choice undercuts it);
3. the component to end in: on the model where each component's states lead to one of them,
   which may stop or leave (:mod:`ridegen.check.total`; every policy stops there surely),
   stopping wins with the gain's share of the largest (Rmin: loses with it), so the value is
   the largest gain times Pmax of winning (Rmin: times 1 - Pmax), which policy iteration on the
   end components' quotient certifies. Its policy, lifted, stays in the kept class where it
   stops.

The values are floating point: the gains come from the LP and their certificate, and the bound
stated adds the gains' distance from the optimum to Pmax's, scaled.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve

from ridegen.arrays import concatenated_ranges, first_in_groups, group_starts
from ridegen.check.iterate import Precision
from ridegen.check.policy import MaybeSystem, attractor, end_components, maybe_system
from ridegen.check.reach import until
from ridegen.check.rewards import RewardResult, choice_rewards
from ridegen.check.total import internal_choices, lifted_policy, restricted_model, stopping_model
from ridegen.errors import RidegenError
from ridegen.mdp import MDP

LP_TOLERANCE = 1e-10
"""HiGHS's primal and dual feasibility tolerances."""


def long_run_reward(
    mdp: MDP, state_rewards: np.ndarray, action_rewards: np.ndarray, maximize: bool
) -> RewardResult:
    """R{max,min}=? [ S ] in every state, with a policy attaining it within the stated bound
    (module docstring)."""
    rewards = choice_rewards(mdp, state_rewards, action_rewards)
    n = mdp.n_states
    system = maybe_system(mdp, np.zeros(n, dtype=bool), np.ones(n, dtype=bool))
    component = end_components(system)
    internal = internal_choices(mdp, component)
    n_components = int(component.max(initial=-1)) + 1
    rows, bound_gain, bias = _frequencies(mdp, component, internal, rewards, n_components,
                                          maximize)  # fmt: skip
    staying = _unichain(mdp, system, component, internal, rows)
    gain = _gains(mdp, component, rewards, staying, n_components)
    certified = _certified(mdp, component, internal, rewards, gain, bound_gain, bias, maximize)
    nowhere = np.zeros(n, dtype=bool)
    quotient, row_origin, stops = stopping_model(mdp, component, internal, nowhere)
    heads = np.flatnonzero(stops >= 0)
    scale = float(gain.max(initial=0.0))
    # Rmax: win with the gain's share of the largest; Rmin: with the rest of it, so that both
    # are Pmax (whose precision policy iteration on the end components' quotient certifies)
    share = gain[component[heads]] / scale if scale > 0 else np.zeros(len(heads))
    duel, win = _win_or_lose(quotient, stops[heads], share if maximize else 1.0 - share)
    everywhere = np.ones(duel.n_states, dtype=bool)
    solved = until(duel, everywhere, win, True, exact=False)
    values = scale * (solved.values[:n] if maximize else 1.0 - solved.values[:n])
    chosen = solved.policy[:n]
    policy = lifted_policy(mdp, system, component, internal, row_origin, chosen, stops)
    # where a component's head stops, its states follow the kept class (not any staying choice)
    stopped = np.zeros(n_components, dtype=bool)
    stopped[component[heads[chosen[heads] == stops[heads]]]] = True
    members = (component >= 0) & stopped[np.maximum(component, 0)]
    policy[members] = staying[members]
    bound = scale * (solved.precision.bound or 0.0) + float(certified.max(initial=0.0))
    statement = (
        f"{solved.precision.statement}; the end components' gains by LP (HiGHS), their "
        f"policies' gains certified within {float(certified.max(initial=0.0)):.1e} of the "
        f"optimum by the bias; error <= {bound:.1e}"
    )
    kind = "verified" if solved.precision.kind in ("verified", "exact", "sound") else "policy"
    stats = dict(solved.stats)
    stats["end_components"] = n_components
    if mdp.exact is not None:
        stats["exact_skipped"] = "long-run averages are computed in floating point"
    return RewardResult(
        values=values,
        exact_values=None,
        policy=policy,
        target=component >= 0,
        infinite=nowhere,
        maybe=component < 0,
        maximize=maximize,
        method=f"LP per end component, then {solved.method} on their quotient (the gains as "
        "probabilities of winning, times the largest)",
        precision=Precision(kind, bound, statement),
        stats=stats,
    )


def _win_or_lose(mdp: MDP, stop_rows: np.ndarray, weights: np.ndarray) -> tuple[MDP, np.ndarray]:
    """``mdp`` (the stop-or-leave model) with two absorbing states added, win and lose, into
    which each of ``stop_rows`` leads with its weight and the rest: the expected weight
    reached is the probability of winning. Other rows and their indices are kept."""
    n = mdp.n_states
    win, lose = n, n + 1
    lengths = np.diff(mdp.transition_start).copy()
    splitting = np.zeros(mdp.n_choices, dtype=bool)
    splitting[stop_rows] = True
    part_of = np.zeros(mdp.n_choices)
    part_of[stop_rows] = weights
    both = splitting & (part_of > 0) & (part_of < 1)
    lengths[both] = 2
    lengths = np.append(lengths, [1, 1])
    transition_start = group_starts(lengths)
    target = np.empty(int(transition_start[-1]), dtype=np.int64)
    probability = np.empty(len(target))
    kept = np.flatnonzero(~splitting)
    entries = concatenated_ranges(mdp.transition_start[kept], mdp.transition_start[kept + 1])
    places = concatenated_ranges(transition_start[kept], transition_start[kept + 1])
    target[places] = mdp.transition_target[entries]
    probability[places] = mdp.transition_probability[entries]
    first = transition_start[stop_rows]
    target[first] = np.where(part_of[stop_rows] > 0, win, lose)
    probability[first] = np.where(part_of[stop_rows] > 0, part_of[stop_rows], 1.0)
    second = transition_start[stop_rows[both[stop_rows]]] + 1
    target[second] = lose
    probability[second] = 1.0 - part_of[stop_rows[both[stop_rows]]]
    target[-2:] = [win, lose]
    probability[-2:] = 1.0
    duel = MDP(
        choice_start=np.append(mdp.choice_start, [mdp.n_choices + 1, mdp.n_choices + 2]),
        choice_action=np.append(mdp.choice_action, [0, 0]).astype(mdp.choice_action.dtype),
        actions=mdp.actions,
        transition_start=transition_start,
        transition_target=target,
        transition_probability=probability,
        initial_state=mdp.initial_state,
    )
    goal = np.zeros(n + 2, dtype=bool)
    goal[win] = True
    return duel, goal


def _frequencies(
    mdp: MDP,
    component: np.ndarray,
    internal: np.ndarray,
    rewards: np.ndarray,
    n_components: int,
    maximize: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per end-component state, the choice of largest long-run frequency in the LP's optimum
    (-1 where none is taken: the state is transient under it); and the LP's dual, a gain per
    component and a bias per state that bound every policy's gain (module docstring)."""
    from scipy.optimize import linprog  # here: importing it costs every check 0.1-0.2 s

    n = mdp.n_states
    choices = np.flatnonzero(internal)
    policy = np.full(n, -1, dtype=np.int64)
    if choices.size == 0:
        return policy, np.zeros(n_components), np.zeros(n)
    owner = mdp.choice_state[choices]
    matrix = mdp.matrix[choices]  # frequencies x states
    # balance at each component state: sum of its choices' frequencies = inflow
    states = np.flatnonzero(component >= 0)
    local = np.full(n, -1, dtype=np.int64)
    local[states] = np.arange(len(states))
    out = sp.csr_array(
        (np.ones(len(choices)), (local[owner], np.arange(len(choices)))),
        shape=(len(states), len(choices)),
    )
    inflow = sp.csr_array(matrix.T)[states]
    balance = sp.csr_array(out - inflow)
    normal = sp.csr_array(
        (np.ones(len(choices)), (component[owner], np.arange(len(choices)))),
        shape=(n_components, len(choices)),
    )
    a_eq = sp.vstack([balance, normal], format="csr")
    b_eq = np.concatenate([np.zeros(len(states)), np.ones(n_components)])
    objective = -rewards[choices] if maximize else rewards[choices]
    result = linprog(
        objective,
        A_eq=a_eq,
        b_eq=b_eq,
        bounds=(0.0, None),
        method="highs-ds",
        options={
            "primal_feasibility_tolerance": LP_TOLERANCE,
            "dual_feasibility_tolerance": LP_TOLERANCE,
        },
    )
    if result.status != 0 or result.x is None:
        raise RidegenError(f"the long-run LP of the end components failed: {result.message}")
    x = np.asarray(result.x, dtype=np.float64)
    # the dual: with the sign of the objective, a bias over the component states and a gain
    # per component such that g + h(s) >= r + P h (Rmax; <= for Rmin) at every choice inside
    sign = -1.0 if maximize else 1.0
    duals = sign * np.asarray(result.eqlin.marginals, dtype=np.float64)
    bias = np.zeros(n)
    bias[states] = duals[: len(states)]
    bound_gain = duals[len(states) :]
    best = np.full(n, -1.0)
    np.maximum.at(best, owner, x)
    take = (x > 0) & (x == best[owner])
    taking = np.zeros(mdp.n_choices, dtype=bool)
    taking[choices[take]] = True
    policy_rows = first_in_groups(taking, mdp.choice_start)
    taken = best > 0
    policy[taken] = policy_rows[taken]
    return policy, bound_gain, bias


def _unichain(
    mdp: MDP,
    system: MaybeSystem,
    component: np.ndarray,
    internal: np.ndarray,
    rows: np.ndarray,
) -> np.ndarray:
    """A policy inside each end component with one recurrent class: the LP's choices (a
    choice that stays inside where the LP takes none), one bottom class of their chain in each
    component (one of the LP's own states where there is one), and moves towards it from the
    component's other states."""
    n = mdp.n_states
    members = component >= 0
    full = np.where(rows >= 0, rows, first_in_groups(internal, mdp.choice_start))
    states = np.flatnonzero(members)
    chosen = full[states]
    entry_choice = np.repeat(np.arange(mdp.n_choices), np.diff(mdp.transition_start))
    picked = np.zeros(mdp.n_choices, dtype=bool)
    picked[chosen] = True
    entries = picked[entry_choice]
    sources = mdp.choice_state[entry_choice[entries]]
    targets = mdp.transition_target[entries]
    graph = sp.csr_array((np.ones(len(sources)), (sources, targets)), shape=(n, n))
    _, scc = connected_components(graph, directed=True, connection="strong")
    leaves = np.zeros(n, dtype=bool)
    leaves[scc[sources[scc[sources] != scc[targets]]]] = True
    bottom = members & ~leaves[scc]
    # per component, a bottom class: preferably one the LP takes (its states have rows)
    from_lp = np.ones(n, dtype=bool)
    np.logical_and.at(from_lp, scc[states], rows[states] >= 0)
    rank = np.where(bottom & from_lp[scc], 0, np.where(bottom, 1, 2))
    order = np.lexsort((np.arange(n), rank, component))
    first_of = np.full(int(component.max(initial=-1)) + 1, -1, dtype=np.int64)
    ordered = order[members[order]]
    first_of[component[ordered[::-1]]] = ordered[::-1]
    assert bottom[first_of[first_of >= 0]].all()
    marked = np.zeros(n, dtype=bool)
    marked[scc[first_of[first_of >= 0]]] = True
    kept_class = bottom & marked[scc]
    policy = np.full(n, -1, dtype=np.int64)
    policy[kept_class] = full[kept_class]
    towards = attractor(system, internal, seeded=kept_class)
    others = members & ~kept_class
    if np.any(towards[others] < 0):
        raise AssertionError("an end component's state cannot reach its kept class")
    policy[others] = system.choices[towards[others]]
    return policy


def _gains(
    mdp: MDP, component: np.ndarray, rewards: np.ndarray, policy: np.ndarray, n_components: int
) -> np.ndarray:
    """Each component's gain under ``policy`` (unichain inside it): g from the linear system
    ``g + h(s) = r(s) + P h(s)``, h = 0 at the first state of each component."""
    states = np.flatnonzero(component >= 0)
    k = len(states)
    if k == 0:
        return np.zeros(n_components)
    chosen = policy[states]
    chain = mdp.matrix[chosen][:, states]
    own = component[states]
    reference = np.full(n_components, k, dtype=np.int64)
    np.minimum.at(reference, own, np.arange(k))
    h_part = sp.identity(k, format="csr") - sp.csr_array(chain)
    g_part = sp.csr_array((np.ones(k), (np.arange(k), own)), shape=(k, n_components))
    matrix = sp.hstack([h_part, g_part], format="csc")
    keep = np.ones(k + n_components, dtype=bool)
    keep[reference] = False  # h(reference) = 0: its column goes
    solution = np.zeros(k + n_components)
    solution[keep] = spsolve(sp.csc_array(matrix[:, keep]), rewards[chosen])
    return solution[k:]


def _certified(
    mdp: MDP,
    component: np.ndarray,
    internal: np.ndarray,
    rewards: np.ndarray,
    gain: np.ndarray,
    bound_gain: np.ndarray,
    bias: np.ndarray,
    maximize: bool,
) -> np.ndarray:
    """How far each component's policy gain may lie from the optimal gain. The dual's g and h
    satisfy ``g + h(s) >= r + P h`` at every choice inside the component up to its largest
    violation e, so no policy's gain exceeds g + e (the optimality equation); the policy's own
    gain is at most the optimum. Rmin mirrors it."""
    rows = np.flatnonzero(internal)
    own = component[mdp.choice_state[rows]]
    ahead = rewards[rows] + mdp.matrix[rows] @ bias - bias[mdp.choice_state[rows]]
    violation = np.zeros(len(gain))
    if maximize:
        np.maximum.at(violation, own, ahead - bound_gain[own])
        distance = bound_gain + np.maximum(violation, 0.0) - gain
    else:
        np.maximum.at(violation, own, bound_gain[own] - ahead)
        distance = gain - (bound_gain - np.maximum(violation, 0.0))
    scale = np.maximum(np.abs(gain), 1.0)
    return np.maximum(distance, 0.0) + 1e-12 * scale


def policy_long_run_values(
    mdp: MDP, state_rewards: np.ndarray, action_rewards: np.ndarray, policy: np.ndarray
) -> np.ndarray:
    """The long-run average reward of each state in the policy's induced Markov chain (every
    state needs one of its own choices): the same analysis, of the model that offers only the
    policy's choices."""
    chain = restricted_model(mdp, policy)
    return long_run_reward(chain, state_rewards, action_rewards[policy], True).values
