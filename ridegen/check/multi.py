"""Multi-objective queries: ``multi(Pmax=? [ phi_1 ], P>=p_2 [ phi_2 ], ...)``.

The best probability of one objective over the policies that meet every other objective's
bound, or (without a query) whether one policy meets them all: PRISM's and Storm's
``multi(...)``, for co-safe and safe path formulas. The method is PRISM's (Etessami,
Kwiatkowska, Vardi, Yannakakis 2008; Forejt et al. 2011):

- The product of the model with every objective's automaton, run side by side: a product
  state is a model state and each automaton's state, and it stops where every automaton has
  accepted or rejected (those states are absorbing). Acceptance is for good, so a run
  satisfies a co-safe objective when it ends, absorbed or for ever inside an end component,
  where that objective's automaton has accepted (a safe one: where its negation's has not).
- A linear program over the occupation measures of the product's choices from its initial
  state (the expected number of times each is taken): flow is conserved at every transient
  state, every end-component state may also *stop* there for good, and each objective's
  probability is a linear function of the measures. Its optimum is the query's answer.
- The measures give the policy: in each state, each choice with probability its share of the
  state's measure, and stopping (staying in the end component for good, by choices that never
  leave it) with the rest. Such a policy needs randomisation (meeting P>=0.5 for one goal and
  P>=0.5 for another may need a coin toss) and memory (the automata's states, and whether it
  has stopped).

The returned policy's own probabilities are then computed by a linear solve of its chain,
with the error bound of :class:`ridegen.check.policy.ChainSolver`: the result is the value the
policy attains. HiGHS's optimum is not certified beyond its feasibility tolerance.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from ridegen.check.iterate import Precision
from ridegen.check.lp import LP_TOLERANCE
from ridegen.check.policy import (
    ChainSolver,
    MaybeSystem,
    chain_backward,
    end_components,
    maybe_system,
)
from ridegen.check.product import Product, letters_of_states, product
from ridegen.check.total import internal_choices
from ridegen.errors import RidegenError
from ridegen.mdp import MDP
from ridegen.pctl import Ltl, Multi, Property
from ridegen.pctl.ltl import automaton, joint_automaton

LOOSE_TOLERANCE = 1e-7
"""HiGHS's default feasibility tolerances, tried where it fails to conclude at the tight ones."""

VERDICT_SLACK = 1e-9
"""An objective's value this close to its threshold meets it, as far as the LP can tell; the
result notes it (HiGHS's tolerances are about 1e-10)."""


@dataclass(frozen=True)
class ObjectiveValue:
    """One objective under the returned policy: its probability and that value's error
    bound (from the policy's chain), the LP's value, and whether its bound is met."""

    text: str
    value: float
    error: float
    lp_value: float
    meets: bool | None


@dataclass
class MultiResult:
    """A multi-objective query's answer: the query's value (or, without a query, whether
    every bound can be met), each objective's value under the returned policy, and the
    policy on the product: per choice the probability it is taken, per state that of
    stopping there for good (then ``staying`` says how)."""

    product: Product
    feasible: bool
    result: float | bool
    objectives: list[ObjectiveValue]
    choice_probability: np.ndarray
    stop_probability: np.ndarray
    staying: np.ndarray
    reachable: np.ndarray
    verdicts: list[str]
    """Per joint automaton state, each objective's verdict so far ("1 holds, 2 open")."""
    precision: Precision
    stats: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def multi_objective(prop: Property) -> MultiResult:
    """Answer ``multi(...)`` (module docstring)."""
    path = prop.path
    assert isinstance(path, Multi) and prop.model is not None
    clock = time.perf_counter()
    found, accepted, verdicts = _joint_product(prop)
    mdp = found.model.mdp
    n = mdp.n_states
    initial = mdp.initial_state
    done = found.automaton.accepting[found.automaton_state]
    reachable = _reachable(mdp, initial)
    transient = reachable & ~done
    system = maybe_system(mdp, np.zeros(n, dtype=bool), transient)
    component = np.full(n, -1, dtype=np.int64)
    component[system.states] = end_components(system)
    stopping = np.flatnonzero(component[system.states] >= 0)
    rows = mdp.matrix[system.choices]
    final = done & reachable
    # per objective: the rows' probability into absorbing states where its automaton accepted,
    # and whether each transient state has accepted (what stopping there gives)
    into = [rows @ (final & a).astype(np.float64) for a in accepted]
    stopped = [a[system.states[stopping]].astype(np.float64) for a in accepted]
    objectives = path.objectives
    signs = [-1.0 if isinstance(o.path, Ltl) and o.path.negated else 1.0 for o in objectives]
    offsets = [1.0 if s < 0 else 0.0 for s in signs]  # P[phi] = offset + sign * accepted
    stats = {
        "product_states": n,
        "product_choices": mdp.n_choices,
        "automaton_states": found.automaton.n_states,
        "transient": int(transient.sum()),
        "stopping_states": len(stopping),
        "variables": system.n_rows + len(stopping),
    }
    if not transient[initial]:
        values = [offsets[i] + signs[i] * float(accepted[i][initial]) for i in range(len(signs))]
        lp_values = values
        x = np.zeros(system.n_rows + len(stopping))
        feasible = _meets_all(objectives, values)
    else:
        measures = [np.concatenate([into[i], stopped[i]]) for i in range(len(signs))]
        outcome = _solve_lp(system, stopping, initial, measures, signs, offsets, objectives,
                            path.query)  # fmt: skip
        stats.update(outcome.stats)
        feasible = outcome.x is not None
        x = outcome.x if outcome.x is not None else np.zeros(system.n_rows + len(stopping))
        lp_values = [offsets[i] + signs[i] * float(measures[i] @ x) for i in range(len(signs))]
    choice_probability, stop_probability = _policy(mdp, system, stopping, x)
    staying = _staying(mdp, component)
    if feasible and transient[initial]:
        values, errors, under_policy, stats["stopped_loops"] = _policy_values(
            mdp, system, transient, choice_probability, stop_probability,
            component[system.states] >= 0, accepted, signs, offsets, initial,
        )  # fmt: skip
    else:
        errors = [0.0] * len(signs)
        under_policy = reachable & False
        under_policy[initial] = True
        if not feasible:
            values = [float("nan")] * len(signs)
    shown = []
    for i, o in enumerate(objectives):
        meets = None if o.bound is None or not feasible else _meets(o, values[i], errors[i])
        shown.append(ObjectiveValue(o.text, values[i], errors[i], lp_values[i], meets))
    notes = _notes(shown, objectives, feasible)
    result: float | bool
    if path.query is None:
        result = feasible and all(v.meets for v in shown)
    elif not feasible:
        result = False
    else:
        result = values[path.query]
    bound = max(errors, default=0.0)
    precision = _precision(path.query, feasible, result, bound, stats)
    stats["seconds"] = time.perf_counter() - clock
    return MultiResult(found, feasible, result, shown, choice_probability, stop_probability,
                       staying, under_policy, verdicts, precision, stats, notes)  # fmt: skip


def _joint_product(prop: Property) -> tuple[Product, list[np.ndarray], list[str]]:
    """The product with every objective's automaton side by side, per objective the product
    states where its automaton has accepted, and per joint automaton state the objectives'
    verdicts so far."""
    path = prop.path
    assert isinstance(path, Multi) and prop.model is not None
    automata = []
    letter_columns = []
    for objective in path.objectives:
        ltl = objective.path
        assert isinstance(ltl, Ltl) and objective.atom_states is not None
        codes = letters_of_states(objective.atom_states)
        letters, letter_of_state = np.unique(codes, return_inverse=True)
        automata.append(automaton(ltl.formulas, ltl.root, letters))
        letter_columns.append(letter_of_state.astype(np.int64).reshape(-1))
    joint_letters, joint_of_state = np.unique(
        np.column_stack(letter_columns), axis=0, return_inverse=True
    )
    joint, parts = joint_automaton(automata, joint_letters)
    found = product(prop.model, joint, joint_of_state.astype(np.int64).reshape(-1))
    accepted = [a.accepting[parts[found.automaton_state, i]] for i, a in enumerate(automata)]
    return found, accepted, _verdicts(path, automata, parts)


def _verdicts(path: Multi, automata: list, parts: np.ndarray) -> list[str]:
    """Per joint automaton state, each objective's verdict so far: holds, fails or open."""
    words = []
    for state in parts.tolist():
        said = []
        for i, (objective, a) in enumerate(zip(path.objectives, automata, strict=True)):
            negated = isinstance(objective.path, Ltl) and objective.path.negated
            verdict = "open"
            if a.accepting[state[i]]:
                verdict = "fails" if negated else "holds"
            elif a.rejecting[state[i]]:
                verdict = "holds" if negated else "fails"
            said.append(f"{i + 1} {verdict}")
        words.append(", ".join(said))
    return words


def _reachable(mdp: MDP, initial: int) -> np.ndarray:
    """The states reachable from the initial state by any choices."""
    graph = sp.csr_array(
        (np.ones(mdp.n_transitions), mdp.transition_target,
         mdp.transition_start[mdp.choice_start]),
        shape=(mdp.n_states, mdp.n_states),
    )  # fmt: skip
    order = breadth_first_order(graph, initial, directed=True, return_predecessors=False)
    reachable = np.zeros(mdp.n_states, dtype=bool)
    reachable[order] = True
    return reachable


@dataclass
class _LpOutcome:
    x: np.ndarray | None
    stats: dict


def _solve_lp(
    system: MaybeSystem,
    stopping: np.ndarray,
    initial: int,
    measures: list[np.ndarray],
    signs: list[float],
    offsets: list[float],
    objectives: tuple[Property, ...],
    query: int | None,
) -> _LpOutcome:
    """The occupation-measure LP: variables are the transient rows' measures, then the
    stopping states'; one flow equation per transient state."""
    from scipy.optimize import linprog  # here: importing it costs every check 0.1-0.2 s

    k, rows, m = system.n_states, system.n_rows, len(stopping)
    leaving = sp.csr_array(
        (np.ones(rows + m), (np.concatenate([system.row_state, stopping]), np.arange(rows + m))),
        shape=(k, rows + m),
    )
    entering = sp.csr_array(system.matrix.T)
    entering.resize((k, rows + m))
    a_eq = sp.csr_array(leaving - entering)
    b_eq = np.zeros(k)
    b_eq[np.searchsorted(system.states, initial)] = 1.0
    upper_rows, upper_bounds = [], []
    for i, o in enumerate(objectives):
        if o.bound is None:
            continue
        relation, threshold = o.bound
        # offset + sign * g x >= p  <=>  -sign g x <= offset - p ; <= p: sign g x <= p - offset
        if relation == ">=":
            upper_rows.append(-signs[i] * measures[i])
            upper_bounds.append(offsets[i] - float(threshold))
        else:
            upper_rows.append(signs[i] * measures[i])
            upper_bounds.append(float(threshold) - offsets[i])
    goal = query if query is not None else 0
    favour_large = (
        objectives[goal].direction == "max"
        if query is not None
        else objectives[0].bound is not None and objectives[0].bound[0] == ">="
    )
    cost = -signs[goal] * measures[goal] if favour_large else signs[goal] * measures[goal]
    start = time.perf_counter()
    problem = {"A_ub": sp.csr_array(np.array(upper_rows)) if upper_rows else None,
               "b_ub": np.array(upper_bounds) if upper_rows else None,
               "A_eq": a_eq, "b_eq": b_eq, "bounds": (0.0, None), "method": "highs"}  # fmt: skip
    tight = {"primal_feasibility_tolerance": LP_TOLERANCE,
             "dual_feasibility_tolerance": LP_TOLERANCE, "presolve": True}  # fmt: skip
    result = linprog(cost, options=tight, **problem)
    stats: dict = {"lp_tolerance": LP_TOLERANCE}
    if result.status not in (0, 2):
        # HiGHS may fail to conclude at its tightest tolerances (seen on infeasible bounds)
        stats["lp_tight_message"] = str(result.message)
        stats["lp_tolerance"] = LOOSE_TOLERANCE
        result = linprog(cost, options={"presolve": True}, **problem)
    stats.update(
        lp_status=int(result.status),
        lp_message=str(result.message),
        lp_seconds=time.perf_counter() - start,
        lp_iterations=int(getattr(result, "nit", 0) or 0),
    )
    if result.status == 2:
        return _LpOutcome(None, stats)
    if result.status != 0 or result.x is None:
        raise RidegenError(f"the multi-objective linear program failed: {result.message}")
    return _LpOutcome(np.maximum(np.asarray(result.x, dtype=np.float64), 0.0), stats)


def _policy(
    mdp: MDP, system: MaybeSystem, stopping: np.ndarray, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per product choice the probability of taking it, per state that of stopping, from the
    measures ``x``; a state without measure (never reached) takes its first choice."""
    rows = system.n_rows
    stop = np.zeros(system.n_states)
    stop[stopping] = x[rows:]
    total = np.bincount(system.row_state, weights=x[:rows], minlength=system.n_states) + stop
    visited = total > 0
    share = np.zeros(rows)
    share[visited[system.row_state]] = (x[:rows] / np.where(total > 0, total, 1.0)[
        system.row_state])[visited[system.row_state]]  # fmt: skip
    first = system.row_start[:-1][~visited]
    share[first] = 1.0
    choice_probability = np.zeros(mdp.n_choices)
    choice_probability[system.choices] = share
    stop_probability = np.zeros(mdp.n_states)
    stop_probability[system.states] = np.where(visited, stop / np.where(visited, total, 1.0),
                                               0.0)  # fmt: skip
    return choice_probability, stop_probability


def _staying(mdp: MDP, component: np.ndarray) -> np.ndarray:
    """Per end-component state, a choice that never leaves its component (what a policy that
    stopped takes from then on); -1 elsewhere."""
    internal = internal_choices(mdp, component)
    states_with = np.flatnonzero(np.bincount(mdp.choice_state[internal], minlength=mdp.n_states))
    staying = np.full(mdp.n_states, -1, dtype=np.int64)
    choices = np.flatnonzero(internal)
    firsts = choices[np.unique(mdp.choice_state[choices], return_index=True)[1]]
    staying[mdp.choice_state[firsts]] = firsts
    assert np.array_equal(np.flatnonzero(staying >= 0), states_with)
    return staying


def _policy_values(
    mdp: MDP,
    system: MaybeSystem,
    transient: np.ndarray,
    choice_probability: np.ndarray,
    stop_probability: np.ndarray,
    may_stop: np.ndarray,
    accepted: list[np.ndarray],
    signs: list[float],
    offsets: list[float],
    initial: int,
) -> tuple[list[float], list[float], np.ndarray, int]:
    """Each objective's probability from the initial state under the policy, and its error
    bound, by a linear solve of the policy's chain over the transient states it reaches; the
    product states it reaches; and how many states had to stop (below).

    Where the measures' rounding leaves a loop of states that never stops nor leaves (states
    the measures reach with probability 0 in exact arithmetic, or by 1e-17 in doubles), the
    policy stops in its states (``may_stop``: they lie in end components): a run kept inside
    for ever ends as one stopped there does (what the automata have accepted cannot change
    inside), and the chain becomes one a solve can take.
    """
    share = choice_probability[system.choices]
    rows_all = mdp.matrix[system.choices]
    k = system.n_states
    own = sp.csr_array((np.ones(system.n_rows), (system.row_state, np.arange(system.n_rows))),
                       shape=(k, system.n_rows))  # fmt: skip
    chain = sp.csr_array(own @ sp.csr_array(sp.diags_array(share) @ system.matrix))
    leaves_row = (share > 0) & ~system.closed
    stop = stop_probability[system.states]
    leaving = (stop > 0) | (np.bincount(system.row_state[leaves_row], minlength=k) > 0)
    # a loop's states lie in end components, where stopping is a choice; states that only
    # lead into such loops reach a stopping state once those stop
    looping = ~chain_backward(chain, np.ones(k, dtype=bool), leaving) & may_stop
    if looping.any():
        states = system.states[looping]
        choice_probability[np.isin(mdp.choice_state, states)] = 0.0
        stop_probability[states] = 1.0
        share = choice_probability[system.choices]
        chain = sp.csr_array(own @ sp.csr_array(sp.diags_array(share) @ system.matrix))
        stop = stop_probability[system.states]
    start = int(np.searchsorted(system.states, initial))
    graph = sp.csr_array((np.ones(chain.nnz), chain.indices, chain.indptr), shape=chain.shape)
    order = breadth_first_order(graph, start, directed=True, return_predecessors=False)
    seen = np.zeros(k, dtype=bool)
    seen[order] = True
    solver = ChainSolver(sp.csr_array(chain[seen][:, seen]))
    local_start = int(np.searchsorted(np.flatnonzero(seen), start))
    values, errors = [], []
    for i, a in enumerate(accepted):
        per_row = share * (rows_all @ (a & ~transient).astype(np.float64))
        rhs = np.bincount(system.row_state, weights=per_row, minlength=k)
        rhs = (rhs + stop * a[system.states])[seen]
        x, _ = solver.solve(rhs)
        x, bound = solver.certify(x, rhs)
        values.append(offsets[i] + signs[i] * float(x[local_start]))
        errors.append(bound)
    reached = np.zeros(mdp.n_states, dtype=bool)
    reached[system.states[seen]] = True
    return values, errors, reached, int(looping.sum())


def _meets(objective: Property, value: float, error: float) -> bool:
    assert objective.bound is not None
    relation, threshold = objective.bound
    slack = VERDICT_SLACK + error
    if relation == ">=":
        return value >= float(threshold) - slack
    return value <= float(threshold) + slack


def _meets_all(objectives: tuple[Property, ...], values: list[float]) -> bool:
    return all(o.bound is None or _meets(o, values[i], 0.0) for i, o in enumerate(objectives))


def _notes(
    shown: list[ObjectiveValue], objectives: tuple[Property, ...], feasible: bool
) -> list[str]:
    if not feasible:
        return ["multi: no policy meets every bound (the linear program is infeasible)"]
    notes = []
    for value, o in zip(shown, objectives, strict=True):
        if o.bound is None:
            continue
        threshold = float(o.bound[1])
        if value.meets is False:
            notes.append(
                f"multi: the returned policy misses {o.text}: it gives {value.value!r} (the "
                f"LP's solution gave {value.lp_value!r}); the linear program's solution is not "
                "precise enough here"
            )
            continue
        if abs(value.value - threshold) <= VERDICT_SLACK + value.error:
            notes.append(
                f"multi: {o.text} is met at its threshold: the policy gives {value.value!r}, "
                f"within {VERDICT_SLACK + value.error:.1e} of {threshold!r} (the linear "
                "program's tolerance), so whether it is met exactly depends on rounding"
            )
    return notes


def _precision(
    query: int | None, feasible: bool, result: float | bool, bound: float, stats: dict
) -> Precision:
    lp = (
        f"multi-objective linear program over the occupation measures of the product's "
        f"{stats['product_states']} states (HiGHS, feasibility tolerance "
        f"{stats.get('lp_tolerance', LP_TOLERANCE):g}; "
        "its optimum is not certified)"
    )
    if not feasible:
        return Precision("policy", None, f"{lp}: infeasible, no policy meets every bound")
    return Precision(
        "policy",
        bound,
        f"{lp}; the returned policy's probabilities by its own linear solve (lu, error <= "
        f"{bound:.1e})",
    )
