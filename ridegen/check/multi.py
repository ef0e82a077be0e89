"""Multi-objective queries: ``multi(Pmax=? [ phi_1 ], P>=p_2 [ phi_2 ], ...)``.

The best probability of one objective over the policies that meet every other objective's
bound, or (without a query) whether one policy meets them all: PRISM's and Storm's
``multi(...)``, for co-safe and safe path formulas and total rewards to keep small
(``R{"time"}min=? [ C ]``, ``R{"fuel"}<=5 [ C ]``: see :class:`_Problem`; by the LP only).

- The product of the model with every objective's automaton, run side by side: a product
  state is a model state and each automaton's state, and it stops where every automaton has
  accepted or rejected (those states are absorbing). Acceptance is for good, so a run
  satisfies a co-safe objective when it ends, absorbed or for ever inside an end component,
  where that objective's automaton has accepted (a safe one: where its negation's has not).
  Every end-component state may also *stop* there for good.
- By default, weighted sums (Forejt, Kwiatkowska, Parker 2012, Storm's default): each
  weighting of the objectives is a Pmax on the product whose goal probability is the
  weighted verdicts (:func:`_encoded`), solved and certified as every Pmax is; its policy is a
  vertex of the achievable probabilities, its optimum a halfspace bounding them. Rounds refine
  the two approximations until they meet (:func:`_weighted_sums`); the mixture of vertices
  achieves the result, the halfspaces bound the optimum.
- With ``method="lp"``, PRISM's linear program (Etessami, Kwiatkowska, Vardi, Yannakakis 2008;
  Forejt et al. 2011) over the occupation measures of the product's choices from its initial
  state (the expected number of times each is taken): flow is conserved at every transient
  state, and each objective's probability is a linear function of the measures. HiGHS's
  optimum is not certified beyond its feasibility tolerance.
- The measures (the LP's, or the vertices' mixed) give the policy: in each state, each choice
  with probability its share of the state's measure, and stopping (staying in the end
  component for good, by choices that never leave it) with the rest. Such a policy needs
  randomisation (meeting P>=0.5 for one goal and P>=0.5 for another may need a coin toss) and
  memory (the automata's states, and whether it has stopped).

The returned policy's own probabilities are then computed by a linear solve of its chain,
with the error bound of :class:`ridegen.check.policy.ChainSolver`: the result is the value the
policy attains.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from ridegen.arrays import concatenated_ranges, group_starts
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
from ridegen.check.reach import until
from ridegen.check.rewards import choice_rewards
from ridegen.check.total import internal_choices
from ridegen.errors import RidegenError
from ridegen.mdp import MDP
from ridegen.pctl import Ltl, Multi, Property
from ridegen.pctl.ltl import Automaton, automaton, joint_automaton

LOOSE_TOLERANCE = 1e-7
"""HiGHS's default feasibility tolerances, tried where it fails to conclude at the tight ones."""

LP_METHODS = {"highs-ipm": "interior point", "highs": "simplex"}
LP_ATTEMPTS = (
    ("highs", None, LP_TOLERANCE),
    ("highs", {"presolve": True}, LOOSE_TOLERANCE),
    ("highs-ipm", {"presolve": True}, LOOSE_TOLERANCE),
)
"""HiGHS's methods in the order tried, with their options (None: the tight tolerances) until
one concludes: the simplex, whose vertex solutions give policies with exact zeros (the
interior point method took 1.6 s where the simplex took 22 s, on a product of 2,688 states
with a reward objective, but its measures' noise of 1e-14 made a policy whose chain doubles
could not solve); then HiGHS's default tolerances (its tightest may not conclude on
infeasible bounds), and its interior point method where its simplex still fails."""

VERDICT_SLACK = 1e-9
"""An objective's value this close to its threshold meets it, as far as the LP can tell; the
result notes it (HiGHS's tolerances are about 1e-10)."""


class LpFailed(RidegenError):
    """HiGHS could not solve the linear program (the weighted sums take over)."""


@dataclass(frozen=True)
class ObjectiveValue:
    """One objective under the returned policy: its probability and that value's error
    bound (from the policy's chain), the solver's value (the LP's, or the weighted sums'
    mixture's), and whether its bound is met."""

    text: str
    value: float
    error: float
    solver_value: float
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
    pareto: list[ParetoPoint] = field(default_factory=list)
    """For two queries: the Pareto curve's points, by the first query's value."""
    pareto_error: float = 0.0
    """How far (in either probability) the true curve may lie beyond the polyline through
    :attr:`pareto`'s points: the weighted optima's lines bound it."""


@dataclass(frozen=True)
class ParetoPoint:
    """A point of the Pareto curve: the two queries' probabilities under a deterministic
    policy on the product (the weighted sums' vertex), and their errors."""

    values: tuple[float, float]
    errors: tuple[float, float]
    choice: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Per product state the policy's choice: a product choice, -1 for stopping for good, -2
    where the policy does not reach it (or the state is absorbing)."""


def multi_objective(prop: Property, method: str = "auto", epsilon: float = 1e-10) -> MultiResult:
    """Answer ``multi(...)`` (module docstring): by weighted sums (:func:`_weighted_answer`, to
    ``epsilon``), or with ``method`` "lp" by the linear program over the occupation measures
    (:func:`_lp_answer`).

    Both give the same randomised policy's form. The weighted sums scale as policy iteration
    does and bound the distance to the optimum (a road map's product of 19,637 states: 3.6 s,
    where HiGHS took 50 s with an interior point method and more than 10 minutes with its
    default simplex); the LP's optimum is not certified."""
    path = prop.path
    assert isinstance(path, Multi)
    clock = time.perf_counter()
    problem = _problem(prop)
    stats = problem.stats
    weighted = (method != "lp" or path.pareto) and not problem.rewarding
    stats["solver"] = "weighted sums" if weighted else "lp"
    answer: _Answer | None = None
    if not problem.transient[problem.initial]:
        answer = _decided_answer(problem)
        if path.pareto:
            return _pareto_result(problem, [ParetoPoint(answer.values(), (0.0, 0.0))], 0.0)
    elif path.pareto:
        points, error, stats["weighted_solves"] = _pareto_curve(
            problem.solve_vertex, problem.larger, epsilon
        )
        return _pareto_result(problem, points, error)
    elif not weighted:
        answer = _lp_answer(problem, path.query)
        if answer is None and problem.rewarding:
            raise RidegenError(
                f"multi(...): {stats['lp_failed']}",
                hint="the weighted sums, which take over where HiGHS fails, take probability "
                "objectives only",
            )
        if answer is None:
            stats["solver"] = "weighted sums"
            weighted = True
    if answer is None:
        answer = _weighted_answer(problem, path.query, epsilon)
    result = _result(problem, path.query, answer, weighted)
    if problem.rewarding and method not in ("lp", "auto"):
        result.notes.append(
            f"multi: --method {method} does not apply: with a reward objective the linear "
            "program answers"
        )
    stats["seconds"] = time.perf_counter() - clock
    return result


@dataclass
class _Problem:
    """What both methods solve: the product (holding only what the initial state reaches),
    its transient states (where some automaton has yet to decide), its end components (whose
    states may stop for good), and per probability objective the product states its
    automaton accepted, with ``P[phi] = offset + sign * P[accepted]`` (a safe objective: 1
    minus its negation's).

    With a reward objective (a total reward, :attr:`rewards`), no state is absorbing: the
    reward goes on after the automata have decided. A policy whose expected total rewards are
    finite ends, almost surely, in an end component where every reward is 0, and stays there:
    only those components' states may stop, by choices of reward 0."""

    found: Product
    system: MaybeSystem
    transient: np.ndarray
    done: np.ndarray
    component: np.ndarray
    may_stop: np.ndarray
    """Per system state: in an end component (with a reward objective, of reward 0)."""
    objectives: tuple[Property, ...]
    accepted: list[np.ndarray]
    """Per objective, the product states where its automaton accepted (all False for a reward
    objective)."""
    rewards: dict[int, np.ndarray]
    """Per reward objective (by index), the reward of each product choice."""
    free: np.ndarray
    """Per product choice: of reward 0 in every reward objective (every choice without one)."""
    signs: list[float]
    offsets: list[float]
    verdicts: list[str]
    stats: dict

    @property
    def mdp(self) -> MDP:
        return self.found.model.mdp

    @property
    def initial(self) -> int:
        return self.mdp.initial_state

    @cached_property
    def stopping(self) -> np.ndarray:
        """The system states (indices) that may stop: the stop variables' order."""
        return np.flatnonzero(self.may_stop)

    @property
    def variables(self) -> int:
        """The occupation measures' count: the system's rows, then the stopping states."""
        return self.system.n_rows + len(self.stopping)

    @cached_property
    def stoppable(self) -> np.ndarray:
        """:attr:`may_stop` over the product's states."""
        stoppable = np.zeros(self.mdp.n_states, dtype=bool)
        stoppable[self.system.states[self.may_stop]] = True
        return stoppable

    @cached_property
    def larger(self) -> list[bool]:
        """Per objective, whether larger probabilities are better (a query's direction, a
        bound's relation)."""
        return [
            o.direction == "max" if o.bound is None else o.bound[0] == ">=" for o in self.objectives
        ]

    @property
    def rewarding(self) -> bool:
        return bool(self.rewards)

    def value(self, i: int, accepted_probability: float) -> float:
        """An objective's value from what its gains (:attr:`gains`) add up to."""
        return self.offsets[i] + self.signs[i] * accepted_probability

    @cached_property
    def gains(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per objective, what it gains per system row taken (the probability of moving into an
        absorbing state its automaton accepted, or the row's reward) and per system state
        where a run stops (1 where its automaton accepted, else 0; a reward: 0)."""
        system = self.system
        rows = self.mdp.matrix[system.choices]
        gains = []
        for i in range(len(self.objectives)):
            if i in self.rewards:
                gains.append((self.rewards[i][system.choices], np.zeros(system.n_states)))
                continue
            absorbing = (self.accepted[i] & ~self.transient).astype(np.float64)
            gains.append((rows @ absorbing, self.accepted[i][system.states].astype(np.float64)))
        return gains

    def solve_vertex(self, weights: np.ndarray) -> _Vertex:
        return _weighted_vertex(self, weights)


def _problem(prop: Property) -> _Problem:
    path = prop.path
    assert isinstance(path, Multi)
    found, accepted, verdicts = _joint_product(prop)
    mdp = found.model.mdp
    n = mdp.n_states
    rewards = _product_rewards(prop, found)
    done = found.automaton.accepting[found.automaton_state]
    transient = ~done
    system = maybe_system(mdp, np.zeros(n, dtype=bool), transient)
    free = _free(rewards, mdp.n_choices)
    system_for_stops = replace(system, closed=system.closed & free[system.choices])
    component = np.full(n, -1, dtype=np.int64)
    component[system.states] = end_components(system_for_stops)
    may_stop = component[system.states] >= 0
    signs = [-1.0 if isinstance(o.path, Ltl) and o.path.negated else 1.0 for o in path.objectives]
    stats: dict = {
        "product_states": n,
        "product_choices": mdp.n_choices,
        "automaton_states": found.automaton.n_states,
        "transient": int(transient.sum()),
        "stopping_states": int(may_stop.sum()),
        "variables": system.n_rows + int(may_stop.sum()),
    }
    return _Problem(found, system, transient, done, component, may_stop, path.objectives,
                    accepted, rewards, free, signs, [1.0 if s < 0 else 0.0 for s in signs],
                    verdicts, stats)  # fmt: skip


def _free(rewards: dict[int, np.ndarray], n_choices: int) -> np.ndarray:
    """Per product choice: of reward 0 in every reward objective (every choice without one)."""
    free = np.ones(n_choices, dtype=bool)
    for choice_reward in rewards.values():
        free &= choice_reward == 0
    return free


def _product_rewards(prop: Property, found: Product) -> dict[int, np.ndarray]:
    """Per reward objective, its reward structure's reward of each product choice (that of the
    model choice it copies)."""
    path = prop.path
    assert isinstance(path, Multi) and prop.model is not None
    model = prop.model.mdp
    copies = concatenated_ranges(model.choice_start[found.model_state],
                                 model.choice_start[found.model_state + 1])  # fmt: skip
    rewards = {}
    for i, objective in enumerate(path.objectives):
        if objective.kind == "reward":
            assert objective.reward is not None
            state_rewards, action_rewards = prop.model.rewards[objective.reward]
            rewards[i] = choice_rewards(model, state_rewards, action_rewards)[copies]
    return rewards


@dataclass
class _Answer:
    """A method's answer before the policy is checked: whether every bound can be met, the
    occupation measures of a policy meeting them (rows, then stopping states), the method's
    own values of the objectives, and (weighted sums with a query) the halfspaces' bound on
    the query's optimum."""

    feasible: bool
    x: np.ndarray
    solver_values: list[float]
    upper: float | None = None

    def values(self) -> tuple[float, float]:
        return (self.solver_values[0], self.solver_values[1])


def _decided_answer(problem: _Problem) -> _Answer:
    """The initial state is absorbing: every objective is decided there."""
    values = [problem.value(i, float(a[problem.initial])) for i, a in enumerate(problem.accepted)]
    return _Answer(_meets_all(problem.objectives, values), np.zeros(problem.variables), values)


def _lp_answer(problem: _Problem, query: int | None) -> _Answer | None:
    """The occupation-measure LP's answer; None where HiGHS fails (the weighted sums answer)."""
    stopping = problem.stopping
    measures = []
    for i in range(len(problem.objectives)):
        per_row, per_stop = problem.gains[i]
        measures.append(np.concatenate([per_row, per_stop[stopping]]))
    try:
        outcome = _solve_lp(problem, measures, query)
    except LpFailed as e:
        problem.stats["lp_failed"] = e.message
        return None
    problem.stats.update(outcome.stats)
    x = outcome.x if outcome.x is not None else np.zeros(problem.variables)
    solver_values = [problem.value(i, float(m @ x)) for i, m in enumerate(measures)]
    return _Answer(outcome.x is not None, x, solver_values)


def _weighted_answer(problem: _Problem, query: int | None, epsilon: float) -> _Answer:
    """The weighted sums' answer: the mixture of vertices meeting the bounds (and best for
    the query, within ``epsilon``), and the halfspaces' bound on the query's optimum."""
    thresholds = [
        None if o.bound is None else (float(o.bound[1]) if up else 1.0 - float(o.bound[1]))
        for o, up in zip(problem.objectives, problem.larger, strict=True)
    ]
    k = len(problem.objectives)
    refined = _weighted_sums(problem.solve_vertex, k, query, thresholds, epsilon)
    problem.stats["weighted_solves"] = len(refined.vertices)
    problem.stats["weighted_rounds"] = refined.rounds
    x = np.zeros(problem.variables)
    if refined.feasible:
        x = _mixture_measures(problem, refined.vertices, refined.mixture)
    pairs = list(zip(refined.mixture, refined.vertices, strict=True))
    solver_values = [float(sum(m * v.values[i] for m, v in pairs)) for i in range(k)]
    upper = None
    if refined.upper is not None and query is not None:
        upper = refined.upper if problem.larger[query] else 1.0 - refined.upper
    return _Answer(refined.feasible, x, solver_values, upper)


def _result(problem: _Problem, query: int | None, answer: _Answer, weighted: bool) -> MultiResult:
    """The policy the measures give, its own probabilities (by a solve of its chain), the
    bounds' verdicts, and what the method claims."""
    mdp, stats = problem.mdp, problem.stats
    choice_probability, stop_probability = _policy(problem, answer.x)
    feasible = answer.feasible
    k = len(problem.objectives)
    errors = [0.0] * k
    under_policy = np.zeros(mdp.n_states, dtype=bool)
    under_policy[problem.initial] = True
    values = answer.solver_values
    if feasible and problem.transient[problem.initial]:
        values, errors, under_policy, stats["stopped_loops"] = _policy_values(
            problem, choice_probability, stop_probability
        )
    elif not feasible:
        values = [float("nan")] * k
    shown = []
    for i, o in enumerate(problem.objectives):
        meets = None if o.bound is None or not feasible else _meets(o, values[i], errors[i])
        shown.append(ObjectiveValue(o.text, values[i], errors[i], answer.solver_values[i], meets))
    notes = _notes(shown, problem.objectives, feasible, weighted)
    if not feasible and problem.rewarding:
        notes[0] += (
            "; policies of infinite expected reward are left out: with a reward objective a "
            "run must end in an end component where every reward is 0"
        )
    if "lp_failed" in stats:
        notes.insert(0, f"multi: {stats['lp_failed']}; weighted sums answered instead")
    result: float | bool
    if query is None:
        result = feasible and all(v.meets for v in shown)
    elif not feasible:
        result = False
    else:
        result = values[query]
    bound = max(errors, default=0.0)
    if weighted:
        precision = _weighted_precision(query, feasible, values, bound, answer.upper, stats)
    else:
        precision = _precision(feasible, bound, stats)
    staying = _staying(mdp, problem.component, problem.free)
    return MultiResult(problem.found, feasible, result, shown, choice_probability,
                       stop_probability, staying, under_policy, problem.verdicts, precision,
                       stats, notes)  # fmt: skip


def _pareto_result(problem: _Problem, points: list[ParetoPoint], error: float) -> MultiResult:
    mdp = problem.mdp
    return MultiResult(
        problem.found, True, tuple(p.values for p in points), [], np.zeros(mdp.n_choices),
        np.zeros(mdp.n_states), _staying(mdp, problem.component, problem.free),
        np.zeros(mdp.n_states, dtype=bool), problem.verdicts,
        _pareto_precision(points, error, problem.stats), problem.stats, [], points, error,
    )  # fmt: skip


def _joint_product(prop: Property) -> tuple[Product, list[np.ndarray], list[str]]:
    """The product with every probability objective's automaton side by side, per objective
    the product states where its automaton has accepted (a reward objective: none), and per
    joint automaton state the objectives' verdicts so far. With a reward objective the
    product goes on where every automaton has decided (the reward does)."""
    path = prop.path
    assert isinstance(path, Multi) and prop.model is not None
    n = prop.model.mdp.n_states
    automata = []
    letter_columns = []
    indices = [i for i, o in enumerate(path.objectives) if o.kind != "reward"]
    for i in indices:
        objective = path.objectives[i]
        ltl = objective.path
        assert isinstance(ltl, Ltl) and objective.atom_states is not None
        codes = letters_of_states(objective.atom_states)
        letters, letter_of_state = np.unique(codes, return_inverse=True)
        automata.append(automaton(ltl.formulas, ltl.root, letters))
        letter_columns.append(letter_of_state.astype(np.int64).reshape(-1))
    if automata:
        joint_letters, joint_of_state = np.unique(
            np.column_stack(letter_columns), axis=0, return_inverse=True
        )
        joint, parts = joint_automaton(automata, joint_letters)
    else:  # rewards alone: one automaton state that never decides
        joint_of_state = np.zeros(n, dtype=np.int64)
        joint = Automaton(np.zeros((1, 1), dtype=np.int64), np.zeros(1, dtype=bool),
                          np.zeros(1, dtype=bool), 0)  # fmt: skip
        parts = np.zeros((1, 0), dtype=np.int64)
    if len(indices) < len(path.objectives):
        joint = replace(joint, accepting=np.zeros_like(joint.accepting))
    found = product(prop.model, joint, joint_of_state.astype(np.int64).reshape(-1),
                    initial_only=True)  # fmt: skip
    accepted = [np.zeros(found.model.mdp.n_states, dtype=bool)] * len(path.objectives)
    for column, (i, a) in enumerate(zip(indices, automata, strict=True)):
        accepted[i] = a.accepting[parts[found.automaton_state, column]]
    return found, accepted, _verdicts(path, indices, automata, parts)


def _verdicts(path: Multi, indices: list[int], automata: list, parts: np.ndarray) -> list[str]:
    """Per joint automaton state, each probability objective's verdict so far (by its
    number among all objectives): holds, fails or open."""
    words = []
    for state in parts.tolist():
        said = []
        for column, (i, a) in enumerate(zip(indices, automata, strict=True)):
            objective = path.objectives[i]
            negated = isinstance(objective.path, Ltl) and objective.path.negated
            verdict = "open"
            if a.accepting[state[column]]:
                verdict = "fails" if negated else "holds"
            elif a.rejecting[state[column]]:
                verdict = "holds" if negated else "fails"
            said.append(f"{i + 1} {verdict}")
        words.append(", ".join(said))
    return words


@dataclass
class _LpOutcome:
    x: np.ndarray | None
    stats: dict


def _solve_lp(problem: _Problem, measures: list[np.ndarray], query: int | None) -> _LpOutcome:
    """The occupation-measure LP: variables are the transient rows' measures, then the
    stopping states'; one flow equation per transient state."""
    from scipy.optimize import linprog  # here: importing it costs every check 0.1-0.2 s

    system, stopping, objectives = problem.system, problem.stopping, problem.objectives
    signs, offsets = problem.signs, problem.offsets
    k, rows, m = system.n_states, system.n_rows, len(stopping)
    leaving = sp.csr_array(
        (np.ones(rows + m), (np.concatenate([system.row_state, stopping]), np.arange(rows + m))),
        shape=(k, rows + m),
    )
    entering = sp.csr_array(system.matrix.T)
    entering.resize((k, rows + m))
    a_eq = sp.csr_array(leaving - entering)
    b_eq = np.zeros(k)
    b_eq[np.searchsorted(system.states, problem.initial)] = 1.0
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
               "A_eq": a_eq, "b_eq": b_eq, "bounds": (0.0, None)}  # fmt: skip
    tight = {"primal_feasibility_tolerance": LP_TOLERANCE,
             "dual_feasibility_tolerance": LP_TOLERANCE, "presolve": True}  # fmt: skip
    stats: dict = {}
    failed = []
    for method, options, tolerance in LP_ATTEMPTS:
        result = linprog(cost, options=options or tight, method=method, **problem)
        stats.update(lp_method=LP_METHODS[method], lp_tolerance=tolerance)
        if result.status in (0, 2):
            break
        failed.append(f"{LP_METHODS[method]} at {tolerance:g}: {result.message}")
    if failed:
        stats["lp_failed_attempts"] = "; ".join(failed)
    stats.update(
        lp_status=int(result.status),
        lp_message=str(result.message),
        lp_seconds=time.perf_counter() - start,
        lp_iterations=int(getattr(result, "nit", 0) or 0),
    )
    if result.status == 2:
        return _LpOutcome(None, stats)
    if result.status != 0 or result.x is None:
        raise LpFailed(f"the multi-objective linear program failed: {result.message}")
    return _LpOutcome(np.maximum(np.asarray(result.x, dtype=np.float64), 0.0), stats)


def _policy(problem: _Problem, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per product choice the probability of taking it, per state that of stopping, from the
    measures ``x``; a state without measure (never reached) takes its first choice."""
    mdp, system, stopping = problem.mdp, problem.system, problem.stopping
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


def _staying(mdp: MDP, component: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Per end-component state, a choice that never leaves its component (what a policy that
    stopped takes from then on), among the ``free`` ones (of reward 0); -1 elsewhere."""
    internal = internal_choices(mdp, component) & free
    states_with = np.flatnonzero(np.bincount(mdp.choice_state[internal], minlength=mdp.n_states))
    staying = np.full(mdp.n_states, -1, dtype=np.int64)
    choices = np.flatnonzero(internal)
    firsts = choices[np.unique(mdp.choice_state[choices], return_index=True)[1]]
    staying[mdp.choice_state[firsts]] = firsts
    assert np.array_equal(np.flatnonzero(staying >= 0), states_with)
    return staying


def _policy_chain(system: MaybeSystem, share: np.ndarray) -> sp.csr_array:
    """The chain over the transient states of a policy taking row r with probability
    ``share[r]`` (the rest of each state's probability stops, or leaves Q?)."""
    own = sp.csr_array((np.ones(system.n_rows), (system.row_state, np.arange(system.n_rows))),
                       shape=(system.n_states, system.n_rows))  # fmt: skip
    return sp.csr_array(own @ sp.csr_array(sp.diags_array(share) @ system.matrix))


def _reached(chain: sp.csr_array, start: int) -> np.ndarray:
    """The states the chain reaches from ``start``."""
    graph = sp.csr_array((np.ones(chain.nnz), chain.indices, chain.indptr), shape=chain.shape)
    order = breadth_first_order(graph, start, directed=True, return_predecessors=False)
    seen = np.zeros(chain.shape[0], dtype=bool)
    seen[order] = True
    return seen


def _policy_values(
    problem: _Problem, choice_probability: np.ndarray, stop_probability: np.ndarray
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
    mdp, system = problem.mdp, problem.system
    share = choice_probability[system.choices]
    k = system.n_states
    chain = _policy_chain(system, share)
    leaves_row = (share > 0) & ~system.closed
    stop = stop_probability[system.states]
    leaving = (stop > 0) | (np.bincount(system.row_state[leaves_row], minlength=k) > 0)
    # a loop's states lie in end components, where stopping is a choice; states that only
    # lead into such loops reach a stopping state once those stop
    looping = ~chain_backward(chain, np.ones(k, dtype=bool), leaving) & problem.may_stop
    if looping.any():
        states = system.states[looping]
        choice_probability[np.isin(mdp.choice_state, states)] = 0.0
        stop_probability[states] = 1.0
        share = choice_probability[system.choices]
        chain = _policy_chain(system, share)
        stop = stop_probability[system.states]
    start = int(np.searchsorted(system.states, problem.initial))
    seen = _reached(chain, start)
    solver = ChainSolver(sp.csr_array(chain[seen][:, seen]))
    local_start = int(np.searchsorted(np.flatnonzero(seen), start))
    values, errors = [], []
    for i in range(len(problem.objectives)):
        row_gain, stop_gain = problem.gains[i]
        rhs = np.bincount(system.row_state, weights=share * row_gain, minlength=k)
        rhs = (rhs + stop * stop_gain)[seen]
        x, _ = solver.solve(rhs)
        x, bound = solver.certify(x, rhs)
        values.append(problem.value(i, float(x[local_start])))
        errors.append(bound)
    reached = np.zeros(mdp.n_states, dtype=bool)
    reached[system.states[seen]] = True
    return values, errors, reached, int(looping.sum())


def _meets(objective: Property, value: float, error: float) -> bool:
    assert objective.bound is not None
    relation, threshold = objective.bound
    slack = VERDICT_SLACK * max(1.0, abs(float(threshold))) + error
    if relation == ">=":
        return value >= float(threshold) - slack
    return value <= float(threshold) + slack


def _meets_all(objectives: tuple[Property, ...], values: list[float]) -> bool:
    return all(o.bound is None or _meets(o, values[i], 0.0) for i, o in enumerate(objectives))


def _notes(
    shown: list[ObjectiveValue], objectives: tuple[Property, ...], feasible: bool, weighted: bool
) -> list[str]:
    if not feasible:
        why = "the weighted optima exclude them" if weighted else "the linear program is infeasible"
        return [f"multi: no policy meets every bound ({why})"]
    notes = []
    for value, o in zip(shown, objectives, strict=True):
        if o.bound is None:
            continue
        threshold = float(o.bound[1])
        if value.meets is False:
            notes.append(
                f"multi: the returned policy misses {o.text}: it gives {value.value!r} (the "
                f"solver gave {value.solver_value!r}); its solution is not precise enough here"
            )
            continue
        if abs(value.value - threshold) <= VERDICT_SLACK + value.error:
            notes.append(
                f"multi: {o.text} is met at its threshold: the policy gives {value.value!r}, "
                f"within {VERDICT_SLACK + value.error:.1e} of {threshold!r} (the solvers' "
                "tolerance), so whether it is met exactly depends on rounding"
            )
    return notes


def _precision(feasible: bool, bound: float, stats: dict) -> Precision:
    method = stats.get("lp_method", "simplex")
    lp = (
        f"multi-objective linear program over the occupation measures of the product's "
        f"{stats['product_states']} states (HiGHS, {method}, feasibility tolerance "
        f"{stats.get('lp_tolerance', LP_TOLERANCE):g}; "
        "its optimum is not certified)"
    )
    if not feasible:
        return Precision("policy", None, f"{lp}: infeasible, no policy meets every bound")
    return Precision(
        "policy",
        bound,
        f"{lp}; the returned policy's values by its own linear solve (lu, error <= {bound:.1e})",
    )


def _weighted_precision(
    query: int | None,
    feasible: bool,
    values: list[float],
    bound: float,
    upper: float | None,
    stats: dict,
) -> Precision:
    """The weighted sums' claim: the policy's own probabilities, and for a query the distance
    to the best any policy meeting the bounds can do, which the halfspaces bound."""
    how = (
        f"weighted sums of the objectives on the product's {stats['product_states']} states "
        f"({stats.get('weighted_solves', 0)} single-objective solves, each certified)"
    )
    if not feasible:
        return Precision("sound", None, f"{how}: no policy meets every bound (the weighted "
                         "optima's halfspaces exclude them)")  # fmt: skip
    if query is None or upper is None:
        return Precision("policy", bound, f"{how}; the returned policy meets every bound by its "
                         f"own linear solve (error <= {bound:.1e})")  # fmt: skip
    gap = abs(upper - values[query])
    total = gap + bound
    return Precision(
        "verified",
        total,
        f"{how}; the returned policy's probabilities by its own linear solve (error <= "
        f"{bound:.1e}), within {gap:.1e} of the best any policy meeting the bounds can do "
        f"(the weighted optima's halfspaces bound it by {upper!r}): error <= {total:.1e}",
    )


# ----------------------------------------------------------------------------------------------
# Weighted sums (the default): each weighting of the objectives one single-objective problem


@dataclass
class _Vertex:
    """A deterministic policy optimal for one weighting of the objectives: per product choice
    whether it is taken, per state whether it stops; the objectives' probabilities under it
    (and their errors); the weighted optimum's value and error."""

    choice_probability: np.ndarray
    stop_probability: np.ndarray
    values: list[float]
    errors: list[float]
    weighted: float
    weighted_error: float
    z: list[float]
    """The values where larger is better: the probability, or 1 minus it."""
    choice: np.ndarray
    """Per product state the policy's choice (see :class:`ParetoPoint`)."""


def _encoded(
    mdp: MDP, done: np.ndarray, may_stop: np.ndarray, worth: np.ndarray
) -> tuple[MDP, np.ndarray]:
    """The product as a reachability problem whose optimum is the weighted sum: every
    absorbing state, and every end-component state by an extra choice (stopping), moves to a
    goal with probability ``worth`` (the weighted sum of the objectives that hold there) and
    to a sink otherwise. Returns the MDP and, per choice of it, the product choice it is (-1
    for a stop, -2 for the goal's and sink's loops)."""
    n = mdp.n_states
    counts = np.diff(mdp.choice_start)
    kept = np.where(done, 0, counts)
    ends = (done | may_stop).astype(np.int64)
    per_state = np.concatenate([kept + ends, [1, 1]])
    choice_start = group_starts(per_state)
    moving = np.flatnonzero(kept > 0)
    old = concatenated_ranges(mdp.choice_start[moving], mdp.choice_start[moving + 1])
    new = concatenated_ranges(choice_start[moving], choice_start[moving] + kept[moving])
    stopping = np.flatnonzero(ends > 0)
    stop_choice = choice_start[stopping] + kept[stopping]
    n_choices = int(choice_start[-1])
    product_choice = np.full(n_choices, -2, dtype=np.int64)
    product_choice[new] = old
    product_choice[stop_choice] = -1
    # transitions: the kept choices' own, a stop's one or two, the goal's and sink's loops
    per_choice = np.ones(n_choices, dtype=np.int64)
    per_choice[new] = np.diff(mdp.transition_start)[old]
    worth_here = worth[stopping]
    split = (worth_here > 0) & (worth_here < 1)
    per_choice[stop_choice] = 1 + split
    transition_start = group_starts(per_choice)
    total = int(transition_start[-1])
    target = np.empty(total, dtype=np.int64)
    probability = np.empty(total)
    entries = concatenated_ranges(mdp.transition_start[old], mdp.transition_start[old + 1])
    at = concatenated_ranges(transition_start[new], transition_start[new + 1])
    target[at] = mdp.transition_target[entries]
    probability[at] = mdp.transition_probability[entries]
    goal, sink = n, n + 1
    first = transition_start[stop_choice]
    target[first] = np.where(worth_here > 0, goal, sink)
    probability[first] = np.where(split, worth_here, 1.0)
    second = first[split] + 1
    target[second] = sink
    probability[second] = 1.0 - worth_here[split]
    loops = transition_start[[n_choices - 2, n_choices - 1]]
    target[loops] = [goal, sink]
    probability[loops] = 1.0
    actions = (*mdp.actions, "stop")
    action = np.full(n_choices, len(actions) - 1, dtype=np.int64)
    action[new] = mdp.choice_action[old]
    encoded = MDP(
        choice_start=choice_start,
        choice_action=action,
        actions=actions,
        transition_start=transition_start,
        transition_target=target,
        transition_probability=probability,
        initial_state=mdp.initial_state,
    )
    return encoded, product_choice


def _weighted_vertex(problem: _Problem, weights: np.ndarray) -> _Vertex:
    """The policy optimal for the weighted sum of the objectives (each counted as its
    probability where larger is better, else as 1 minus it), by Pmax on :func:`_encoded`,
    and the objectives' probabilities under it."""
    mdp, transient, larger = problem.mdp, problem.transient, problem.larger
    n = mdp.n_states
    worth = np.zeros(n)
    for i, (w, up) in enumerate(zip(weights, larger, strict=True)):
        held = problem.accepted[i] if problem.signs[i] > 0 else ~problem.accepted[i]
        worth += w * (held if up else ~held)
    worth = np.clip(worth / max(float(weights.sum()), 1e-300), 0.0, 1.0)
    encoded, product_choice = _encoded(mdp, problem.done, problem.stoppable, worth)
    goal = np.zeros(encoded.n_states, dtype=bool)
    goal[n] = True
    solved = until(encoded, np.ones(encoded.n_states, dtype=bool), goal, True, exact=False)
    chosen = solved.policy[:n]
    choice_probability = np.zeros(mdp.n_choices)
    stop_probability = np.zeros(n)
    moving = transient & (chosen >= 0) & (product_choice[np.maximum(chosen, 0)] >= 0)
    choice_probability[product_choice[chosen[moving]]] = 1.0
    stopped = transient & (chosen >= 0) & (product_choice[np.maximum(chosen, 0)] == -1)
    stop_probability[stopped] = 1.0
    # states the solve leaves without a choice (decided there) take their first one
    undecided = transient & ~moving & ~stopped
    choice_probability[mdp.choice_start[:-1][undecided]] = 1.0
    values, errors, reached, _ = _policy_values(problem, choice_probability, stop_probability)
    bound = solved.precision.bound
    z = [v if up else 1.0 - v for v, up in zip(values, larger, strict=True)]
    choice = np.full(n, -2, dtype=np.int64)
    taken = np.flatnonzero(choice_probability > 0)
    choice[mdp.choice_state[taken]] = taken
    choice[stop_probability > 0] = -1
    choice[~reached] = -2
    return _Vertex(choice_probability, stop_probability, values, errors,
                   float(solved.values[mdp.initial_state]),
                   float("inf") if bound is None else float(bound), z, choice)  # fmt: skip


WEIGHTED_ROUNDS = 200
"""Weighted sums solved at most, beyond the objectives' own optima."""


@dataclass
class _Refined:
    """What the weighted sums found: the vertices mixed, their mixture, the over-approximation's
    value of the query (None: achievability), and whether every bound can be met."""

    vertices: list[_Vertex]
    mixture: np.ndarray
    feasible: bool
    upper: float | None
    rounds: int


def _small_lp(
    cost: np.ndarray,
    a_ub: list,
    b_ub: list,
    a_eq: list | None = None,
    b_eq: list | None = None,
    bounds: tuple = (0.0, None),
):
    from scipy.optimize import linprog  # here: importing it costs every check 0.1-0.2 s

    def matrix(rows: list | None) -> np.ndarray | None:
        return np.array(rows) if rows else None

    return linprog(cost, A_ub=matrix(a_ub), b_ub=matrix(b_ub), A_eq=matrix(a_eq),
                   b_eq=matrix(b_eq), bounds=bounds, method="highs")  # fmt: skip


def _weighted_sums(
    solve_vertex,
    k: int,
    query: int | None,
    thresholds: list[float | None],
    epsilon: float,
) -> _Refined:
    """The achievable probabilities, approximated from both sides by weighted sums (Forejt,
    Kwiatkowska, Parker 2012; Storm's default): each weighting's optimal policy is a vertex
    of the achievable set (coordinates z_i, larger better), and its optimum a supporting
    halfspace. The query's best value over the vertices' mixtures meeting the thresholds is
    achievable; over the halfspaces it is an upper bound. Each round adds the weighting that
    separates the upper bound's point from the mixtures, until the two meet within
    ``epsilon`` plus the solves' own errors (achievability: until a mixture meets every
    threshold, or the halfspaces show none can)."""
    vertices: list[_Vertex] = []
    points: list[list[float]] = []
    halfspaces: list[tuple[np.ndarray, float]] = []

    def add(weights: np.ndarray) -> None:
        vertex = solve_vertex(weights)
        vertices.append(vertex)
        points.append(vertex.z)
        halfspaces.append((weights, vertex.weighted + vertex.weighted_error))

    order = ([query] if query is not None else []) + [i for i in range(k) if i != query]
    for i in order:
        add(np.eye(k)[i])
    bounded = [i for i in range(k) if thresholds[i] is not None]
    goal = query if query is not None else bounded[0]
    rounds = 0
    while True:
        # the upper bound: the halfspaces and the thresholds
        cost = -np.eye(k)[goal]
        a_ub = [list(w) for w, _ in halfspaces] + [list(-np.eye(k)[i]) for i in bounded]
        b_ub = [b for _, b in halfspaces] + [-thresholds[i] for i in bounded]  # type: ignore[operator]
        over = _small_lp(cost, a_ub, b_ub, bounds=(0.0, 1.0))
        if over.status == 2:
            return _Refined(vertices, np.zeros(len(vertices)), False, None, rounds)
        upper = float(-over.fun)
        top = np.asarray(over.x)
        # the achievable part: mixtures of the vertices meeting the thresholds
        z = np.array(points)
        under = _small_lp(
            -z[:, goal],
            [list(-z[:, i]) for i in bounded],
            [-thresholds[i] for i in bounded],  # type: ignore[operator]
            [[1.0] * len(points)],
            [1.0],
        )
        if under.status == 0:
            mixture = np.maximum(np.asarray(under.x), 0.0)
            mixture /= mixture.sum()
            # the halfspaces carry their solves' errors: the gap cannot close below them
            slack = epsilon + 2.0 * max(v.weighted_error for v in vertices)
            if query is None or upper - float(-under.fun) <= slack:
                return _Refined(vertices, mixture, True, upper if query is not None else None,
                                rounds)  # fmt: skip
        if rounds >= WEIGHTED_ROUNDS:
            raise RidegenError(
                f"multi(...): the weighted sums did not meet within {WEIGHTED_ROUNDS} rounds "
                f"(upper bound {upper!r})",
                hint="a smaller model takes the linear program (--method lp)",
            )
        # the weighting that separates the upper bound's point from the mixtures
        rows = [[*p, -1.0] for p in points]
        separation = _small_lp(
            np.concatenate([-top, [1.0]]),
            rows,
            [0.0] * len(points),
            [[1.0] * k + [0.0]],
            [1.0],
            bounds=[(0.0, None)] * k + [(None, None)],
        )
        weights = np.maximum(np.asarray(separation.x)[:k], 0.0)
        gap = float(-separation.fun)
        rounds += 1
        if gap <= epsilon / 4 + max(v.weighted_error for v in vertices):
            # the upper bound's point is a mixture, up to rounding: mix what there is
            if under.status == 0:
                return _Refined(vertices, mixture, True, upper, rounds)
            raise RidegenError(
                "multi(...): the weighted sums cannot decide the bounds: they lie within "
                "rounding of what the policies can reach",
                hint="a smaller model takes the linear program (--method lp)",
            )
        add(weights)


def _mixture_measures(
    problem: _Problem, vertices: list[_Vertex], mixture: np.ndarray
) -> np.ndarray:
    """The occupation measures (rows, then stopping states, as the LP's) of following vertex
    j with probability ``mixture[j]``: the sum of each vertex policy's own, each from a
    sparse solve of its chain's transpose over the states it reaches."""
    from scipy.sparse.linalg import spsolve

    system, stopping = problem.system, problem.stopping
    k = system.n_states
    x = np.zeros(problem.variables)
    start = int(np.searchsorted(system.states, problem.initial))
    for vertex, weight in zip(vertices, mixture, strict=True):
        if weight <= 0:
            continue
        share = vertex.choice_probability[system.choices]
        chain = _policy_chain(system, share)
        seen = _reached(chain, start)
        inner = sp.csr_array(chain[seen][:, seen])
        unit = np.zeros(int(seen.sum()))
        unit[int(np.searchsorted(np.flatnonzero(seen), start))] = 1.0
        visits = np.zeros(k)
        system_matrix = (sp.eye_array(inner.shape[0], format="csc") - inner.T).tocsc()
        visits[seen] = np.atleast_1d(spsolve(system_matrix, unit))
        x[: system.n_rows] += weight * visits[system.row_state] * share
        x[system.n_rows :] += weight * visits[stopping] * vertex.stop_probability[
            system.states[stopping]]  # fmt: skip
    return np.maximum(x, 0.0)


def _pareto_curve(
    solve_vertex: Callable[[np.ndarray], _Vertex], larger: list[bool], epsilon: float
) -> tuple[list[ParetoPoint], float, int]:
    """The Pareto curve of two objectives by weighted sums: from each objective's own
    optimum, every segment between neighbouring vertices asks the weighting normal to it for
    a vertex beyond; a segment none lies beyond (by more than ``epsilon`` and the solve's
    error) is on the curve up to that distance. With the weights summing to 1, the distance
    between the segment's line and the weighted optimum's is the max-norm distance."""
    first, second = solve_vertex(np.array([1.0, 0.0])), solve_vertex(np.array([0.0, 1.0]))
    solves = 2
    found = [first, second]
    segments = [(first, second)]
    error = 0.0
    while segments:
        a, b = segments.pop()
        normal = np.array([b.z[1] - a.z[1], a.z[0] - b.z[0]])
        if normal.min() < 0 or normal.sum() <= epsilon:
            error = max(error, a.weighted_error, b.weighted_error)
            continue  # one point, or one dominates the other
        normal /= normal.sum()
        beyond = solve_vertex(normal)
        solves += 1
        excess = float(normal @ np.array(beyond.z) - normal @ np.array(a.z))
        if excess <= epsilon + beyond.weighted_error or solves >= WEIGHTED_ROUNDS:
            error = max(error, excess + beyond.weighted_error)
            continue
        found.append(beyond)
        segments += [(a, beyond), (beyond, b)]
    points = {}
    for vertex in found:
        dominated = any(
            other.z[0] >= vertex.z[0] - epsilon and other.z[1] >= vertex.z[1] - epsilon
            and max(other.z[0] - vertex.z[0], other.z[1] - vertex.z[1]) > epsilon
            for other in found
        )  # fmt: skip
        values = (float(vertex.values[0]), float(vertex.values[1]))
        if not dominated:
            errors = (float(vertex.errors[0]), float(vertex.errors[1]))
            points[values] = ParetoPoint(values, errors, vertex.choice)
    ordered = sorted(points.values(), key=lambda p: p.values[0] if larger[0] else -p.values[0])
    return ordered, error, solves


def _pareto_precision(points: list[ParetoPoint], error: float, stats: dict) -> Precision:
    worst = max((max(p.errors) for p in points), default=0.0)
    return Precision(
        "sound",
        error + worst,
        f"weighted sums of the objectives on the product's {stats['product_states']} states "
        f"({stats.get('weighted_solves', 0)} single-objective solves, each certified): "
        f"{len(points)} points of deterministic policies, by their own linear solves (error "
        f"<= {worst:.1e}); every trade-off any policy achieves lies within {error:.1e} of the "
        "polyline through them, and each of its points is achieved by tossing a coin between "
        "the two policies of its segment",
    )
