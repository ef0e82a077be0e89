"""PRISM's explicit model files -> Model: what ``prism -exportmodel`` writes, checked directly.

- ``BASE.tra``: ``states choices transitions``, then ``s c t p [action]`` per transition;
- ``BASE.lab``: ``0="init" 1="deadlock" 2="goal" ...``, then ``s: 0 2 ...`` per labelled state;
- ``BASE.sta`` (optional): ``(x,y,b)``, then ``i:(1,0,true)`` per state; without it, properties
  can refer to labels only.

Probabilities are read as exact rationals (PRISM writes decimals), kept exact when every
distribution sums to exactly 1, and otherwise as floats within PRISM's tolerance of 1e-5.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from ridegen.arrays import group_starts
from ridegen.errors import RidegenError, SourceText
from ridegen.files import read_source
from ridegen.mdp import MDP, ExactProbabilities, Variable
from ridegen.prism.model import Model

SUFFIXES = (".tra", ".all")
SUM_TOLERANCE = 1e-5  # PRISM's default -sumroundoff

_NUMBER = r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?(?:/[0-9]+)?"
_TRANSITION = re.compile(rf"\s*([0-9]+)\s+([0-9]+)\s+([0-9]+)\s+({_NUMBER})(?:\s+(\S+))?\s*")
_HEADER = re.compile(r"\s*([0-9]+)\s+([0-9]+)\s+([0-9]+)\s*")
_LABEL_DECLARATION = re.compile(r'\s*([0-9]+)="([^"]*)"')
_LABELLED = re.compile(r"\s*([0-9]+)\s*:((?:\s+[0-9]+)*)\s*")
_STATE = re.compile(r"\s*([0-9]+)\s*:\s*\((.*)\)\s*")


def is_explicit(path: str) -> bool:
    return Path(path).suffix in SUFFIXES


def load_explicit(path: str, max_states: int) -> Model:
    """Read BASE.tra, BASE.lab and (if present) BASE.sta for a path to BASE.tra or BASE.all."""
    base = Path(path).with_suffix("")
    transitions = read_source(base.with_suffix(".tra"), "transitions file")
    labels_file = base.with_suffix(".lab")
    if not labels_file.exists():
        raise RidegenError(
            f"the labels file {labels_file} is missing",
            file=transitions.name,
            hint="PRISM's explicit models come as BASE.tra and BASE.lab (and BASE.sta)",
        )
    labels = read_source(labels_file, "labels file")
    states_file = base.with_suffix(".sta")
    states = read_source(states_file, "states file") if states_file.exists() else None
    return _Reader(transitions, labels, states, max_states).model()


@dataclass
class _Transitions:
    source: np.ndarray
    choice: np.ndarray
    target: np.ndarray
    texts: list[str]
    actions: list[str]
    lines: np.ndarray


class _Reader:
    def __init__(
        self,
        transitions: SourceText,
        labels: SourceText,
        states: SourceText | None,
        max_states: int,
    ) -> None:
        self.transitions = transitions
        self.labels = labels
        self.states = states
        self.max_states = max_states
        self.warnings: list[str] = []

    def model(self) -> Model:
        n, n_choices, rows = self._read_transitions()
        mdp = self._mdp(n, n_choices, rows)
        initial, label_arrays, deadlocks = self._read_labels(n)
        mdp.initial_state = initial
        mdp.labels = label_arrays
        mdp.deadlocks = deadlocks
        variable_types: dict[str, str] = {}
        if self.states is not None:
            mdp.variables, mdp.state_values = self._read_states(n)
            variable_types = {v.name: "bool" if v.is_bool else "int" for v in mdp.variables}
        mdp.validate()
        return Model(
            mdp=mdp,
            warnings=self.warnings,
            rewards={},
            constants={},
            source=self.transitions,
            variable_types=variable_types,
        )

    # .tra ----------------------------------------------------------------------------------

    def _read_transitions(self) -> tuple[int, int, _Transitions]:
        source = self.transitions
        lines = source.lines
        if not lines or _HEADER.fullmatch(lines[0]) is None:
            raise source.error(
                "expected the header 'STATES CHOICES TRANSITIONS' of an MDP's .tra file",
                1,
                1,
                hint="ridegen reads PRISM's explicit files of MDPs (prism -exportmodel)",
            )
        n, n_choices, n_transitions = (int(x) for x in _HEADER.fullmatch(lines[0]).groups())  # type: ignore[union-attr]
        if n < 1 or n > self.max_states:
            raise source.error(
                f"the model has {n:,} states; ridegen's limit is {self.max_states:,}"
                if n > self.max_states
                else "the model has no states",
                1,
                1,
                hint="raise the limit with --max-states" if n > self.max_states else None,
            )
        body = [(k, line) for k, line in enumerate(lines[1:], start=2) if line.strip()]
        if len(body) != n_transitions:
            raise source.error(
                f"the header announces {n_transitions} transitions, the file has {len(body)}",
                1,
                1,
            )
        sources, choices, targets, texts, actions, numbers = [], [], [], [], [], []
        for number, line in body:
            match = _TRANSITION.fullmatch(line)
            if match is None:
                raise source.error(
                    "expected a transition 'STATE CHOICE TARGET PROBABILITY [ACTION]'",
                    number,
                    1,
                )
            s, c, t, p, action = match.groups()
            for value, limit, what, column in ((s, n, "state", match.start(1)),
                                               (t, n, "target", match.start(3))):  # fmt: skip
                if int(value) >= limit:
                    raise source.error(
                        f"{what} {value} is outside 0..{limit - 1}", number, column + 1
                    )
            sources.append(int(s))
            choices.append(int(c))
            targets.append(int(t))
            texts.append(p)
            actions.append(action or "")
            numbers.append(number)
        rows = _Transitions(
            np.asarray(sources, dtype=np.int64),
            np.asarray(choices, dtype=np.int64),
            np.asarray(targets, dtype=np.int64),
            texts,
            actions,
            np.asarray(numbers, dtype=np.int64),
        )
        return n, n_choices, rows

    def _mdp(self, n: int, n_choices: int, rows: _Transitions) -> MDP:
        source = self.transitions
        order = np.lexsort((rows.target, rows.choice, rows.source))
        s, c, t = rows.source[order], rows.choice[order], rows.target[order]
        new_choice = np.ones(len(s), dtype=bool)
        new_choice[1:] = (s[1:] != s[:-1]) | (c[1:] != c[:-1])
        repeated = ~new_choice & np.r_[False, t[1:] == t[:-1]]
        if repeated.any():
            line = int(rows.lines[order][np.argmax(repeated)])
            raise source.error("this transition repeats a target of the same choice", line, 1)
        choice_of_state = c[new_choice]
        state_of_choice = s[new_choice]
        counts = np.bincount(state_of_choice, minlength=n)
        local = np.arange(len(state_of_choice)) - np.repeat(np.cumsum(counts) - counts, counts)
        if np.any(local != choice_of_state) or len(state_of_choice) != n_choices:
            raise source.error(
                "the choices of each state must be numbered 0, 1, ... and their total must "
                "match the header",
                1,
                1,
            )
        missing = np.flatnonzero(counts == 0)
        if len(missing):
            raise source.error(f"state {int(missing[0])} has no transitions", 1, 1)
        first = np.flatnonzero(new_choice)
        transition_start = np.r_[first, len(s)].astype(np.int64)
        # actions and probabilities by their distinct texts: a model has few of them
        action_code, action_names = _codes(rows.actions)
        code = action_code[order]
        mixed = code != np.repeat(code[first], np.diff(transition_start))
        if mixed.any():
            line = int(rows.lines[order][np.argmax(mixed)])
            raise source.error("the transitions of one choice name different actions", line, 1)
        of_choice = code[first]  # actions numbered in the order the choices first take them
        used, first_use = np.unique(of_choice, return_index=True)
        by_use = used[np.argsort(first_use)]
        rank = np.zeros(len(action_names), dtype=np.int32)
        rank[by_use] = np.arange(len(by_use), dtype=np.int32)
        choice_action = rank[of_choice]
        actions = tuple(action_names[a] for a in by_use.tolist())
        text_code, texts = _codes(rows.texts)
        _, first_seen = np.unique(text_code, return_index=True)  # each text's first line
        lines = rows.lines[first_seen].tolist()
        distinct = [self._probability(x, n) for x, n in zip(texts, lines, strict=True)]
        codes = text_code[order]
        probability = np.array([float(f) for f in distinct])[codes]
        exact = self._exact(distinct, codes, transition_start, probability, rows.lines[order])
        choice_start = group_starts(counts)
        return MDP(
            choice_start=choice_start,
            choice_action=choice_action,
            actions=actions,
            transition_start=transition_start,
            transition_target=t,
            transition_probability=probability,
            initial_state=0,
            exact=exact,
        )

    def _probability(self, text: str, line: int) -> Fraction:
        try:
            value = Fraction(text)
        except (ValueError, ZeroDivisionError):
            value = None
        if value is None or not 0 < value <= 1:
            match = _TRANSITION.fullmatch(self.transitions.lines[line - 1])
            column = match.start(4) + 1 if match else 1
            if value is None:
                message, hint = f"the probability {text} is not a number", None
            else:
                message, hint = f"the probability {text} is outside (0, 1]", "PRISM omits zeros"
            raise self.transitions.error(message, line, column, hint)
        return value

    def _exact(
        self,
        distinct: list[Fraction],
        codes: np.ndarray,
        starts: np.ndarray,
        probability: np.ndarray,
        lines: np.ndarray,
    ) -> ExactProbabilities | None:
        """The exact probabilities (``distinct[codes]``) where every choice sums to exactly 1."""
        sums = np.add.reduceat(probability, starts[:-1])
        bad = np.abs(sums - 1.0) > SUM_TOLERANCE
        if bad.any():
            c = int(np.argmax(bad))
            raise self.transitions.error(
                f"the probabilities of this choice sum to {float(sums[c])!r}, not 1",
                int(lines[starts[c]]),
                1,
            )
        if _sum_to_one(distinct, codes, starts):
            packed = ExactProbabilities.from_fractions(distinct)
            return ExactProbabilities(packed.numerator[codes], packed.denominator[codes])
        # Decimals that do not add up to exactly 1 (0.3333333333333333 three times): floats,
        # normalised within PRISM's tolerance, and no exact results.
        probability /= np.repeat(sums, np.diff(starts))
        self.warnings.append(
            "the probabilities are decimals that do not all sum to exactly 1: checked in "
            "floating point, normalised within 1e-5 (PRISM accepts them so, and computes with "
            "them as written)"
        )
        return None

    # .lab ----------------------------------------------------------------------------------

    def _read_labels(self, n: int) -> tuple[int, dict[str, np.ndarray], np.ndarray]:
        source = self.labels
        lines = source.lines
        declarations = _LABEL_DECLARATION.findall(lines[0]) if lines else []
        if not declarations or _LABEL_DECLARATION.sub("", lines[0]).strip():
            raise source.error('expected the header 0="init" 1="deadlock" ... of a .lab file', 1, 1)
        names: dict[int, str] = {}
        for k, name in declarations:
            if int(k) in names or name in names.values():
                twice = f"label number {k}" if int(k) in names else f'the label "{name}"'
                raise source.error(f"{twice} is declared twice in the header", 1, 1)
            names[int(k)] = name
        arrays = {name: np.zeros(n, dtype=bool) for name in names.values()}
        line_of: dict[int, int] = {}
        for number, line in enumerate(lines[1:], start=2):
            if not line.strip():
                continue
            match = _LABELLED.fullmatch(line)
            if match is None:
                raise source.error("expected 'STATE: LABEL LABEL ...'", number, 1)
            state = int(match.group(1))
            if state >= n:
                raise source.error(f"state {state} is outside 0..{n - 1}", number, 1)
            if state in line_of:
                raise source.error(
                    f"state {state} has a second line (the first is line {line_of[state]}): "
                    "expected one line per state",
                    number,
                    1,
                )
            line_of[state] = number
            for index in match.group(2).split():
                if int(index) not in names:
                    raise source.error(f"label number {index} is not declared", number, 1)
                arrays[names[int(index)]][state] = True
        initial = np.flatnonzero(arrays.pop("init", np.zeros(n, dtype=bool)))
        if len(initial) != 1:
            raise source.error(
                f"the model has {len(initial)} initial states; ridegen needs exactly one", 1, 1
            )
        deadlocks = np.flatnonzero(arrays.pop("deadlock", np.zeros(n, dtype=bool)))
        return int(initial[0]), arrays, deadlocks.astype(np.int64)

    # .sta ----------------------------------------------------------------------------------

    def _read_states(self, n: int) -> tuple[tuple[Variable, ...], np.ndarray]:
        source = self.states
        assert source is not None
        lines = source.lines
        header = re.fullmatch(r"\s*\((.*)\)\s*", lines[0]) if lines else None
        if header is None:
            raise source.error("expected the header (VARIABLE,VARIABLE,...) of a .sta file", 1, 1)
        names = [name.strip() for name in header.group(1).split(",")]
        values = np.zeros((n, len(names)), dtype=np.int64)
        seen = np.zeros(n, dtype=bool)
        booleans = np.zeros(len(names), dtype=bool)
        for number, line in enumerate(lines[1:], start=2):
            if not line.strip():
                continue
            match = _STATE.fullmatch(line)
            if match is None:
                raise source.error("expected 'STATE:(VALUE,VALUE,...)'", number, 1)
            state = int(match.group(1))
            parts = [part.strip() for part in match.group(2).split(",")]
            if state >= n or len(parts) != len(names):
                raise source.error(
                    f"expected a state in 0..{n - 1} with {len(names)} values", number, 1
                )
            if seen[state]:
                raise source.error(
                    f"state {state} has a second line: expected one line per state", number, 1
                )
            for k, part in enumerate(parts):
                if part in ("true", "false"):
                    booleans[k] = True
                    values[state, k] = part == "true"
                elif re.fullmatch(r"-?[0-9]+", part):
                    values[state, k] = int(part)
                else:
                    raise source.error(f"the value {part} is not an integer or Boolean", number, 1)
            seen[state] = True
        if not seen.all():
            raise source.error(f"state {int(np.argmin(seen))} has no values", 1, 1)
        variables = tuple(
            Variable(name, int(values[:, k].min()), int(values[:, k].max()), bool(booleans[k]))
            for k, name in enumerate(names)
        )
        return variables, values


def _codes(texts: list[str]) -> tuple[np.ndarray, list[str]]:
    """Each text's number among the distinct texts (in order of first appearance)."""
    number: dict[str, int] = {}
    codes = np.fromiter(
        (number.setdefault(x, len(number)) for x in texts), dtype=np.int64, count=len(texts)
    )
    return codes, list(number)


def _sum_to_one(distinct: list[Fraction], codes: np.ndarray, starts: np.ndarray) -> bool:
    """Whether every choice's fractions sum to exactly 1: in int64 over a common denominator
    where it and the sums fit (decimals: a power of ten), else with Fractions per choice."""
    widest = max(int(np.diff(starts).max(initial=0)), 1)
    common = 1
    for f in distinct:
        common = math.lcm(common, f.denominator)
        if common * widest >= 1 << 63:
            break
    if common * widest < 1 << 63:
        scaled = np.array([f.numerator * (common // f.denominator) for f in distinct], np.int64)
        return bool(np.all(np.add.reduceat(scaled[codes], starts[:-1]) == common))
    fractions = [distinct[k] for k in codes.tolist()]
    return all(
        sum(fractions[a:b], Fraction(0)) == 1 for a, b in itertools.pairwise(starts.tolist())
    )
