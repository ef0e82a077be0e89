"""Results as text (PRISM-like lines and a policy table), JSON, PRISM strategy files and
Graphviz pictures of the policy."""

from __future__ import annotations

import itertools
import json
import math
import re
import textwrap
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from ridegen import __version__
from ridegen.arrays import concatenated_ranges
from ridegen.check.checker import PropertyResult
from ridegen.check.filters import FilterResult, states_phrase
from ridegen.check.graph import backward_reachable
from ridegen.check.product import automaton_variable
from ridegen.files import comment_text
from ridegen.mdp import MDP
from ridegen.numbers import decimal_text
from ridegen.pctl import Cumulative, Instantaneous, LongRun, Next, Total, Until
from ridegen.prism import Model

POLICY_ROWS_ALL = 100
"""``--policy auto`` lists every state up to this many states, else the reachable ones."""

POLICY_ROWS_MAX = 200
"""At most this many policy rows in text; --json and --export-strategy have all of them."""

FRACTION_CHARS = 64
"""Longer exact fractions are summarised in text (the JSON output has them in full)."""

FILTER_STATES_SHOWN = 10
"""States listed with a filter's minimum or maximum (PRISM lists 10 too)."""

_PAIR = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)-([A-Za-z_][A-Za-z0-9_]*)$")


# ---------------------------------------------------------------------------------------------
# values


def format_float(value: float) -> str:
    """The shortest text that reads back as the same double."""
    if np.isnan(value):
        return "NaN"
    if np.isinf(value):
        return "Infinity" if value > 0 else "-Infinity"
    return repr(float(value))


def format_exact(value: Fraction) -> str:
    text = str(value)
    if len(text) <= FRACTION_CHARS:
        return text
    digits = len(str(value.denominator))
    return f"a fraction with a {digits}-digit denominator (see --json)"


def format_decided(exact: Fraction | None, value: float | None) -> str:
    """A value that decides a bound: the fraction where it is short, else the double (and
    where it is exact, that the fraction is in --json)."""
    if exact is None:
        return format_float(value or 0.0)
    if len(str(exact)) <= FRACTION_CHARS:
        return str(exact)
    return f"{format_float(float(exact))} (exact in --json)"


def format_result_value(result: PropertyResult) -> str:
    """The ``Result:`` text: the value or truth in the initial state, and its precision."""
    if result.filtered is not None:
        return _filtered_value(result.filtered, result)
    value = result.result
    if value is None:
        return "none"
    if result.multi is not None and result.multi.pareto:
        return f"Pareto curve of {len(result.multi.pareto)} points ({precision_claim(result)})"
    if isinstance(value, bool) and result.multi is not None:
        if result.prop.path.query is not None:  # type: ignore[union-attr]
            return "false (no policy meets every bound)"
        return str(value).lower() + (
            " (a policy meets every bound)" if value else " (no policy meets every bound)"
        )
    if isinstance(value, bool) and result.decided_by is not None:
        return str(value).lower()
    if isinstance(value, bool):
        shown = format_decided(result.initial_exact, result.initial_value)
        operator = "R" if result.prop.kind == "reward" else "P"
        which = operator + ("min" if result.prop.direction == "min" else "max")
        return f"{str(value).lower()} ({which} = {shown} in the initial state)"
    if isinstance(value, Fraction):
        return f"{format_float(float(value))} (exact: {format_exact(value)})"
    return f"{format_float(value)} ({precision_claim(result)})"


def _filtered_value(filtered: FilterResult, result: PropertyResult) -> str:
    """A filter's result, its precision and (as PRISM prints it) its explanation."""
    value = filtered.value
    explanation = f" ({filtered.explanation.lower()})" if filtered.explanation else ""
    if value is None:
        return f"none (filter({filtered.filter.operator}, ...) lists the values above)"
    if isinstance(value, bool):
        return f"{str(value).lower()}{explanation}"
    if isinstance(value, int) and not isinstance(value, Fraction):
        return f"{value}{explanation}"
    if isinstance(value, tuple):
        shown = "[" + ",".join(format_float(float(v)) for v in value) + "]"
    else:
        shown = format_float(float(value))
    if filtered.exact and isinstance(value, tuple):
        exact = f"[{value[0]},{value[1]}]"
        claim = f"exact: {exact}" if len(exact) <= FRACTION_CHARS else "exact: see --json"
    elif filtered.exact:
        claim = f"exact: {format_exact(Fraction(value))}"
    elif filtered.bound is not None and math.isfinite(filtered.bound):
        claim = f"error <= {filtered.bound:.1e}"
    else:
        claim = precision_claim(result)
    return f"{shown} ({claim}){explanation}"


def filter_lines(result: PropertyResult) -> Iterator[str]:
    """What PRISM's log says about a filter before its result (the same sentences), and the
    states it finds: those with the minimum or maximum, or the listed values."""
    filtered = result.filtered
    if filtered is None:
        return
    prop_filter = filtered.filter
    model = result.prop.product_of or result.prop.model
    mdp = model.mdp  # type: ignore[union-attr]
    if prop_filter.states_text is not None and not prop_filter.initial:
        yield f"States satisfying filter {prop_filter.states_text}: {filtered.states}"
    op = prop_filter.operator
    value = filtered.value
    if op in ("argmin", "argmax"):
        which = "minimum" if op == "argmin" else "maximum"
        yield f"{which.capitalize()} value over {states_phrase(prop_filter)}: {_filter_text(value)}"
        assert filtered.matching is not None
        yield f"Number of states with {which} value: {len(filtered.matching)}"
    elif op == "forall":
        assert result.model_satisfied is not None
        count = int(result.model_satisfied[prop_filter.states].sum())
        if prop_filter.initial:
            yield f"Property satisfied in {count} of {filtered.states} initial states."
        elif prop_filter.states_text is None:
            yield f"Property satisfied in {count} of all {filtered.states} states."
        else:
            yield f"Property satisfied in {count} of {filtered.states} filter states."
    elif op == "exists":
        yield str(filtered.explanation)
    elif filtered.explanation is not None:
        yield f"{filtered.explanation}: {_filter_text(value)}"
    if filtered.matching is not None:
        shown = filtered.matching[:FILTER_STATES_SHOWN]
        approximately = "" if filtered.exact else "(approximately) "
        more = len(filtered.matching) - len(shown)
        tail = f" (the first {len(shown)}; --json has all)" if more else ""
        yield f"There are {len(filtered.matching)} states with {approximately}this value{tail}:"
        for state in shown.tolist():
            yield f"  {mdp.state_name(state)}"
    if filtered.listed is not None:
        if result.satisfied is not None:
            where = (
                ""
                if prop_filter.states_text is None
                else (f" that are also in filter {prop_filter.states_text}")
            )
            yield f"Satisfying states{where}:"
        else:
            which = "non-zero only" if op == "print" else "including zeros"
            yield f"Results ({which}) for filter {prop_filter.states_text or 'true'}:"
        for state, shown_value in filtered.listed:
            text = "" if isinstance(shown_value, bool) else f"={_filter_text(shown_value)}"
            yield f"  {mdp.state_name(state)}{text}"


def _filter_text(value: object) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):
        return f"[{_filter_text(value[0])},{_filter_text(value[1])}]"
    if isinstance(value, Fraction):
        return format_exact(value)
    if isinstance(value, float):
        return format_float(value)
    return str(value)


def precision_claim(result: PropertyResult) -> str:
    """A short claim for the Result line; the Method line says how it is known."""
    precision = result.precision
    if precision is None:
        return "floating point"
    if precision.bound is not None and not math.isfinite(precision.bound):
        return "error not bounded"
    if precision.kind in ("sound", "verified") and precision.bound is not None:
        return f"error <= {precision.bound:.1e}"
    if precision.kind == "policy" and precision.bound is not None:
        return f"policy's values: error <= {precision.bound:.1e}; optimum not bounded"
    if precision.kind == "estimated" and precision.bound is not None:
        return f"estimated error {precision.bound:.1e}, not guaranteed"
    if precision.kind == "none":
        return "did not converge"
    return precision.kind


def precision_text(result: PropertyResult) -> str:
    precision = result.precision
    return str(precision) if precision is not None else "unknown precision"


# ---------------------------------------------------------------------------------------------
# policies and routes


@dataclass(frozen=True)
class PolicyRow:
    state: int
    name: str
    action: str | None
    value: float
    note: str


def policy_rows(result: PropertyResult, states: np.ndarray) -> list[PolicyRow]:
    """Each of ``states`` with its chosen action and its value."""
    prop = result.prop
    assert prop.model is not None and result.values is not None
    mdp = prop.model.mdp
    decided = prop.decided_states()
    names = mdp.state_names_of(states)
    actions = _policy_actions(result, states)
    rows = []
    for state, name, action in zip(states.tolist(), names, actions, strict=True):
        note = "" if action is not None else _why_no_choice(result, state, decided)
        rows.append(PolicyRow(state, name, action, float(result.values[state]), note))
    return rows


def action_labels(mdp: MDP) -> list[str]:
    """Each action's name as the report prints it: ``(unlabelled)`` for the unnamed one."""
    return [a or "(unlabelled)" for a in mdp.actions]


def _policy_actions(result: PropertyResult, states: np.ndarray | None = None) -> list[str | None]:
    """The chosen action of each of ``states`` (every state by default; ``(unlabelled)`` for
    an unlabelled command), None where the policy makes no choice, by array operations (10^6
    states: a state at a time took seconds)."""
    mdp = result.prop.model.mdp  # type: ignore[union-attr]
    choice = _chosen_choices(result)
    if choice is not None and states is not None:
        choice = choice[states]
    actions = np.full(mdp.n_states if states is None else len(states), None, dtype=object)
    if choice is not None:
        chosen = choice >= 0
        labels = np.array(action_labels(mdp), dtype=object)
        actions[chosen] = labels[mdp.choice_action[choice[chosen]]]
    return actions.tolist()


def _chosen_choices(result: PropertyResult) -> np.ndarray | None:
    if result.policy is not None:
        return result.policy
    if result.bounded is not None:
        return result.bounded.first_choice
    return None


def _why_no_choice(
    result: PropertyResult, state: int, decided: tuple[np.ndarray, np.ndarray] | None
) -> str:
    if decided is not None:
        holds, fails = decided
        if holds[state]:
            return "path formula already true" if result.prop.negated else "target reached"
        if fails[state]:
            return "path formula already false"
    if result.values is not None and result.values[state] == 0:
        return "value 0 under every policy"
    if result.values is not None and result.values[state] == 1:
        return "value 1 under every policy"
    return "any choice"


def route(result: PropertyResult) -> tuple[list[int], float] | None:
    """The most likely path under the policy from the initial state to a target state.

    The path of largest probability (shortest in -log p) in the chain the policy induces,
    stopping at its first target and passing only states where the policy chooses; following
    each step's likeliest successor instead can miss it, or loop and find none.
    """
    decided = result.prop.decided_states()
    if result.policy is None or decided is None:
        return None
    return _likeliest_path(result, decided[0])


def failure_route(result: PropertyResult) -> tuple[list[int], float] | None:
    """For a bound decided by Pmin: the most likely path under the policy from the initial
    state to a state from which the policy never satisfies the path formula.

    Every run that misses the target under the policy reaches such a state (the chain's
    bottom components without a target consist of them), so this is how the worst case fails.
    """
    prop = result.prop
    policy = result.policy
    if policy is None or prop.kind != "bound" or prop.direction != "min":
        return None
    assert prop.left_states is not None and prop.right_states is not None
    if prop.negated:  # every run failing it meets a state where the until holds
        return _likeliest_path(result, prop.right_states)
    mdp = prop.model.mdp  # type: ignore[union-attr]
    chosen = np.zeros(mdp.n_choices, dtype=bool)
    chosen[policy[policy >= 0]] = True
    lost = ~backward_reachable(mdp, prop.left_states, prop.right_states, chosen)
    return _likeliest_path(result, lost)


def _likeliest_path(result: PropertyResult, goal: np.ndarray) -> tuple[list[int], float] | None:
    """The most probable path in the policy's chain from the initial state to ``goal``."""
    prop = result.prop
    policy = result.policy
    assert policy is not None and prop.model is not None
    mdp = prop.model.mdp
    if goal[mdp.initial_state]:
        return [mdp.initial_state], 1.0
    moving = np.flatnonzero((policy >= 0) & ~goal)
    chosen = policy[moving]
    starts = mdp.transition_start[chosen]
    counts = mdp.transition_start[chosen + 1] - starts
    entries = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
    chain = sp.csr_matrix(
        (
            mdp.transition_probability[entries],
            (np.repeat(moving, counts), mdp.transition_target[entries]),
        ),
        shape=(mdp.n_states, mdp.n_states),
    )  # one row per moving state; repeated targets summed
    steps = chain.copy()
    steps.data = -np.log(np.minimum(steps.data, 1.0))  # explicit zeros (p = 1) stay edges
    distance, previous = dijkstra(steps, indices=mdp.initial_state, return_predecessors=True)
    reached = np.flatnonzero(goal & np.isfinite(distance))
    if reached.size == 0:
        return None
    state = int(reached[np.argmin(distance[reached])])
    path = [state]
    while state != mdp.initial_state:
        state = int(previous[state])
        path.append(state)
    path.reverse()
    probability = 1.0
    for a, b in itertools.pairwise(path):
        probability *= float(chain[a, b])
    return path, probability


def route_text(mdp: MDP, path: list[int]) -> str:
    """Region pairs A-B, B-C, ... read as the regions A B C ...; other states as names."""
    names = [mdp.state_name(s) for s in path]
    pairs = [_PAIR.match(name) for name in names]
    if all(pairs) and all(
        a.group(2) == b.group(1)
        for a, b in itertools.pairwise(pairs)  # type: ignore[union-attr]
    ):
        regions = [pairs[0].group(1)] + [m.group(2) for m in pairs]  # type: ignore[union-attr]
        return " ".join(regions)
    return " -> ".join(names)


# ---------------------------------------------------------------------------------------------
# witnesses of bounds

_NEGATED = {">=": "<", ">": "<=", "<=": ">", "<": ">="}


@dataclass(frozen=True)
class Witness:
    """What the policy of a bound ``P~p`` or ``R~r`` shows in the initial state.

    A bound on an MDP must hold under every policy, so it is decided by the optimum on the
    wrong side of it; the policy attaining that optimum is a counterexample when the bound
    fails, and the worst case that still meets it when it holds.
    """

    optimum: str
    holds: bool
    state: str
    value: str
    comparison: str
    bound: str
    quantity: str
    stationary: bool

    @property
    def role(self) -> str:
        return "worst case" if self.holds else "counterexample"

    def sentence(self) -> str:
        policy = "the policy" if self.stationary else "the policy (depending on the steps left)"
        verdict = (
            f"which meets {self.bound} there, as every policy does"
            if self.holds
            else f"so {self.bound} fails there"
        )
        return (
            f"{policy} attaining {self.optimum}; under it the {self.quantity} is {self.value} "
            f"{self.comparison} in the initial state {self.state}, {verdict}"
        )


def witness(result: PropertyResult) -> Witness | None:
    """The witness of a bound property's verdict in the initial state; None for queries."""
    prop = result.prop
    verdict = result.result
    if prop.bound is None or not isinstance(verdict, bool) or prop.model is None:
        return None
    if result.filtered is not None:  # the verdict is over the filter's states
        return None
    relation, threshold = prop.bound
    letter = "P"
    if prop.kind == "reward":
        letter = f'R{{"{prop.reward}"}}' if prop.reward else "R"
    exact = result.initial_exact
    value = format_decided(exact, result.initial_value)
    threshold_text = _threshold_text(threshold)
    shown = relation if verdict else _NEGATED[relation]
    mdp = prop.model.mdp
    return Witness(
        optimum=letter[0] + prop.direction,
        holds=verdict,
        state=mdp.state_name(mdp.initial_state),
        value=value,
        comparison=f"{shown} {threshold_text}",
        bound=f"{letter}{relation}{threshold_text}",
        quantity=_quantity(result),
        stationary=result.policy is not None,
    )


def _threshold_text(threshold: Fraction) -> str:
    """A bound as it is usually written: 0.5 rather than 1/2; 1/3 where no decimal is exact."""
    return decimal_text(
        threshold.numerator, threshold.denominator, lambda n, d: str(Fraction(n, d))
    )


def _quantity(result: PropertyResult) -> str:
    path = result.prop.path
    if isinstance(path, Cumulative):
        return f"expected cumulative reward within {path.step_bound} steps"
    if isinstance(path, Instantaneous):
        return f"expected instantaneous reward at step {path.step}"
    if isinstance(path, Until) and path.low:
        if path.step_bound is None:
            return f"probability from step {path.low} on"
        return f"probability between steps {path.low} and {path.step_bound}"
    if isinstance(path, Until) and path.step_bound is not None:
        return f"probability within {path.step_bound} steps"
    if isinstance(path, Next):
        return "probability that the next state satisfies it"
    if isinstance(path, Total):
        return "expected total reward"
    if isinstance(path, LongRun):
        return "long-run average reward"
    return "expected reward" if result.prop.kind == "reward" else "probability"


# ---------------------------------------------------------------------------------------------
# text


def model_summary(model: Model, name: str) -> str:
    mdp = model.mdp
    exact = "exact" if mdp.exact is not None else "floating-point"
    why = f" ({mdp.floating})" if mdp.exact is None and mdp.floating else ""
    return (
        f"Model {name}: {mdp.n_states} states (1 initial), {mdp.n_choices} choices, "
        f"{mdp.n_transitions} transitions, {exact} probabilities{why}"
    )


def text_report(
    model: Model, model_name: str, results: list[PropertyResult], policy_mode: str = "auto"
) -> str:
    return "\n".join(_text_lines(model, model_name, results, policy_mode)) + "\n"


def _text_lines(
    model: Model, model_name: str, results: list[PropertyResult], policy_mode: str
) -> Iterator[str]:
    yield f"ridegen {__version__}"
    yield model_summary(model, model_name)
    if model.terminal_states is not None:
        yield (
            f"Terminal states: {model.terminal_states}, where the properties' outcome is settled:"
            " absorbing, not explored further (--terminal-states)"
        )
    for warning in model.warnings:
        yield f"Warning: {warning}"
    for result in results:
        yield ""
        yield "-" * 69
        yield ""
        yield f"Model checking: {result.prop.full_text}"
        if result.error is not None:
            yield ""
            yield f"Error: {result.error.message}"
            if result.error.hint:
                yield f"hint: {result.error.hint}"
            continue
        solved = result.solved
        if solved is not None:
            sizes = ", ".join(f"{k} = {v}" for k, v in precomputation(result).items())
            yield f"Precomputation: {sizes}"
            yield f"Method: {solved.method}; {solved.precision}"
        elif result.bounded is not None:
            yield f"Method: {result.bounded.method}; {result.bounded.precision}"
        elif result.decided_by is not None:
            yield f"Method: state formula; {result.decided_by}"
        elif result.multi is not None:
            solver = result.multi.stats["solver"]
            yield f"Method: multi-objective {solver}; {result.multi.precision}"
        for note in result.notes:
            yield f"Note: {note}"
        yield from filter_lines(result)
        yield from multi_objective_lines(result)
        yield f"Result: {format_result_value(result)}"
        yield from _policy_lines(result, policy_mode)
        yield from _multi_policy_lines(result, policy_mode)


PARETO_POINTS_SHOWN = 50
"""Pareto points the text report lists."""


def multi_objective_lines(result: PropertyResult) -> Iterator[str]:
    """Each objective of multi(...) under the returned policy, beside the solver's value; or
    the Pareto curve's points."""
    answer = result.multi
    if answer is None or not answer.feasible:
        return
    if answer.pareto:
        texts = [o.text for o in result.prop.path.objectives]  # type: ignore[union-attr]
        yield (
            f"Pareto curve of ({texts[0]}, {texts[1]}): {len(answer.pareto)} points, each "
            "attained by a deterministic policy on the product; every achievable trade-off "
            f"lies within {answer.pareto_error:.1e} of the polyline through them:"
        )
        for point in answer.pareto[:PARETO_POINTS_SHOWN]:
            first, second = point.values
            yield f"  ({format_float(first)}, {format_float(second)})"
        if len(answer.pareto) > PARETO_POINTS_SHOWN:
            yield f"  ... {len(answer.pareto) - PARETO_POINTS_SHOWN} more (--json has them all)"
        return
    solved_by = "the LP's" if answer.stats["solver"] == "lp" else "the weighted sums'"
    for i, objective in enumerate(answer.objectives, start=1):
        met = "" if objective.meets is None else ("; met" if objective.meets else "; NOT met")
        yield (
            f"Objective {i}: {objective.text}: {format_float(objective.value)} under the "
            f"returned policy (error <= {objective.error:.1e}; {solved_by}: "
            f"{format_float(objective.solver_value)}){met}"
        )


def multi_policy_rows(result: PropertyResult, states: np.ndarray) -> list[tuple[str, str]]:
    """The randomised policy of multi(...) in ``states``: each state's name and what it does
    (its choices with their probabilities, and stopping for good)."""
    answer = result.multi
    assert answer is not None
    mdp = answer.product.model.mdp
    labels = action_labels(mdp)
    rows = []
    for state in states.tolist():
        first, last = int(mdp.choice_start[state]), int(mdp.choice_start[state + 1])
        parts = [
            f"{labels[mdp.choice_action[c]]} {_fixed(answer.choice_probability[c])}"
            for c in range(first, last)
            if answer.choice_probability[c] > 0
        ]
        stop = float(answer.stop_probability[state])
        if stop > 0:
            staying = labels[mdp.choice_action[answer.staying[state]]]
            parts.append(f"stop {_fixed(stop)} (then {staying} for good)")
        rows.append((mdp.state_name(state), ", ".join(parts) or "-"))
    return rows


def _multi_policy_lines(result: PropertyResult, policy_mode: str) -> Iterator[str]:
    answer = result.multi
    if policy_mode == "none" or answer is None or not answer.feasible or answer.pareto:
        return
    mdp = answer.product.model.mdp
    done = answer.product.automaton.accepting[answer.product.automaton_state]
    listed = np.flatnonzero(answer.reachable & ~done)
    scope = "the product's states the policy reaches from the initial state, where it decides"
    if policy_mode == "all":
        listed = np.flatnonzero(~done)
        scope = "every product state where it decides"
    omitted = max(0, len(listed) - POLICY_ROWS_MAX)
    rows = multi_policy_rows(result, listed[:POLICY_ROWS_MAX])
    objectives = result.prop.path.objectives  # type: ignore[union-attr]
    rewarding = any(o.kind == "reward" for o in objectives)
    where = (
        "in end components of reward 0"
        if rewarding
        else "where the automata's verdicts can no longer change"
    )
    yield ""
    yield (
        f"Policy (randomised, on the product: {scope}; each choice with its probability, "
        f"and stopping for good {where}):"
    )
    width = max([len("state"), *(len(name) for name, _ in rows)])
    yield f"  {'state':<{width}}  choices"
    for name, does in rows:
        yield f"  {name:<{width}}  {does}"
    if omitted:
        yield f"  ... {omitted} more rows (--json has all of them)"
    if not len(listed):
        yield f"  (none: the initial state {mdp.state_name(mdp.initial_state)} decides it)"
        return
    variable = automaton_variable(mdp)
    memories = np.unique(answer.product.automaton_state[listed[:POLICY_ROWS_MAX]])
    legend = "; ".join(f"{variable}={q}: {answer.verdicts[q]}" for q in memories.tolist())
    if any(answer.verdicts):
        yield f"  (the objectives' verdicts so far: {legend})"


def _policy_lines(result: PropertyResult, policy_mode: str) -> Iterator[str]:
    if policy_mode == "none" or _chosen_choices(result) is None:  # a state formula has none
        return
    mdp = result.prop.model.mdp  # type: ignore[union-attr]
    found = route(result)
    if policy_mode == "auto" and mdp.n_states > POLICY_ROWS_ALL and result.bounded is not None:
        steps = result.bounded.steps
        listed = np.flatnonzero(_reachable_within(mdp, steps))
        scope = f"states reachable from the initial state within {steps} steps"
    elif policy_mode == "auto" and mdp.n_states > POLICY_ROWS_ALL:
        listed = np.flatnonzero(_reachable_under_policy(result))
        scope = "states reachable under the policy from the initial state"
    else:
        listed = np.arange(mdp.n_states)
        scope = "all states"
    omitted = max(0, len(listed) - POLICY_ROWS_MAX)
    shown = policy_rows(result, listed[:POLICY_ROWS_MAX])
    direction = "maximising" if result.prop.direction == "max" else "minimising"
    yield ""
    found_witness = witness(result)
    if found_witness is not None:
        yield f"{found_witness.role.capitalize()}: {found_witness.sentence()}."
    yield f"Policy ({direction}; {scope}, in the model's order; value = {value_meaning(result)}):"
    width = max([len("state"), *(len(r.name) for r in shown)])
    action_width = max([len("action"), *(len(r.action or "-") for r in shown)])
    yield f"  {'state':<{width}}  {'action':<{action_width}}  value"
    for row in shown:
        action = row.action or "-"
        note = f"  ({row.note})" if row.note else ""
        yield f"  {row.name:<{width}}  {action:<{action_width}}  {_fixed(row.value)}{note}"
    if omitted:
        yield f"  ... {omitted} more rows (--json and --export-strategy have all of them)"
    if found is not None:
        path, probability = found
        yield ""
        yield (
            f"Route (most likely path under the policy): {route_text(mdp, path)}  "
            f"(probability of this path {_path_probability(probability)})"
        )
    failing = failure_route(result)
    if failing is None:
        return
    path, probability = failing
    heading = (
        "Route to failure (most likely path under the policy to a state from which it never "
        "satisfies the path formula):"
    )
    if len(path) == 1:
        initial = mdp.state_name(path[0])
        yield f"{heading} none needed: it never does from the initial state {initial}"
    else:
        shown = _path_probability(probability)
        yield f"{heading} {route_text(mdp, path)}  (probability of this path {shown})"


def value_meaning(result: PropertyResult) -> str:
    """What the value column holds: a stationary policy's own value, or, for step bounds, the
    optimum over the steps (the policy shown is only the first choice with all steps to go)."""
    if result.bounded is not None:
        optimal = "maximal" if result.prop.direction == "max" else "minimal"
        return f"{optimal} {_quantity(result)}"
    if result.reward is not None and isinstance(result.prop.path, Total):
        return "expected total reward under it"
    if result.reward is not None and isinstance(result.prop.path, LongRun):
        return "long-run average reward under it"
    if result.reward is not None:
        return "expected reward until the target under it"
    return "probability under it"


def _path_probability(probability: float) -> str:
    """Six decimals, as PRISM prints values, unless that would print a long route's tiny
    probability as 0.000000."""
    if probability == 0.0 or probability >= 1e-4:
        return f"{probability:.6f}"
    return f"{probability:.3e}"


def _fixed(value: float) -> str:
    return f"{value:.6f}" if np.isfinite(value) else format_float(value)


def _reachable_within(mdp: MDP, steps: int) -> np.ndarray:
    """States reachable from the initial state in at most ``steps`` steps, by any choices: a
    step-bounded policy's choices depend on the steps left, so each of these may be met."""
    reached = np.zeros(mdp.n_states, dtype=bool)
    reached[mdp.initial_state] = True
    frontier = np.array([mdp.initial_state])
    for _ in range(steps):
        choices = concatenated_ranges(mdp.choice_start[frontier], mdp.choice_start[frontier + 1])
        entries = concatenated_ranges(
            mdp.transition_start[choices], mdp.transition_start[choices + 1]
        )
        successors = np.unique(mdp.transition_target[entries])
        frontier = successors[~reached[successors]]
        if frontier.size == 0:
            break
        reached[frontier] = True
    return reached


def _reachable_under_policy(result: PropertyResult) -> np.ndarray:
    """States reachable from the initial state under the policy (all successors followed)."""
    mdp = result.prop.model.mdp  # type: ignore[union-attr]
    reached = np.zeros(mdp.n_states, dtype=bool)
    reached[_breadth_first_under_policy(result)] = True
    return reached


def _breadth_first_under_policy(result: PropertyResult) -> np.ndarray:
    """The states reachable under the policy, nearest the initial state first."""
    mdp = result.prop.model.mdp  # type: ignore[union-attr]
    policy = result.policy
    reached = np.zeros(mdp.n_states, dtype=bool)
    reached[mdp.initial_state] = True
    layers = [np.array([mdp.initial_state])]
    if policy is None:
        return layers[0]
    frontier = layers[0]
    while frontier.size:
        chosen = policy[frontier]
        chosen = chosen[chosen >= 0]
        if chosen.size == 0:
            break
        entries = concatenated_ranges(
            mdp.transition_start[chosen], mdp.transition_start[chosen + 1]
        )
        targets = np.unique(mdp.transition_target[entries])
        frontier = targets[~reached[targets]]
        reached[frontier] = True
        layers.append(frontier)
    return np.concatenate(layers)


# ---------------------------------------------------------------------------------------------
# JSON and strategies


def json_text(data: object, allow_nan: bool = True) -> str:
    """``data`` as JSON, indented by nesting, except that a list of plain values or of flat
    objects (one entry per state: values, policies, names) is written on one line.

    Python's indenting encoder is pure Python, its one-line encoder C: at 10^6 states, with
    the rows of :func:`_json_policy`, ``--json`` took 7 s instead of 21 s of a check of 49 s.
    ``allow_nan`` as in :func:`json.dumps`.
    """
    encoder = json.JSONEncoder(allow_nan=allow_nan)
    return _json_block(data, 0, encoder) + "\n"


def _json_block(value: object, depth: int, encoder: json.JSONEncoder) -> str:
    pad, inner = " " * depth, " " * (depth + 1)
    if isinstance(value, dict) and value:
        items = [
            f"{inner}{encoder.encode(str(key))}: {_json_block(item, depth + 1, encoder)}"
            for key, item in value.items()
        ]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(value, list) and value and _nested(value[0]):
        items = [inner + _json_block(item, depth + 1, encoder) for item in value]
        return "[\n" + ",\n".join(items) + "\n" + pad + "]"
    return encoder.encode(value)


def _nested(first: object) -> bool:
    """Whether a list starting with ``first`` holds structure (properties, runs), not one
    entry per state."""
    if isinstance(first, list):
        return True
    return isinstance(first, dict) and any(isinstance(v, dict | list) for v in first.values())


def json_report(model: Model, model_name: str, results: list[PropertyResult]) -> dict:
    mdp = model.mdp
    names = mdp.state_names_of()
    return {
        "ridegen": __version__,
        "model": {
            "file": model_name,
            "states": mdp.n_states,
            "choices": mdp.n_choices,
            "transitions": mdp.n_transitions,
            "initial_state": mdp.initial_state,
            "exact_probabilities": mdp.exact is not None,
            "terminal_states": model.terminal_states,
            "state_names": names,
            "warnings": list(model.warnings),
        },
        "properties": [_json_property(result, names) for result in results],
    }


def _json_property(result: PropertyResult, names: list[str]) -> dict:
    """One property's entry; ``names`` are the model's state names, worked out once."""
    prop = result.prop
    entry: dict = {
        "name": prop.name,
        "text": prop.text,
        "kind": prop.kind,
        "direction": prop.direction,
        "line": prop.line,
        "seconds": round(result.seconds, 6),
    }
    if prop.bound is not None:
        entry["bound"] = {"relation": prop.bound[0], "threshold": str(prop.bound[1])}
    if result.error is not None:
        entry["error"] = result.error.message
        return entry
    if result.multi is not None:
        entry.update(_json_multi(result))
        return entry
    if result.filtered is not None:  # over the model's states, also for an LTL formula
        entry["filter"] = _json_filter(result, names)
    if prop.product_of is not None:
        entry["product"] = _json_product(result)
        names = prop.model.mdp.state_names_of()  # type: ignore[union-attr]
    value = result.result
    if isinstance(value, bool | int) and not isinstance(value, Fraction):
        entry["result"] = value
    elif isinstance(value, tuple):
        entry["result"] = [json_number(float(v)) for v in value]
        if result.result_is_exact:
            entry["result_exact"] = [str(v) for v in value]
    elif isinstance(value, Fraction):
        entry["result"] = float(value)
        entry["result_exact"] = str(value)
    else:
        entry["result"] = json_number(value)
    entry["precision"] = precision_text(result)
    solved = result.solved if result.solved is not None else result.bounded
    if solved is not None:
        entry["method"] = solved.method
        entry["precision_kind"] = solved.precision.kind
        entry["precision_bound"] = solved.precision.bound
    elif result.decided_by is not None:
        entry["method"] = "state formula"
        entry["precision_kind"] = result.decided_by.kind
        entry["precision_bound"] = result.decided_by.bound
    if result.solved is not None:
        entry["precomputation"] = precomputation(result)
    assert result.values is not None
    entry["values"] = json_numbers(result.values)
    if result.exact_values is not None:
        entry["values_exact"] = [
            str(v) if isinstance(v, Fraction) else json_number(v) for v in result.exact_values
        ]
    if result.satisfied is not None:
        entry["satisfied"] = [bool(v) for v in result.satisfied]
    if result.notes:
        entry["notes"] = list(result.notes)
    found_witness = witness(result)
    if found_witness is not None:
        entry["witness"] = {
            "role": found_witness.role,
            "optimum": found_witness.optimum,
            "holds": found_witness.holds,
            "initial_state": found_witness.state,
            "value": json_number(result.initial_value),
            **({"value_exact": str(result.initial_exact)} if result.initial_exact is not None
               else {}),
            "stationary": found_witness.stationary,
            "description": found_witness.sentence(),
        }  # fmt: skip
    if _chosen_choices(result) is not None:
        entry["policy"] = _json_policy(result, names, entry["values"])
        found = route(result)
        if found is not None:
            entry["route"] = [prop.model.mdp.state_name(s) for s in found[0]]  # type: ignore[union-attr]
            entry["route_probability"] = found[1]
        failing = failure_route(result)
        if failing is not None:
            entry["failure_route"] = [prop.model.mdp.state_name(s) for s in failing[0]]  # type: ignore[union-attr]
            entry["failure_route_probability"] = failing[1]
    return entry


def _json_multi(result: PropertyResult) -> dict:
    """multi(...): the result, each objective under the policy, the product, and the
    randomised policy in every product state where it decides."""
    answer = result.multi
    assert answer is not None
    found = answer.product
    mdp = found.model.mdp
    if answer.pareto:
        return {
            "result": [[json_number(v) for v in p.values] for p in answer.pareto],
            "method": "multi-objective weighted sums",
            "precision": precision_text(result),
            "precision_kind": answer.precision.kind,
            "precision_bound": answer.precision.bound,
            "pareto": [
                {
                    "values": [json_number(v) for v in p.values],
                    "errors": list(p.errors),
                    "policy": _json_vertex_policy(mdp, p.choice),
                }
                for p in answer.pareto
            ],
            "pareto_error": answer.pareto_error,
            "stats": {k: v for k, v in answer.stats.items() if isinstance(v, int | float | str)},
            **({"notes": list(result.notes)} if result.notes else {}),
        }
    entry: dict = {
        "result": answer.result if isinstance(answer.result, bool) else json_number(answer.result),
        "feasible": answer.feasible,
        "method": f"multi-objective {answer.stats['solver']}",
        "precision": precision_text(result),
        "precision_kind": answer.precision.kind,
        "precision_bound": answer.precision.bound,
        "objectives": [
            {
                "text": o.text,
                **(
                    {
                        "value": json_number(o.value),
                        "error": o.error,
                        "solver_value": json_number(o.solver_value),
                    }
                    if answer.feasible
                    else {}
                ),
                **({} if o.meets is None else {"met": o.meets}),
            }
            for o in answer.objectives
        ],
        "product": {
            "states": mdp.n_states,
            "choices": mdp.n_choices,
            "transitions": mdp.n_transitions,
            "automaton_states": found.automaton.n_states,
            "initial_state": mdp.state_name(mdp.initial_state),
        },
        "stats": {k: v for k, v in answer.stats.items() if isinstance(v, int | float | str)},
    }
    if result.notes:
        entry["notes"] = list(result.notes)
    if answer.feasible:
        done = found.automaton.accepting[found.automaton_state]
        labels = action_labels(mdp)
        policy = []
        for state in np.flatnonzero(~done).tolist():
            first, last = int(mdp.choice_start[state]), int(mdp.choice_start[state + 1])
            row: dict = {
                "state": mdp.state_name(state),
                "model_state": int(found.model_state[state]),
                "reached": bool(answer.reachable[state]),
                "choices": [
                    {"action": labels[mdp.choice_action[c]],
                     "probability": float(answer.choice_probability[c])}
                    for c in range(first, last) if answer.choice_probability[c] > 0
                ],
            }  # fmt: skip
            if answer.stop_probability[state] > 0:
                row["stop"] = float(answer.stop_probability[state])
                row["then"] = labels[mdp.choice_action[answer.staying[state]]]
            policy.append(row)
        entry["policy"] = policy
    return entry


def _json_vertex_policy(mdp: MDP, choice: np.ndarray) -> list[dict]:
    """A Pareto point's deterministic policy: its action, or stopping, in each product state
    it reaches where it decides."""
    labels = action_labels(mdp)
    rows = []
    for state in np.flatnonzero(choice != -2).tolist():
        c = int(choice[state])
        rows.append({"state": mdp.state_name(state),
                     "action": "stop" if c == -1 else labels[mdp.choice_action[c]]})  # fmt: skip
    return rows


def _json_filter(result: PropertyResult, names: list[str]) -> dict:
    """The filter: its operator, states, PRISM's explanation, and the states it names."""
    filtered = result.filtered
    assert filtered is not None
    prop_filter = filtered.filter
    entry: dict = {
        "operator": prop_filter.operator,
        "states_formula": prop_filter.states_text,
        "states": filtered.states,
        "explanation": filtered.explanation.lower() if filtered.explanation else None,
        "exact": filtered.exact,
        "error_bound": filtered.bound,
    }
    if filtered.matching is not None:
        entry["matching_states"] = [names[s] for s in filtered.matching.tolist()]
    if filtered.listed is not None:
        entry["listed"] = [
            {"state": names[s], "value": v if isinstance(v, bool) else json_number(float(v)),
             **({"value_exact": str(v)} if isinstance(v, Fraction) else {})}
            for s, v in filtered.listed
        ]  # fmt: skip
    return entry


def _json_product(result: PropertyResult) -> dict:
    """An LTL formula's product: its size, and the values in the model's own states (where
    each starts its paths), as PRISM's and Storm's values of the formula are."""
    prop = result.prop
    mdp = prop.model.mdp  # type: ignore[union-attr]
    values = result.model_values
    assert prop.product_starts is not None and values is not None
    entry: dict = {
        "states": mdp.n_states,
        "choices": mdp.n_choices,
        "transitions": mdp.n_transitions,
        "automaton_variable": automaton_variable(mdp),
        "start_of_model_state": prop.product_starts.tolist(),
        "model_values": json_numbers(values),
    }
    satisfied = result.model_satisfied
    if satisfied is not None:
        entry["model_satisfied"] = [bool(v) for v in satisfied]
    return entry


def json_numbers(values: np.ndarray) -> list[float | str]:
    """:func:`json_number` of every value, in one pass over the array."""
    numbers: list[float | str] = np.asarray(values, dtype=np.float64).tolist()
    for i in np.flatnonzero(np.isinf(values)):
        numbers[i] = "Infinity" if values[i] > 0 else "-Infinity"
    return numbers


def _json_policy(result: PropertyResult, names: list[str], values: list[float | str]) -> list[dict]:
    """The rows of :func:`policy_rows` without their notes (which cost a look per state)."""
    return [
        {"state": name, "action": action, "value": value}
        for name, action, value in zip(names, _policy_actions(result), values, strict=True)
    ]


def json_number(value: float | None) -> float | str | None:
    """JSON has no infinity: an infinite expected reward is written as PRISM prints it."""
    if value is None:
        return None
    value = float(value)
    if np.isinf(value):
        return "Infinity" if value > 0 else "-Infinity"
    return value


def precomputation(result: PropertyResult) -> dict[str, int]:
    """The sizes PRISM logs: yes/no/maybe for probabilities, target/inf/maybe for rewards; and
    for rewards "zero", the maybe states the graph alone shows to be worth 0, where there are
    any (PRISM solves them with the rest). For G, W and R, yes and no are the path formula's
    (the no and yes of the until it negates); for total rewards "staying" counts the states of
    the end components where the policy may stay for good."""
    if result.reach is not None:
        reach = result.reach
        yes, no = (reach.no, reach.yes) if result.prop.negated else (reach.yes, reach.no)
        return {"yes": int(yes.sum()), "no": int(no.sum()),
                "maybe": int(reach.maybe.sum())}  # fmt: skip
    assert result.reward is not None
    reward = result.reward
    settled = "staying" if isinstance(result.prop.path, Total | LongRun) else "target"
    sizes = {settled: int(reward.target.sum()), "inf": int(reward.infinite.sum()),
             "maybe": int(reward.maybe.sum())}  # fmt: skip
    if reward.zero is not None and reward.zero.any():
        sizes["zero"] = int(reward.zero.sum())
    return sizes


def strategy_text(result: PropertyResult) -> str:
    """The policy in PRISM's ``-exportstrat`` action-list form: ``(0)=a1`` per line.

    States are numbered as PRISM numbers them (sorted by their variable values) and listed
    wherever the policy makes a choice: every state but those where the path formula is decided
    (targets; for P, also states outside the left operand). PRISM leaves out the states where
    any choice attains the value and applies their first choice, which ridegen writes out.
    """
    mdp = result.prop.model.mdp  # type: ignore[union-attr]
    choice = _chosen_choices(result)
    assert choice is not None
    lines = [
        f"{mdp.state_tuple(s)}={mdp.action_of(int(c))}" for s, c in enumerate(choice) if c >= 0
    ]
    return "\n".join(lines) + ("\n" if lines else "")


# ---------------------------------------------------------------------------------------------
# pictures

DOT_STATES_MAX = 2000
"""A picture shows at most this many states (Graphviz lays out a few thousand legibly)."""


def _dot_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _dot_value(result: PropertyResult, state: int) -> str:
    """A state's value as the table shows it, and exactly where that is short (= 14/25)."""
    assert result.values is not None
    shown = _fixed(float(result.values[state]))
    exact = result.exact_values[state] if result.exact_values is not None else None
    if isinstance(exact, Fraction) and exact.denominator > 1 and len(str(exact)) <= 16:
        return f"{shown} = {exact}"
    return shown


def _dot_probability(mdp: MDP, k: int) -> str:
    if mdp.exact is not None:
        return str(mdp.exact.fraction(k))
    return format_float(float(mdp.transition_probability[k]))


@dataclass(frozen=True)
class PolicyPicture:
    """A DOT text, and what to tell the user when it is not the whole policy."""

    text: str
    note: str | None = None


@dataclass(frozen=True)
class _Drawn:
    """The states a picture draws, in order, and the sentence its title gives them."""

    states: list[int]
    scope: str
    route: list[int] | None


def policy_dot(result: PropertyResult, model_name: str) -> PolicyPicture:
    """The policy as a Graphviz picture: the states it reaches from the initial state.

    In the manner of the paper's Fig. 3: each state shows its name and value; the chosen
    action leads to a small point that splits into its outcomes, labelled with their
    probabilities (a sure outcome is one arrow). Targets are green with a double border,
    states where the path formula is already false or the value is 0 under every policy red;
    the most likely route to a target is drawn thick and blue. Render with ``dot -Tsvg``.

    A policy reaching more than DOT_STATES_MAX states is drawn around its most likely route
    (see _route_neighbourhood); outcomes leading out of the drawn states go to one grey node
    per state, labelled with their number and total probability, so that every drawn choice's
    outcomes still sum to one.
    """
    prop = result.prop
    mdp = prop.model.mdp  # type: ignore[union-attr]
    policy = result.policy
    assert policy is not None and result.values is not None
    reachable = _breadth_first_under_policy(result)
    note = None
    if len(reachable) <= DOT_STATES_MAX:
        found = route(result)
        drawn = _Drawn(
            sorted(reachable.tolist()),
            f"the {len(reachable)} states the policy reaches from the initial state",
            found[0] if found is not None else None,
        )
    else:
        drawn = _route_neighbourhood(result, reachable, DOT_STATES_MAX)
        note = (
            f"the policy reaches {len(reachable)} states from the initial state, more than the "
            f"{DOT_STATES_MAX} a picture shows: it shows {drawn.scope}"
        )
    on_route = set(itertools.pairwise(drawn.route)) if drawn.route is not None else set()
    shown = set(drawn.states)
    decided = prop.decided_states()
    title = [prop.full_text]
    found_witness = witness(result)
    if found_witness is not None:
        title.append(f"{found_witness.role.capitalize()}: {found_witness.sentence()}")
    title.append(f"{model_name}: {drawn.scope}")
    if note is not None:
        title.append(
            f"(the policy reaches {len(reachable)} states, more than the {DOT_STATES_MAX} a "
            "picture shows; grey nodes sum up the outcomes leading elsewhere)"
        )
    lines = [
        f"// ridegen {__version__}: the policy for {comment_text(prop.full_text)}",
        f"// on {comment_text(model_name)}: {drawn.scope}.",
        "// Render: dot -Tsvg FILE -o policy.svg",
        "digraph policy {",
        "  rankdir=LR;",
        f'  graph [label={_dot_string(_title_text(title))}, labelloc=t, fontname="Helvetica"];',
        '  node [shape=ellipse, fontname="Helvetica", fontsize=11];',
        '  edge [fontname="Helvetica", fontsize=9];',
        "  start [shape=point, width=0.08];",
        f"  start -> s{mdp.initial_state};",
    ]
    route_style = ', color="#1f6fb4", penwidth=2.2'
    elsewhere_style = ', color="#999999", fontcolor="#666666", style=dashed'
    for state in drawn.states:
        label = f"{mdp.state_name(state)}\n{_dot_value(result, state)}"
        style = ""
        if decided is not None and decided[0][state]:
            style = ', peripheries=2, style=filled, fillcolor="#d9f0d3"'
        elif policy[state] < 0 and _why_no_choice(result, state, decided) in (
            "path formula already false",
            "value 0 under every policy",
        ):
            style = ', style=filled, fillcolor="#f4cccc"'
        lines.append(f"  s{state} [label={_dot_string(label)}{style}];")
    for state in drawn.states:
        c = int(policy[state])
        if c < 0:
            continue
        action = _dot_string(mdp.action_of(c) or "(unlabelled)")
        lo, hi = int(mdp.transition_start[c]), int(mdp.transition_start[c + 1])
        targets = mdp.transition_target[lo:hi].tolist()
        elsewhere = [k for k, t in zip(range(lo, hi), targets, strict=True) if t not in shown]
        if elsewhere:
            count = len({targets[k - lo] for k in elsewhere})
            more = f"... {count} more state{'s' if count > 1 else ''}"
            lines.append(
                f"  m{state} [label={_dot_string(more)}, shape=box, style=filled, "
                'color="#999999", fillcolor="#eeeeee", fontcolor="#666666"];'
            )
        if hi - lo == 1 or len(elsewhere) == hi - lo:
            head, extra = f"s{targets[0]}", route_style if (state, targets[0]) in on_route else ""
            if elsewhere:
                head, extra = f"m{state}", elsewhere_style
            lines.append(f"  s{state} -> {head} [label={action}{extra}];")
            continue
        into_route = any((state, t) in on_route for t in targets)
        lines.append(f"  c{c} [shape=point, width=0.05];")
        lines.append(
            f"  s{state} -> c{c} [label={action}, arrowhead=none"
            f"{route_style if into_route else ''}];"
        )
        for k, target in zip(range(lo, hi), targets, strict=True):
            if target not in shown:
                continue
            extra = route_style if (state, target) in on_route else ""
            probability = _dot_string(_dot_probability(mdp, k))
            lines.append(f"  c{c} -> s{target} [label={probability}{extra}];")
        if elsewhere:
            total = _dot_string(_dot_total_probability(mdp, elsewhere))
            lines.append(f"  c{c} -> m{state} [label={total}{elsewhere_style}];")
    lines.append("}")
    return PolicyPicture("\n".join(lines) + "\n", note)


def _title_text(parts: list[str]) -> str:
    """Graphviz does not wrap labels: the title's parts on lines of at most 100 characters."""
    return "\n".join(line for part in parts for line in textwrap.wrap(part, 100))


def _dot_total_probability(mdp: MDP, entries: list[int]) -> str:
    if mdp.exact is not None:
        return str(sum((mdp.exact.fraction(k) for k in entries), Fraction(0)))
    return format_float(float(np.sum(mdp.transition_probability[entries])))


def _route_neighbourhood(result: PropertyResult, reachable: np.ndarray, limit: int) -> _Drawn:
    """At most ``limit`` states around the policy's most likely route: the route's states,
    then the states one policy step off it, likeliest step first, then those one step further,
    and so on while there is room.

    The route is the one to the target; where the policy reaches no target, the states
    nearest the initial state stand in for it. A route longer than ``limit`` is drawn from its
    start.
    """
    mdp = result.prop.model.mdp  # type: ignore[union-attr]
    policy = result.policy
    assert policy is not None
    found = route(result)
    kind = "the most likely route to the target"
    if found is None:
        # no target is reached under the policy, so the initial state is already lost and
        # the route to failure is that state alone: nothing to draw around
        spine = reachable[:limit].tolist()
        return _Drawn(
            spine, f"the {len(spine)} states nearest the initial state (it reaches no target)", None
        )
    path, probability = found
    spine = path[:limit]
    drawn = set(spine)
    layers: list[list[int]] = []
    left_out = 0
    frontier = spine
    while frontier and len(drawn) < limit:
        layer, left_out = _next_layer(mdp, policy, frontier, drawn, limit - len(drawn))
        if not layer:
            break
        layers.append(layer)
        drawn.update(layer)
        frontier = layer
    off = [s for layer in layers for s in layer]
    if len(spine) < len(path):
        scope = (
            f"the first {len(spine)} of the {len(path)} states of {kind} (probability "
            f"{probability:.3g})"
        )
    else:
        steps = "one policy step" if len(layers) <= 1 else f"{len(layers)} policy steps"
        within = "one policy step off it" if len(layers) <= 1 else f"within {steps} of it"
        nearby = f"{len(off)} states {within}" + (
            f" (the likeliest; {left_out} more left out)" if left_out else ""
        )
        scope = f"{kind} ({len(spine)} states, probability {probability:.3g}) and {nearby}"
    return _Drawn(spine + off, scope, spine)


def _next_layer(
    mdp: MDP, policy: np.ndarray, frontier: list[int], drawn: set[int], room: int
) -> tuple[list[int], int]:
    """The states one policy step from ``frontier`` not yet drawn, likeliest step first (ties:
    nearest the start of the frontier), at most ``room`` of them; and how many did not fit."""
    steps: dict[int, tuple[float, int]] = {}
    for position, state in enumerate(frontier):
        c = int(policy[state])
        if c < 0:
            continue
        lo, hi = int(mdp.transition_start[c]), int(mdp.transition_start[c + 1])
        for k in range(lo, hi):
            target = int(mdp.transition_target[k])
            p = float(mdp.transition_probability[k])
            if target not in drawn and (target not in steps or steps[target][0] < p):
                steps[target] = (p, position)
    ranked = sorted(steps, key=lambda t: (-steps[t][0], steps[t][1], t))
    return ranked[:room], max(0, len(ranked) - room)
