"""The environment file: a partitioned environment with trial counts, or a generic MDP.

Two forms share one YAML file format (see docs/environment.md):

- a *road map* (the paper's Sec. II and IV): regions that are roads or intersections, each
  intersection's roads in counter-clockwise order, the controllers available in each region,
  the start (region and heading), and for every state (previous region, current region) and
  controller the number of trials that ended in each next region;
- a *generic* MDP for models that are not road maps (the paper's Fig. 3): named states with
  properties and actions, each action giving counts or exact probabilities per next state.

The YAML is composed here from libyaml's (or PyYAML's) event stream and the node tree walked,
so that every error names its line and column (PyYAML's constructor loses positions and
silently accepts duplicate keys; its composer is slow on big files). Loading checks the shape
of the file; :func:`validate_road_map` checks what the parts say about each other, and also
serves environments built in code (``ridegen.synthetic``). Positions are not kept after
loading: a later error composes the source again to find its place (:meth:`RoadMap.error`).
"""

from __future__ import annotations

import contextlib
import gc
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from fractions import Fraction
from functools import cached_property
from typing import Any, TypeAlias

import numpy as np
import yaml

from ridegen.arrays import unique
from ridegen.errors import RidegenError, SourceText
from ridegen.files import read_source
from ridegen.numbers import abridged, outside_doubles, unreadable
from ridegen.scan import (
    Counts,
    RegionLine,
    ScannedTrials,
    TrialTable,
    locate_written,
    scan_trials,
)

IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")

# Keywords of the PRISM language (PRISM 3.3 to 4.10, including the POMDP, PTA, interval and
# game extensions) and Storm's additions (its model types ctmdp and ma, and the functions and
# operators its parser reserves): none of them may name an action.
_KEYWORD_TEXT = """
    A bool clock const ctmc ctmdp C double dtmc E endinit endinvariant endmodule endobservables
    endplayer endrewards endsystem false formula filter func F global G idtmc imdp init
    invariant ipomdp I int label lts ma max mdp min module X nondeterministic observable
    observables of Pmax Pmin P player pomdp popta probabilistic prob pta rate rewards Rmax Rmin
    R S smg stochastic system true U W
    atLeastOneOf atMostOneOf ceil exactlyOneOf floor
"""
PRISM_KEYWORDS = frozenset(_KEYWORD_TEXT.split())
STORM_ONLY_KEYWORDS = frozenset(
    {"ctmdp", "ma", "atLeastOneOf", "atMostOneOf", "ceil", "exactlyOneOf", "floor"}
)

ROAD = "road"
INTERSECTION = "intersection"
FOLLOW_ROAD = "FollowRoad"
GO_RIGHT, GO_STRAIGHT, GO_LEFT = "GoRight", "GoStraight", "GoLeft"

# Default controllers by kind: the paper's Sec. IV-B.
DEFAULT_CONTROLLERS: dict[str, tuple[str, ...]] = {
    ROAD: (FOLLOW_ROAD,),
    "4-way": (GO_RIGHT, GO_STRAIGHT, GO_LEFT),
    "3-way": (GO_RIGHT, GO_LEFT),
}

# Entering an intersection from road r, the other roads in counter-clockwise order after r
# are the right, (straight,) left exits (ride-topology.md).
TURNS: dict[int, dict[str, int]] = {
    4: {GO_RIGHT: 1, GO_STRAIGHT: 2, GO_LEFT: 3},
    3: {GO_RIGHT: 1, GO_LEFT: 2},
}

MAX_COUNT = 10**15  # beyond this, counts would lose precision as floats

_WAY = re.compile(r"([1-9][0-9]*)-way")
_PRISM_MODEL = re.compile(r"^[ \t]*(?:mdp|dtmc|ctmc|nondeterministic|module[ \t]+\w+)[ \t]*$", re.M)
_COUNT = re.compile(r"[0-9]+")
_NEGATIVE = re.compile(r"-[0-9]+")
_PROBABILITY = re.compile(r"(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?|[0-9]+/[0-9]+")

Pair: TypeAlias = tuple[str, str]
Key: TypeAlias = tuple[str | int, ...]


def pair_name(pair: Pair) -> str:
    """The paper's name of a state: ``R1-I2`` is in I2, having come from R1."""
    return f"{pair[0]}-{pair[1]}"


def is_identifier(name: str) -> bool:
    return IDENTIFIER.fullmatch(name) is not None


def way_kind(arity: int) -> str:
    return f"{arity}-way"


@dataclass
class Region:
    """A road or an intersection; an intersection lists its roads counter-clockwise."""

    name: str
    kind: str
    properties: tuple[str, ...] = ()
    roads: tuple[str, ...] = ()
    controllers: tuple[str, ...] | None = None
    arity: int | None = None  # asserted by a kind such as 3-way; None for plain intersection


@dataclass
class RoadMap:
    """A partitioned environment of roads and intersections with its trial counts.

    ``trials[(prev, curr)][controller][next] = count``: nested dicts, or the
    :class:`~ridegen.scan.TrialTable` that the fast path reads (:attr:`trial_table` is the
    table either way). A road map read from a file keeps its ``source``, so that later checks
    can point at the text (see :meth:`error`); one built in code has none.
    """

    regions: dict[str, Region]
    start: Pair
    trials: Counts = field(default_factory=dict)
    controllers: dict[str, tuple[str, ...]] = field(default_factory=dict)
    source: SourceText | None = field(default=None, compare=False, repr=False)

    @cached_property
    def trial_table(self) -> TrialTable:
        """The trials in columns, for the checks and the MDP."""
        if isinstance(self.trials, TrialTable):
            return self.trials
        return TrialTable.from_counts(self.trials)

    # topology -------------------------------------------------------------------------

    @cached_property
    def _adjacency(self) -> dict[str, tuple[str, ...]]:
        joined: dict[str, list[str]] = {name: [] for name in self.regions}
        for region in self.regions.values():
            if region.kind == INTERSECTION:
                joined[region.name] = list(region.roads)
                for road in region.roads:
                    if road in joined and self.regions[road].kind == ROAD:
                        joined[road].append(region.name)
        return {name: tuple(regions) for name, regions in joined.items()}

    def adjacent(self, name: str) -> tuple[str, ...]:
        """An intersection's roads counter-clockwise; a road's intersections in file order."""
        return self._adjacency[name]

    @cached_property
    def state_index(self) -> StateIndex:
        """The states (:func:`all_pairs`) as numbers of regions in file order; the topology
        must have passed :func:`check_topology`."""
        number = {name: k for k, name in enumerate(self.regions)}
        previous: list[int] = []
        current: list[int] = []
        for name, k in number.items():
            joined = self.adjacent(name)
            previous.extend([k] * len(joined))
            current.extend(map(number.__getitem__, joined))
        return StateIndex(
            np.asarray(previous, dtype=np.int64), np.asarray(current, dtype=np.int64), number
        )

    def controller_ranks(self, controllers: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """Per region (file order) and controller name: the name's place among the region's
        controllers, or -1 where it is not available; and how many each region has."""
        kits: dict[tuple[str, ...], int] = {}
        kit = np.fromiter(
            (kits.setdefault(self.controllers_of(name), len(kits)) for name in self.regions),
            dtype=np.int64,
            count=len(self.regions),
        )
        ranks = np.full((len(kits), len(controllers)), -1, dtype=np.int64)
        for names, k in kits.items():
            for j, controller in enumerate(controllers):
                if controller in names:
                    ranks[k, j] = names.index(controller)
        sizes = np.asarray([len(names) for names in kits], dtype=np.int64)
        return ranks[kit], sizes[kit]

    def controllers_of(self, name: str) -> tuple[str, ...]:
        """The controllers available in a region: its own list, its kind's, or the default."""
        region = self.regions[name]
        if region.controllers is not None:
            return region.controllers
        kind = ROAD if region.kind == ROAD else way_kind(len(region.roads))
        if kind in self.controllers:
            return self.controllers[kind]
        return DEFAULT_CONTROLLERS.get(kind, ())

    def intended_exit(self, pair: Pair, controller: str) -> str | None:
        """The road a GoRight/GoStraight/GoLeft is designed to reach, by the CCW rule.

        For FollowRoad in a road, the far end (or, at a dead end, the intersection it came
        from). None where the rule says nothing (other controllers or arities).
        """
        previous, current = pair
        region = self.regions[current]
        if region.kind == ROAD:
            if controller != FOLLOW_ROAD:
                return None
            ends = self.adjacent(current)
            others = [end for end in ends if end != previous]
            return others[0] if others else previous
        turn = TURNS.get(len(region.roads), {}).get(controller)
        if turn is None or previous not in region.roads:
            return None
        entry = region.roads.index(previous)
        return region.roads[(entry + turn) % len(region.roads)]

    def properties(self) -> list[str]:
        """All properties, in order of first appearance."""
        seen: dict[str, None] = {}
        for region in self.regions.values():
            seen.update(dict.fromkeys(region.properties))
        return list(seen)

    def with_trials(self, trials: Counts) -> RoadMap:
        return replace(self, trials=trials)

    # errors ---------------------------------------------------------------------------

    def error(self, message: str, key: Key | None = None, hint: str | None = None) -> RidegenError:
        """A user error at the part of the file that ``key`` names, e.g. ``("region", "R1")``.

        Positions are not kept while loading (big files would keep millions of nodes alive):
        on this rare path the source is composed again and the key looked up by its path.
        """
        if self.source is None:
            return RidegenError(message, hint=hint)
        if key is None:
            return self.source.error(message, hint=hint)
        written = locate_written(self.source.text, key)
        if written is not None:
            return self.source.error(message, *written, hint)
        node = _locate(self.source, key)
        if node is None:
            return self.source.error(message, hint=hint)
        return self.source.error(message, node.line, node.column, hint)


class StateIndex:
    """A road map's states as pairs of region numbers, in the documented order, and the
    state of any pair of numbers."""

    def __init__(self, previous: np.ndarray, current: np.ndarray, number: dict[str, int]) -> None:
        self.previous = previous
        self.current = current
        self.number = number
        self.width = max(len(number), 1)
        keys = previous * self.width + current
        self._order = np.argsort(keys, kind="stable")
        self._sorted = keys[self._order]

    def __len__(self) -> int:
        return len(self.previous)

    def numbers(self, names: Iterable[str]) -> np.ndarray:
        """The regions' numbers, -1 for names that are not regions."""
        get = self.number.get
        return np.asarray([get(name, -1) for name in names], dtype=np.int64)

    def find(self, previous: np.ndarray, current: np.ndarray) -> np.ndarray:
        """The state of each pair (previous[i], current[i]) of region numbers, -1 if none."""
        keys = previous.astype(np.int64) * self.width + current
        if not len(self._sorted):
            return np.full(len(keys), -1, dtype=np.int64)
        at = np.minimum(np.searchsorted(self._sorted, keys), len(self._sorted) - 1)
        hit = (self._sorted[at] == keys) & (previous >= 0) & (current >= 0)
        return np.where(hit, self._order[at], -1)


@dataclass
class GenericState:
    """A state of a generic MDP: its properties and, per action, the next-state distribution."""

    name: str
    properties: tuple[str, ...] = ()
    actions: dict[str, dict[str, Fraction]] = field(default_factory=dict)


@dataclass
class GenericModel:
    """An MDP given state by state (the paper's Fig. 3); states keep their file order."""

    states: dict[str, GenericState]
    initial: str

    def properties(self) -> list[str]:
        seen: dict[str, None] = {}
        for state in self.states.values():
            seen.update(dict.fromkeys(state.properties))
        return list(seen)


Environment: TypeAlias = RoadMap | GenericModel


# loading ------------------------------------------------------------------------------


def load_environment(path: str) -> Environment:
    """Read and check an environment file ('-' is standard input)."""
    return parse_environment(read_source(path, "environment file"))


def parse_environment(source: SourceText) -> Environment:
    with _collector_paused():
        return _parse(_with_line_feeds(source))


def _with_line_feeds(source: SourceText) -> SourceText:
    """The text with its CR LF line breaks as LF (a file saved on Windows).

    YAML reads CR LF as one line break and normalises it in every value, so the text means the
    same and each error keeps its line and column; the written form's scanner knows LF alone
    (a 10^6-state file in CR LF went whole through YAML: a minute and 7 GB).
    """
    if "\r\n" not in source.text:
        return source
    return SourceText(source.text.replace("\r\n", "\n"), source.name)


@contextlib.contextmanager
def _collector_paused() -> Iterator[None]:
    """Pause the cyclic garbage collector: a big file makes millions of nodes that it would
    traverse again and again (most of the load time) while freeing nothing."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _parse(source: SourceText) -> Environment:
    return _parse_with(source, scan_trials(source.text))


def _parse_with(source: SourceText, scanned: ScannedTrials | None) -> Environment:
    """Read and check the file, its trials ``scanned`` from the text where they could be.

    Whatever goes wrong in reading the scanned form, the YAML path reads the file again: it is
    the definition, and finds the error and its position. Checks after reading
    (:func:`validate_road_map`) locate their errors themselves, so they run once.
    """
    environment = None
    if scanned is not None:
        with contextlib.suppress(RidegenError):
            environment = _read(source, scanned)
    if environment is None:
        environment = _read(source, None)
    if isinstance(environment, RoadMap):
        validate_road_map(environment)
    return environment


def _read(source: SourceText, scanned: ScannedTrials | None) -> Environment:
    """The file's shape; with ``scanned``, only the text before its trials goes through YAML,
    and of that not the regions where :func:`scan_regions` reads them."""
    reader = _Reader(source)
    regions: dict[str, Region] | None = None
    if scanned is None:
        root = reader.compose()
    else:
        head = source.text[: scanned.start]
        if scanned.regions is not None:
            regions = written_regions(scanned.regions.regions)
            if regions is not None:
                head = scanned.regions.blanked(head)
        root = _Reader(SourceText(head, source.name)).compose()
    keys = reader.mapping(root, "the environment file")
    if scanned is not None and ("trials" in keys or "regions" not in keys or "states" in keys):
        raise RidegenError("not a road map with one trials section")
    if "regions" in keys and "states" in keys:
        raise reader.error(
            "an environment has either 'regions' (a road map) or 'states' (a generic MDP), "
            "not both",
            keys["states"][0],
        )
    if "regions" in keys:
        trials = scanned.trials if scanned is not None else None
        return reader.road_map(root, trials, regions)
    if "states" in keys:
        return reader.generic(root)
    raise reader.error(
        "the environment file has neither 'regions' (a road map) nor 'states' (a generic MDP)",
        root,
        hint="see docs/environment.md for both forms",
    )


REGION_KEYS = ("kind", "properties", "roads", "controllers")


def written_regions(lines: list[RegionLine]) -> dict[str, Region] | None:
    """The regions of :func:`scan_regions`'s lines, or None unless the YAML path reads each
    line without an error (which it then reports, with its position): the same checks as
    :meth:`_Reader.region`, as tests compare."""
    regions: dict[str, Region] = {}
    for name, entries in lines:
        fields: dict[str, str | list[str]] = {}
        for key, scalar, items in entries:
            if key in fields or key not in REGION_KEYS:
                return None
            fields[key] = scalar if items is None else items
        kind, properties = fields.get("kind"), fields.get("properties", [])
        roads, controllers = fields.get("roads"), fields.get("controllers")
        if name in regions or not isinstance(kind, str) or isinstance(properties, str):
            return None
        way = _WAY.fullmatch(kind)
        if kind not in (ROAD, INTERSECTION) and way is None:
            return None
        if (kind == ROAD) != (roads is None) or isinstance(roads, str):
            return None
        if isinstance(controllers, str) or not PRISM_KEYWORDS.isdisjoint(controllers or ()):
            return None
        if any(
            len(set(names)) != len(names) for names in (properties, roads or (), controllers or ())
        ):
            return None
        regions[name] = Region(
            name,
            ROAD if kind == ROAD else INTERSECTION,
            tuple(properties),
            tuple(roads or ()),
            tuple(controllers) if controllers is not None else None,
            int(way.group(1)) if way is not None else None,
        )
    return regions


class _Node:
    """A YAML node: a scalar (its text), a map (key/value node pairs) or a seq (nodes).

    It keeps libyaml's 0-based start position and shows 1-based ``line``/``column``, so a node
    is itself a position for :meth:`SourceText.error`. Plain ints rather than libyaml's mark
    objects, and equal scalar texts shared: a 10^6-state environment has 10^7 nodes.
    """

    __slots__ = ("column0", "kind", "line0", "plain", "value")

    def __init__(self, kind: str, value: Any, mark: Any, plain: bool) -> None:
        self.kind = kind
        self.value = value
        self.line0 = mark.line
        self.column0 = mark.column
        self.plain = plain

    @property
    def line(self) -> int:
        return int(self.line0) + 1

    @property
    def column(self) -> int:
        return int(self.column0) + 1


_Entries: TypeAlias = dict[str, tuple[_Node, _Node]]


def _compose(source: SourceText) -> _Node | None:
    """The node tree of a single-document YAML text, built from libyaml's event stream.

    PyYAML's own composer resolves every scalar's tag in Python, which makes big environment
    files slow; positions and the scalar's style (plain or quoted) are all that is needed here.
    """
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)(source.text)
    scalar, alias = yaml.ScalarEvent, yaml.AliasEvent
    starts = {yaml.MappingStartEvent: "map", yaml.SequenceStartEvent: "seq"}
    ends = (yaml.MappingEndEvent, yaml.SequenceEndEvent)
    stack: list[_Node] = []
    anchors: dict[str, _Node] = {}
    texts: dict[str, str] = {}
    root: _Node | None = None
    documents = 0
    get_event = loader.get_event
    try:
        while (event := get_event()) is not None:
            cls = event.__class__
            if cls is scalar:
                text = event.value
                text = texts.setdefault(text, text)
                plain = not event.style and event.tag is None  # !!str 5 is text, as "5" is
                node = _Node("scalar", text, event.start_mark, plain)
                if event.anchor is not None:
                    anchors[event.anchor] = node
            elif cls in starts:
                node = _Node(starts[cls], [], event.start_mark, False)
                if event.anchor is not None:
                    anchors[event.anchor] = node
                stack.append(node)
                continue
            elif cls in ends:
                node = stack.pop()
                if node.kind == "map":
                    items = node.value
                    node.value = list(zip(items[0::2], items[1::2], strict=True))
            elif cls is alias:
                if event.anchor not in anchors:
                    mark = event.start_mark
                    raise source.error(
                        f"YAML syntax error: unknown alias '*{event.anchor}'",
                        mark.line + 1,
                        mark.column + 1,
                    )
                node = anchors[event.anchor]
            else:
                if cls is yaml.DocumentStartEvent:
                    documents += 1
                    if documents > 1:
                        mark = event.start_mark
                        raise source.error(
                            "YAML syntax error: more than one document (a second '---')",
                            mark.line + 1,
                            mark.column + 1,
                            hint="an environment file holds one document",
                        )
                continue
            if stack:
                stack[-1].value.append(node)
            else:
                root = node
    finally:
        loader.dispose()
    return root


def _locate(source: SourceText, key: Key) -> _Node | None:
    """The node a validation key names, found by composing the source again."""
    try:
        with _collector_paused():
            root = _compose(source)
    except (yaml.YAMLError, RidegenError):
        return None

    def child(node: _Node | None, name: str, key_node: bool = False) -> _Node | None:
        if node is None or node.kind != "map":
            return None
        for k, v in node.value:
            if k.kind == "scalar" and k.value == name:
                return k if key_node else v
        return None

    what, *rest = key
    names = [str(part) for part in rest]
    regions = child(root, "regions")
    trials = child(root, "trials")
    if what == "region":
        return child(regions, names[0], key_node=True)
    if what in ("kind", "roads", "controllers"):
        return child(child(regions, names[0]), what)
    if what == "road":
        roads = child(child(regions, names[0]), "roads")
        index = int(rest[1])
        if roads is None or roads.kind != "seq" or index >= len(roads.value):
            return roads
        return roads.value[index]
    if what == "kind-controllers":
        return child(child(root, "controllers"), names[0], key_node=True)
    if what == "start":
        return child(root, "start")
    if what in ("start-region", "start-heading"):
        return child(child(root, "start"), what.removeprefix("start-"))
    if what == "trials":
        return child(root, "trials", key_node=True)
    if what == "state":
        return child(trials, pair_name((names[0], names[1])), key_node=True)
    state = child(trials, pair_name((names[0], names[1]))) if len(names) >= 2 else None
    if what == "choice":
        return child(state, names[2], key_node=True)
    if what in ("outcome", "count"):
        return child(child(state, names[2]), names[3], key_node=what == "outcome")
    return None


class _Reader:
    """Walks the YAML node tree, checking the shape of every part as it goes."""

    def __init__(self, source: SourceText) -> None:
        self.source = source

    # generic node helpers --------------------------------------------------------------

    def error(self, message: str, node: _Node | None, hint: str | None = None) -> RidegenError:
        if node is None:
            return self.source.error(message, hint=hint)
        return self.source.error(message, node.line, node.column, hint)

    def compose(self) -> _Node:
        try:
            root = _compose(self.source)
        except yaml.MarkedYAMLError as e:
            mark = e.problem_mark or e.context_mark
            if (
                mark is e.problem_mark
                and e.context_mark is not None
                and self.source.line_text(mark.line + 1) is None
            ):  # found only at the end of the file: show where the construct began
                mark = e.context_mark
            problem = e.problem or e.context or "malformed YAML"
            if e.context and e.context_mark is not None and mark is e.problem_mark:
                cm = e.context_mark
                problem += f" ({e.context} at line {cm.line + 1}, column {cm.column + 1})"
            elif e.context and e.problem and mark is e.context_mark:
                problem += f" by the end of the file ({e.context} here)"
            line = mark.line + 1 if mark is not None else None
            column = mark.column + 1 if mark is not None else None
            text = self.source.line_text(line) or ""
            hint = None
            if column is not None and text[column - 1 : column] == "\t":
                hint = "YAML does not allow tabs for indentation; indent with spaces"
            elif (
                e.context == "while scanning a simple key"
                and e.context_mark is not None
                and mark.line == e.context_mark.line
                and mark.column - e.context_mark.column > 1024
            ):
                hint = "YAML keys are at most 1024 characters long; shorten the name"
            elif _PRISM_MODEL.search(self.source.text):
                hint = (
                    "this looks like a PRISM model: export and spec read an environment file "
                    "(YAML, see docs/environment.md); ridegen check reads models"
                )
            raise self.source.error(f"YAML syntax error: {problem}", line, column, hint) from None
        except yaml.reader.ReaderError as e:
            line, column = self.source.position_of(e.position)
            raise self.source.error(f"YAML syntax error: {e.reason}", line, column) from None
        except yaml.YAMLError as e:
            raise self.source.error(f"YAML syntax error: {e}") from None
        if root is None or (root.kind == "scalar" and root.plain and root.value == ""):
            raise self.source.error(
                "the environment file is empty", hint="see docs/environment.md for its form"
            )
        return root

    def mapping(self, node: _Node, what: str, allowed: Iterable[str] | None = None) -> _Entries:
        """A mapping's entries by key text; duplicate and (if given) unknown keys refused."""
        if node.kind != "map":
            raise self.error(
                f"{what} must be a mapping (key: value lines), found {_shape(node)}", node
            )
        entries: _Entries = {}
        allowed_keys = list(allowed) if allowed is not None else None
        for key_node, value_node in node.value:
            if key_node.kind != "scalar":
                raise self.error(
                    f"a key in {what} must be a plain name, found {_shape(key_node)}", key_node
                )
            key = key_node.value
            if key in entries:
                first = entries[key][0]
                raise self.error(
                    f"duplicate key '{key}' in {what} (first given at line {first.line}, "
                    f"column {first.column})",
                    key_node,
                )
            if allowed_keys is not None and key not in allowed_keys:
                raise self.error(
                    f"unknown key '{key}' in {what}; expected one of: {', '.join(allowed_keys)}",
                    key_node,
                )
            entries[key] = (key_node, value_node)
        return entries

    def sequence(self, node: _Node, what: str) -> list[_Node]:
        if node.kind != "seq":
            raise self.error(f"{what} must be a list such as [a, b], found {_shape(node)}", node)
        return list(node.value)

    def scalar(self, node: _Node, what: str) -> str:
        if node.kind != "scalar":
            raise self.error(f"{what} must be a single value, found {_shape(node)}", node)
        return node.value

    def name(self, node: _Node, what: str, *, action: bool = False) -> str:
        """A name that must be a PRISM identifier (and, for an action, no PRISM keyword)."""
        text = self.scalar(node, what)
        if not is_identifier(text):
            raise self.error(
                f"{what} '{text}' is not a valid name; expected letters, digits and '_', "
                "not starting with a digit",
                node,
                hint="names become PRISM identifiers, so [A-Za-z_][A-Za-z0-9_]* only",
            )
        if action and text in PRISM_KEYWORDS:
            raise self.error(
                f"{what} '{text}' is a {'Storm' if text in STORM_ONLY_KEYWORDS else 'PRISM'} "
                "keyword and cannot be an action label",
                node,
                hint="choose another name (PRISM reserves e.g. A C E F G I P R S U W X)",
            )
        return text

    def names(self, node: _Node, what: str, item: str, *, action: bool = False) -> list[str]:
        result: list[str] = []
        for element in self.sequence(node, what):
            name = self.name(element, item, action=action)
            if name in result:
                raise self.error(f"{item} '{name}' is listed twice in {what}", element)
            result.append(name)
        return result

    def bad_count(self, node: _Node, what: str, outcome: str = "") -> RidegenError:
        text = self.scalar(node, what)
        region, colon, count = outcome.partition(":")
        if colon and not text and _COUNT.fullmatch(count.strip()):
            return self.error(
                f"{what} is missing: YAML read '{outcome}' as one name",
                node,
                hint=f"a colon needs a space after it: {region}: {count.strip()}",
            )
        if _COUNT.fullmatch(text):
            return self.error(
                f"{what} is the text '{text}' (quoted or tagged), not a number; "
                f"write it plain: {text}",
                node,
            )
        if _NEGATIVE.fullmatch(text) and int(text) != 0:
            return self.error(f"{what} is negative ({text}); counts are trials, 0 or more", node)
        return self.error(
            f"{what} must be a whole number of trials (0, 1, 2, ...), found '{text}'", node
        )

    # road map --------------------------------------------------------------------------

    def road_map(
        self,
        root: _Node,
        scanned: TrialTable | None = None,
        scanned_regions: dict[str, Region] | None = None,
    ) -> RoadMap:
        """The road map; its trials and regions from the node tree, or already ``scanned``
        from the text."""
        top = self.mapping(root, "a road map", ("regions", "controllers", "start", "trials"))
        for required in ("start", "trials"):
            if required not in top and not (required == "trials" and scanned is not None):
                raise self.error(
                    f"the road map has no '{required}' section",
                    root,
                    hint="a road map has regions, start and trials (controllers is optional)",
                )
        regions = scanned_regions or self.regions(top["regions"][1])
        controllers = self.kind_controllers(top["controllers"][1]) if "controllers" in top else {}
        start = self.start(top["start"][1])
        trials: Counts
        if scanned is None:
            trials = self.trials(top["trials"][1], regions)
        elif any(
            scanned.names[k] not in regions
            for k in unique(np.concatenate((scanned.previous, scanned.current)))
        ):
            raise RidegenError("a state names an unknown region")  # the YAML path says where
        else:
            trials = scanned
        return RoadMap(
            regions=regions,
            start=start,
            trials=trials,
            controllers=controllers,
            source=self.source,
        )

    def regions(self, node: _Node) -> dict[str, Region]:
        regions: dict[str, Region] = {}
        for key_node, value_node in self.mapping(node, "regions").values():
            name = self.name(key_node, "region name")
            regions[name] = self.region(name, value_node)
        if not regions:
            raise self.error("the road map has no regions", node)
        return regions

    def region(self, name: str, node: _Node) -> Region:
        what = f"region {name}"
        entries = self.mapping(node, what, ("kind", "properties", "roads", "controllers"))
        if "kind" not in entries:
            raise self.error(
                f"{what} has no kind; expected kind: road, intersection, 3-way or 4-way", node
            )
        kind_node = entries["kind"][1]
        kind_text = self.scalar(kind_node, f"the kind of {what}")
        way = _WAY.fullmatch(kind_text)
        if kind_text not in (ROAD, INTERSECTION) and way is None:
            raise self.error(
                f"unknown kind '{kind_text}' for {what}; expected road, intersection, "
                "3-way or 4-way (or N-way)",
                kind_node,
            )
        properties: tuple[str, ...] = ()
        if "properties" in entries:
            properties = tuple(
                self.names(entries["properties"][1], f"the properties of {what}", "property")
            )
        controllers = None
        if "controllers" in entries:
            node_c = entries["controllers"][1]
            controllers = tuple(
                self.names(node_c, f"the controllers of {what}", "controller", action=True)
            )
        if kind_text == ROAD:
            if "roads" in entries:
                raise self.error(
                    f"{what} is a road and cannot list roads; intersections list their roads",
                    entries["roads"][0],
                )
            return Region(name, ROAD, properties, (), controllers)
        if "roads" not in entries:
            raise self.error(
                f"intersection {name} has no roads; expected roads: [...] in counter-clockwise "
                "order",
                node,
            )
        roads_node = entries["roads"][1]
        roads: list[str] = []
        for element in self.sequence(roads_node, f"the roads of {name}"):
            road = self.name(element, "road name")
            if road in roads:
                raise self.error(f"intersection {name} lists road {road} twice", element)
            roads.append(road)
        arity = int(way.group(1)) if way is not None else None
        return Region(name, INTERSECTION, properties, tuple(roads), controllers, arity)

    def kind_controllers(self, node: _Node) -> dict[str, tuple[str, ...]]:
        result: dict[str, tuple[str, ...]] = {}
        for kind, (key_node, value_node) in self.mapping(node, "controllers").items():
            if kind != ROAD and _WAY.fullmatch(kind) is None:
                raise self.error(
                    f"unknown kind '{kind}' in controllers; expected road, 3-way, 4-way (or N-way)",
                    key_node,
                )
            names = self.names(value_node, f"the controllers of {kind}", "controller", action=True)
            if not names:
                raise self.error(f"the controllers of {kind} are empty", value_node)
            result[kind] = tuple(names)
        return result

    def start(self, node: _Node) -> Pair:
        entries = self.mapping(node, "start", ("region", "heading"))
        for required in ("region", "heading"):
            if required not in entries:
                raise self.error(
                    f"start has no '{required}'; expected start: {{region: R1, heading: I2}}", node
                )
        region_node = entries["region"][1]
        heading_node = entries["heading"][1]
        return self.name(region_node, "start region"), self.name(heading_node, "start heading")

    def trials(
        self, node: _Node, regions: Mapping[str, Region]
    ) -> dict[Pair, dict[str, dict[str, int]]]:
        trials: dict[Pair, dict[str, dict[str, int]]] = {}
        for key, (key_node, value_node) in self.mapping(node, "trials").items():
            pair = self.pair(key_node, key, regions)
            controllers: dict[str, dict[str, int]] = {}
            for controller, (_, outcomes_node) in self.mapping(value_node, f"state {key}").items():
                what = f"the trials of {controller} at {key}"
                counts: dict[str, int] = {}
                for outcome, (_, n_node) in self.mapping(outcomes_node, what).items():
                    text = n_node.value
                    if (
                        n_node.kind == "scalar"
                        and n_node.plain
                        and text.isdigit()
                        and text.isascii()
                    ):
                        refused = unreadable(text)
                        if refused is not None:
                            raise self.error(
                                f"the count of {outcome} for {controller} at {key} {refused}",
                                n_node,
                            )
                        counts[outcome] = int(text)  # check_trials refuses it beyond MAX_COUNT
                    else:
                        raise self.bad_count(
                            n_node,
                            f"the count of {outcome} for {controller} at {key}",
                            outcome,
                        )
                controllers[controller] = counts
            trials[pair] = controllers
        return trials

    def pair(self, node: _Node, key: str, regions: Mapping[str, Region]) -> Pair:
        parts = key.split("-")
        if len(parts) != 2 or not all(is_identifier(part) for part in parts):
            raise self.error(
                f"'{key}' is not a state name; expected PREVIOUS-CURRENT such as R1-I2",
                node,
            )
        for part in parts:
            if part not in regions:
                raise self.error(f"unknown region '{part}' in state {key}", node)
        return parts[0], parts[1]

    def run(self, node: _Node) -> RunRecord:
        """One entry of an observations file's runs: specification, observed, simulated."""
        entries = self.mapping(node, "a run entry", ("specification", "observed", "simulated"))
        for required in ("specification", "observed"):
            if required not in entries:
                raise self.error(
                    f"the run entry has no '{required}'",
                    node,
                    hint="a run entry: {specification: 'Pmax=? [ (S | R) U D ]', observed: "
                    "{satisfied: 22, runs: 35}}",
                )
        spec_node = entries["specification"][1]
        specification = self.scalar(spec_node, "the specification")
        at = (spec_node.line, spec_node.column + (0 if spec_node.plain else 1))
        satisfied, runs = self.run_counts(entries["observed"][1], "observed")
        simulated = None
        if "simulated" in entries:
            simulated = self.run_counts(entries["simulated"][1], "simulated")
        return RunRecord(specification, satisfied, runs, simulated, at)

    def run_counts(self, node: _Node, what: str) -> tuple[int, int]:
        entries = self.mapping(node, f"the {what} runs", ("satisfied", "runs"))
        counts = []
        for key in ("satisfied", "runs"):
            if key not in entries:
                raise self.error(f"the {what} runs have no '{key}'", node)
            value = entries[key][1]
            text = value.value
            if not (value.kind == "scalar" and value.plain and text.isdigit() and text.isascii()):
                raise self.bad_count(value, f"the {what} runs' {key}")
            refused = unreadable(text)
            if refused is not None or int(text) > MAX_COUNT:
                raise self.error(
                    f"the {what} runs' {key} is {abridged(text)}; expected 0 to {MAX_COUNT:.0e}",
                    value,
                )
            counts.append(int(text))
        satisfied, runs = counts
        if runs == 0:
            raise self.error(f"the {what} runs number 0; expected at least one", entries["runs"][1])
        if satisfied > runs:
            raise self.error(
                f"the {what} runs say {satisfied} satisfied of {runs} runs; expected at most "
                f"{runs}",
                entries["satisfied"][1],
            )
        return satisfied, runs

    # generic form ----------------------------------------------------------------------

    def generic(self, root: _Node) -> GenericModel:
        top = self.mapping(root, "a generic MDP", ("states", "initial"))
        if "initial" not in top:
            raise self.error("the generic MDP has no 'initial' state", root)
        states_node = top["states"][1]
        entries = self.mapping(states_node, "states")
        if not entries:
            raise self.error("the generic MDP has no states", states_node)
        names = [self.name(key_node, "state name") for key_node, _ in entries.values()]
        known = set(names)
        states: dict[str, GenericState] = {}
        for name, (key_node, value_node) in zip(names, entries.values(), strict=True):
            states[name] = self.generic_state(name, key_node, value_node, known)
        initial_node = top["initial"][1]
        initial = self.name(initial_node, "initial state")
        if initial not in states:
            raise self.error(
                f"initial state '{initial}' is not one of the states ({_listing(names)})",
                initial_node,
            )
        return GenericModel(states, initial)

    def generic_state(
        self, name: str, key_node: _Node, node: _Node, names: set[str]
    ) -> GenericState:
        what = f"state {name}"
        entries = self.mapping(node, what, ("properties", "actions"))
        properties: tuple[str, ...] = ()
        if "properties" in entries:
            properties = tuple(
                self.names(entries["properties"][1], f"the properties of {what}", "property")
            )
        if "actions" not in entries:
            raise self.error(f"{what} has no actions; every state needs at least one", key_node)
        actions_node = entries["actions"][1]
        actions: dict[str, dict[str, Fraction]] = {}
        for action, (a_node, value_node) in self.mapping(
            actions_node, f"the actions of {what}"
        ).items():
            self.name(a_node, "action", action=True)
            actions[action] = self.distribution(name, action, a_node, value_node, names)
        if not actions:
            raise self.error(f"{what} has no actions; every state needs at least one", actions_node)
        return GenericState(name, properties, actions)

    def distribution(
        self, state: str, action: str, a_node: _Node, node: _Node, names: set[str]
    ) -> dict[str, Fraction]:
        """Counts (all whole numbers) or exact probabilities (decimals/fractions summing to 1)."""
        what = f"action {action} of state {state}"
        entries = self.mapping(node, what)
        values: dict[str, tuple[str, _Node]] = {}
        for target, (t_node, v_node) in entries.items():
            self.name(t_node, "next state")
            if target not in names:
                raise self.error(f"unknown state '{target}' in {what}", t_node)
            text = self.scalar(v_node, f"the value of {target} in {what}")
            refused = unreadable(text) if _PROBABILITY.fullmatch(text) else None
            if refused is not None:
                shown = abridged(text)
                raise self.error(f"the value of {target} in {what}, {shown}, {refused}", v_node)
            values[target] = (text, v_node)
        if all(_COUNT.fullmatch(text) and v.plain for text, v in values.values()):
            counts = {target: int(text) for target, (text, _) in values.items()}
            total = sum(counts.values())
            if total == 0:
                raise self.error(
                    f"{what} has no trials (no positive count)",
                    a_node,
                    hint="give counts (whole numbers) or probabilities summing to 1",
                )
            return {t: Fraction(c, total) for t, c in counts.items() if c > 0}
        probabilities: dict[str, Fraction] = {}
        for target, (text, v_node) in values.items():
            if _NEGATIVE.fullmatch(text) or text.startswith("-"):
                raise self.error(f"the value of {target} in {what} is negative ({text})", v_node)
            if not _PROBABILITY.fullmatch(text):
                raise self.error(
                    f"the value of {target} in {what} must be a count (0, 1, 2, ...) or a "
                    f"probability such as 0.56 or 14/25, found '{text}'",
                    v_node,
                )
            try:
                value = Fraction(text)
            except ZeroDivisionError:
                raise self.error(
                    f"the value of {target} in {what} divides by zero", v_node
                ) from None
            problem = outside_doubles(value, normal=True)
            if problem is not None:
                raise self.error(
                    f"the probability of {target} in {what} is {text}, {problem}",
                    v_node,
                    hint="the checker computes in doubles (the smallest is about 5e-324)",
                )
            if value > 1:
                raise self.error(
                    f"the probability of {target} in {what} is {text}, more than 1",
                    v_node,
                    hint="write all values as whole-number counts, or all as probabilities",
                )
            probabilities[target] = value
        total = sum(probabilities.values(), Fraction(0))
        if total != 1:
            raise self.error(
                f"the probabilities of {what} sum to {_show(total)}, not exactly 1",
                a_node,
                hint="probabilities are taken exactly as written (0.1 is 1/10)",
            )
        return {t: p for t, p in probabilities.items() if p > 0}


def _shape(node: _Node) -> str:
    if node.kind == "map":
        return "a mapping"
    if node.kind == "seq":
        return "a list"
    if node.value == "" and node.plain:
        return "nothing"
    return f"'{node.value}'"


def _show(value: Fraction) -> str:
    if value.denominator == 1:
        return str(value.numerator)
    if float(value) == 1.0:  # "= 1, not exactly 1" would read as a contradiction
        return f"{value} = 1 {'+' if value > 1 else '-'} {float(abs(value - 1)):g}"
    return f"{value} = {float(value):g}"


def _listing(names: Iterable[str], limit: int = 8) -> str:
    items = list(names)
    if len(items) > limit:
        return ", ".join(items[:limit]) + f", ... ({len(items)} in all)"
    return ", ".join(items)


# checking a road map ----------------------------------------------------------------------


def validate_road_map(road_map: RoadMap) -> None:
    """Check what the parts of a road map say about each other; raise a positioned error."""
    check_topology(road_map)
    check_trials(road_map)


def check_topology(road_map: RoadMap) -> None:
    """Intersections list real roads, arities match, every road joins one or two intersections."""
    regions = road_map.regions
    joined: dict[str, list[tuple[str, int]]] = {
        name: [] for name, region in regions.items() if region.kind == ROAD
    }
    for region in regions.values():
        if region.kind != INTERSECTION:
            continue
        for index, road in enumerate(region.roads):
            key = ("road", region.name, index)
            if road not in regions:
                raise road_map.error(
                    f"intersection {region.name} lists unknown region '{road}'", key
                )
            if regions[road].kind != ROAD:
                raise road_map.error(
                    f"the kind of intersection {region.name} does not match its roads: it lists "
                    f"{road}, which is an intersection, not a road",
                    key,
                    hint="intersections join roads; roads join intersections",
                )
            joined[road].append((region.name, index))
        if region.arity is not None and region.arity != len(region.roads):
            raise road_map.error(
                f"the kind of intersection {region.name} does not match its roads: it is "
                f"{way_kind(region.arity)} but lists {len(region.roads)} road"
                f"{'s' if len(region.roads) != 1 else ''}",
                ("roads", region.name),
            )
        if not region.roads:
            raise road_map.error(
                f"intersection {region.name} lists no roads", ("roads", region.name)
            )
        if len(set(region.roads)) != len(region.roads):
            twice = next(r for r in region.roads if region.roads.count(r) > 1)
            raise road_map.error(
                f"intersection {region.name} lists road {twice} twice", ("roads", region.name)
            )
    for road, ends in joined.items():
        if not ends:
            raise road_map.error(
                f"road {road} is joined to no intersection",
                ("region", road),
                hint="list it in the roads of one intersection (a dead end) or of two",
            )
        if len(ends) > 2:
            names = ", ".join(name for name, _ in ends)
            raise road_map.error(
                f"road {road} is listed by {len(ends)} intersections ({names}); a road joins "
                "at most two",
                ("road", *ends[2]),
            )
    for kind, controllers in road_map.controllers.items():
        _check_distinct(road_map, controllers, ("kind-controllers", kind), f"kind {kind}")
    for region in regions.values():
        if region.controllers is not None:
            key = ("controllers", region.name)
            if not region.controllers:
                raise road_map.error(f"region {region.name} has an empty controllers list", key)
            _check_distinct(road_map, region.controllers, key, f"region {region.name}")
        if not road_map.controllers_of(region.name):
            arity = len(region.roads)
            raise road_map.error(
                f"intersection {region.name} has {arity} roads and there are no default "
                f"controllers for a {way_kind(arity)} intersection",
                ("region", region.name),
                hint=f"give it controllers: [...], or add '{way_kind(arity)}: [...]' to the "
                "controllers section",
            )
    previous, current = road_map.start
    for part, key in ((previous, ("start-region",)), (current, ("start-heading",))):
        if part not in regions:
            raise road_map.error(f"the start names unknown region '{part}'", key)
    if current not in road_map.adjacent(previous):
        raise road_map.error(
            f"the start (region {previous}, heading {current}) is not a state: "
            f"{_not_joined(road_map, previous, current)}",
            ("start",),
            hint="start: {region: R, heading: I} is the state R-I, with I adjacent to R",
        )


def _check_distinct(road_map: RoadMap, names: Iterable[str], key: Key, what: str) -> None:
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise road_map.error(f"controller {name} is listed twice for {what}", key)
        seen.add(name)


def _not_joined(road_map: RoadMap, a: str, b: str) -> str:
    kind_a, kind_b = road_map.regions[a].kind, road_map.regions[b].kind
    if kind_a == kind_b:
        plural = "roads" if kind_a == ROAD else "intersections"
        return f"{a} and {b} are both {plural}; a state pairs a road with an adjacent intersection"
    return f"{a} is not joined to {b} ({a} joins {_listing(road_map.adjacent(a))})"


def check_trials(road_map: RoadMap) -> None:
    """Every available controller of every state is counted, and only those, with real outcomes.

    The arrays of :attr:`RoadMap.trial_table` find the states that may be wrong; each of those,
    in file order, is then checked by :func:`_check_state`, which says what is wrong and where.
    """
    table = road_map.trial_table
    states = road_map.state_index
    region = states.numbers(table.names)
    for row in _suspect_states(road_map, table, states, region):
        pair = table.pair(row)
        _check_state(road_map, pair, road_map.trials[pair])
    found = states.find(region[table.previous], region[table.current])
    counted = np.zeros(len(states), dtype=bool)
    counted[found[found >= 0]] = True
    if not counted.all():
        missing = np.flatnonzero(~counted)
        regions = list(road_map.regions)
        names = _listing(
            (pair_name((regions[states.previous[k]], regions[states.current[k]])) for k in missing),
            limit=5,
        )
        raise road_map.error(
            f"no trials for state{'s' if len(missing) > 1 else ''} {names}",
            ("trials",),
            hint="every pair of adjacent regions is a state and needs trials for each controller",
        )


def _suspect_states(
    road_map: RoadMap, table: TrialTable, states: StateIndex, region: np.ndarray
) -> np.ndarray:
    """The rows of ``table`` that :func:`_check_state` might refuse (at least all that it
    does), in file order; ``region`` numbers the table's names among the regions."""
    previous, current = region[table.previous], region[table.current]
    suspect = states.find(previous, current) < 0
    current = np.maximum(current, 0)
    ranks, sizes = road_map.controller_ranks(table.controllers)
    n_choices = np.diff(table.choice_start)
    choice_row = np.repeat(np.arange(table.n_states), n_choices)
    at = current[choice_row]
    bad_choice = ranks[at, table.choice_controller] < 0
    suspect |= n_choices != sizes[current]  # none twice: so some available one is missing
    outcome_choice = np.repeat(np.arange(len(at)), np.diff(table.outcome_start))
    count = table.outcome_count
    bad_outcome = (
        (states.find(at[outcome_choice], region[table.outcome_region]) < 0)
        | (count < 0)
        | (count > MAX_COUNT)
    )
    bad_choice |= np.bincount(outcome_choice, weights=count > 0, minlength=len(at)) == 0
    bad_choice |= np.bincount(outcome_choice, weights=bad_outcome, minlength=len(at)) > 0
    suspect |= np.bincount(choice_row, weights=bad_choice, minlength=table.n_states) > 0
    return np.flatnonzero(suspect)


def _check_state(
    road_map: RoadMap, pair: Pair, controllers: Mapping[str, Mapping[str, int]]
) -> None:
    """One state's trials: a state, every available controller counted, real outcomes."""
    previous, current = pair
    name = pair_name(pair)
    for part in pair:
        if part not in road_map.regions:
            raise road_map.error(f"unknown region '{part}' in state {name}", ("state", *pair))
    if current not in road_map.adjacent(previous):
        raise road_map.error(
            f"{name} is not a state: {_not_joined(road_map, previous, current)}",
            ("state", *pair),
        )
    available = road_map.controllers_of(current)
    for controller, counts in controllers.items():
        if controller not in available:
            raise road_map.error(
                f"controller {controller} is not available in {current}, where {name} is; "
                f"{current} has {_listing(available)}",
                ("choice", *pair, controller),
            )
        check_counts(road_map, pair, controller, counts)
    for controller in available:
        if controller not in controllers:
            raise road_map.error(
                f"controller {controller} at {name} has no trials; every controller "
                f"available in {current} ({_listing(available)}) must be counted",
                ("state", *pair),
            )


def all_pairs(road_map: RoadMap) -> Iterator[Pair]:
    """The states (region pairs) in the documented order: see ``ridegen.regions``."""
    for name in road_map.regions:
        for other in road_map.adjacent(name):
            yield name, other


# writing --------------------------------------------------------------------------------


def format_road_map(road_map: RoadMap, header: str = "") -> str:
    """The road map as an environment file: header comment, regions, start, trials.

    Each controller's counts carry a comment naming its intended exit, so a reader can see
    successes and failures at a glance.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    if lines:
        lines.append("")
    lines.append("regions:")
    for region in road_map.regions.values():
        parts = []
        if region.kind == INTERSECTION:
            parts.append(f"kind: {way_kind(len(region.roads))}")
            parts.append(f"roads: [{', '.join(region.roads)}]")
        else:
            parts.append(f"kind: {ROAD}")
        if region.properties:
            parts.append(f"properties: [{', '.join(region.properties)}]")
        if region.controllers is not None:
            parts.append(f"controllers: [{', '.join(region.controllers)}]")
        lines.append(f"  {region.name}: {{{', '.join(parts)}}}")
    if road_map.controllers:
        lines += ["", "controllers:"]
        lines += [f"  {kind}: [{', '.join(names)}]" for kind, names in road_map.controllers.items()]
    previous, current = road_map.start
    lines += ["", f"start: {{region: {previous}, heading: {current}}}", "", "trials:"]
    for pair in all_pairs(road_map):
        lines.append(f"  {pair_name(pair)}:")
        for controller, counts in road_map.trials.get(pair, {}).items():
            outcomes = ", ".join(f"{region}: {count}" for region, count in counts.items())
            row = f"    {controller}: {{{outcomes}}}"
            intended = road_map.intended_exit(pair, controller)
            if intended is not None:
                row = f"{row:<44}  # intended: {intended}"
            lines.append(row)
    return "\n".join(lines) + "\n"


# observations (ridegen validate) ---------------------------------------------------------


@dataclass(frozen=True)
class RunRecord:
    """Runs of a policy that a specification's check gave: how many satisfied it (on the robot,
    and optionally in simulation). ``at`` is where the specification's text starts in the file
    (line, column), for errors in it."""

    specification: str
    satisfied: int
    runs: int
    simulated: tuple[int, int] | None
    at: tuple[int, int]


@dataclass(frozen=True)
class Observations:
    """What ``ridegen validate`` reads: trial counts observed per state and controller, in a
    road map's trials form, and runs of policies; ``source`` is the file's text, for errors
    in its specifications."""

    trials: Counts
    runs: list[RunRecord]
    source: SourceText


def load_observations(path: str, road_map: RoadMap) -> Observations:
    """The observations file: trials observed for some of ``road_map``'s states and
    controllers (checked against it), and runs of policies."""
    source = read_source(path, "observations file")
    reader = _Reader(source)
    with _collector_paused():
        root = reader.compose()
    top = reader.mapping(root, "the observations file", ("trials", "runs"))
    if not top:
        raise reader.error(
            "the observations file has neither 'trials' nor 'runs'",
            root,
            hint="see docs/environment.md (Validation) for both sections",
        )
    observed = reader.trials(top["trials"][1], road_map.regions) if "trials" in top else {}
    located = replace(road_map, trials=observed, source=source)
    _check_observed_trials(road_map, observed, located)
    runs = [reader.run(node) for node in reader.sequence(top["runs"][1], "runs")] if (
        "runs" in top
    ) else []  # fmt: skip
    if not runs and not any(observed.values()):
        raise reader.error("the observations file lists no trials and no runs", root)
    return Observations(observed, runs, source)


def _check_observed_trials(road_map: RoadMap, observed: Counts, located: RoadMap) -> None:
    for pair, controllers in observed.items():
        name = pair_name(pair)
        if pair not in road_map.trials:
            raise located.error(
                f"{name} is not a state of the environment's trials", ("state", *pair)
            )
        for controller, counts in controllers.items():
            if controller not in road_map.trials[pair]:
                counted = _listing(road_map.trials[pair])
                raise located.error(
                    f"controller {controller} has no trials at {name} in the environment "
                    f"(it counts {counted} there)",
                    ("choice", *pair, controller),
                )
            check_counts(located, pair, controller, counts, observed=True)


def check_counts(
    road_map: RoadMap, pair: Pair, controller: str, counts: dict[str, int], observed: bool = False
) -> None:
    """One controller's counts at one state: outcomes adjacent to its region, counts in range,
    some positive (``observed``: counts of an observations file, whose errors say so)."""
    name = pair_name(pair)
    current = pair[1]
    exits = road_map.adjacent(current)
    for outcome, count in counts.items():
        if outcome not in road_map.regions:
            raise road_map.error(
                f"unknown region '{outcome}' among the outcomes of {controller} at {name}",
                ("outcome", *pair, controller, outcome),
            )
        if outcome not in exits:
            raise road_map.error(
                f"outcome {outcome} of {controller} at {name} is not adjacent to "
                f"{current} ({current} joins {_listing(exits)})",
                ("outcome", *pair, controller, outcome),
            )
        if not 0 <= count <= MAX_COUNT:
            shown = abridged(str(count))
            raise road_map.error(
                f"the count of {outcome} for {controller} at {name} is {shown}; "
                f"expected a number of trials from 0 to {MAX_COUNT:.0e}",
                ("count", *pair, controller, outcome),
            )
    if sum(counts.values()) == 0:
        if observed:
            raise road_map.error(
                f"controller {controller} at {name} has no observed trials (no positive count)",
                ("choice", *pair, controller),
            )
        raise road_map.error(
            f"controller {controller} at {name} has no trials (no positive count)",
            ("choice", *pair, controller),
            hint="every available controller needs at least one trial",
        )
