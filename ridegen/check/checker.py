"""Property -> algorithm: answer each PCTL property of a model.

``P{max,min}=? [ a U b ]`` and ``[ F b ]`` go to :func:`ridegen.check.reach.until` (the
paper's Sec. III-C), step-bounded ones and ``X`` to :mod:`ridegen.check.bounded`. ``G``, ``W``
and ``R`` are negated untils (see :class:`ridegen.pctl.Until`): 1 minus the until's values under
the opposite optimum, whose policy attains them. A bound ``P~p`` is
decided by the optimum that matters on an MDP (it must hold for every policy): ``P>=p`` and
``P>p`` by the minimum, ``P<=p`` and ``P<p`` by the maximum.
"""

from __future__ import annotations

import operator
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from fractions import Fraction

import numpy as np

from ridegen.check.average import long_run_reward
from ridegen.check.bounded import (
    BoundedResult,
    bounded_until,
    cumulative_reward,
    delayed_until,
    instantaneous_reward,
    next_step,
)
from ridegen.check.filters import FilterResult, apply_filter
from ridegen.check.iterate import Precision
from ridegen.check.lp import TOWARDS_EXIT
from ridegen.check.multi import MultiResult, multi_objective
from ridegen.check.product import automaton_variable, product_property
from ridegen.check.reach import ReachabilityResult, until
from ridegen.check.rewards import RewardResult, reachability_reward, refuse_negative
from ridegen.check.total import total_reward
from ridegen.errors import RidegenError
from ridegen.mdp import MDP
from ridegen.pctl import (
    Cumulative,
    Filter,
    Instantaneous,
    LongRun,
    Ltl,
    Multi,
    Next,
    Property,
    StateFormula,
    Until,
)
from ridegen.pctl.properties import settled_filter_states
from ridegen.prism.ast import LocatedError
from ridegen.prism.parser import located

COMPARE: dict[str, Callable[[object, object], bool]] = {
    ">=": operator.ge,
    ">": operator.gt,
    "<=": operator.le,
    "<": operator.lt,
}


@dataclass(frozen=True)
class Options:
    """How to solve: the numerical method, its target precision, exact arithmetic."""

    method: str = "auto"
    epsilon: float = 1e-10
    exact: bool | None = None


@dataclass
class PropertyResult:
    """The answer to one property: in the initial state, and over all states."""

    prop: Property
    values: np.ndarray | None = None
    exact_values: list[Fraction] | list[Fraction | float] | None = None  # float: infinite
    reach: ReachabilityResult | None = None
    bounded: BoundedResult | None = None
    reward: RewardResult | None = None
    satisfied: np.ndarray | None = None
    error: RidegenError | None = None
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)
    filtered: FilterResult | None = None
    """The result of PRISM's filter(...) around the property, which is then its result."""
    decided_by: Precision | None = None
    """For a state formula (no solve of its own): how its truths are known."""
    multi: MultiResult | None = None
    """For multi(...): its answer, on the product with every objective's automaton."""

    @property
    def initial_value(self) -> float | None:
        if self.values is None or self.prop.model is None:
            return None
        return float(self.values[self.prop.model.mdp.initial_state])

    @property
    def initial_exact(self) -> Fraction | None:
        if self.exact_values is None or self.prop.model is None:
            return None
        value = self.exact_values[self.prop.model.mdp.initial_state]
        return value if isinstance(value, Fraction) else None

    @property
    def model_satisfied(self) -> np.ndarray | None:
        """Where a bound holds, over the model's states (an LTL formula's product's states
        are pairs of a model state and the automaton's state)."""
        return _on_model(self.satisfied, self.prop)

    @property
    def model_values(self) -> np.ndarray | None:
        """The values over the model's states (see :attr:`model_satisfied`)."""
        return _on_model(self.values, self.prop)

    @property
    def model_exact_values(self) -> list[Fraction] | list[Fraction | float] | None:
        starts = self.prop.product_starts
        if self.exact_values is None or starts is None:
            return self.exact_values
        return [self.exact_values[s] for s in starts.tolist()]

    @property
    def result(self) -> float | Fraction | bool | int | tuple | None:
        """What PRISM prints as the result: the value, or the truth, in the initial state; or
        what the property's filter makes of the values."""
        if self.error is not None or self.prop.model is None:
            return None
        if self.filtered is not None:
            return self.filtered.value
        if self.multi is not None:
            return self.multi.result
        initial = self.prop.model.mdp.initial_state
        if self.satisfied is not None:
            return bool(self.satisfied[initial])
        exact = self.initial_exact
        return exact if exact is not None else self.initial_value

    @property
    def result_is_exact(self) -> bool:
        """Whether :attr:`result` is exact: a fraction, a truth or a count."""
        if self.filtered is not None:
            return self.filtered.exact
        return self.initial_exact is not None or isinstance(self.result, bool)

    @property
    def result_bound(self) -> float | None:
        """The error bound of a floating :attr:`result` (None where exact or unknown)."""
        if self.result_is_exact:
            return None
        if self.filtered is not None:
            return self.filtered.bound
        if self.multi is not None and isinstance(self.multi.result, bool):
            return None
        precision = self.precision
        return precision.bound if precision is not None else None

    @property
    def policy(self) -> np.ndarray | None:
        """The stationary policy attaining the values (not for step-bounded properties)."""
        solved = self.solved
        return solved.policy if solved is not None else None

    @property
    def solved(self) -> ReachabilityResult | RewardResult | None:
        return self.reach if self.reach is not None else self.reward

    @property
    def precision(self) -> Precision | None:
        """What is claimed about the values, step-bounded or not."""
        if self.multi is not None:
            return self.multi.precision
        answered = self.solved if self.solved is not None else self.bounded
        return answered.precision if answered is not None else self.decided_by


def _on_model(array: np.ndarray | None, prop: Property) -> np.ndarray | None:
    starts = prop.product_starts
    return array if array is None or starts is None else array[starts]


def check_property(prop: Property, options: Options) -> PropertyResult:
    """Answer one property; a property ridegen cannot check yields a result with an error.
    An LTL formula's result is the product's, and its property the until on the product."""
    assert prop.model is not None
    clock = time.perf_counter()
    outcome = PropertyResult(prop)
    try:
        _check_nested(prop, options, outcome)
        if isinstance(prop.path, Multi):
            _multi(prop, options, outcome)
            outcome.seconds = time.perf_counter() - clock
            return outcome
        if isinstance(prop.path, Ltl):
            prop = outcome.prop = _on_product(prop, outcome)
        assert prop.model is not None
        _solve(prop.model.mdp, prop, options, outcome)
        if prop.filter is not None:
            _filter(outcome, _settled_filter(prop, options, outcome))
    except RidegenError as e:
        outcome.error = prop.error(e)
    outcome.seconds = time.perf_counter() - clock
    return outcome


def check_properties(properties: list[Property], options: Options) -> list[PropertyResult]:
    return [check_property(prop, options) for prop in properties]


def _check_nested(prop: Property, options: Options, outcome: PropertyResult) -> None:
    """Check the bounded operators nested in the property's state formulas, then evaluate
    those formulas with their verdicts (as PRISM and Storm do, every state's). A nested bound
    decided by floating values within their error of the threshold is noted: its verdict
    there depends on rounding."""
    if prop.settled:
        return
    assert prop.model is not None
    verdicts = _verdicts(prop.nested, prop.model.mdp.n_states, options, outcome)
    try:
        prop.settle(verdicts)
    except LocatedError as e:
        assert prop.source is not None
        raise located(prop.source, e) from None


def _verdicts(
    nested: dict[str, Property], n_states: int, options: Options, outcome: PropertyResult
) -> dict[str, np.ndarray]:
    """Where each nested bounded operator holds (by the label it stands for), with notes."""
    verdicts: dict[str, np.ndarray] = {}
    for name, inner in nested.items():
        result = check_property(inner, options)
        if result.error is not None:
            raise result.error
        satisfied = result.model_satisfied
        assert satisfied is not None and inner.bound is not None
        verdicts[name] = satisfied
        count = int(satisfied.sum())
        outcome.notes.append(f"nested {inner.text}: true in {count} of {n_states} states")
        outcome.notes.extend(_close_verdicts(result, float(inner.bound[1])))
    return verdicts


def _settled_filter(prop: Property, options: Options, outcome: PropertyResult) -> Filter:
    """The filter with its states, once the bounded operators in them are checked."""
    prop_filter = prop.filter
    assert prop_filter is not None
    if prop_filter.states is not None:
        return prop_filter
    model = prop.product_of or prop.model
    assert model is not None and prop_filter.expression is not None
    verdicts = _verdicts(prop_filter.nested, model.mdp.n_states, options, outcome)
    states = model.evaluate(prop_filter.expression, {**prop.file_labels, **verdicts})
    text = prop_filter.states_text
    return replace(prop_filter, states=settled_filter_states(prop_filter.operator, states, text))


def _filter(outcome: PropertyResult, prop_filter: Filter) -> None:
    """The filter's result; for a bound, a note where floating values lie within their error
    of the threshold in some of the filter's states (their verdicts depend on rounding)."""
    precision = outcome.precision
    values, bound = outcome.model_values, outcome.prop.bound
    if bound is not None and outcome.exact_values is None and values is not None:
        margin = max(precision.bound or 0.0, 1e-12) if precision is not None else 1e-12
        close = prop_filter.states & (np.abs(values - float(bound[1])) <= margin)
        if close.any():
            outcome.notes.append(
                f"filter: in {int(close.sum())} of its {int(prop_filter.states.sum())} states "
                f"the value is within {margin:.1e} of {float(bound[1])!r}, so the verdict there "
                "depends on rounding (use --exact where the model is exact)"
            )
    outcome.filtered = apply_filter(
        prop_filter,
        outcome.model_values,
        outcome.model_exact_values,
        outcome.model_satisfied,
        precision.bound if precision is not None else None,
    )


def _multi(prop: Property, options: Options, outcome: PropertyResult) -> None:
    """multi(...): each objective's nested operators first, then the weighted sums (or the
    LP) on the product."""
    assert isinstance(prop.path, Multi) and prop.model is not None
    for objective in prop.path.objectives:
        _check_nested(objective, options, outcome)
    if options.exact:
        outcome.notes.append(
            "multi: --exact does not apply; multi(...) is solved in floating point"
        )
    answer = outcome.multi = multi_objective(prop, options.method, options.epsilon)
    mdp = answer.product.model.mdp
    outcome.notes.append(
        f"multi: checked on the product of the model's {prop.model.mdp.n_states} states with "
        f"the objectives' automata side by side ({answer.product.automaton.n_states} joint "
        f"states): {mdp.n_states} states, {mdp.n_choices} choices, {mdp.n_transitions} "
        f"transitions; the policy's states are pairs of a model state and the automata's "
        f"state {automaton_variable(mdp)}"
    )
    outcome.notes.extend(answer.notes)


def _on_product(prop: Property, outcome: PropertyResult) -> Property:
    """The LTL property as an until on its product, which a note describes."""
    on_product, found = product_property(prop)
    mdp = found.model.mdp
    original = prop.model.mdp  # type: ignore[union-attr]
    outcome.notes.append(
        f"LTL: checked on the product of the model's {original.n_states} states with the "
        f"formula's deterministic automaton of {found.automaton.n_states} states: "
        f"{mdp.n_states} states, {mdp.n_choices} choices, "
        f"{mdp.n_transitions} transitions; the policy's states are pairs of a model state and "
        f"the automaton's state {automaton_variable(mdp)}"
    )
    return on_product


def _close_verdicts(result: PropertyResult, threshold: float) -> list[str]:
    values = result.model_values
    if result.exact_values is not None or values is None:
        return []
    precision = result.precision
    margin = max(precision.bound or 0.0, 1e-12) if precision is not None else 1e-12
    close = np.abs(values - threshold) <= margin
    if not close.any():
        return []
    return [
        f"nested {result.prop.text}: in {int(close.sum())} states the value is within "
        f"{margin:.1e} of {threshold!r}, so the verdict there depends on rounding (use --exact "
        "where the model is exact)"
    ]


FORMULA_PRECISION = Precision(
    "exact", 0.0, "its labels and variables, and its bounded operators' verdicts (checked "
    "first), combined state by state"
)  # fmt: skip


def _solve(mdp: MDP, prop: Property, options: Options, outcome: PropertyResult) -> None:
    if isinstance(prop.path, StateFormula):
        assert prop.right_states is not None
        outcome.satisfied = prop.right_states.copy()
        outcome.values = outcome.satisfied.astype(np.float64)
        outcome.decided_by = FORMULA_PRECISION
        return
    if prop.kind == "reward":
        _solve_reward(mdp, prop, options, outcome)
        _decide_bound(prop, outcome)
        return
    path = prop.path
    maximize = prop.direction == "max"
    if isinstance(path, Next):
        assert prop.right_states is not None
        outcome.bounded = next_step(mdp, prop.right_states, maximize, options.exact)
        _take_bounded(outcome, "next: only the choice made now counts; it is reported")
        _decide_bound(prop, outcome)
        return
    if not isinstance(path, Until):
        raise RidegenError(f"the path formula of {prop.text} is not supported")
    assert prop.left_states is not None and prop.right_states is not None
    if path.negated:
        maximize = not maximize
    if path.low:
        _solve_delayed(mdp, prop, path, maximize, options, outcome)
    elif path.step_bound is not None:
        outcome.bounded = bounded_until(
            mdp, prop.left_states, prop.right_states, path.step_bound, maximize, options.exact
        )
        _take_bounded(outcome, _first_choice(path.step_bound))
    else:
        outcome.reach = until(
            mdp,
            prop.left_states,
            prop.right_states,
            maximize,
            method=options.method,
            epsilon=options.epsilon,
            exact=options.exact,
        )
        outcome.values = outcome.reach.values
        outcome.exact_values = outcome.reach.exact_values
        _note_exact_values(outcome.reach.stats, outcome)
        if outcome.reach.stats.get("proposal") == TOWARDS_EXIT:
            outcome.notes.append(
                "the LP's first tied choices make a chain that doubles cannot solve (it leaves "
                "only after a rare run of events); among them it proposed the most probable "
                "way out"
            )
        if prop.staying is not None:
            inside = prop.staying >= 0
            outcome.reach.policy[inside] = prop.staying[inside]
    if path.negated:
        _complement(outcome, "max" if maximize else "min", path.text)
    _decide_bound(prop, outcome)


def _solve_delayed(
    mdp: MDP,
    prop: Property,
    path: Until,
    maximize: bool,
    options: Options,
    outcome: PropertyResult,
) -> None:
    """``U[k1,k2]`` and ``U>=k``: the until after the lower bound, then the steps before it."""
    assert prop.left_states is not None and prop.right_states is not None
    later: BoundedResult | ReachabilityResult
    if path.step_bound is None:
        later = until(mdp, prop.left_states, prop.right_states, maximize, method=options.method,
                      epsilon=options.epsilon, exact=options.exact)  # fmt: skip
    else:
        later = bounded_until(mdp, prop.left_states, prop.right_states,
                              path.step_bound - path.low, maximize, options.exact)  # fmt: skip
    outcome.bounded = delayed_until(mdp, prop.left_states, path.low, later, maximize,
                                    options.exact)  # fmt: skip
    steps = "1 step" if path.low == 1 else f"{path.low} steps"
    outcome.bounded.method = f"backward induction over {steps}, after {later.method}"
    _take_bounded(
        outcome,
        "step-bounded: the optimal policy depends on the steps taken; the first choice is reported",
    )


def _complement(outcome: PropertyResult, until_direction: str, until_text: str) -> None:
    """The values of a negated until from the until's: 1 minus them (the until's policy, for
    the opposite optimum, attains them; their error bound is the until's)."""
    assert outcome.values is not None
    outcome.values = 1.0 - outcome.values
    if outcome.exact_values is not None:
        outcome.exact_values = [1 - v for v in outcome.exact_values]
    outcome.notes.insert(0, f"checked as 1 - P{until_direction}=? [ {until_text} ]")


def _note_exact_values(stats: dict, outcome: PropertyResult) -> None:
    """Say why a model with exact probabilities got floating results, or exact ones by a way
    other than the floating policy (a user comparing with PRISM's or Storm's exact engine
    wants to know)."""
    reason = stats.get("exact_skipped")
    if reason is not None:
        outcome.notes.append(f"floating point only: {reason}")
    singular = stats.get("singular_in_doubles")
    if singular is not None:
        reason = stats.get("singular_reason", "a probability rounds away next to 1")
        solved_by = {
            "exact": "exact policy iteration from a proper policy solved it",
            "ii": "interval iteration bounded the values instead",
            "lp": "the LP proposed a policy whose chain they can solve",
        }[stats.get("singular_solved_by", "exact")]
        outcome.notes.append(f"the chain of {singular}'s policy cannot be solved in doubles "
                             f"({reason}): {solved_by}")  # fmt: skip


def _solve_reward(mdp: MDP, prop: Property, options: Options, outcome: PropertyResult) -> None:
    assert prop.model is not None and prop.reward is not None
    state_rewards, action_rewards = prop.model.rewards[prop.reward]
    negative = prop.model.negative_rewards.get(prop.reward)
    if negative is not None:
        raise negative  # at the reward item in the model file
    refuse_negative(mdp, state_rewards, action_rewards, prop.reward)  # explicit files
    maximize = prop.direction == "max"
    path = prop.path
    if isinstance(path, Until):
        assert prop.right_states is not None
        outcome.reward = reachability_reward(
            mdp, state_rewards, action_rewards, prop.right_states, maximize, options.exact
        )
        outcome.values = outcome.reward.values
        outcome.exact_values = outcome.reward.exact_values
        _note_exact_values(outcome.reward.stats, outcome)
    elif isinstance(path, Cumulative):
        outcome.bounded = cumulative_reward(
            mdp, state_rewards, action_rewards, path.step_bound, maximize, options.exact
        )
        _take_bounded(outcome, _first_choice(path.step_bound))
    elif isinstance(path, Instantaneous):
        outcome.bounded = instantaneous_reward(
            mdp, state_rewards, path.step, maximize, options.exact
        )
        _take_bounded(outcome, _first_choice(path.step))
    elif isinstance(path, LongRun):
        if options.exact:
            raise RidegenError(
                f"long-run averages ({prop.text}) are computed in floating point only",
                hint="drop --exact for this property",
            )
        outcome.reward = long_run_reward(mdp, state_rewards, action_rewards, maximize)
        outcome.values = outcome.reward.values
        _note_exact_values(outcome.reward.stats, outcome)
    else:
        outcome.reward = total_reward(mdp, state_rewards, action_rewards, maximize, options.exact)
        outcome.values = outcome.reward.values
        outcome.exact_values = outcome.reward.exact_values
        _note_exact_values(outcome.reward.stats, outcome)


def _take_bounded(outcome: PropertyResult, policy_note: str) -> None:
    """The values of a step-bounded result, and why its policy table shows only first
    choices (``policy_note``; and why a model with exact probabilities got floats)."""
    bounded = outcome.bounded
    assert bounded is not None
    outcome.values = bounded.values
    outcome.exact_values = bounded.exact_values
    _note_exact_values(bounded.stats, outcome)
    outcome.notes.append(policy_note)


def _first_choice(steps: int) -> str:
    return (
        f"step-bounded: the optimal policy depends on the steps left; the first choice "
        f"with {steps} steps to go is reported"
    )


def _decide_bound(prop: Property, outcome: PropertyResult) -> None:
    if prop.bound is not None:
        relation, threshold = prop.bound
        compare = COMPARE[relation]
        if outcome.exact_values is not None:
            outcome.satisfied = np.array(
                [compare(v, threshold) for v in outcome.exact_values], dtype=bool
            )
        else:
            outcome.satisfied = compare(outcome.values, float(threshold))
            _note_close_call(outcome, float(threshold))


def _note_close_call(outcome: PropertyResult, threshold: float) -> None:
    """A floating value within its precision of the bound cannot decide it reliably."""
    precision = outcome.precision
    bound = precision.bound if precision is not None else None
    value = outcome.initial_value
    if value is None:
        return
    margin = max(bound or 0.0, 1e-12)
    if abs(value - threshold) <= margin:
        outcome.notes.append(
            f"the value {value!r} is within {margin:.1e} of the bound {threshold!r}: the "
            "verdict depends on rounding (use --exact where the model is exact)"
        )
