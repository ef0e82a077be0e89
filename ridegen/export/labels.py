"""Label names and specifications in the environment's property names.

PRISM reserves S, R, U, F, G, X, W, P, E, A, C, I (and more) as keywords, so ``label "S"`` is a
syntax error in PRISM 4.10. Every property P is therefore exported as the label ``"is_P"``
(``ridegen.regions.label_name``), one uniform rule for road maps and generic MDPs alike.

So that users can still write specifications as the paper does, :func:`translate_property`
rewrites a PRISM property whose bare names are the environment's properties into one that uses
the exported labels: ``Pmax=? [ (S | R) U D ]`` becomes ``Pmax=? [ ("is_S" | "is_R") U "is_D" ]``.
A small tokenizer keeps everything else verbatim: quoted labels, numbers, operators, comments
and spacing. A name that is also a PRISM operator is read by its place in the formula: ``U``
between two formulas is "until", ``U`` where a formula is expected is the property U.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

from ridegen.errors import RidegenError, SourceText
from ridegen.prism.parser import parse_properties_file
from ridegen.regions import label_name

_TOKEN = re.compile(
    r"""
    (?P<space>\s+)
  | (?P<comment>//[^\n]*)
  | (?P<string>"[^"\n]*")
  | (?P<number>(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op><=>|=>|<=|>=|!=|->|[()\[\]{}!&|=<>+\-*/?:;,'])
    """,
    re.VERBOSE,
)

QUANTIFIERS = frozenset({"P", "Pmax", "Pmin", "S", "R", "Rmax", "Rmin", "E", "A"})
UNARY_TEMPORAL = frozenset({"F", "G", "X"})
BINARY_TEMPORAL = frozenset({"U", "W", "R"})
REWARD_PATHS = frozenset({"C", "I"})
NEUTRAL_KEYWORDS = frozenset({"max", "min"})
OPERAND_KEYWORDS = frozenset({"true", "false"})
FUNCTIONS = frozenset({"floor", "ceil", "round", "pow", "mod", "log", "filter", "func", "multi"})
_COMPARISONS = frozenset({"<", "<=", ">", ">=", "="})
_QUANTIFIER_FOLLOWERS = _COMPARISONS | {"[", "{"}
_OPERAND_ENDS = frozenset({")", "]", "}"})


@dataclass(frozen=True)
class _Token:
    kind: str
    text: str
    start: int


def _tokens(source: SourceText) -> list[_Token]:
    text = source.text
    tokens: list[_Token] = []
    position = 0
    while position < len(text):
        match = _TOKEN.match(text, position)
        if match is None:
            line, column = source.position_of(position)
            raise source.error(
                f"unexpected character '{text[position]}' in the property", line, column
            )
        kind = match.lastgroup or "op"
        tokens.append(_Token(kind, match.group(), position))
        position = match.end()
    return tokens


MAX_READINGS = 64
"""How many readings of ambiguous operator names (``F U D``) ``translate_property`` tries."""


def translate_property(text: str, properties: Iterable[str], name: str = "<property>") -> str:
    """Rewrite the bare property names of a PRISM property as the exported labels.

    F, G or X before a formula is the operator; but with a property F, ``F U D`` is well
    formed only as ``"is_F" U "is_D"``. Where the operator reading fails or leaves an
    operator without its formula, the readings of such names as properties are tried; if
    none fits, the first reading stands (its error, or its text passed through).
    """
    source = SourceText(text, name)
    known = list(properties)
    tokens = _tokens(source)
    first = _read(source, tokens, known, frozenset())
    tried, queue = 1, [(frozenset[int](), first.ambiguous)]
    while not first.fits and queue and tried < MAX_READINGS:
        as_property, ambiguous = queue.pop(0)
        for position in sorted(p for p in ambiguous if p > max(as_property, default=-1)):
            chosen = as_property | {position}
            reading = _read(source, tokens, known, chosen)
            tried += 1
            if reading.fits:
                return _parsed(source, tokens, reading)
            queue.append((chosen, reading.ambiguous))
    if first.error is not None:
        raise first.error
    return _parsed(source, tokens, first)


def _parsed(source: SourceText, tokens: list[_Token], reading: _Reading) -> str:
    """The translation, once the property grammar reads it: a syntax error is reported at
    its place in the text as written (a name and its label differ in length)."""
    translated = reading.text
    try:
        parsed = parse_properties_file(SourceText(translated, source.name))
    except RidegenError as e:
        if e.line is None or e.column is None:
            raise
        lines = translated.split("\n")
        offset = sum(len(line) + 1 for line in lines[: e.line - 1]) + e.column - 1
        at = len(source.text)
        written = 0  # where each token starts in the translation
        for token, piece in zip(tokens, reading.pieces, strict=True):
            length = len(piece)
            if offset < written + length:
                at = token.start + min(offset - written, len(token.text) - 1)
                break
            written += length
        line, column = source.position_of(at)
        raise source.error(e.message, line, column, e.hint) from None
    if not parsed.properties:
        raise source.error("expected a property, found none", 1, 1)
    return translated


@dataclass(frozen=True)
class _Reading:
    """One reading of a property: its translation or error, whether every operator has its
    formula, and the places of F, G, X that could also be read as properties."""

    pieces: tuple[str, ...]  # each token's translation
    error: RidegenError | None
    complete: bool
    ambiguous: frozenset[int]

    @property
    def text(self) -> str:
        return "".join(self.pieces)

    @property
    def fits(self) -> bool:
        return self.error is None and self.complete


def _read(
    source: SourceText, tokens: list[_Token], known: list[str], as_property: frozenset[int]
) -> _Reading:
    """Translate, reading the F, G, X at the places ``as_property`` as properties."""
    known_set = set(known)
    significant = [k for k, token in enumerate(tokens) if token.kind not in ("space", "comment")]
    replacement: dict[int, str] = {}
    ambiguous: set[int] = set()
    complete = True
    expect_operand = True
    skip_bound_until = -1

    def next_text(position: int) -> str | None:
        return tokens[significant[position + 1]].text if position + 1 < len(significant) else None

    def next_kind(position: int) -> str | None:
        return tokens[significant[position + 1]].kind if position + 1 < len(significant) else None

    def failed(token: _Token, message: str, hint: str | None = None) -> _Reading:
        line, column = source.position_of(token.start)
        error = source.error(message, line, column, hint)
        return _Reading((), error, False, frozenset(ambiguous))

    def bound_end(position: int) -> int:
        """The last token of a time bound right after a temporal operator (or position)."""
        following = next_text(position)
        if following in _COMPARISONS and position + 2 < len(significant):
            return position + 2
        if following == "[":
            end = position + 1
            while end < len(significant) and tokens[significant[end]].text != "]":
                end += 1
            return end
        return position

    for position, k in enumerate(significant):
        token = tokens[k]
        if position <= skip_bound_until:
            continue
        if token.kind != "name":
            if (expect_operand and token.text in (")", "]")) or (
                not expect_operand and token.text in ("(", "!")
            ):
                complete = False  # an operator without its formula, or two formulas in a row
            if token.kind in ("string", "number") or token.text in _OPERAND_ENDS:
                expect_operand = False
            else:
                expect_operand = True
            continue
        word = token.text
        following = next_text(position)
        if expect_operand and word in QUANTIFIERS and following in _QUANTIFIER_FOLLOWERS:
            continue
        if (
            expect_operand
            and word in REWARD_PATHS
            and (following in _COMPARISONS or following == "]")
        ):
            # R=? [ C<=5 ], R=? [ I=5 ], R=? [ C ]: reward path operators, not properties
            skip_bound_until = bound_end(position)
            expect_operand = False
            continue
        if expect_operand and word in UNARY_TEMPORAL and position not in as_property:
            starts_operand = next_kind(position) in ("name", "string", "number") or following in (
                "(",
                "!",
            )
            if (
                starts_operand
                or following in _COMPARISONS
                or following == "["
                or word not in known_set
            ):
                if word in known_set:
                    ambiguous.add(position)
                skip_bound_until = bound_end(position)
                continue
        if word in NEUTRAL_KEYWORDS and not (expect_operand and word in known_set):
            expect_operand = True
            continue
        if not expect_operand:
            if word in BINARY_TEMPORAL:
                skip_bound_until = bound_end(position)
                expect_operand = True
                continue
            return failed(
                token,
                f"expected an operator such as &, |, U or ] before '{word}'",
                hint="between two formulas write an operator, e.g. (S | R) U D",
            )
        if word in known_set:
            replacement[k] = f'"{label_name(word)}"'
            expect_operand = False
            continue
        if word in OPERAND_KEYWORDS:
            expect_operand = False
            continue
        if word in FUNCTIONS and following == "(":
            continue
        listing = ", ".join(known) if known else "none"
        return failed(
            token,
            f"unknown property '{word}'; the environment's properties are {listing}",
            hint='bare names are properties; quote a label to pass it through, e.g. "init"',
        )
    pieces = tuple(replacement.get(k, token.text) for k, token in enumerate(tokens))
    return _Reading(pieces, None, complete, frozenset(ambiguous))


def label_table(properties: Iterable[str]) -> list[tuple[str, str]]:
    """(property, exported label) for each property, in order."""
    return [(prop, label_name(prop)) for prop in properties]
