"""Readers for what PRISM writes: logs, -exportresults tables and -exportstrat action lists.

PRISM is the reference users compare ridegen with, so its outputs are read as PRISM wrote them
(3.x to 4.x), keeping what PRISM claims about each number: `(exact)`, `(exact floating point)`
or `(+/- E estimated; rel err R)`. The diff needs that claim to choose a fair tolerance.

Logs are read line by line. A property's block starts at `Model checking:` (or `Simulating:`)
and collects `Model constants:` / `Property constants:` (one block per constant value in an
experiment), then its `Result:` or `Error:` line. An `Error:` while PRISM builds the model, or
outside any block, stops PRISM's whole run: it is kept as the model error. A block that ends
without a result (a truncated log) is kept as an incomplete result rather than dropped, so a
diff can say what is missing. Result lines whose value is not a single number or truth value
(ranges over several initial states, Pareto sets, rational functions) are kept with
``value=None`` and their raw text.

Export-results tables (plain and CSV list forms, and PRISM's comment form) must be well formed:
a cell that is not a PRISM value is refused with its position. Those files carry no accuracy
claim; fractions `p/q` come only from PRISM's exact engines and count as exact.

In every form, a number ridegen cannot read faithfully is refused with its position rather
than rounded: more than 1000 digits (100,000 for each part of an exact fraction) or a decimal
exponent beyond ±400 (as everywhere in ridegen), or a double beyond what doubles hold (`1e400`
would read as Infinity, `1e-400` as 0; PRISM prints doubles as Java does, never so).
"""

from __future__ import annotations

import csv
import re
import sys
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Literal

from ridegen.errors import RidegenError, SourceText
from ridegen.numbers import (
    MAX_DIGITS,
    MAX_EXPONENT,
    MAX_FRACTION_DIGITS,
    abridged,
    outside_doubles,
    unreadable,
)

ConstantValue = int | float | bool | str
Value = float | Fraction | bool

Accuracy = Literal[
    "exact", "exact floating point", "bounded", "estimated", "probabilistic", "unstated"
]

EXPECTED_KINDS = (
    "a PRISM log (starting 'PRISM' and '====='), an -exportresults table (a 'Result' header) "
    "or an -exportstrat action list (lines like '(0)=a1')"
)
_WHAT_TO_GIVE = (
    "give the log PRISM printed (prism model.nm props.pctl > prism.log), "
    "or a file PRISM wrote with -exportresults or -exportstrat"
)


@dataclass(frozen=True)
class PrismResult:
    """One result PRISM reported: a property (at one set of constant values) and its value."""

    name: str | None
    text: str | None
    constants: dict[str, ConstantValue]
    value: Value | None
    exact: bool
    accuracy: Accuracy
    error_estimate: float | None
    relative_error: float | None
    error: str | None
    line: int
    raw: str = ""
    confidence: float | None = None
    explanation: str | None = None
    incomplete: bool = False
    warnings: tuple[str, ...] = ()


@dataclass
class PrismOutput:
    """Everything read from one PRISM output file."""

    kind: Literal["log", "results", "strategy"]
    form: str
    results: list[PrismResult] = field(default_factory=list)
    model_error: str | None = None
    model_error_position: tuple[int, int] | None = None
    model_error_line: int | None = None
    strategy: list[tuple[str, str]] = field(default_factory=list)
    version: str | None = None
    properties: list[tuple[str | None, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    name: str | None = None
    strategy_positions: list[tuple[int, int, int]] = field(default_factory=list)
    """(line, column of the state, column of the action) of each strategy entry."""
    constant_positions: dict[tuple[str, str], tuple[int, int]] = field(default_factory=dict)
    """(name, value as written) -> (line, column) where PRISM's output first gives it."""
    lines: list[str] = field(default_factory=list, repr=False)
    """The file's lines, for excerpts in errors found after reading (diff's pairing)."""

    def excerpt(self, line: int) -> tuple[int, str | None]:
        """The column where the text of ``line`` starts, and the line (None if unknown)."""
        if not 1 <= line <= len(self.lines):
            return 1, None
        text = self.lines[line - 1]
        return len(text) - len(text.lstrip()) + 1, text

    def constant_values(self) -> list[dict[str, ConstantValue]]:
        """The distinct constant values PRISM used, in order: what ridegen must check too."""
        seen: list[dict[str, ConstantValue]] = []
        for result in self.results:
            if result.constants not in seen:
                seen.append(dict(result.constants))
        return seen

    def constant_position(self, name: str, value: ConstantValue) -> tuple[int, int, str] | None:
        """Where the output first gives ``name`` the value ``value``: (line, column, text)."""
        for (known, text), (line, column) in self.constant_positions.items():
            read = _constant_value(text)
            if known == name and type(read) is type(value) and read == value:
                return line, column, text
        return None


def read_prism_output(source: SourceText) -> PrismOutput:
    """Read a PRISM log, results table or strategy; refuse anything else with a position."""
    lines = [line.rstrip("\r\n") for line in source.lines]
    if lines:
        lines[0] = lines[0].lstrip("\ufeff")
    first = _first_nonblank(lines, 0)
    output = _read_kind(lines, first, source)
    output.lines = lines
    return output


def _read_kind(lines: list[str], first: int | None, source: SourceText) -> PrismOutput:
    if first is None:
        raise source.error(
            f"empty file: expected {EXPECTED_KINDS}",
            hint=_WHAT_TO_GIVE,
        )
    if _looks_like_log(lines, first):
        return _read_log(lines, source)
    head = lines[first].strip()
    if head.startswith("// RESULT"):
        return _read_results_comment(lines, source)
    if _looks_like_results(lines, first):
        return _read_results_table(lines, source)
    if _STRATEGY_RE.match(head) or _STRATEGY_OLD_RE.match(head):
        return _read_strategy(lines, source)
    shown = head if len(head) <= 60 else head[:57] + "..."
    raise source.error(
        f"not a PRISM output: found '{shown}', expected {EXPECTED_KINDS}",
        line=first + 1,
        column=len(lines[first]) - len(lines[first].lstrip()) + 1,
        hint=_WHAT_TO_GIVE,
    )


# ---------------------------------------------------------------------------------------------
# Values as PRISM prints them (Java's Double.toString, BigRational, Boolean)

_NUMBER = r"-?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_VALUE_RE = re.compile(
    rf"(?P<value>true|false|-?Infinity|NaN|-?\d+/\d+|{_NUMBER})(?P<rest>(?:\s*\([^()]*\))*)\s*$"
)
_GROUP_RE = re.compile(r"\(([^()]*)\)")
_BOUND_RE = re.compile(
    rf"^\+/-\s*(?P<err>{_NUMBER}|Infinity|NaN)"
    rf"(?P<kind>\s+estimated|\s+with probability\s+(?P<prob>{_NUMBER}))?"
    rf"(?:;\s*rel err\s*(?P<rel>{_NUMBER}|Infinity|NaN))?\s*$"
)
_NUMBER_RE = re.compile(rf"^{_NUMBER}$")
_POSITION_RE = re.compile(r"line (\d+), column (\d+)")
_NAME_RE = re.compile(r'^"([^"]*)"\s*:\s*(.*)$')


@dataclass(frozen=True)
class _Parsed:
    value: Value | None
    exact: bool
    accuracy: Accuracy
    error_estimate: float | None = None
    relative_error: float | None = None
    confidence: float | None = None
    explanation: str | None = None
    problem: tuple[str, str, str] | None = None
    """The number, why it cannot be read as written and a hint (value is then None): the
    caller, which knows the position, refuses it."""


def _number(text: str, exact: bool) -> float | Fraction:
    if "/" in text:
        return Fraction(text)
    if text in ("Infinity", "-Infinity", "NaN"):
        return float(text.replace("Infinity", "inf").replace("NaN", "nan"))
    return Fraction(text) if exact else float(text)


_UNREADABLE_HINT = (
    f"ridegen reads numbers of at most {MAX_DIGITS} digits (fractions p/q: {MAX_FRACTION_DIGITS} "
    f"each), with exponents within ±{MAX_EXPONENT}"
)
_DOUBLES_HINT = "PRISM prints doubles as Java does, from 4.9E-324 to 1.8E308"


def _number_problem(word: str, exact: bool) -> tuple[str, str] | None:
    """Why a number cannot be read as written, and a hint; or None. A fraction of denominator
    0, too many digits or too large an exponent to expand (:func:`unreadable`), or, unless
    exact, beyond doubles; an exact value beyond the largest double could not be compared in
    doubles either."""
    if word in ("Infinity", "-Infinity", "NaN"):
        return None
    if re.fullmatch(r"-?\d+/0+", word):
        return "has denominator 0", "PRISM prints an infinite or undefined value as Infinity or NaN"
    limit = MAX_FRACTION_DIGITS if "/" in word else MAX_DIGITS
    for part in word.lstrip("-").split("/"):
        why = unreadable(part, limit)
        if why is not None:
            return why, _UNREADABLE_HINT
    value = Fraction(word)
    if exact:
        if abs(value) > sys.float_info.max:
            return "is outside the range of doubles", _DOUBLES_HINT
        return None
    beyond = outside_doubles(value)
    return None if beyond is None else (f"is {beyond}", _DOUBLES_HINT)


def _problem_error(source: SourceText, parsed: _Parsed, line: int, column: int) -> RidegenError:
    """The error for a result whose number cannot be read as written (at line, column)."""
    assert parsed.problem is not None
    word, why, hint = parsed.problem
    return source.error(f"the number {abridged(word)} {why}", line, column, hint)


def _parse_value(text: str) -> _Parsed | None:
    """A PRISM result value with its parenthesised claims, or None if it is not one value."""
    match = _VALUE_RE.fullmatch(text.strip())
    if match is None:
        return None
    word = match.group("value")
    claims = _GROUP_RE.findall(match.group("rest"))
    accuracy: Accuracy = "unstated"
    error_estimate = relative_error = confidence = None
    explanations: list[str] = []
    for claim in claims:
        claim = claim.strip()
        bound = _BOUND_RE.match(claim)
        if claim == "exact":
            accuracy = "exact"
        elif claim == "exact floating point":
            accuracy = "exact floating point"
        elif bound is not None:
            error_estimate = float(_number(bound.group("err"), False))
            if bound.group("rel") is not None:
                relative_error = float(_number(bound.group("rel"), False))
            kind = bound.group("kind") or ""
            if "estimated" in kind:
                accuracy = "estimated"
            elif "probability" in kind:
                accuracy = "probabilistic"
                confidence = float(bound.group("prob"))
            else:
                accuracy = "bounded"
        elif accuracy == "exact" and _NUMBER_RE.match(claim):
            continue  # the decimal PRISM prints beside an exact fraction
        else:
            explanations.append(claim)
    explanation = "; ".join(explanations) or None
    if word in ("true", "false"):
        return _Parsed(word == "true", accuracy == "exact", accuracy, explanation=explanation)
    exact = accuracy == "exact" or "/" in word
    if exact and accuracy == "unstated":
        accuracy = "exact"
    problem = _number_problem(word, exact)
    if problem is not None:
        return _Parsed(None, exact, accuracy, problem=(word, *problem))
    return _Parsed(
        _number(word, exact),
        exact,
        accuracy,
        error_estimate,
        relative_error,
        confidence,
        explanation,
    )


def _constant_value(text: str) -> ConstantValue:
    text = text.strip()
    if text in ("true", "false"):
        return text == "true"
    if not _NUMBER_RE.match(text) or unreadable(text) is not None:
        return text  # too long a number is refused by _read_constant, which knows where
    if re.fullmatch(r"-?\d+", text):
        return int(text)
    return float(text)


def _read_constant(
    out: PrismOutput, source: SourceText, name: str, text: str, line: int, columns: tuple[int, int]
) -> ConstantValue:
    """One constant's value; ``columns`` are those of its name (kept for later errors about
    the constant) and of its value. A number that cannot be read as written is refused."""
    value_column = columns[1] + len(text) - len(text.lstrip())
    text = text.strip()
    problem = None
    if _NUMBER_RE.match(text):
        problem = _number_problem(text, exact=bool(re.fullmatch(r"-?\d+", text)))
    if problem is not None:
        why, hint = problem
        raise source.error(
            f"the value of the constant {name}, {abridged(text)}, {why}", line, value_column, hint
        )
    out.constant_positions.setdefault((name, text), (line, columns[0]))
    return _constant_value(text)


def _parse_constants(
    text: str, out: PrismOutput, source: SourceText, line: int, offset: int
) -> dict[str, ConstantValue]:
    """`K=2,N=3` (PRISM's Values.toString) as a dict; ``offset`` is the 0-based column of
    ``text`` in its line."""
    constants: dict[str, ConstantValue] = {}
    start = 0
    for part in text.split(","):
        written, sep, value = part.partition("=")
        name = written.strip()
        if sep and name:
            at = offset + start
            columns = (at + len(written) - len(written.lstrip()) + 1, at + len(written) + 2)
            constants[name] = _read_constant(out, source, name, value, line, columns)
        start += len(part) + 1
    return constants


def _split_name(text: str) -> tuple[str | None, str]:
    match = _NAME_RE.match(text.strip())
    if match is None:
        return None, text.strip()
    return match.group(1), match.group(2).strip()


def _position(message: str) -> tuple[int, int] | None:
    found = _POSITION_RE.findall(message)
    if not found:
        return None
    line, column = found[-1]
    return int(line), int(column)


def _first_nonblank(lines: list[str], start: int) -> int | None:
    for index in range(start, len(lines)):
        if lines[index].strip():
            return index
    return None


# ---------------------------------------------------------------------------------------------
# Logs


def _looks_like_log(lines: list[str], first: int) -> bool:
    if lines[first].strip() == "PRISM":
        following = _first_nonblank(lines, first + 1)
        if following is not None and re.fullmatch(r"=+", lines[following].strip()):
            return True
    return any(line.startswith(("Model checking: ", "Simulating: ", "Result: ")) for line in lines)


@dataclass
class _Block:
    line: int
    name: str | None
    text: str | None
    constants: dict[str, ConstantValue] = field(default_factory=dict)
    building: bool = False
    warnings: list[str] = field(default_factory=list)
    done: bool = False

    def without_value(
        self, line: int, error: str | None = None, raw: str = "", incomplete: bool = False
    ) -> PrismResult:
        """The block's result when PRISM gave none: an error, or a log cut short."""
        return PrismResult(
            name=self.name,
            text=self.text,
            constants=dict(self.constants),
            value=None,
            exact=False,
            accuracy="unstated",
            error_estimate=None,
            relative_error=None,
            error=error,
            line=line,
            raw=raw,
            incomplete=incomplete,
            warnings=tuple(self.warnings),
        )


def _read_log(lines: list[str], source: SourceText) -> PrismOutput:
    out = PrismOutput(kind="log", form="log", name=source.name)
    block: _Block | None = None
    in_catalogue = False

    def finish(current: _Block | None) -> None:
        if current is not None and not current.done:
            out.results.append(current.without_value(current.line, incomplete=True))

    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if in_catalogue:
            entry = re.match(r"^\((\d+)\)\s+(.*)$", text)
            if entry is not None:
                out.properties.append(_split_name(entry.group(2)))
                continue
            in_catalogue = False
        if out.version is None and text.startswith("Version:"):
            out.version = text[len("Version:") :].strip() or None
        elif re.fullmatch(r"\d+ propert(?:y|ies):", text):
            in_catalogue = True
        elif text.startswith(("Model checking: ", "Simulating: ")):
            finish(block)
            name, prop = _split_name(text.split(":", 1)[1])
            block = _Block(number, name, prop)
        elif text.startswith(("Model constants: ", "Property constants: ")):
            if block is not None:
                offset = len(line) - len(line.lstrip()) + text.index(":") + 1
                given = text.split(":", 1)[1]
                block.constants.update(_parse_constants(given, out, source, number, offset))
        elif text.startswith("Building model"):
            if block is not None:
                block.building = True
        elif text.startswith("Time for model construction"):
            if block is not None:
                block.building = False
        elif text.startswith("Warning: "):
            warning = text[len("Warning: ") :]
            if block is not None and not block.done:
                block.warnings.append(warning)
            else:
                out.warnings.append(warning)
        elif text.startswith("Result: "):
            raw = text[len("Result: ") :]
            parsed = _parse_value(raw)
            if parsed is not None and parsed.problem is not None:
                indent = len(line) - len(line.lstrip()) + len("Result: ")
                column = indent + len(raw) - len(raw.lstrip()) + 1
                raise _problem_error(source, parsed, number, column)
            if block is None or block.done:
                block = _Block(number, None, None)
            out.results.append(
                PrismResult(
                    name=block.name,
                    text=block.text,
                    constants=dict(block.constants),
                    value=parsed.value if parsed else None,
                    exact=parsed.exact if parsed else False,
                    accuracy=parsed.accuracy if parsed else "unstated",
                    error_estimate=parsed.error_estimate if parsed else None,
                    relative_error=parsed.relative_error if parsed else None,
                    error=None,
                    line=number,
                    raw=raw,
                    confidence=parsed.confidence if parsed else None,
                    explanation=parsed.explanation if parsed else None,
                    warnings=tuple(block.warnings),
                )
            )
            block.done = True
        elif text.startswith("Error: "):
            message = text[len("Error: ") :]
            if block is not None and block.done:
                out.warnings.append(f"Error: {message}")
                continue
            if block is None or block.building:
                out.model_error = message
                out.model_error_position = _position(message)
                out.model_error_line = number
            if block is not None:
                out.results.append(block.without_value(number, error=message, raw=text))
                block.done = True
    finish(block)
    return out


# ---------------------------------------------------------------------------------------------
# Export-results tables: `prism ... -exportresults file[:csv]`

_MATRIX_HEAD_RE = re.compile(r'^"?(?:.*, )?[A-Za-z_]\w*(?:\\[A-Za-z_]\w*)?:"?$')


def _is_header(text: str) -> bool:
    return text == "Result" or text.endswith(("\tResult", ", Result"))


def _looks_like_results(lines: list[str], first: int) -> bool:
    head = lines[first].strip()
    if _is_header(head):
        return True
    if head.endswith(":") or (head.startswith('"') and head.endswith('"') and len(head) > 1):
        following = _first_nonblank(lines, first + 1)
        if following is None:
            return False
        nxt = lines[following].strip()
        return _is_header(nxt) or bool(_MATRIX_HEAD_RE.match(nxt)) or "\t" in nxt
    return False


def _matrix_error(source: SourceText, line: int) -> Exception:
    return source.error(
        "this -exportresults file is in matrix form, which ridegen does not read",
        line=line,
        column=1,
        hint="export the results as a list: -exportresults file.txt or file.csv:csv "
        "(without ':matrix')",
    )


def _unquote_csv(text: str, source: SourceText, line: int) -> str:
    try:
        fields = next(csv.reader([text]))
    except csv.Error as e:
        raise source.error(f"bad CSV property line: {e}", line=line, column=1) from None
    if len(fields) != 1:
        raise source.error(
            "bad CSV property line: expected one quoted property", line=line, column=1
        )
    return fields[0]


def _read_results_table(lines: list[str], source: SourceText) -> PrismOutput:
    out = PrismOutput(kind="results", form="plain", name=source.name)
    index = _first_nonblank(lines, 0)
    while index is not None:
        name: str | None = None
        text: str | None = None
        head = lines[index].strip()
        if not _is_header(head):
            if _MATRIX_HEAD_RE.match(head) and _is_matrix_row(lines, index + 1):
                raise _matrix_error(source, index + 1)
            if head.endswith(":"):
                name, text = _split_name(head[:-1])
            elif head.startswith('"') and head.endswith('"') and len(head) > 1:
                out.form = "csv"
                name, text = _split_name(_unquote_csv(head, source, index + 1))
            else:
                raise source.error(
                    f"expected a property line (ending in ':') or a 'Result' header, "
                    f"found '{head}'",
                    line=index + 1,
                    column=1,
                )
            index += 1
            if index >= len(lines) or not lines[index].strip():
                raise source.error(
                    "expected the 'Result' header of an -exportresults table after the property",
                    line=index + 1 if index < len(lines) else index,
                    column=1,
                )
            head = lines[index].strip()
            if not _is_header(head):
                if _MATRIX_HEAD_RE.match(head):
                    raise _matrix_error(source, index + 1)
                raise source.error(
                    f"expected the 'Result' header of an -exportresults table, found '{head}'",
                    line=index + 1,
                    column=1,
                )
        separator = "\t"
        if head != "Result":
            separator = "\t" if head.endswith("\tResult") else ", "
            if separator == ", ":
                out.form = "csv"
        names = head.split(separator)[:-1] if head != "Result" else []
        header_line = index + 1
        index += 1
        rows = 0
        while index < len(lines) and lines[index].strip():
            out.results.append(
                _read_row(lines[index], index + 1, names, separator, name, text, source, out)
            )
            rows += 1
            index += 1
        if rows == 0:
            raise source.error(
                "the 'Result' header has no result rows below it",
                line=header_line,
                column=1,
                hint="the file may be truncated; re-export the results from PRISM",
            )
        index = _first_nonblank(lines, index)
    return out


def _is_matrix_row(lines: list[str], index: int) -> bool:
    return index < len(lines) and ("\t" in lines[index] or ", " in lines[index])


def _read_row(
    line: str,
    number: int,
    names: list[str],
    separator: str,
    name: str | None,
    text: str | None,
    source: SourceText,
    out: PrismOutput,
) -> PrismResult:
    fields = line.strip().split(separator, len(names)) if names else [line.strip()]
    if len(fields) != len(names) + 1:
        raise source.error(
            f"expected {len(names) + 1} columns ({', '.join([*names, 'Result'])}), "
            f"found {len(fields)}",
            line=number,
            column=1,
        )
    indent = len(line) - len(line.lstrip())
    constants: dict[str, ConstantValue] = {}
    start = indent
    for constant, value in zip(names, fields[:-1], strict=True):
        column = start + len(value) - len(value.lstrip()) + 1
        constants[constant] = _read_constant(
            out, source, constant, value, number, (column, start + 1)
        )
        start += len(value) + len(separator)
    cell = fields[-1].strip()
    prefix = separator.join(fields[:-1]) + separator if names else ""
    column = indent + len(prefix) + 1
    base = {
        "name": name,
        "text": text,
        "constants": constants,
        "line": number,
        "raw": cell,
        "error_estimate": None,
        "relative_error": None,
    }
    if cell.startswith("Error:"):
        return PrismResult(
            **base,
            value=None,
            exact=False,
            accuracy="unstated",
            error=cell[len("Error:") :].strip(),
        )
    if cell == "null":
        return PrismResult(
            **base, value=None, exact=False, accuracy="unstated", error=None, incomplete=True
        )
    parsed = _parse_value(cell)
    if parsed is not None and parsed.problem is not None:
        raise _problem_error(source, parsed, number, column)
    if parsed is None or "(" in cell:
        raise source.error(
            f"'{cell}' is not a PRISM result value (expected a number, a fraction p/q, "
            "true/false, Infinity, NaN or an Error: message)",
            line=number,
            column=column,
        )
    return PrismResult(
        **base, value=parsed.value, exact=parsed.exact, accuracy=parsed.accuracy, error=None
    )


_COMMENT_RE = re.compile(r"^//\s*RESULT\s*(?:\((?P<constants>[^()]*)\))?\s*:\s*(?P<value>.*)$")


def _read_results_comment(lines: list[str], source: SourceText) -> PrismOutput:
    """PRISM's `:comment` form: `// RESULT (K=2): 0.5` lines, then the property they belong to."""
    out = PrismOutput(kind="results", form="comment", name=source.name)
    pending: list[tuple[int, dict[str, ConstantValue], str]] = []

    def flush(name: str | None, text: str | None) -> None:
        for number, constants, cell in pending:
            out.results.append(_comment_result(number, constants, cell, name, text, source))
        pending.clear()

    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        match = _COMMENT_RE.match(text)
        if match is not None:
            offset = len(line) - len(line.lstrip()) + max(match.start("constants"), 0)
            given = match.group("constants") or ""
            constants = _parse_constants(given, out, source, number, offset)
            pending.append((number, constants, match.group("value").strip()))
        elif text.startswith("//"):
            continue
        elif pending:
            flush(*_split_name(text.rstrip(";")))
        else:
            raise source.error(
                f"expected a '// RESULT: value' line before the property '{text}'",
                line=number,
                column=1,
            )
    flush(None, None)
    return out


def _comment_result(
    number: int,
    constants: dict[str, ConstantValue],
    cell: str,
    name: str | None,
    text: str | None,
    source: SourceText,
) -> PrismResult:
    base = {
        "name": name,
        "text": text,
        "constants": constants,
        "line": number,
        "raw": cell,
        "error_estimate": None,
        "relative_error": None,
    }
    if cell.startswith("Error"):
        error = cell.split(":", 1)[1].strip() if ":" in cell else cell
        return PrismResult(**base, value=None, exact=False, accuracy="unstated", error=error)
    parsed = _parse_value(cell)
    column = source.lines[number - 1].find(cell) + 1
    if parsed is not None and parsed.problem is not None:
        raise _problem_error(source, parsed, number, column)
    if parsed is None:
        raise source.error(
            f"'{cell}' is not a PRISM result value (expected a number, a fraction p/q, "
            "true/false, Infinity, NaN or an Error: message)",
            line=number,
            column=column,
        )
    return PrismResult(
        **base, value=parsed.value, exact=parsed.exact, accuracy=parsed.accuracy, error=None
    )


# ---------------------------------------------------------------------------------------------
# Strategies: `prism ... -exportstrat file` (actions). 4.8+ prints `(1,0)=a`; older `3:a`.

_STRATEGY_RE = re.compile(r"^(\([^()]*\))=(.*)$")
_STRATEGY_OLD_RE = re.compile(r"^(\d+)[=:](.*)$")
"""The older form names states by their index in PRISM's state list (sorted by value)."""


def _read_strategy(lines: list[str], source: SourceText) -> PrismOutput:
    out = PrismOutput(kind="strategy", form="actions", name=source.name)
    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text:
            continue
        match = _STRATEGY_RE.match(text) or _STRATEGY_OLD_RE.match(text)
        if match is None:
            raise source.error(
                f"expected a strategy entry 'state=action' like '(0)=a1', found '{text}'",
                line=number,
                column=len(line) - len(line.lstrip()) + 1,
            )
        out.strategy.append((match.group(1), match.group(2).strip()))
        indent = len(line) - len(line.lstrip())
        action = match.start(2) + len(match.group(2)) - len(match.group(2).lstrip())
        out.strategy_positions.append((number, indent + 1, indent + action + 1))
    return out
