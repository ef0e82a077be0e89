"""The trials section of a road map, read without YAML when it is in the written form.

A road map's trial counts are nearly all of its text (a 10^6-state grid: 190 MB, 2 * 10^7 YAML
nodes, a minute and 7 GB through the node tree). The form :func:`format_road_map` writes, and
people copy, is one line per state and per controller:

    trials:
      R1-I2:
        GoRight: {R3: 425, R6: 39, R4: 36}        # intended: R3

When ``trials:`` is the file's last top-level key and every line after it has exactly this
form (blank and comment lines allowed), :func:`scan_trials` reads the counts with one regular
expression and the rest of the file goes through YAML as usual. Anything else -- other
indentation, a duplicate key, block style, a quoted name, no final newline -- returns None and
the whole file takes the YAML path, which is the definition and gives every error its
position. Tests check both paths give the same environment on shipped and generated files.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ridegen.numbers import MAX_DIGITS, unreadable

Counts = dict[tuple[str, str], dict[str, dict[str, int]]]

_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_END = r"(?:[ ]+\#[^\n]*)?[ ]*\n"  # YAML: a comment follows a space
_TRIALS_KEY = re.compile(r"^trials:" + _END, re.M)
_LINE = re.compile(
    rf"(?P<blank>[ ]*(?:\#[^\n]*)?\n)"
    rf"|[ ]{{2}}(?P<previous>{_NAME})-(?P<current>{_NAME}):{_END}"
    rf"|[ ]{{4}}(?P<controller>{_NAME}):[ ]\{{(?P<counts>[^{{}}\n#]*)\}}{_END}"
)
_OUTCOME = rf"[ ]*{_NAME}:[ ]+[0-9]+[ ]*"
_OUTCOMES = re.compile(rf"(?:{_OUTCOME}(?:,{_OUTCOME})*)?[ ]*")
_COUNT = re.compile(rf"({_NAME}):[ ]+([0-9]+)")


@dataclass(frozen=True)
class ScannedTrials:
    """The counts, and where the ``trials:`` line starts (the text before it is the rest)."""

    start: int
    trials: Counts


def scan_trials(text: str) -> ScannedTrials | None:
    """The trials section read by regular expression, or None if it is not in the written form."""
    keys = list(_TRIALS_KEY.finditer(text))
    if len(keys) != 1 or not text.endswith("\n"):
        return None
    start = keys[0].start()
    position = keys[0].end()
    trials: Counts = {}
    controllers: dict[str, dict[str, int]] | None = None
    match = _LINE.match
    well_formed = _OUTCOMES.fullmatch
    counted = _COUNT.findall
    names: dict[str, str] = {}  # one string per name: 10^7 occurrences in a big file
    name_of = names.setdefault
    end = len(text)
    while position < end:
        line = match(text, position)
        if line is None:
            return None
        position = line.end()
        if line.lastgroup == "blank":
            continue
        previous, current, name, inner = line.group("previous", "current", "controller", "counts")
        if previous is not None:
            pair = (name_of(previous, previous), name_of(current, current))
            if pair in trials:
                return None
            controllers = trials[pair] = {}
            continue
        if controllers is None or name in controllers or well_formed(inner) is None:
            return None
        found = counted(inner)
        if len(inner) > MAX_DIGITS and any(unreadable(n) is not None for _, n in found):
            return None  # the general reader says which and where
        counts = {name_of(outcome, outcome): int(n) for outcome, n in found}
        if len(counts) != len(found):
            return None
        controllers[name_of(name, name)] = counts
    if not trials or any(not state for state in trials.values()):
        return None
    return ScannedTrials(start, trials)
