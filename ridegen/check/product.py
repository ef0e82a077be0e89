"""LTL path formulas: the product of the model with the formula's automaton.

A state of the product is a model state and the automaton's state after reading the atoms of
every state of the path so far, that one included (PRISM's and Storm's convention): the initial
state is (s0, delta(start, L(s0))). Its choices are the model state's, and choice c of state s
goes from (s, q) to (t, delta(q, L(t))) with the probability it goes to t. The pairs reachable
from every model state's start are built, except beyond those where the automaton has
accepted or rejected for good (their choices loop).

The probability of a co-safe formula is then that of reaching the automaton's accepting state
in the product, and a stationary policy of the product (a model state's choice given the
automaton's state, the memory the formula needs) attains it. A safe formula's probability is 1
minus its co-safe negation's under the opposite optimum (a negated until on the product). An
omega formula holds on the runs that end in an end component meeting one of its conditions;
its probability is that of reaching such components, where the policy then stays, visiting
what the condition asks again and again (Pmin: 1 minus that for its negation).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ridegen.arrays import concatenated_ranges, first_in_groups, group_starts
from ridegen.check.policy import attractor, end_components, maybe_system
from ridegen.check.total import internal_choices
from ridegen.errors import RidegenError
from ridegen.mdp import MDP, ExactProbabilities, Variable
from ridegen.pctl.ltl import Automaton, Condition, Predicate, automaton, omega_automaton
from ridegen.pctl.properties import Ltl, Property, Until
from ridegen.prism import ast
from ridegen.prism.model import Model

MAX_ATOMS = 62
"""A state's atoms are the bits of one int64."""

AUTOMATON_VARIABLE = "_da"
"""The automaton's state in the product's states, named as PRISM names it."""


@dataclass(frozen=True)
class Product:
    """The product: its model; for each of its states the model state and the automaton
    state; for each model state the product state its paths start in (-1 where it was not
    explored from) and its letter; for an omega formula, the conditions on end components
    under which it holds."""

    model: Model
    automaton: Automaton
    model_state: np.ndarray
    automaton_state: np.ndarray
    starts: np.ndarray
    conditions: list[Condition]
    letter_of_state: np.ndarray

    def holds(self, predicate: Predicate) -> np.ndarray:
        """A condition of an omega formula over the product's states."""
        if predicate[0] == "letter":
            return predicate[1][self.letter_of_state[self.model_state]]
        return predicate[1][self.automaton_state]

    @property
    def accepting(self) -> np.ndarray:
        return self.automaton.accepting[self.automaton_state]

    @property
    def rejecting(self) -> np.ndarray:
        return self.automaton.rejecting[self.automaton_state]


def letters_of_states(atom_states: list[np.ndarray]) -> np.ndarray:
    """Each state's atoms as the bits of an int (bit i: atom i holds)."""
    if len(atom_states) > MAX_ATOMS:
        raise RidegenError(
            f"the LTL formula has {len(atom_states)} distinct state formulas; at most "
            f"{MAX_ATOMS} are supported",
            hint="name combinations of them as labels",
        )
    n = len(atom_states[0]) if atom_states else 0
    codes = np.zeros(n, dtype=np.int64)
    for i, states in enumerate(atom_states):
        codes |= states.astype(np.int64) << i
    return codes


def ltl_product(prop: Property) -> Product:
    """The product of the property's model with its LTL formula's automaton."""
    path = prop.path
    assert isinstance(path, Ltl) and prop.model is not None and prop.atom_states is not None
    codes = letters_of_states(prop.atom_states)
    letters, letter_of_state = np.unique(codes, return_inverse=True)
    conditions: list[Condition] = []
    if path.kind == "omega":
        found, conditions = omega_automaton(path.formulas, path.root, list(path.items), letters,
                                            negated=prop.direction == "min")  # fmt: skip
    else:
        found = automaton(path.formulas, path.root, letters)
    return product(prop.model, found, letter_of_state.astype(np.int64), conditions)


def product(
    model: Model,
    found: Automaton,
    letter_of_state: np.ndarray,
    conditions: list[Condition] | None = None,
    initial_only: bool = False,
) -> Product:
    """The product of model and automaton, the part reachable from every model state's start
    (s, delta(start, L(s))), so that the formula's value is known in every model state (see
    the module docstring); with ``initial_only`` from the initial state's alone (multi(...)
    answers there only). Where the automaton is accepting or rejecting, the formula's truth
    is settled, whatever comes next: such pairs keep their choices, each of them a self-loop,
    and are not explored further (as Storm's builder leaves its terminal states)."""
    mdp = model.mdp
    n, k = mdp.n_states, found.n_states
    delta = found.delta
    sink = found.accepting | found.rejecting
    everywhere = np.arange(n, dtype=np.int64)
    starts = everywhere * k + delta[found.start, letter_of_state]
    seen = np.zeros(n * k, dtype=bool)
    frontier = starts[[mdp.initial_state]] if initial_only else starts
    seen[frontier] = True
    while frontier.size:
        states, memories = np.divmod(frontier, k)
        moving = ~sink[memories]
        states, memories = states[moving], memories[moving]
        entries = _entries(mdp, states)
        targets = mdp.transition_target[entries]
        sources = np.repeat(memories, _entries_per_state(mdp, states))
        keys = targets * k + delta[sources, letter_of_state[targets]]
        keys = np.unique(keys[~seen[keys]])
        seen[keys] = True
        frontier = keys
    pairs = np.flatnonzero(seen)
    model_state, automaton_state = np.divmod(pairs, k)
    counts = np.diff(mdp.choice_start)[model_state]
    choice_start = group_starts(counts)
    choices = concatenated_ranges(mdp.choice_start[model_state], mdp.choice_start[model_state + 1])
    settled = np.repeat(sink[automaton_state], counts)
    moving = ~settled
    per_choice = np.where(
        settled, 1, mdp.transition_start[choices + 1] - mdp.transition_start[choices]
    )
    transition_start = group_starts(per_choice)
    moved = choices[moving]
    entries = concatenated_ranges(mdp.transition_start[moved], mdp.transition_start[moved + 1])
    positions = concatenated_ranges(transition_start[:-1][moving], transition_start[1:][moving])
    loops = transition_start[:-1][settled]
    memory = np.repeat(np.repeat(automaton_state, counts)[moving], per_choice[moving])
    targets = mdp.transition_target[entries]
    keys = targets * k + delta[memory, letter_of_state[targets]]
    total = int(transition_start[-1])
    transition_target = np.empty(total, dtype=np.int64)
    transition_target[positions] = np.searchsorted(pairs, keys)
    transition_target[loops] = np.repeat(np.arange(len(pairs)), counts)[settled]
    transition_probability = np.empty(total)
    transition_probability[positions] = mdp.transition_probability[entries]
    transition_probability[loops] = 1.0
    exact = None
    if mdp.exact is not None:
        numerator = np.ones(total, dtype=mdp.exact.numerator.dtype)
        denominator = np.ones(total, dtype=mdp.exact.denominator.dtype)
        numerator[positions] = mdp.exact.numerator[entries]
        denominator[positions] = mdp.exact.denominator[entries]
        exact = ExactProbabilities(numerator, denominator)
    deadlocks = None
    if mdp.deadlocks is not None:
        deadlocks = np.flatnonzero(np.isin(model_state, mdp.deadlocks))
    variable = _automaton_variable(mdp, k)
    state_values = None
    if mdp.state_values is not None:
        state_values = np.column_stack(
            [mdp.state_values[model_state], automaton_state.astype(mdp.state_values.dtype)]
        )
    state_names = None
    if mdp.state_names is not None or not mdp.variables:  # names, or numbers (explicit files)
        names = mdp.state_names_of()
        state_names = [
            f"{names[s]} {variable.name}={q}"
            for s, q in zip(model_state.tolist(), automaton_state.tolist(), strict=True)
        ]
    product_mdp = MDP(
        choice_start=choice_start,
        choice_action=mdp.choice_action[choices],
        actions=mdp.actions,
        transition_start=transition_start,
        transition_target=transition_target,
        transition_probability=transition_probability,
        initial_state=int(np.searchsorted(pairs, starts[mdp.initial_state])),
        labels={name: states[model_state] for name, states in mdp.labels.items()},
        state_names=state_names,
        variables=(*mdp.variables, variable) if mdp.variables else (),
        state_values=state_values if mdp.variables else None,
        exact=exact,
        deadlocks=deadlocks,
    )
    rewards = {
        name: (state_rewards[model_state], choice_rewards[choices])
        for name, (state_rewards, choice_rewards) in model.rewards.items()
    }
    product_model = replace(model, mdp=product_mdp, warnings=[], rewards=rewards,
                            terminal_states=None)  # fmt: skip
    return Product(product_model, found, model_state, automaton_state,
                   _positions(pairs, starts), list(conditions or []),
                   letter_of_state)  # fmt: skip


def _positions(pairs: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Each key's index in the sorted ``pairs``, -1 where it is not one (a start the product
    did not explore from)."""
    at = np.minimum(np.searchsorted(pairs, keys), len(pairs) - 1)
    return np.where(pairs[at] == keys, at, -1)


def _entries(mdp: MDP, states: np.ndarray) -> np.ndarray:
    choices = concatenated_ranges(mdp.choice_start[states], mdp.choice_start[states + 1])
    return concatenated_ranges(mdp.transition_start[choices], mdp.transition_start[choices + 1])


def _entries_per_state(mdp: MDP, states: np.ndarray) -> np.ndarray:
    first = mdp.transition_start[mdp.choice_start[states]]
    last = mdp.transition_start[mdp.choice_start[states + 1]]
    return last - first


def automaton_variable(mdp: MDP) -> str:
    """The name of the automaton's state in a product's states."""
    return mdp.variables[-1].name if mdp.variables else AUTOMATON_VARIABLE


def _automaton_variable(mdp: MDP, k: int) -> Variable:
    names = {v.name for v in mdp.variables}
    name = AUTOMATON_VARIABLE
    while name in names:
        name += "_"
    return Variable(name, 0, max(k - 1, 0))


_TRUE = ast.Literal(True, "true")


def product_property(prop: Property) -> tuple[Property, Product]:
    """The property as an until on the product (module docstring). Co-safe: reach the
    accepting automaton state, ``true U accepting``; safe: that until's negation, for the
    negation's automaton. The rejecting states (the formula already false, or for a safe one
    already true) are outside the until's left operand, so that they show as decided.
    Omega: reach the end components where the formula holds and stay inside (Pmin: 1 minus
    reaching those where its negation holds)."""
    path = prop.path
    assert isinstance(path, Ltl)
    found = ltl_product(prop)
    common = {"atom_states": None, "model": found.model, "nested": {},
              "product_of": prop.model, "product_starts": found.starts}  # fmt: skip
    if path.kind != "omega":
        until = Until(_TRUE, _TRUE, negated=path.negated, text=path.text)
        on_product = replace(prop, path=until, left_states=~found.rejecting,
                             right_states=found.accepting, **common)  # fmt: skip
        return on_product, found
    ending, staying = accepting_end_components(found)
    negated = prop.direction == "min"
    formula = f"!({path.text})" if negated else path.text
    until = Until(_TRUE, _TRUE, negated=negated,
                  text=f"F (end components where {formula} holds)")  # fmt: skip
    n = found.model.mdp.n_states
    on_product = replace(prop, path=until, left_states=np.ones(n, dtype=bool),
                         right_states=ending, staying=staying, **common)  # fmt: skip
    return on_product, found


def accepting_end_components(found: Product) -> tuple[np.ndarray, np.ndarray]:
    """The states of the product's end components where the omega formula holds (each of
    its conditions: within the states where its stays hold, the end components with a state
    to visit), and a policy there: choices that stay inside, and move towards the states to
    visit (so that they are visited again and again)."""
    mdp = found.model.mdp
    n = mdp.n_states
    everything = maybe_system(mdp, np.zeros(n, dtype=bool), np.ones(n, dtype=bool))
    accepting = np.zeros(n, dtype=bool)
    staying = np.full(n, -1, dtype=np.int64)
    for condition in found.conditions:
        allowed = np.ones(n, dtype=bool)
        for predicate in condition.stay:
            allowed &= found.holds(predicate)
        system = maybe_system(mdp, np.zeros(n, dtype=bool), allowed)
        component = np.full(n, -1, dtype=np.int64)
        component[system.states] = end_components(system)
        inside = component >= 0
        if condition.visit is not None:
            visited = found.holds(condition.visit) & inside
            inside &= np.isin(component, np.unique(component[visited]))
        fresh = inside & ~accepting
        if not fresh.any():
            continue
        # the policy of the whole components, kept where no earlier condition chose: a run
        # entering an earlier one's states stays there, as that one does
        component[~inside] = -1
        internal = internal_choices(mdp, component)
        choice = first_in_groups(internal, mdp.choice_start)
        if condition.visit is not None:
            targets = visited & inside
            rows = attractor(everything, internal, seeded=targets)
            towards = inside & ~targets
            assert (rows[towards] >= 0).all()
            choice[towards] = everything.choices[rows[towards]]
        staying[fresh] = choice[fresh]
        accepting |= fresh
    return accepting, staying
