"""Environment -> MDP: the paper's Sec. IV-B construction from region pairs.

A state is an ordered pair of adjacent regions (road, intersection) or (intersection, road):
``R1-I2`` is the robot in I2, having come from R1. Its actions are the controllers of the second
region, its labels the properties of the second region, and a controller's outcome z (a region
adjacent to the second region y) leads from (x, y) to (y, z) with probability count / trials,
kept exactly.

State numbering (stable, documented in docs/environment.md): pairs ordered by their first region
in file order, then by the second region -- for a road its intersections in file order, for an
intersection its roads counter-clockwise. A generic MDP keeps its states in file order. The
state variable is ``s`` and each state keeps its name.

The MDP's labels are named as they are exported: property P is the label ``is_P`` (PRISM
reserves S, R, U and other single letters as keywords, so ``label "S"`` is a syntax error in
PRISM 4.10).
"""

from __future__ import annotations

import numpy as np

from ridegen.arrays import concatenated_ranges, group_starts
from ridegen.environment import (
    Environment,
    GenericModel,
    Pair,
    RoadMap,
    StateIndex,
    all_pairs,
)
from ridegen.mdp import MDP, ExactProbabilities, Variable

LABEL_PREFIX = "is_"
STATE_VARIABLE = "s"


def label_name(prop: str) -> str:
    """The exported label of a property: ``S`` -> ``is_S``."""
    return LABEL_PREFIX + prop


def state_pairs(road_map: RoadMap) -> list[Pair]:
    """The states of a road map in the documented numbering."""
    return list(all_pairs(road_map))


def build_mdp(environment: Environment) -> MDP:
    if isinstance(environment, RoadMap):
        return road_map_mdp(environment)
    return generic_mdp(environment)


def road_map_mdp(road_map: RoadMap) -> MDP:
    """The MDP of region pairs; the road map must have passed ``validate_road_map``.

    Built from the columns of :attr:`RoadMap.trial_table`: every state's row of trials is
    found by its pair, its choices put in its region's order of controllers, and every
    outcome's next region turned into the state (current region, next region).
    """
    states = road_map.state_index
    table = road_map.trial_table
    n = len(states)
    region = states.numbers(table.names)
    row_state = states.find(region[table.previous], region[table.current])
    choice_row = np.repeat(np.arange(table.n_states), np.diff(table.choice_start))
    choice_state = row_state[choice_row]
    ranks, _ = road_map.controller_ranks(table.controllers)
    rank = ranks[states.current[choice_state], table.choice_controller]
    order = np.lexsort((rank, choice_state))  # the MDP's choices, as choices of the table
    choice_state = choice_state[order]
    controller = table.choice_controller[order]
    first = np.full(len(table.controllers), len(controller), dtype=np.int64)
    np.minimum.at(first, controller, np.arange(len(controller)))
    met = np.flatnonzero(first < len(controller))
    by_appearance = met[np.argsort(first[met])]
    action_of = np.zeros(len(table.controllers), dtype=np.int32)
    action_of[by_appearance] = np.arange(len(by_appearance), dtype=np.int32)
    choices_per_state = np.bincount(choice_state, minlength=n)
    listed = np.diff(table.outcome_start)[order]
    outcomes = concatenated_ranges(table.outcome_start[:-1][order], table.outcome_start[1:][order])
    choice_of = np.repeat(np.arange(len(listed)), listed)
    target = states.find(
        states.current[choice_state][choice_of], region[table.outcome_region[outcomes]]
    )
    counts = table.outcome_count[outcomes]
    # per choice: outcomes by target state, those never observed dropped
    order = np.lexsort((target, choice_of))
    observed = counts[order]
    seen = observed > 0
    numerator, target = observed[seen], target[order][seen]
    size = np.bincount(choice_of[order][seen], minlength=len(listed))
    transition_start = group_starts(size)
    totals = np.add.reduceat(numerator, transition_start[:-1])
    denominator = np.repeat(totals, size)
    probability = numerator / denominator
    divisor = np.gcd(numerator, denominator)
    choice_start = group_starts(choices_per_state)
    mdp = MDP(
        choice_start=choice_start,
        choice_action=action_of[controller],
        actions=tuple(table.controllers[k] for k in by_appearance),
        transition_start=transition_start,
        transition_target=target,
        transition_probability=probability,
        initial_state=int(states.find(*states.numbers(road_map.start).reshape(2, 1))[0]),
        labels=_labels(road_map, states.current),
        state_names=_state_names(road_map, states),
        variables=(Variable(STATE_VARIABLE, 0, n - 1),),
        state_values=np.arange(n, dtype=np.int64).reshape(n, 1),
        exact=ExactProbabilities(numerator // divisor, denominator // divisor),
    )
    mdp.validate()
    return mdp


def _state_names(road_map: RoadMap, states: StateIndex) -> list[str]:
    """The paper's names of the states (``R1-I2``), in their order: the form of
    :func:`~ridegen.environment.pair_name`, written out (a call a name: 0.3 s at 10^6 states)."""
    names = list(road_map.regions)
    previous, current = states.previous.tolist(), states.current.tolist()
    return [f"{names[a]}-{names[b]}" for a, b in zip(previous, current, strict=True)]


def _labels(road_map: RoadMap, current: np.ndarray) -> dict[str, np.ndarray]:
    """Per property, the states whose current region (number ``current``) has it."""
    properties = road_map.properties()
    column = {prop: k for k, prop in enumerate(properties)}
    having = np.zeros((len(properties), len(road_map.regions)), dtype=bool)
    marks = [
        (column[prop], k)
        for k, region in enumerate(road_map.regions.values())
        for prop in region.properties
    ]
    if marks:
        having[tuple(np.asarray(marks).T)] = True
    return {label_name(prop): having[column[prop]][current] for prop in properties}


def generic_mdp(model: GenericModel) -> MDP:
    """The MDP of a generic model, states in file order."""
    names = list(model.states)
    index = {name: k for k, name in enumerate(names)}
    choices = (
        (index[name], action, {index[target]: p for target, p in distribution.items()})
        for name, state in model.states.items()
        for action, distribution in state.actions.items()
    )
    labels = {
        label_name(prop): [index[s.name] for s in model.states.values() if prop in s.properties]
        for prop in model.properties()
    }
    n = len(names)
    return MDP.from_choices(
        n,
        choices,
        initial_state=index[model.initial],
        labels=labels,
        state_names=names,
        variables=(Variable(STATE_VARIABLE, 0, n - 1),),
        state_values=np.arange(n, dtype=np.int64).reshape(n, 1),
    )
