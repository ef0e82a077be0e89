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

from ridegen.environment import (
    Environment,
    GenericModel,
    Pair,
    RoadMap,
    all_pairs,
    pair_name,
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
    """The MDP of region pairs; the road map must have passed ``validate_road_map``."""
    pairs = state_pairs(road_map)
    n = len(pairs)
    # state of (current, next) by current region, then next: string keys hash once, tuples not
    state_of: dict[str, dict[str, int]] = {}
    for k, (first, second) in enumerate(pairs):
        state_of.setdefault(first, {})[second] = k
    region_controllers = {name: road_map.controllers_of(name) for name in road_map.regions}
    action_index: dict[str, int] = {}
    choices_per_state = np.zeros(n, dtype=np.int64)
    choice_action: list[int] = []
    choice_size: list[int] = []
    targets: list[int] = []
    counts: list[int] = []
    trials = road_map.trials
    for k, pair in enumerate(pairs):
        current = pair[1]
        controllers = region_controllers[current]
        choices_per_state[k] = len(controllers)
        next_state = state_of[current].__getitem__
        by_controller = trials[pair]
        for controller in controllers:
            outcomes = by_controller[controller]
            choice_action.append(action_index.setdefault(controller, len(action_index)))
            choice_size.append(len(outcomes))
            targets.extend(map(next_state, outcomes))
            counts.extend(outcomes.values())
    # per choice: outcomes by target state, those never observed dropped
    listed = np.asarray(choice_size, dtype=np.int64)
    choice_of = np.repeat(np.arange(len(listed)), listed)
    target = np.asarray(targets, dtype=np.int64)
    order = np.lexsort((target, choice_of))
    observed = np.asarray(counts, dtype=np.int64)[order]
    seen = observed > 0
    numerator, target = observed[seen], target[order][seen]
    size = np.bincount(choice_of[order][seen], minlength=len(listed))
    transition_start = np.zeros(len(size) + 1, dtype=np.int64)
    np.cumsum(size, out=transition_start[1:])
    totals = np.add.reduceat(numerator, transition_start[:-1])
    denominator = np.repeat(totals, size)
    probability = numerator / denominator
    divisor = np.gcd(numerator, denominator)
    choice_start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(choices_per_state, out=choice_start[1:])
    mdp = MDP(
        choice_start=choice_start,
        choice_action=np.asarray(choice_action, dtype=np.int32),
        actions=tuple(action_index),
        transition_start=transition_start,
        transition_target=target,
        transition_probability=probability,
        initial_state=state_of[road_map.start[0]][road_map.start[1]],
        labels=_labels(road_map, pairs),
        state_names=[pair_name(pair) for pair in pairs],
        variables=(Variable(STATE_VARIABLE, 0, n - 1),),
        state_values=np.arange(n, dtype=np.int64).reshape(n, 1),
        exact=ExactProbabilities(numerator // divisor, denominator // divisor),
    )
    mdp.validate()
    return mdp


def _labels(road_map: RoadMap, pairs: list[Pair]) -> dict[str, np.ndarray]:
    region_index = {name: k for k, name in enumerate(road_map.regions)}
    second = np.fromiter(
        (region_index[pair[1]] for pair in pairs), dtype=np.int64, count=len(pairs)
    )
    labels: dict[str, np.ndarray] = {}
    for prop in road_map.properties():
        having = np.zeros(len(region_index), dtype=bool)
        for name, region in road_map.regions.items():
            if prop in region.properties:
                having[region_index[name]] = True
        labels[label_name(prop)] = having[second]
    return labels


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
