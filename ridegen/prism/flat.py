"""The fast path for the flat model form that ``ridegen export`` writes.

The lark grammar (``prism.lark``) defines the language, and :func:`ridegen.prism.load_model`
parses with it in general. Reading a 10^6-state export through lark takes minutes, yet such a
file is one module with one integer variable and one line per command:

    mdp
    module robot
      s : [0..33] init 0;
      // state 0: R1-I2
      [GoRight] s=0 -> 17/20:(s'=21) + 39/500:(s'=22) + 9/125:(s'=23);
      ...
    endmodule
    label "is_S" = s=0 | (s>=5 & s<=7) | (s=10 | s=12);

:func:`read_flat` reads exactly this form with regular expressions and string methods, each
run over the whole text or over many commands at once (a Python step per line or per update
takes seconds at 10^6 states), and builds the same :class:`Model` as the general path (the
tests check that on every shipped and generated model). It returns None for anything else, and
also for anything unusual in this form (a value out of range, a sum that is not exactly one, a
deadlock, a repeated target): the general path then builds the model or reports the error in
its own words. Reward structures after the labels (costs a user added to an export) are cut
off here and read by lark from a text of their own, with the file's positions
(:meth:`FlatModel.rewards_program`): a 79,200-state export with a reward structure took 77 s
through lark, and takes as long as without one.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterator
from fractions import Fraction
from itertools import repeat

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from ridegen.arrays import group_starts, unique
from ridegen.errors import SourceText
from ridegen.mdp import MDP, ExactProbabilities, Variable
from ridegen.numbers import unreadable
from ridegen.prism.explore import state_names_from_comments
from ridegen.prism.model import Model
from ridegen.prism.parser import INT_LIMIT, keywords

_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
_INT = r"(?:0|[1-9][0-9]*)"
# No "+" in an exponent: "+" always separates updates.
_NUMBER = r"(?:[0-9]+/[1-9][0-9]*|[0-9]*\.?[0-9]+(?:[eE]-?[0-9]+)?)"
# \s of a statement, which holds no line end; in the whole text it keeps to one line.
_W = r"[^\S\n]"


def command_patterns(many: str) -> tuple[re.Pattern[str], re.Pattern[str]]:
    """A command statement's pattern, and that of a command's line in the whole text, with
    every repeat of whitespace and of updates written ``many``: ``*`` or the possessive ``*+``.

    An update list is checked with its command: one update without a probability, or any
    number with one, each assigning the guard's variable. The line pattern starts at the line
    end before the line (a literal first character: re then skips ahead quickly); re.split
    reads it into strings, not a match object per line.
    """
    w = _W + many
    bare = rf"{w}\({w}(?P=variable)'{w}={w}-?{_INT}{w}\){w}"
    update = rf"{w}{_NUMBER}{w}:{bare}"
    command = (
        rf"\[{w}({_IDENT})?{w}\]{w}(?P<variable>{_IDENT}){w}={w}(-?{_INT}){w}->{w}"
        rf"({update}(?:\+{update}){many}|{bare}){w};"
    )
    return re.compile(command), re.compile(rf"\n{w}{command}{w}(?://[^\n]*)?$", re.M)


_MODEL_TYPE = re.compile(r"mdp|nondeterministic")
_MODULE = re.compile(rf"module\s+({_IDENT})")
_VARIABLE = re.compile(
    rf"({_IDENT})\s*:\s*\[\s*(-?{_INT})\s*\.\.\s*(-?{_INT})\s*\](?:\s+init\s+(-?{_INT}))?\s*;"
)
# Possessive repeats (Python 3.11 on) spare re the states to backtrack to, a fifth of its time
# on a big text; no repeat in these patterns is followed by what it could match.
_COMMAND, _COMMAND_LINE = command_patterns("*+" if sys.version_info >= (3, 11) else "*")
_GROUPS = 1 + _COMMAND_LINE.groups
_PUNCTUATION = str.maketrans(":()=+", "     ")
_BLOCK = 1 << 16  # commands whose update lists _updates splits at once
# A line, after the line end before it, that is neither empty nor a comment.
_STATEMENT_LINE = re.compile(rf"\n(?!{_W}*(?://|\n|\Z))")
_LABEL = re.compile(rf'label\s+"({_IDENT})"\s*=\s*(.*?)\s*;')
# Reward structures after the module and its labels (costs a user appended to an export).
_REWARDS = re.compile(rf"^{_W}*rewards\b", re.M)
_RANGE_ATOM = re.compile(
    rf"\(\s*({_IDENT})\s*>=\s*(-?{_INT})\s*&\s*({_IDENT})\s*<=\s*(-?{_INT})\s*\)"
)
_EQUAL_ATOM = re.compile(rf"({_IDENT})\s*=\s*(-?{_INT})")

MAX_RANGE = 1 << 40
"""Variable ranges beyond this go to the general path (and its --max-states check)."""


class _NotFlat(Exception):
    """The text is not in the flat form, or is unusual: use the general path."""


def read_flat(source: SourceText, max_states: int) -> Model | None:
    """The model of a flat export, or None when the general path must read the text (also
    where reward structures follow: :func:`ridegen.prism.load_model` reads those with lark)."""
    flat = parse_flat(source)
    if flat is None or flat.rewards_text is not None:
        return None
    return build_flat(flat, max_states)


def parse_flat(source: SourceText) -> FlatModel | None:
    """The statements of a flat export (text -> commands), or None if it is not one."""
    try:
        return FlatModel(source).parse()
    except _NotFlat:
        return None


def build_flat(flat: FlatModel, max_states: int) -> Model | None:
    """The model of parsed flat statements (commands -> MDP), or None if they are unusual."""
    try:
        return flat.build(max_states)
    except (_NotFlat, OverflowError):
        return None  # OverflowError: a literal beyond int64, which the general path names


class _Numbering(dict[str, int]):
    """Numbers 0, 1, 2, ... for keys in the order they are first looked up."""

    def __missing__(self, key: str) -> int:
        self[key] = len(self)
        return len(self) - 1


class FlatModel:
    """The statements of a flat export."""

    def __init__(self, source: SourceText) -> None:
        self.source = source
        self.variable: Variable | None = None
        self.initial = 0
        self.actions: dict[str, int] = {}
        self.labels: dict[str, str] = {}
        self.command_state: list[str] = []  # the guard's value, as written
        self.command_action: list[int] = []
        self.command_updates: list[str] = []  # each in _COMMAND's update-list form
        self.comment_text = source.text  # holds every "// state N: NAME" line of the text
        self.module = ""
        self.rewards_text: str | None = None  # from the first reward structure on, if any
        self.rewards_line = 0  # its line in the file

    # text -> commands ---------------------------------------------------------------------

    def parse(self) -> FlatModel:
        text = self.source.text
        if _odd_whitespace(text):
            raise _NotFlat
        returns = "\r" in text
        if returns:
            text = text.replace("\r\n", "\n").replace("\r", "\n")  # PRISM's line ends
        rewards = _REWARDS.search(text, max(text.rfind("endmodule"), 0))
        if rewards is not None:
            self.rewards_text = text[rewards.start() :]
            self.rewards_line = text.count("\n", 0, rewards.start()) + 1
            text = text[: rewards.start()]
        pieces = _COMMAND_LINE.split(text)
        between = pieces[::_GROUPS]  # the lines around the command lines
        if not returns:  # else the state names' lines are the text's own, not these
            self.comment_text = "".join(between)  # all but the commands: a fifth of the text
        lines = iter(_statements(between[0]))
        self._declarations(lines)
        if len(pieces) > 1:
            if _STATEMENT_LINE.search("".join(between[1:-1])):
                raise _NotFlat  # a statement among the commands that is not one
            for line in lines:
                self._command(line)
            self._command_lines(pieces)
            lines = iter(_statements(between[-1]))
        for line in lines:
            if line == "endmodule":
                break
            self._command(line)
        else:
            raise _NotFlat
        for line in lines:
            match = self._expect(_LABEL, line)
            label = match.group(1)
            if label in self.labels or label in ("init", "deadlock"):
                raise _NotFlat
            self.labels[label] = match.group(2)
        return self

    def _declarations(self, lines: Iterator[str]) -> None:
        """The model type, the module and its variable."""
        self._expect(_MODEL_TYPE, next(lines, ""))
        module = self._expect(_MODULE, next(lines, "")).group(1)
        self.module = module
        declaration = self._expect(_VARIABLE, next(lines, ""))
        name, low, high, init = declaration.groups()
        low_value, high_value = int(low), int(high)
        self.initial = int(init) if init is not None else low_value
        if (
            max(abs(low_value), abs(high_value)) >= INT_LIMIT
            or not low_value <= self.initial <= high_value
            or high_value - low_value > MAX_RANGE
            or {module, name} & keywords()
            or module == name
        ):
            raise _NotFlat
        self.variable = Variable(name, low_value, high_value)

    @staticmethod
    def _expect(pattern: re.Pattern[str], line: str) -> re.Match[str]:
        match = pattern.fullmatch(line)
        if match is None:
            raise _NotFlat
        return match

    def _command(self, line: str) -> None:
        match = self._expect(_COMMAND, line)
        action, variable, value, updates = match.groups()
        assert self.variable is not None
        if variable != self.variable.name:
            raise _NotFlat
        self.command_state.append(value)
        self.command_action.append(self._action(action))
        self.command_updates.append(updates)

    def _command_lines(self, pieces: list[str]) -> None:
        """The commands _COMMAND_LINE split off, a field at a time."""
        assert self.variable is not None
        if set(pieces[2::_GROUPS]) != {self.variable.name}:
            raise _NotFlat
        actions = pieces[1::_GROUPS]
        index = {action: self._action(action) for action in dict.fromkeys(actions)}
        self.command_action.extend(map(index.__getitem__, actions))
        self.command_state.extend(pieces[3::_GROUPS])
        self.command_updates.extend(pieces[4::_GROUPS])

    def _action(self, action: str | None) -> int:
        """The action's number, in order of first appearance."""
        assert self.variable is not None
        name = action or ""
        if name in keywords() or name == self.variable.name:
            raise _NotFlat
        return self.actions.setdefault(name, len(self.actions))

    def rewards_program(self) -> str | None:
        """The reward structures as a model text of their own, for lark: the module's header,
        its actions (in commands that never fire), then blank lines up to where they start in
        the file, so that every position stays the file's. None if the header is too long."""
        variable = self.variable
        assert variable is not None and self.rewards_text is not None
        header = [
            "mdp",
            f"module {self.module}",
            f"{variable.name} : [{variable.low}..{variable.high}] init {self.initial};",
            *(f"[{action}] false -> true;" for action in self.actions if action),
            "endmodule",
        ]
        blank = self.rewards_line - 1 - len(header)
        if blank < 0:
            return None
        return "\n".join(header) + "\n" * (blank + 1) + self.rewards_text

    # commands -> arrays -----------------------------------------------------------------------

    def _updates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per command its number of updates; per update its target value, exact numerator
        and denominator.

        parse checked every update list, so splitting the joined lists at their punctuation
        leaves a probability and a target per update: string operations on many commands at
        once, where a match per update took seconds at 10^6 states. A block of commands at a
        time, so that the strings made stay few and reuse the memory of the last block's.
        """
        assert self.variable is not None
        name = self.variable.name
        # If its letters are in no probability or target, dropping them drops just its name.
        drop_name = set(name).isdisjoint("0123456789eE")
        table = str.maketrans(":()=+'", "      ", name) if drop_name else _PUNCTUATION
        updates = self.command_updates
        counts = 1 + np.fromiter(
            map(str.count, updates, repeat("+")), dtype=np.int64, count=len(updates)
        )
        total = int(counts.sum())
        target = np.empty(total, dtype=np.int64)
        probability = np.empty(total, dtype=np.intp)  # per update, its index in numbering
        numbering = _Numbering()
        done = 0
        for first in range(0, len(updates), _BLOCK):
            block = updates[first : first + _BLOCK]
            text = "\n".join(block)
            if text.count(":") != counts[first : first + _BLOCK].sum():
                text = "\n".join(u if ":" in u else "1:" + u for u in block)  # probability one
            if not drop_name:
                text = text.replace(f"{name}'", " ")
            tokens = text.translate(table).split()
            probabilities = tokens[0::2]
            end = done + len(probabilities)
            probability[done:end] = list(map(numbering.__getitem__, probabilities))
            target[done:end] = np.array(tokens[1::2], dtype=np.int64)  # OverflowError: not flat
            done = end
        assert done == total
        numerator, denominator = _fractions(list(numbering))
        return counts, target, numerator[probability], denominator[probability]

    def build(self, max_states: int) -> Model:
        variable, initial = self.variable, self.initial
        assert variable is not None
        if not self.command_state:
            raise _NotFlat
        counts, target_value, numerator, denominator = self._updates()
        source_value = np.asarray(self.command_state, dtype=np.int64)
        if target_value.min() < variable.low or target_value.max() > variable.high:
            raise _NotFlat
        if np.abs(source_value).max() >= INT_LIMIT:
            raise _NotFlat  # the general path refuses such literals by name
        # Reachable states from the initial one, numbered by value (PRISM's order).
        values, (source, target, [start]) = _distinct(
            source_value, target_value, np.array([initial], dtype=np.int64)
        )
        graph = sp.csr_array(
            (np.ones(len(target), dtype=np.int8), (np.repeat(source, counts), target)),
            shape=(len(values), len(values)),
        )
        order = breadth_first_order(graph, start, directed=True, return_predecessors=False)
        if len(order) > max_states:
            raise _NotFlat
        reachable = np.zeros(len(values), dtype=bool)
        reachable[order] = True
        number = np.cumsum(reachable) - 1
        n = int(reachable.sum())
        # Choices: per state, unlabelled commands first, then by the action's first appearance
        # in the file, then in file order -- the general path's order.
        action_names = sorted(self.actions, key=lambda a: (a != "", self.actions[a]))
        rank = np.empty(len(self.actions), dtype=np.int64)
        rank[[self.actions[a] for a in action_names]] = np.arange(len(action_names))
        command_action = np.asarray(self.command_action, dtype=np.int64)
        command_rank = rank[command_action]
        live = np.flatnonzero(reachable[source])
        in_file_order = len(live) == len(source_value)
        if not _in_order(source[live], command_rank[live]):
            live = live[np.lexsort((live, command_rank[live], source[live]))]
            in_file_order = False
        state_of_choice = number[source[live]]
        choices_per_state = np.bincount(state_of_choice, minlength=n)
        if np.any(choices_per_state == 0):
            raise _NotFlat  # deadlocks: the general path fixes and reports them
        update_start = group_starts(counts)
        lengths = counts[live]
        transition_start = group_starts(lengths)
        gather: np.ndarray | None = None  # where each transition's update is; None: in place
        if not in_file_order:
            gather = np.repeat(update_start[live] - transition_start[:-1], lengths) + np.arange(
                int(transition_start[-1])
            )
        targets = number[target if gather is None else target[gather]]
        if not _rising_within(targets, transition_start):
            choice_of = np.repeat(np.arange(len(live)), lengths)
            order = np.lexsort((targets, choice_of))
            targets, gather = targets[order], order if gather is None else gather[order]
            same = (choice_of[1:] == choice_of[:-1]) & (targets[1:] == targets[:-1])
            if np.any(same):
                raise _NotFlat  # repeated targets are merged by the general path
        num, den = numerator, denominator
        if gather is not None:
            num, den = num[gather], den[gather]
        used_actions = np.bincount(command_action[live], minlength=len(self.actions))
        used = sorted(np.flatnonzero(used_actions).tolist(), key=lambda a: rank[a])
        remap = np.zeros(len(self.actions), dtype=np.int32)
        remap[used] = np.arange(len(used), dtype=np.int32)
        names_by_index = {index: name for name, index in self.actions.items()}
        choice_start = group_starts(choices_per_state)
        state_values = values[reachable].reshape(-1, 1)
        mdp = MDP(
            choice_start=choice_start,
            choice_action=remap[command_action[live]],
            actions=tuple(names_by_index[a] for a in used),
            transition_start=transition_start,
            transition_target=targets.astype(np.int64),
            transition_probability=num / den,
            initial_state=int(number[start]),
            variables=(variable,),
            state_values=state_values.astype(np.int32 if _fits_int32(variable) else np.int64),
            exact=ExactProbabilities(num, den),
            deadlocks=np.zeros(0, dtype=np.int64),
        )
        for label, text in self.labels.items():
            mdp.labels[label] = self._label_states(text, state_values[:, 0])
        mdp.state_names = state_names_from_comments(self.comment_text, variable, state_values)
        try:
            mdp.validate()
        except ValueError:
            raise _NotFlat from None
        return Model(
            mdp=mdp,
            warnings=[],
            rewards={},
            constants={},
            source=self.source,
            variable_types={variable.name: "int"},
            modules=(),
            synchs=tuple(a for a in action_names if a),
        )

    def _label_states(self, text: str, values: np.ndarray) -> np.ndarray:
        """A disjunction of ``s=N`` and ``(s>=A & s<=B)``, grouped by parentheses, or false.

        The intervals are marked all at once: a label can name most of 10^6 states one by one.
        """
        assert self.variable is not None
        if text == "false":
            return np.zeros(len(values), dtype=bool)
        # re.split: the text around the atoms, then each atom's groups, as flat strings
        ranges = _RANGE_ATOM.split(text)
        equals = _EQUAL_ATOM.split("#".join(ranges[::5]))
        rest = "#".join(equals[::3]).replace(" ", "")
        names = {*ranges[1::5], *ranges[3::5], *equals[1::3]}
        if names != {self.variable.name}:
            raise _NotFlat
        if not re.fullmatch(r"\(*#\)*(?:\|\(*#\)*)*", rest):
            raise _NotFlat
        depth = 0
        for char in rest:
            depth += (char == "(") - (char == ")")
            if depth < 0:
                raise _NotFlat
        if depth != 0:
            raise _NotFlat
        low = list(map(int, ranges[2::5])) + list(map(int, equals[2::3]))
        high = list(map(int, ranges[4::5])) + list(map(int, equals[2::3]))
        if max(map(abs, low + high), default=0) >= INT_LIMIT:
            raise _NotFlat
        start = np.searchsorted(values, low)
        stop = np.searchsorted(values, [h + 1 for h in high])
        some = start < stop
        cover = np.bincount(start[some], minlength=len(values) + 1)
        cover -= np.bincount(stop[some], minlength=len(values) + 1)
        return np.cumsum(cover[:-1]) > 0


_ODD_WHITESPACE = re.compile(r"[^\S \t\n\r\f]")


def _odd_whitespace(text: str) -> bool:
    """Whether the text has whitespace that PRISM's lexer does not skip.

    PRISM skips spaces, tabs, line ends and form feeds. The patterns here use Python's class of
    whitespace, which also takes the vertical tab, the separators 0x1c to 0x1f and Unicode
    spaces: such a text goes to the lark parser, which refuses them outside comments. Testing
    for single characters scans 200 MB in a tenth of a second, a pattern in 0.6 s.
    """
    if any(char in text for char in "\x0b\x1c\x1d\x1e\x1f"):
        return True
    return not text.isascii() and _ODD_WHITESPACE.search(text) is not None


def _fractions(numbers: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Exact reduced numerators and denominators of ``431/500``, ``1`` and ``0.25``."""
    limit = 1 << 53  # numerator / denominator in floats is then correctly rounded
    pairs = np.empty((len(numbers), 2), dtype=np.int64)
    for k, text in enumerate(numbers):
        if unreadable(text) is not None:
            raise _NotFlat  # before Fraction reads it: the general path refuses it by name
        value = Fraction(text)
        if not 0 < value <= 1 or value.denominator > limit:
            raise _NotFlat
        pairs[k] = value.numerator, value.denominator
    return pairs[:, 0], pairs[:, 1]


def _distinct(*arrays: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """The sorted distinct values of the arrays, and where each entry is among them.

    Values spanning at most a few times their number are marked in a table (linear time);
    sparser ones are sorted.
    """
    every = np.concatenate(arrays)
    low, high = int(every.min()), int(every.max())
    if high - low >= 4 * len(every) + 1024:
        values = unique(every)
        return values, [np.searchsorted(values, a) for a in arrays]
    present = np.zeros(high - low + 1, dtype=bool)
    present[every - low] = True
    position = np.cumsum(present) - 1
    return np.flatnonzero(present) + low, [position[a - low] for a in arrays]


def _in_order(major: np.ndarray, minor: np.ndarray) -> bool:
    """Whether the (major, minor) pairs already ascend, so that a stable sort would not move
    them: exports list states and actions in order, and sorting millions costs."""
    ahead = major[1:] > major[:-1]
    level = major[1:] == major[:-1]
    return bool(np.all(ahead | (level & (minor[1:] >= minor[:-1]))))


def _rising_within(values: np.ndarray, start: np.ndarray) -> bool:
    """Whether values rise strictly within each run ``start[k]:start[k + 1]`` (none empty):
    then they need no sort and repeat nowhere, as in exports."""
    rising = values[1:] > values[:-1]
    rising[start[1:-1] - 1] = True  # from one run to the next
    return bool(rising.all())


def _statements(text: str) -> list[str]:
    """Non-empty lines without comments; each must be one whole statement."""
    statements = []
    for raw in text.split("\n"):
        line = raw.split("//", 1)[0].strip()
        if line:
            statements.append(line)
    return statements


def _fits_int32(variable: Variable) -> bool:
    return variable.low >= -(2**31) and variable.high < 2**31
