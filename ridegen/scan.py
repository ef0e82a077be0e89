"""A road map's regions and trials sections, read without YAML when in the written form.

A road map's trial counts are nearly all of its text (a 10^6-state grid: 190 MB, 2 * 10^7 YAML
nodes, a minute and 7 GB through the node tree), and its regions most of the rest (a 10^6-state
city: 380,000 regions, 10 s through YAML). The form :func:`format_road_map` writes, and people
copy, is one line per region, state and controller:

    regions:
      R1: {kind: road, properties: [S]}
      I2: {kind: 4-way, roads: [R1, R3, R6, R4], properties: [S]}
    trials:
      R1-I2:
        GoRight: {R3: 425, R6: 39, R4: 36}        # intended: R3

When ``trials:`` is the file's last top-level key and every line after it has exactly this
form (blank and comment lines allowed), :func:`scan_trials` reads the counts with one regular
expression, into the columns of a :class:`TrialTable`; :func:`scan_regions` does the same for
the lines of the regions section, and the rest of the file goes through YAML as usual.
Anything else -- other indentation, a duplicate key, block style, a quoted name, no final
newline -- returns None and the whole file takes the YAML path, which is the definition and
gives every error its position. Tests check both paths give the same environment on shipped,
generated and edited files.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from itertools import chain, compress

import numpy as np

from ridegen.arrays import group_starts, unique

Pair = tuple[str, str]
Counts = Mapping[Pair, Mapping[str, Mapping[str, int]]]
"""``counts[(previous, current)][controller][next] = trials``."""

COUNT_DIGITS = 18
"""Counts of more digits go to the YAML path (int64 holds 18; ``check_trials`` refuses more than
10^15 with the count's position)."""

BEYOND = 2**62
"""What :meth:`TrialTable.from_counts` stores for a count outside int64 (any count beyond
10^15 is refused, with its own number, from the counts themselves)."""


@dataclass(frozen=True, eq=False)
class TrialTable(Mapping[Pair, dict[str, dict[str, int]]]):
    """Trial counts in columns: states (rows), their choices, the choices' outcomes.

    Row i is the state ``(names[previous[i]], names[current[i]])``; its choices are
    ``choice_start[i]:choice_start[i + 1]``, choice j the controller
    ``controllers[choice_controller[j]]`` with outcomes ``outcome_start[j]:outcome_start[j + 1]``,
    each a next region ``names[outcome_region[k]]`` and its ``outcome_count[k]`` trials. The
    checks and the MDP's construction work on these arrays (a 10^6-state city: 5 million
    counts); as a mapping the table is the ``counts[pair][controller][next]`` of :data:`Counts`,
    built state by state on demand. Rows, controllers and outcomes are in file order, none
    twice.
    """

    names: tuple[str, ...]
    previous: np.ndarray
    current: np.ndarray
    choice_start: np.ndarray
    controllers: tuple[str, ...]
    choice_controller: np.ndarray
    outcome_start: np.ndarray
    outcome_region: np.ndarray
    outcome_count: np.ndarray
    _rows: dict[Pair, int] = field(default_factory=dict, repr=False)

    @classmethod
    def from_counts(cls, counts: Counts) -> TrialTable:
        """The table of nested mappings (read through YAML, or built in code)."""
        names: dict[str, int] = {}
        controllers: dict[str, int] = {}
        name_id, controller_id = names.setdefault, controllers.setdefault
        previous: list[int] = []
        current: list[int] = []
        choices: list[int] = []
        choice_controller: list[int] = []
        sizes: list[int] = []
        regions: list[int] = []
        numbers: list[int] = []
        for (first, second), by_controller in counts.items():
            previous.append(name_id(first, len(names)))
            current.append(name_id(second, len(names)))
            choices.append(len(by_controller))
            for controller, outcomes in by_controller.items():
                choice_controller.append(controller_id(controller, len(controllers)))
                sizes.append(len(outcomes))
                for region, number in outcomes.items():
                    regions.append(name_id(region, len(names)))
                    numbers.append(number if -BEYOND <= number <= BEYOND else BEYOND)
        return cls(
            names=tuple(names),
            previous=np.asarray(previous, dtype=np.int32),
            current=np.asarray(current, dtype=np.int32),
            choice_start=group_starts(choices),
            controllers=tuple(controllers),
            choice_controller=np.asarray(choice_controller, dtype=np.int32),
            outcome_start=group_starts(sizes),
            outcome_region=np.asarray(regions, dtype=np.int32),
            outcome_count=np.asarray(numbers, dtype=np.int64),
        )

    @property
    def n_states(self) -> int:
        return len(self.previous)

    def pair(self, row: int) -> Pair:
        return self.names[self.previous[row]], self.names[self.current[row]]

    def state(self, row: int) -> dict[str, dict[str, int]]:
        """Row ``row``'s counts by controller and next region."""
        counts: dict[str, dict[str, int]] = {}
        for j in range(self.choice_start[row], self.choice_start[row + 1]):
            outcomes = range(self.outcome_start[j], self.outcome_start[j + 1])
            counts[self.controllers[self.choice_controller[j]]] = {
                self.names[self.outcome_region[k]]: int(self.outcome_count[k]) for k in outcomes
            }
        return counts

    def __getitem__(self, pair: Pair) -> dict[str, dict[str, int]]:
        if not self._rows:
            self._rows.update((self.pair(row), row) for row in range(self.n_states))
        return self.state(self._rows[pair])

    def __iter__(self) -> Iterator[Pair]:
        return (self.pair(row) for row in range(self.n_states))

    def __len__(self) -> int:
        return self.n_states


_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_END = r"(?:[ ]+\#[^\n]*)?[ ]*\n"  # YAML: a comment follows a space
_TRIALS_KEY = re.compile(r"^trials:" + _END, re.M)
_OUTCOME = rf"[ ]*{_NAME}:[ ]+[0-9]+[ ]*"
_LINE = re.compile(
    rf"^(?:[ ]*(?:\#[^\n]*)?\n"  # blank
    rf"|[ ]{{2}}({_NAME})-({_NAME}):{_END}"  # a state
    rf"|[ ]{{4}}({_NAME}):[ ]\{{((?:{_OUTCOME}(?:,{_OUTCOME})*)?[ ]*)\}}{_END})",  # a choice
    re.M,
)


@dataclass(frozen=True)
class ScannedTrials:
    """The counts, where the ``trials:`` line starts (the text before it is the rest), and the
    regions section of that rest if it is written one region a line."""

    start: int
    trials: TrialTable
    regions: ScannedRegions | None = None


def scan_trials(text: str) -> ScannedTrials | None:
    """The trials section read by regular expression, or None if it is not in the written form.

    One expression matches one line; the section is in the form when it matches every line.
    The counts are then cut out of the choices' texts all together (Python touches each
    count once, in C loops: a 10^6-state city's 5 million in a few seconds). The regions are
    read first (:func:`scan_regions`), so that each name of the trials is looked up once,
    among them.
    """
    key = _trials_key(text)
    if key is None:
        return None
    start, position = key.start(), key.end()
    regions = scan_regions(text[:start])
    lines = _LINE.findall(text, position)
    if not lines or len(lines) != text.count("\n", position):
        return None
    previous, current, controller, inner = zip(*lines, strict=True)
    del lines
    is_state = np.fromiter(map(bool, previous), dtype=bool, count=len(previous))
    is_choice = np.fromiter(map(bool, controller), dtype=bool, count=len(controller))
    kinds = is_state[is_state | is_choice]  # True: a state, False: one of its choices
    if not len(kinds) or not kinds[0]:
        return None
    choice_row = (np.cumsum(kinds) - 1)[~kinds]
    n_states = int(kinds.sum())
    choices = np.bincount(choice_row, minlength=n_states)
    if np.any(choices == 0):
        return None
    states = is_state.tolist()
    previous, current = list(compress(previous, states)), list(compress(current, states))
    chosen = is_choice.tolist()
    controller, inner = list(compress(controller, chosen)), list(compress(inner, chosen))
    sizes = np.fromiter(map(str.count, inner, [":"] * len(inner)), np.int64, len(inner))
    parts = list(filter(None, ",".join(inner).replace(" ", "").replace(":", ",").split(",")))
    outcomes, digits = parts[0::2], parts[1::2]
    if len(digits) != sizes.sum() or max(map(len, digits), default=0) > COUNT_DIGITS:
        return None
    count = np.fromstring(",".join(digits), dtype=np.int64, sep=",") if digits else None
    known = [name for name, _ in regions.regions] if regions is not None else []
    columns = _numbered((previous, current, outcomes), known)
    controllers = {name: k for k, name in enumerate(dict.fromkeys(controller))}
    table = TrialTable(
        names=columns[0],
        previous=columns[1],
        current=columns[2],
        choice_start=group_starts(choices),
        controllers=tuple(controllers),
        choice_controller=np.fromiter(
            map(controllers.__getitem__, controller), np.int32, len(controller)
        ),
        outcome_start=group_starts(sizes),
        outcome_region=columns[3],
        outcome_count=count if count is not None else np.zeros(0, dtype=np.int64),
    )
    return ScannedTrials(start, table, regions) if _distinct(table) else None


def _numbered(
    columns: tuple[list[str], ...], known: list[str]
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """The names of ``columns`` as numbers among ``known`` (the regions), or, where some name
    is not one of them (an error, said later with its place), among the names that occur."""
    index = {name: k for k, name in enumerate(known)}
    if len(index) == len(known):
        try:
            return (tuple(known), *(_numbers(column, index) for column in columns))  # type: ignore[return-value]
        except KeyError:
            pass
    index = {name: k for k, name in enumerate(dict.fromkeys(chain(*columns)))}
    return (tuple(index), *(_numbers(column, index) for column in columns))  # type: ignore[return-value]


def _numbers(names: list[str], index: dict[str, int]) -> np.ndarray:
    return np.fromiter(map(index.__getitem__, names), np.int32, len(names))


def _distinct(table: TrialTable) -> bool:
    """No state twice, no controller twice in a state, no next region twice in a choice."""
    width = len(table.names)
    choice_state = np.repeat(np.arange(table.n_states), np.diff(table.choice_start))
    choices = len(table.choice_controller)
    outcome_choice = np.repeat(np.arange(choices), np.diff(table.outcome_start))
    keys = (
        table.previous.astype(np.int64) * width + table.current,
        choice_state * max(len(table.controllers), 1) + table.choice_controller,
        outcome_choice * width + table.outcome_region,
    )
    return all(len(unique(k)) == len(k) for k in keys)


_REGIONS_KEY = re.compile(r"^regions:" + _END, re.M)
_TOP_LEVEL = re.compile(r"^[^ #\n]", re.M)
_SCALAR = r"[A-Za-z0-9_][A-Za-z0-9_-]*"
_VALUE = rf"(?:{_SCALAR}|\[[ ]*(?:{_NAME}(?:[ ]*,[ ]*{_NAME})*)?[ ]*\])"
_ENTRY = rf"{_NAME}:[ ]+{_VALUE}"
_REGION = re.compile(
    rf"^(?:[ ]*(?:\#[^\n]*)?\n"  # blank
    rf"|[ ]{{2}}({_NAME}):[ ]+\{{[ ]*((?:{_ENTRY}(?:[ ]*,[ ]*{_ENTRY})*)?)[ ]*\}}{_END})",
    re.M,
)
_PART = re.compile(rf"({_NAME}):[ ]+(?:({_SCALAR})|\[([^\]]*)\])")

RegionLine = tuple[str, list[tuple[str, str, list[str] | None]]]
"""A region's name and its entries: key, and the scalar text or the list of names."""


@dataclass(frozen=True)
class ScannedRegions:
    """The regions section's lines, and the span of the section in the text it was read from
    (from its ``regions:`` line to the next top-level line)."""

    start: int
    end: int
    regions: list[RegionLine]

    def blanked(self, text: str) -> str:
        """``text`` with the section as ``regions: {}`` and blank lines, so that what YAML
        reads of the rest keeps its lines."""
        lines = text.count("\n", self.start, self.end)
        return text[: self.start] + "regions: {}" + "\n" * lines + text[self.end :]


def scan_regions(text: str) -> ScannedRegions | None:
    """The regions section, one region a line, by regular expression; None if not so written."""
    keys = list(_REGIONS_KEY.finditer(text))
    if len(keys) != 1:
        return None
    position = keys[0].end()
    following = _TOP_LEVEL.search(text, position)
    end = following.start() if following is not None else len(text)
    lines = _REGION.findall(text, position, end)
    if len(lines) != text.count("\n", position, end):
        return None
    parts = _PART.findall
    regions: list[RegionLine] = [
        (
            name,
            [
                (key, scalar, None if scalar else _names(items))
                for key, scalar, items in parts(entries)
            ],
        )
        for name, entries in lines
        if name
    ]
    return ScannedRegions(keys[0].start(), end, regions) if regions else None


def _names(items: str) -> list[str]:
    """The names of a flow list's inside (``R1, R3 ,R6``)."""
    return [item.strip() for item in items.split(",")] if items.strip() else []


_KEY_PARTS = {"state": 2, "choice": 3, "outcome": 4, "count": 4}
"""The parts after the kind of the keys :func:`locate_written` finds: pair, controller, outcome."""
_OTHER_BREAKS = ("\r", "\x85", "\u2028", "\u2029")


def locate_written(text: str, key: tuple[str | int, ...]) -> tuple[int, int] | None:
    """Where (line, column) the trials part that ``key`` names starts in a text whose trials
    :func:`scan_trials` reads, or None: the YAML path composes the file to find other parts
    (a 10^6-state file: a minute, for one error message)."""
    what, *parts = key
    trials = trials_line(text) if len(parts) == _KEY_PARTS.get(str(what)) else None
    if trials is None or any(mark in text for mark in _OTHER_BREAKS):
        return None  # YAML counts the other breaks as line breaks too
    names = [re.escape(str(part)) for part in parts]
    state = re.compile(rf"^[ ]{{2}}({names[0]})-{names[1]}:", re.M)
    states = list(state.finditer(text, trials))
    if len(states) != 1:
        return None
    at, end = states[0].start(1), len(text)
    if what != "state":
        following = re.compile(r"^[ ]{2}\S", re.M).search(text, states[0].end())
        end = following.start() if following is not None else end
        choice = re.compile(rf"^[ ]{{4}}({names[2]}):[ ]\{{([^}}\n]*)\}}", re.M).search(
            text, states[0].end(), end
        )
        if choice is None:
            return None
        at = choice.start(1)
        if what in ("outcome", "count"):
            outcome = re.compile(rf"(?:^|,)[ ]*({names[3]}):[ ]+([0-9]+)").search(choice.group(2))
            if outcome is None:
                return None
            at = choice.start(2) + outcome.start(1 if what == "outcome" else 2)
    line_start = text.rfind("\n", 0, at) + 1
    return text.count("\n", 0, at) + 1, at - line_start + 1


def trials_line(text: str) -> int | None:
    """Where the one ``trials:`` line of the text starts, if there is exactly one and it is
    the last top-level line."""
    key = _trials_key(text)
    if key is None or _TOP_LEVEL.search(text, key.end()):
        return None
    return key.start()


def _trials_key(text: str) -> re.Match[str] | None:
    """The text's one ``trials:`` line, if it has exactly one and ends with a line break.

    Candidates are found with ``str.find``: a regular expression's search for a line start
    takes 2 s over a 10^6-state file.
    """
    if not text.endswith("\n"):
        return None
    starts = [0] if text.startswith("trials:") else []
    at = text.find("\ntrials:")
    while at >= 0:
        starts.append(at + 1)
        at = text.find("\ntrials:", at + 1)
    keys = [key for at in starts if (key := _TRIALS_KEY.match(text, at)) is not None]
    return keys[0] if len(keys) == 1 else None
