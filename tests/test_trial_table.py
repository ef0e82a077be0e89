"""The trials in columns (ridegen.scan.TrialTable): the same counts as the nested dicts, the
same verdicts from the vectorised check_trials as from checking every state one by one, and the
same MDP as built state by state from the dicts."""

from __future__ import annotations

import copy
from fractions import Fraction

import numpy as np
import pytest
from conftest import MODELS
from hypothesis import given, settings
from hypothesis import strategies as st

from ridegen.environment import (
    RoadMap,
    _check_state,
    all_pairs,
    check_topology,
    check_trials,
    format_road_map,
    load_environment,
    pair_name,
    parse_environment,
)
from ridegen.errors import RidegenError, SourceText
from ridegen.mdp import MDP
from ridegen.regions import road_map_mdp
from ridegen.scan import TrialTable, scan_trials
from ridegen.synthetic import city_road_map, grid_road_map, synthetic_road_map

RIDE = load_environment(str(MODELS / "ride.yaml"))
assert isinstance(RIDE, RoadMap)
GRID = synthetic_road_map(grid_road_map(2, 3), seed=3)


def nested(counts: object) -> dict:
    """Plain dicts all the way down, in the mapping's order."""
    assert hasattr(counts, "items")
    return {
        pair: {c: dict(outcomes) for c, outcomes in by_controller.items()}
        for pair, by_controller in counts.items()  # type: ignore[attr-defined]
    }


def test_the_table_is_the_nested_counts() -> None:
    counts = nested(RIDE.trials)
    table = TrialTable.from_counts(counts)
    assert len(table) == 34
    assert list(table) == list(counts)
    assert nested(table) == counts
    assert table == counts and counts == table
    assert table[("R1", "I2")] == counts[("R1", "I2")]
    assert ("R1", "R2") not in table


def test_the_scanned_table_is_the_one_of_the_dicts() -> None:
    text = format_road_map(GRID, "grid")
    scanned = scan_trials(text)
    assert scanned is not None
    assert nested(scanned.trials) == nested(GRID.trials)
    fast = parse_environment(SourceText(text, "grid.yaml"))
    assert isinstance(fast, RoadMap) and isinstance(fast.trials, TrialTable)


def reference_check(road_map: RoadMap) -> None:
    """check_trials as the definition states it: every state in file order, then the missing."""
    for pair, controllers in road_map.trials.items():
        _check_state(road_map, pair, controllers)
    missing = [pair_name(p) for p in all_pairs(road_map) if p not in road_map.trials]
    if missing:
        shown = ", ".join(missing[:5]) + (
            f", ... ({len(missing)} in all)" if len(missing) > 5 else ""
        )
        raise RidegenError(f"no trials for state{'s' if len(missing) > 1 else ''} {shown}")


def verdict(check: object, road_map: RoadMap) -> str:
    try:
        check(road_map)  # type: ignore[operator]
    except RidegenError as e:
        return e.message
    return "ok"


EDITS = (
    "drop state",
    "drop controller",
    "unavailable controller",
    "foreign outcome",
    "unknown outcome",
    "negative",
    "huge",
    "all zero",
    "not a state",
    "no outcomes",
    "reorder",
)


def edited(road_map: RoadMap, edits: list[tuple[str, int, int]]) -> RoadMap:
    """``road_map`` with its trials changed by ``edits`` (kind, which state, which part)."""
    trials = copy.deepcopy(nested(road_map.trials))
    regions = list(road_map.regions)
    for kind, k, j in edits:
        pairs = list(trials)
        if not pairs:
            break
        pair = pairs[k % len(pairs)]
        controllers = trials[pair]
        names = list(controllers)
        controller = names[j % len(names)] if names else None
        outcomes = controllers.get(controller, {}) if controller else {}
        if kind == "drop state":
            del trials[pair]
        elif kind == "drop controller" and controller:
            del controllers[controller]
        elif kind == "unavailable controller":
            controllers["GoBack"] = {pair[0]: 3}
        elif kind == "foreign outcome" and controller:
            outcomes[regions[j % len(regions)]] = 5
        elif kind == "unknown outcome" and controller:
            outcomes["Nowhere"] = 1
        elif kind in ("negative", "huge") and outcomes:
            first = next(iter(outcomes))
            outcomes[first] = -1 if kind == "negative" else 10**15 + 1 + 10**30 * (j % 2)
        elif kind == "all zero" and controller:
            controllers[controller] = dict.fromkeys(outcomes, 0)
        elif kind == "not a state":
            trials[(regions[k % len(regions)], regions[j % len(regions)])] = dict(controllers)
        elif kind == "no outcomes" and controller:
            controllers[controller] = {}
        elif kind == "reorder":
            trials[pair] = dict(reversed(list(controllers.items())))
            for c in trials[pair]:
                trials[pair][c] = dict(reversed(list(trials[pair][c].items())))
    return road_map.with_trials(trials)


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from([RIDE, GRID]),
    st.lists(
        st.tuples(st.sampled_from(EDITS), st.integers(0, 200), st.integers(0, 200)),
        max_size=4,
    ),
)
def test_the_vectorised_check_says_what_the_state_by_state_one_says(
    road_map: RoadMap, edits: list[tuple[str, int, int]]
) -> None:
    changed = edited(road_map, edits)
    check_topology(changed)
    assert verdict(check_trials, changed) == verdict(reference_check, changed)


def test_an_unknown_region_in_a_state_built_in_code_is_a_clear_error() -> None:
    trials = nested(RIDE.trials)
    trials[("Nowhere", "I2")] = trials[("R1", "I2")]
    assert verdict(check_trials, RIDE.with_trials(trials)) == (
        "unknown region 'Nowhere' in state Nowhere-I2"
    )


def reference_mdp(road_map: RoadMap) -> tuple[list, list, dict]:
    """The MDP state by state from the dicts: per state, per controller in the region's order,
    the action and the exact distribution over next states (unobserved outcomes dropped)."""
    pairs = list(all_pairs(road_map))
    state = {pair: k for k, pair in enumerate(pairs)}
    choices = []
    for pair in pairs:
        for controller in road_map.controllers_of(pair[1]):
            counts = road_map.trials[pair][controller]
            total = sum(counts.values())
            distribution = {
                state[(pair[1], region)]: Fraction(n, total) for region, n in counts.items() if n
            }
            choices.append((state[pair], controller, distribution))
    return pairs, choices, {"initial": state[road_map.start]}


def as_listed(mdp: MDP) -> tuple[list, list, dict]:
    choices = []
    for s in range(mdp.n_states):
        for c in range(mdp.choice_start[s], mdp.choice_start[s + 1]):
            distribution = mdp.exact_distribution(c)
            assert distribution is not None
            targets = mdp.transition_target[mdp.transition_start[c] : mdp.transition_start[c + 1]]
            assert list(targets) == sorted(targets)
            choices.append((s, mdp.actions[mdp.choice_action[c]], distribution))
    names = [tuple(name.split("-")) for name in mdp.state_names]
    return names, choices, {"initial": mdp.initial_state}


@pytest.mark.parametrize(
    "road_map",
    [
        RIDE,
        GRID,
        synthetic_road_map(city_road_map(30, seed=5)),
        edited(GRID, [("reorder", k, 0) for k in range(40)]),
    ],
    ids=["ride", "grid", "city", "reordered"],
)
def test_the_mdp_of_the_columns_is_the_mdp_of_the_dicts(road_map: RoadMap) -> None:
    mdp = road_map_mdp(road_map)
    assert as_listed(mdp) == reference_mdp(road_map)
    first_use = {}
    for _, controller, _ in reference_mdp(road_map)[1]:
        first_use.setdefault(controller, len(first_use))
    assert mdp.actions == tuple(first_use)


def test_zero_counts_drop_their_outcomes() -> None:
    trials = nested(RIDE.trials)
    outcomes = trials[("R1", "I2")]["GoRight"]
    first = next(iter(outcomes))
    outcomes[first] = 0
    road_map = RIDE.with_trials(trials)
    assert as_listed(road_map_mdp(road_map)) == reference_mdp(road_map)
    assert np.all(road_map_mdp(road_map).transition_probability > 0)
