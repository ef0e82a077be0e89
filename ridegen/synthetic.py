"""Synthetic trial counts: a seeded, documented noise model standing in for the paper's simulator.

The paper estimated its probabilities from 500 simulated trials per (state, controller) and did
not publish the counts. This module makes counts of the same shape so that anyone can regenerate
them; they are synthetic, not the paper's.

The noise model, per state (x, y) and controller, in state-numbering order:

- Intersection controllers (GoRight, GoStraight, GoLeft): a success rate is drawn uniformly from
  the controller type's range (``NoiseModel.success``); the intended exit (the counter-clockwise
  rule) gets that share, the failures are spread evenly over the other exits of the
  intersection (never back into the entry road). Left turns are the least reliable, as in the
  paper's Fig. 5(b, c). A controller without an intended exit spreads evenly over the exits.
- FollowRoad on a road with two ends: the far intersection with a success rate drawn from
  ``NoiseModel.follow_road``, otherwise a U-turn back to the intersection it came from.
- FollowRoad on a dead end: always back to the only intersection.

The trials are then drawn multinomially. The generator is numpy's legacy ``RandomState``, whose
streams numpy keeps stable across versions (NEP 19), so one seed always gives the same counts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ridegen.environment import (
    FOLLOW_ROAD,
    GO_LEFT,
    GO_RIGHT,
    GO_STRAIGHT,
    INTERSECTION,
    ROAD,
    Pair,
    Region,
    RoadMap,
    check_topology,
)
from ridegen.regions import state_pairs

DEFAULT_SEED = 2010
TRIALS = 500


def _default_success() -> dict[str, tuple[float, float]]:
    return {GO_RIGHT: (0.85, 0.95), GO_STRAIGHT: (0.80, 0.90), GO_LEFT: (0.55, 0.70)}


@dataclass(frozen=True)
class NoiseModel:
    """Success-rate ranges per controller type; see the module docstring."""

    trials: int = TRIALS
    success: Mapping[str, tuple[float, float]] = field(default_factory=_default_success)
    follow_road: tuple[float, float] = (0.95, 0.99)

    def describe(self) -> list[str]:
        """The model in words, for the header of a generated environment file."""
        rates = [f"  {c}: [{low}, {high}]" for c, (low, high) in self.success.items()]
        low, high = self.follow_road
        return [
            f"{self.trials} trials per (state, controller), drawn multinomially.",
            "Intersection controllers: the intended exit (counter-clockwise rule) gets a",
            "success rate drawn uniformly per state from the controller's range,",
            *rates,
            "  and the failures are spread evenly over the other exits (no U-turn).",
            f"{FOLLOW_ROAD}: the road's far intersection with a rate drawn from [{low}, {high}],",
            "  else a U-turn; on a dead end always back to the intersection it came from.",
            "Generator: numpy.random.RandomState(seed), whose streams numpy keeps stable.",
        ]


def synthetic_trials(
    road_map: RoadMap, noise: NoiseModel | None = None, seed: int = DEFAULT_SEED
) -> dict[Pair, dict[str, dict[str, int]]]:
    """Trial counts for every state and available controller of a road map's topology."""
    noise = noise or NoiseModel()
    check_topology(road_map)
    rows: list[tuple[Pair, str, list[str], str | None]] = []
    low: list[float] = []
    high: list[float] = []
    for pair in state_pairs(road_map):
        previous, current = pair
        region = road_map.regions[current]
        exits = _exits(road_map, region, previous)
        for controller in road_map.controllers_of(current):
            intended = road_map.intended_exit(pair, controller)
            if region.kind == ROAD:
                rate = noise.follow_road if controller == FOLLOW_ROAD else (0.0, 1.0)
            else:
                rate = noise.success.get(controller, (0.0, 1.0))
            if intended not in exits:
                intended = None
            rows.append((pair, controller, exits, intended))
            low.append(rate[0])
            high.append(rate[1])
    state = np.random.RandomState(seed)
    success = state.uniform(np.asarray(low), np.asarray(high))
    width = max(len(exits) for _, _, exits, _ in rows)
    probabilities = np.zeros((len(rows), width))
    for k, (_, _, exits, intended) in enumerate(rows):
        if intended is None:
            probabilities[k, : len(exits)] = 1.0 / len(exits)
        elif len(exits) == 1:
            probabilities[k, 0] = 1.0
        else:
            probabilities[k, : len(exits)] = (1.0 - success[k]) / (len(exits) - 1)
            probabilities[k, exits.index(intended)] = success[k]
    counts = _multinomial(state, noise.trials, probabilities)
    trials: dict[Pair, dict[str, dict[str, int]]] = {}
    for k, (pair, controller, exits, _) in enumerate(rows):
        trials.setdefault(pair, {})[controller] = {
            region: int(counts[k, j]) for j, region in enumerate(exits)
        }
    return trials


def _exits(road_map: RoadMap, region: Region, previous: str) -> list[str]:
    """Where a controller in ``region`` can end, entered from ``previous``."""
    adjacent = list(road_map.adjacent(region.name))
    if region.kind == INTERSECTION:
        entry = adjacent.index(previous)
        others = adjacent[entry + 1 :] + adjacent[:entry]
        return others or [previous]
    far = [end for end in adjacent if end != previous]
    return [*far, previous]


def _multinomial(state: np.random.RandomState, n: int, p: np.ndarray) -> np.ndarray:
    """Multinomial draws for every row of p at once, as a chain of binomials."""
    counts = np.zeros(p.shape, dtype=np.int64)
    remaining = np.full(p.shape[0], n, dtype=np.int64)
    rest = p.sum(axis=1)
    for j in range(p.shape[1] - 1):
        share = np.divide(p[:, j], rest, out=np.zeros_like(rest), where=rest > 0)
        counts[:, j] = state.binomial(remaining, np.clip(share, 0.0, 1.0))
        remaining -= counts[:, j]
        rest = rest - p[:, j]
    counts[:, -1] = remaining
    return counts


def synthetic_road_map(
    road_map: RoadMap, noise: NoiseModel | None = None, seed: int = DEFAULT_SEED
) -> RoadMap:
    return road_map.with_trials(synthetic_trials(road_map, noise, seed))


def grid_road_map(
    rows: int, cols: int, *, unsafe: float = 0.1, seed: int = DEFAULT_SEED
) -> RoadMap:
    """A rows x cols grid of 4-way intersections, without trials (benchmarks, scaling tests).

    Intersection ``I{r}_{c}`` (row 0 north, column 0 west); road ``H{r}_{c}`` joins it to its
    east neighbour, ``V{r}_{c}`` to its south neighbour; the border has dead-end stubs ``N{c}``,
    ``S{c}``, ``W{r}``, ``E{r}`` so that every intersection is 4-way. Every region is Safe
    (``S``) except a seeded fraction ``unsafe`` of the inner roads (``U``); the stub
    ``E{rows-1}`` is the Destination (``S``, ``D``). The robot starts on ``W0`` heading into
    ``I0_0``.
    """
    if rows < 1 or cols < 1:
        raise ValueError("a grid needs at least one row and one column")
    state = np.random.RandomState(seed)

    def east(r: int, c: int) -> str:
        return f"H{r}_{c}" if c < cols - 1 else f"E{r}"

    def west(r: int, c: int) -> str:
        return f"H{r}_{c - 1}" if c > 0 else f"W{r}"

    def north(r: int, c: int) -> str:
        return f"V{r - 1}_{c}" if r > 0 else f"N{c}"

    def south(r: int, c: int) -> str:
        return f"V{r}_{c}" if r < rows - 1 else f"S{c}"

    inner = [f"H{r}_{c}" for r in range(rows) for c in range(cols - 1)]
    inner += [f"V{r}_{c}" for r in range(rows - 1) for c in range(cols)]
    stubs = [f"N{c}" for c in range(cols)] + [f"S{c}" for c in range(cols)]
    stubs += [f"W{r}" for r in range(rows)] + [f"E{r}" for r in range(rows)]
    unsafe_roads = set(np.asarray(inner)[state.random_sample(len(inner)) < unsafe].tolist())
    regions: dict[str, Region] = {}
    for road in inner + stubs:
        props = ("U",) if road in unsafe_roads else ("S",)
        regions[road] = Region(road, ROAD, props)
    regions[f"E{rows - 1}"] = Region(f"E{rows - 1}", ROAD, ("S", "D"))
    for r in range(rows):
        for c in range(cols):
            name = f"I{r}_{c}"
            # counter-clockwise: east, north, west, south
            roads = (east(r, c), north(r, c), west(r, c), south(r, c))
            regions[name] = Region(name, INTERSECTION, ("S",), roads, arity=4)
    return RoadMap(regions=regions, start=("W0", "I0_0"))


def city_layout(intersections: int, state: np.random.RandomState) -> tuple[np.ndarray, np.ndarray]:
    """The plan of :func:`city_road_map`: intersection positions (n x 2) and its roads between
    intersections as index pairs (i < j), those of the largest connected part only.

    The points are uniform in the unit square; the roads are edges of their Delaunay
    triangulation taken shortest first while both ends have fewer than 4 (so no two cross).
    """
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import Delaunay

    if intersections < 3:
        raise ValueError("a city needs at least three intersections")
    points = state.random_sample((intersections, 2))
    triangles = Delaunay(points).simplices
    edges = np.sort(
        np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [0, 2]]])
    )
    edges = np.unique(edges, axis=0)
    lengths = np.hypot(*(points[edges[:, 0]] - points[edges[:, 1]]).T)
    degree = np.zeros(intersections, dtype=np.int64)
    kept = []
    for i, j in edges[np.argsort(lengths, kind="stable")].tolist():
        if degree[i] < 4 and degree[j] < 4:
            kept.append((i, j))
            degree[i] += 1
            degree[j] += 1
    pairs = np.asarray(kept, dtype=np.int64)
    graph = coo_array(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(intersections, intersections)
    )
    _, component = connected_components(graph, directed=False)
    inside = component == np.bincount(component).argmax()
    return points, pairs[inside[pairs[:, 0]]]


def city_road_map(intersections: int, *, unsafe: float = 0.1, seed: int = DEFAULT_SEED) -> RoadMap:
    """A random city of at most ``intersections`` 3- and 4-way intersections, without trials.

    An irregular planar road network beside :func:`grid_road_map`'s regular one, laid out by
    :func:`city_layout`. Intersection ``I{i}``; road ``R{i}_{j}`` joins ``I{i}`` and ``I{j}``;
    an intersection left with fewer than 3 roads gets dead-end stubs ``X{i}_{k}`` into its
    widest angular gaps. The robot starts on the stub ``Home`` into the intersection nearest
    the south-west corner; the stub ``Goal`` (``S``, ``D``) leaves the one nearest the
    north-east corner (each the nearest with fewer than 4 roads). Roads between intersections
    are Unsafe (``U``) with probability ``unsafe``, every other region Safe (``S``). Each
    intersection lists its roads counter-clockwise by their direction.
    """
    state = np.random.RandomState(seed)
    points, pairs = city_layout(intersections, state)
    nodes = np.unique(pairs)
    roads: dict[int, list[tuple[float, str]]] = {int(i): [] for i in nodes}
    regions: dict[str, Region] = {}
    hazard = state.random_sample(len(pairs)) < unsafe
    for (i, j), is_unsafe in zip(pairs.tolist(), hazard.tolist(), strict=True):
        name = f"R{i}_{j}"
        regions[name] = Region(name, ROAD, ("U",) if is_unsafe else ("S",))
        dx, dy = points[j] - points[i]
        roads[i].append((float(np.arctan2(dy, dx)), name))
        roads[j].append((float(np.arctan2(-dy, -dx)), name))

    def nearest(x: float, y: float) -> int:
        free = [i for i in roads if len(roads[i]) < 4]
        if not free:
            raise ValueError("every intersection of this city has 4 roads: try another seed")
        return min(free, key=lambda i: float(np.hypot(points[i, 0] - x, points[i, 1] - y)))

    def add_stub(i: int, name: str, properties: tuple[str, ...]) -> None:
        angles = sorted(angle for angle, _ in roads[i])
        gaps = np.diff([*angles, angles[0] + 2 * np.pi])
        widest = int(np.argmax(gaps))
        direction = float(np.angle(np.exp(1j * (angles[widest] + gaps[widest] / 2))))
        roads[i].append((direction, name))
        regions[name] = Region(name, ROAD, properties)

    home = nearest(0.0, 0.0)
    add_stub(home, "Home", ("S",))
    add_stub(nearest(1.0, 1.0), "Goal", ("S", "D"))
    for i in nodes.tolist():
        for k in range(3 - len(roads[i])):
            add_stub(i, f"X{i}_{k}", ("S",))
    for i in nodes.tolist():
        listed = tuple(name for _, name in sorted(roads[i]))
        regions[f"I{i}"] = Region(f"I{i}", INTERSECTION, ("S",), listed, arity=len(listed))
    return RoadMap(regions=regions, start=("Home", f"I{home}"))
