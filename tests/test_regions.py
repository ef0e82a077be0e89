"""Environment -> MDP of region pairs (Sec. IV-B), checked against ride-topology.md and the
raw YAML counts; Fig. 3 against fig3-mdp.md; the synthetic noise model."""

from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import yaml
from conftest import MODELS
from scipy.sparse.csgraph import breadth_first_order
from test_environment import RIDE_CCW, RIDE_PROPERTIES, RIDE_ROAD_ENDS

from ridegen.environment import RoadMap, load_environment, validate_road_map
from ridegen.mdp import MDP
from ridegen.regions import build_mdp, label_name
from ridegen.synthetic import (
    NoiseModel,
    city_layout,
    city_road_map,
    grid_road_map,
    synthetic_road_map,
    synthetic_trials,
)

# the documented numbering, derived by hand: pairs by first region in file order (R1..R9,
# I1..I5); a road's intersections in file order, an intersection's roads counter-clockwise
_STATES = """
    R1-I2 R1-I4 R2-I1 R2-I3 R3-I1 R3-I2 R4-I2 R4-I3 R5-I1 R5-I4 R6-I2 R6-I4 R7-I3 R7-I5
    R8-I4 R8-I5 R9-I5 I1-R3 I1-R5 I1-R2 I2-R1 I2-R3 I2-R6 I2-R4 I3-R4 I3-R2 I3-R7 I4-R5
    I4-R1 I4-R8 I4-R6 I5-R8 I5-R9 I5-R7
"""
RIDE_STATES = _STATES.split()


@pytest.fixture(scope="module")
def ride_mdp() -> MDP:
    return build_mdp(load_environment(str(MODELS / "ride.yaml")))


@pytest.fixture(scope="module")
def raw_counts() -> dict[str, dict[str, dict[str, int]]]:
    """The trial counts as PyYAML's own constructor reads them: an independent path."""
    return yaml.safe_load((MODELS / "ride.yaml").read_text(encoding="utf-8"))["trials"]


def exact(mdp: MDP, choice: int) -> dict[int, Fraction]:
    distribution = mdp.exact_distribution(choice)
    assert distribution is not None
    return distribution


def test_ride_has_the_34_documented_states(ride_mdp: MDP) -> None:
    assert ride_mdp.n_states == 34
    assert ride_mdp.state_names == RIDE_STATES
    assert ride_mdp.state_name(ride_mdp.initial_state) == "R1-I2"
    for name in RIDE_STATES:
        first, second = name.split("-")
        if first.startswith("R"):
            assert second in RIDE_ROAD_ENDS[first]
        else:
            assert first in RIDE_CCW and second in RIDE_CCW[first]


def test_actions_are_the_controllers_of_the_second_region(ride_mdp: MDP) -> None:
    for state, name in enumerate(RIDE_STATES):
        actions = {ride_mdp.action_of(c) for c in ride_mdp.choices_of(state)}
        second = name.split("-")[1]
        if second.startswith("R"):
            assert actions == {"FollowRoad"}
        elif len(RIDE_CCW[second]) == 4:
            assert actions == {"GoLeft", "GoRight", "GoStraight"}
        else:
            assert actions == {"GoLeft", "GoRight"}


def test_transitions_are_counts_over_trials_into_the_next_pair(
    ride_mdp: MDP, raw_counts: dict[str, dict[str, dict[str, int]]]
) -> None:
    index = {name: k for k, name in enumerate(RIDE_STATES)}
    for state, name in enumerate(RIDE_STATES):
        second = name.split("-")[1]
        for choice in ride_mdp.choices_of(state):
            counts = raw_counts[name][ride_mdp.action_of(choice)]
            total = sum(counts.values())
            expected = {
                index[f"{second}-{outcome}"]: Fraction(count, total)
                for outcome, count in counts.items()
                if count > 0
            }
            assert exact(ride_mdp, choice) == expected, (name, ride_mdp.action_of(choice))
            floats = ride_mdp.distribution(choice)
            assert floats == {t: float(p) for t, p in expected.items()}


def test_outcomes_in_any_order_and_unobserved_ones() -> None:
    """Outcomes listed against the state order, and one never observed (count 0), in RIDE."""
    road_map = load_environment(str(MODELS / "ride.yaml"))
    assert isinstance(road_map, RoadMap)
    reference = build_mdp(road_map)
    pair = ("R1", "I2")
    trials = {key: dict(by_controller) for key, by_controller in road_map.trials.items()}
    go_left = dict(reversed(list(trials[pair]["GoLeft"].items())))
    dropped = next(iter(go_left))
    go_left[dropped] = 0
    trials[pair] = {**trials[pair], "GoLeft": go_left}
    mdp = build_mdp(road_map.with_trials(trials))
    index = {name: k for k, name in enumerate(RIDE_STATES)}
    state = index["R1-I2"]
    total = sum(go_left.values())
    expected = {
        index[f"I2-{region}"]: Fraction(count, total)
        for region, count in go_left.items()
        if count > 0
    }
    (choice,) = [c for c in mdp.choices_of(state) if mdp.action_of(c) == "GoLeft"]
    assert exact(mdp, choice) == expected and index[f"I2-{dropped}"] not in expected
    start, stop = mdp.transition_start[choice], mdp.transition_start[choice + 1]
    assert list(mdp.transition_target[start:stop]) == sorted(expected)
    for other in range(mdp.n_choices):
        if other != choice:
            assert exact(mdp, other) == exact(reference, other)


def test_the_papers_example_transitions(ride_mdp: MDP) -> None:
    index = {name: k for k, name in enumerate(RIDE_STATES)}
    r1_i2 = index["R1-I2"]
    by_action = {ride_mdp.action_of(c): exact(ride_mdp, c) for c in ride_mdp.choices_of(r1_i2)}
    # GoLeft leads to I2-R4, GoRight to I2-R3, GoStraight to I2-R6 (most likely outcome)
    for action, target in (("GoLeft", "I2-R4"), ("GoRight", "I2-R3"), ("GoStraight", "I2-R6")):
        distribution = by_action[action]
        assert max(distribution, key=lambda t: distribution[t]) == index[target]
    # at the dead end R9, FollowRoad comes back: I5-R9 -> R9-I5 surely
    (choice,) = ride_mdp.choices_of(index["I5-R9"])
    assert exact(ride_mdp, choice) == {index["R9-I5"]: Fraction(1)}


def test_every_distribution_sums_to_exactly_one(ride_mdp: MDP) -> None:
    for choice in range(ride_mdp.n_choices):
        assert sum(exact(ride_mdp, choice).values(), Fraction(0)) == 1


def test_labels_are_the_properties_of_the_second_region(ride_mdp: MDP) -> None:
    properties = sorted(set().union(*RIDE_PROPERTIES.values()))
    assert sorted(ride_mdp.labels) == sorted(label_name(p) for p in properties)
    for prop in properties:
        members = ride_mdp.labels[f"is_{prop}"]
        for state, name in enumerate(RIDE_STATES):
            assert members[state] == (prop in RIDE_PROPERTIES[name.split("-")[1]]), (prop, name)


def test_every_state_is_reachable_from_the_start(ride_mdp: MDP) -> None:
    graph = sp.csr_array(
        (np.ones(ride_mdp.n_transitions), (ride_mdp.choice_state[ride_mdp.transition_choice],
                                             ride_mdp.transition_target)),
        shape=(ride_mdp.n_states, ride_mdp.n_states),
    )  # fmt: skip
    reached = breadth_first_order(graph, ride_mdp.initial_state, return_predecessors=False)
    assert len(reached) == 34


# Fig. 3 -----------------------------------------------------------------------------------


def fig3_reference(reference: Path) -> dict[tuple[str, str], dict[str, Fraction]]:
    """The matrix table of fig3-mdp.md: (state, action) -> {next state: probability}."""
    rows: dict[tuple[str, str], dict[str, Fraction]] = {}
    text = (reference / "fig3-mdp.md").read_text(encoding="utf-8")
    for line in text.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) == 6 and re.fullmatch(r"q\d", cells[0]):
            rows[(cells[0], cells[1])] = {
                f"q{k}": Fraction(value) for k, value in enumerate(cells[2:]) if value != "0"
            }
    assert len(rows) == 8
    return rows


def test_fig3_matches_the_reference_matrix(reference: Path) -> None:
    mdp = build_mdp(load_environment(str(MODELS / "fig3.yaml")))
    expected = fig3_reference(reference)
    assert mdp.state_names == ["q0", "q1", "q2", "q3"]
    got = {}
    for state in range(mdp.n_states):
        for choice in mdp.choices_of(state):
            got[(f"q{state}", mdp.action_of(choice))] = {
                f"q{t}": p for t, p in exact(mdp, choice).items()
            }
    assert got == expected
    assert mdp.initial_state == 0
    assert {name: np.flatnonzero(a).tolist() for name, a in mdp.labels.items()} == {
        "is_Init": [0],
        "is_R2": [2],
        "is_R3": [3],
    }


# the synthetic noise model ------------------------------------------------------------------


def test_synthetic_counts_are_seeded_and_complete() -> None:
    road_map = load_environment(str(MODELS / "ride.yaml"))
    assert isinstance(road_map, RoadMap)
    topology = road_map.with_trials({})
    first = synthetic_trials(topology, seed=5)
    assert first == synthetic_trials(topology, seed=5)
    assert first != synthetic_trials(topology, seed=6)
    validate_road_map(topology.with_trials(first))
    for pair, controllers in first.items():
        for controller, counts in controllers.items():
            assert sum(counts.values()) == 500
            intended = topology.intended_exit(pair, controller)
            # the intended exit gets the success share; no U-turn at intersections
            assert max(counts, key=lambda r: counts[r]) == intended
            if pair[1].startswith("I"):
                assert counts.get(pair[0], 0) == 0


def test_synthetic_success_rates_follow_the_noise_model() -> None:
    noise = NoiseModel(trials=100_000)
    road_map = synthetic_road_map(grid_road_map(3, 3), noise, seed=1)
    for pair, controllers in road_map.trials.items():
        for controller, counts in controllers.items():
            share = counts[road_map.intended_exit(pair, controller)] / noise.trials
            if controller == "FollowRoad":
                low, high = (
                    (1.0, 1.0) if len(road_map.adjacent(pair[1])) == 1 else noise.follow_road
                )
            else:
                low, high = noise.success[controller]
            assert low - 0.01 <= share <= high + 0.01, (pair, controller, share)


def test_grid_is_all_four_way_and_builds() -> None:
    road_map = synthetic_road_map(grid_road_map(3, 4))
    validate_road_map(road_map)
    intersections = [r for r in road_map.regions.values() if r.kind == "intersection"]
    assert len(intersections) == 12
    assert all(len(r.roads) == 4 for r in intersections)
    mdp = build_mdp(road_map)
    assert mdp.n_states == 8 * 12  # each of the 4 roads of each intersection: 2 pairs
    assert mdp.state_name(mdp.initial_state) == "W0-I0_0"
    assert mdp.labels["is_D"].sum() == 1


def _crossing(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Whether segments a-b and c-d (arrays of points) cross at a point inside both."""

    def turn(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.sign(
            (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
        )

    return (turn(a, b, c) * turn(a, b, d) < 0) & (turn(c, d, a) * turn(c, d, b) < 0)


def test_crossing_sees_a_cross_and_not_a_corner() -> None:
    o, x, y, xy = (np.array(p, dtype=float) for p in ((0, 0), (1, 0), (0, 1), (1, 1)))
    assert _crossing(o, xy, x, y) and not _crossing(o, x, o, y) and not _crossing(o, x, y, xy)


def test_city_roads_never_cross_and_join_one_part() -> None:
    points, pairs = city_layout(400, np.random.RandomState(7))
    assert len(points) == 400 and np.all(pairs[:, 0] < pairs[:, 1])
    i, j = np.triu_indices(len(pairs), 1)
    first, second = pairs[i], pairs[j]
    apart = ~np.any(first[:, :, None] == second[:, None, :], axis=(1, 2))
    ends = points[first[apart]], points[second[apart]]
    assert not np.any(_crossing(ends[0][:, 0], ends[0][:, 1], ends[1][:, 0], ends[1][:, 1]))
    degree = np.bincount(pairs.ravel())
    assert degree.max() <= 4
    graph = sp.coo_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(400, 400))
    reached = breadth_first_order(
        graph, int(pairs[0, 0]), directed=False, return_predecessors=False
    )
    assert len(reached) == len(np.unique(pairs)) > 350  # the largest part is nearly all


def test_city_intersections_list_their_roads_counter_clockwise() -> None:
    points, _ = city_layout(200, np.random.RandomState(3))
    road_map = city_road_map(200, seed=3)
    validate_road_map(synthetic_road_map(road_map))
    intersections = [r for r in road_map.regions.values() if r.kind == "intersection"]
    assert {len(r.roads) for r in intersections} == {3, 4}
    for region in intersections:
        here = int(region.name[1:])
        angles = []
        for road in region.roads:
            if road.startswith("R"):
                i, j = (int(end) for end in road[1:].split("_"))
                there = points[j if i == here else i]
                angles.append(np.arctan2(*(there - points[here])[::-1]))
        turns = np.diff(angles) % (2 * np.pi)
        assert turns.sum() < 2 * np.pi, region  # one turn round, counter-clockwise


def test_city_is_seeded_connected_and_reaches_the_goal() -> None:
    road_map = city_road_map(150, seed=11)
    assert road_map == city_road_map(150, seed=11)
    assert road_map != city_road_map(150, seed=12)
    mdp = build_mdp(synthetic_road_map(road_map))
    assert mdp.state_name(mdp.initial_state).startswith("Home-I")
    assert mdp.labels["is_D"].sum() == 1 and mdp.labels["is_U"].any()
    steps = mdp.matrix.tocoo()
    graph = sp.coo_array(
        (steps.data, (mdp.choice_state[steps.row], steps.col)), shape=(mdp.n_states,) * 2
    )
    reached = breadth_first_order(graph.tocsr(), mdp.initial_state, return_predecessors=False)
    assert len(reached) == mdp.n_states  # every pair of adjacent regions, from Home


def test_city_refuses_too_few_intersections() -> None:
    with pytest.raises(ValueError, match="at least three"):
        city_road_map(2)
