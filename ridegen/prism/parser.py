"""PRISM text -> syntax tree, with syntax errors in words.

The grammar is ``prism.lark``; lark's LALR parser runs the transformer below while it parses
(no parse tree is built, and nothing recurses, so expressions of any depth are fine). Errors
name the file, line and column, show the line, and say what was found and what was expected in
words built from the grammar's own terminals (``';'``, ``a name``, ``an operator``...).

The lexer is lark's basic one, not the contextual one: the grammar has no context-dependent
tokens, and the contextual lexer, offering only the tokens a state accepts, would read ``->``
after ``&`` as ``-`` ``>`` (reporting the wrong token) and ``module`` as a name where a name is
expected, where PRISM reserves its keywords.
"""

from __future__ import annotations

import os
import pickle
import re
import weakref
from fractions import Fraction
from functools import cache
from importlib import resources
from typing import Any

import lark
from lark import Lark, Token, Transformer
from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from ridegen.errors import RidegenError, SourceText
from ridegen.numbers import abridged, outside_doubles, unreadable
from ridegen.prism import ast

INT_LIMIT = 1 << 62  # integer literals beyond this would overflow the vectorised evaluation
"""Decimal exponents beyond this leave the range of doubles (and 10^exponent takes ages)."""

# Terminal categories used to summarise long lists of expected tokens.
_EXPRESSION_START = {
    "NUMBER", "TRUE", "FALSE", "IDENT", "MIN", "MAX", "FUNC", "LPAR", "MINUS", "NOT", "QUOTED",
    "P", "PMIN", "PMAX", "R", "RMIN", "RMAX", "S", "E", "A", "FILTER", "F", "G", "X",
}  # fmt: skip
_OPERATORS = {
    "PLUS", "MINUS", "STAR", "SLASH", "EQ", "NE", "LT", "GT", "LE", "GE", "AND", "OR",
    "IMPLIES", "IFF", "QMARK", "U", "W", "R",
}  # fmt: skip
MDP_KEYWORDS = frozenset({"mdp", "nondeterministic"})

MODEL_TYPES: dict[str, tuple[str, str | None]] = {
    "dtmc": ("a discrete-time Markov chain", None),
    "probabilistic": ("a discrete-time Markov chain", "PRISM's older keyword for dtmc"),
    "ctmc": ("a continuous-time Markov chain", None),
    "stochastic": ("a continuous-time Markov chain", "PRISM's older keyword for ctmc"),
    "pta": ("a probabilistic timed automaton", None),
    "pomdp": ("a partially observable Markov decision process", None),
    "popta": ("a partially observable probabilistic timed automaton", None),
    "lts": ("a labelled transition system", "a PRISM model type"),
    "idtmc": ("an interval discrete-time Markov chain", "a PRISM model type"),
    "imdp": ("an interval Markov decision process", "a PRISM model type"),
    "ipomdp": ("an interval partially observable Markov decision process", "a PRISM model type"),
    "ma": ("a Markov automaton", "a Storm model type"),
    "ctmdp": ("a continuous-time Markov decision process", "a Storm and PRISM-games model type"),
    "smg": ("a stochastic multi-player game", "a PRISM-games and Storm model type"),
    "csg": ("a concurrent stochastic game", "a PRISM-games model type"),
    "stpg": ("a stochastic two-player game", "a PRISM-games model type"),
}
"""The model types ridegen refuses by name: PRISM's own (its keywords) and those of other
tools and PRISM versions, which PRISM's language does not reserve (a variable may be called
``ma``). What each is, and whose it is where that is not plain PRISM."""

_WORDS = {
    "IDENT": "a name",
    "IDENTPRIME": "a primed variable such as x'",
    "NUMBER": "a number",
    "QUOTED": 'a label in double quotes such as "goal"',
    "$END": "the end of the input",
}


# the transformer -------------------------------------------------------------------------------


def _model_type_error(token: Token) -> ast.LocatedError:
    """The refusal of a model type other than an MDP, or of a name where a model item starts
    (the syntax error PRISM would report there)."""
    word = str(token)
    known = MODEL_TYPES.get(word)
    if known is None:
        expected = _describe_expected(_model_item_starts())
        return _refuse(token, f"syntax error: found the name '{word}', expected {expected}")
    what, whose = known
    return _refuse(
        token,
        f"only MDPs are supported: this model is declared '{word}', {what}"
        + (f" ({whose})" if whose else ""),
        "ridegen checks Markov decision processes: models declared 'mdp' (or "
        "'nondeterministic'), or with no model type, which PRISM reads as an MDP",
    )


FILTER_OPERATORS = (
    "min", "max", "argmin", "argmax", "count", "sum", "avg", "first", "range", "forall",
    "exists", "print", "printall", "state",
)  # fmt: skip
"""PRISM's filter operators (its manual's "Filters")."""

FILTER_ALIASES = {"+": "sum", "&": "forall", "|": "exists"}


def _pos(token: Token | ast.Node) -> dict[str, int]:
    return {"line": token.line or 0, "column": token.column or 0}


def _refuse(token: Token | ast.Node, message: str, hint: str | None = None) -> ast.LocatedError:
    return ast.LocatedError(message, token.line, token.column, hint)


def _time_bound(children: list[Any]) -> ast.TimeBound:
    first = children[0]
    if first.type == "LSQB":
        return ast.TimeBound("[]", children[1], children[2], **_pos(first))
    op = str(first)
    if op in ("<=", "<"):
        return ast.TimeBound(op, None, children[1], **_pos(first))
    return ast.TimeBound(op, children[1], None, **_pos(first))


def _query(spec: tuple[str | None, ast.Expr | None, str | None]) -> dict[str, Any]:
    relation, bound, query = spec
    return {"relation": relation, "bound": bound, "query": query}


class _ToAst(Transformer):
    """Callbacks named after the grammar's rules and aliases; each returns an AST node."""

    # expressions -------------------------------------------------------------------------

    def number(self, children: list[Token]) -> ast.Literal:
        token = children[0]
        text = str(token)
        refused = unreadable(text)
        if refused is not None:
            raise _refuse(token, f"the number {abridged(text)} {refused}")
        if any(c in text for c in ".eE"):
            mantissa, _, exponent = text.lower().partition("e")
            value = Fraction(mantissa) * Fraction(10) ** int(exponent or 0)
            problem = outside_doubles(value)
            if problem is not None:
                raise _refuse(token, f"the number {abridged(text)} is {problem}")
            return ast.Literal(value, text, **_pos(token))
        value_int = int(text)
        if value_int >= INT_LIMIT:
            raise _refuse(token, f"the integer {text} is too large")
        return ast.Literal(value_int, text, **_pos(token))

    def true(self, children: list[Token]) -> ast.Literal:
        return ast.Literal(True, "true", **_pos(children[0]))

    def false(self, children: list[Token]) -> ast.Literal:
        return ast.Literal(False, "false", **_pos(children[0]))

    def identifier(self, children: list[Token]) -> ast.Ident:
        return ast.Ident(str(children[0]), **_pos(children[0]))

    def label_reference(self, children: list[Token]) -> ast.LabelRef:
        return ast.LabelRef(str(children[0])[1:-1], **_pos(children[0]))

    def parenthesised(self, children: list[Any]) -> ast.Paren:
        return ast.Paren(children[1], **_pos(children[0]))

    def call(self, children: list[Any]) -> ast.Expr:
        if children[0].type == "FUNC":
            name_token, args = children[1], children[2]
        else:
            name_token, args = children[0], children[1]
        name = str(name_token)
        if name == "multi":
            return ast.MultiOp(tuple(args), **_pos(name_token))
        return ast.Call(name, tuple(args), **_pos(name_token))

    def arguments(self, children: list[ast.Expr]) -> list[ast.Expr]:
        return children

    def unary(self, children: list[Any]) -> ast.Unary:
        return ast.Unary(str(children[0]), children[1], **_pos(children[0]))

    def binary(self, children: list[Any]) -> ast.Binary:
        left, op, right = children
        return ast.Binary(str(op), left, right, **_pos(op))

    def ite(self, children: list[Any]) -> ast.Ite:
        condition, qmark, then, otherwise = children
        return ast.Ite(condition, then, otherwise, **_pos(qmark))

    def time_bound(self, children: list[Any]) -> ast.TimeBound:
        return _time_bound(children)

    def temporal_unary(self, children: list[Any]) -> ast.TemporalUnary:
        op, bound, operand = children
        return ast.TemporalUnary(str(op), operand, bound, **_pos(op))

    def temporal_binary(self, children: list[Any]) -> ast.TemporalBinary:
        left, op, bound, right = children
        return ast.TemporalBinary(str(op), left, right, bound, **_pos(op))

    def bound_spec(self, children: list[Any]) -> tuple[str | None, ast.Expr | None, str | None]:
        return (str(children[0]), children[1], None)

    def query_spec(self, children: list[Token]) -> tuple[str | None, ast.Expr | None, str | None]:
        word = str(children[0])
        return (None, None, "=" if word == "=" else word)

    def probability(self, children: list[Any]) -> ast.Expr:
        keyword, spec, path, filtered = children
        if filtered is not None:
            return filtered
        return ast.ProbabilityOp(path=path, **_query(spec), **_pos(keyword))

    def probability_short(self, children: list[Any]) -> ast.Expr:
        keyword, path, filtered = children
        if filtered is not None:
            return filtered
        query = "min" if keyword.type == "PMIN" else "max"
        return ast.ProbabilityOp(None, None, query, path, **_pos(keyword))

    def reward_index(self, children: list[ast.Expr]) -> ast.Expr:
        return children[0]

    def reward(self, children: list[Any]) -> ast.Expr:
        keyword, index, spec, path, filtered = children
        if filtered is not None:
            return filtered
        return ast.RewardOp(index=index, path=path, **_query(spec), **_pos(keyword))

    def reward_short(self, children: list[Any]) -> ast.Expr:
        keyword, path, filtered = children
        if filtered is not None:
            return filtered
        query = "min" if keyword.type == "RMIN" else "max"
        return ast.RewardOp(None, None, None, query, path, **_pos(keyword))

    def cumulative(self, children: list[Any]) -> ast.RewardPath:
        keyword, _, bound = children
        return ast.RewardPath("C", bound, **_pos(keyword))

    def instantaneous(self, children: list[Any]) -> ast.RewardPath:
        return ast.RewardPath("I", children[2], **_pos(children[0]))

    def steady_reward(self, children: list[Token]) -> ast.RewardPath:
        return ast.RewardPath("S", None, **_pos(children[0]))

    def filter_suffix(self, children: list[Any]) -> ast.Unsupported:
        return ast.Unsupported("a filter in P[ ... {...} ]", **_pos(children[0]))

    def steady_state(self, children: list[Any]) -> ast.Unsupported:
        return ast.Unsupported(
            "the steady-state operator S",
            "ridegen checks reachability properties",
            **_pos(children[0]),
        )

    def ctl(self, children: list[Any]) -> ast.Unsupported:
        return ast.Unsupported(f"the CTL operator {children[0]}", **_pos(children[0]))

    def filter(self, children: list[Any]) -> ast.FilterOp:
        keyword, written, operand, states = children
        operator = FILTER_ALIASES.get(str(written), str(written))
        if operator not in FILTER_OPERATORS:
            raise _refuse(
                written,
                f'unknown filter operator "{written}"',
                "use one of " + ", ".join(FILTER_OPERATORS) + " (+, & and | stand for sum, "
                "forall and exists)",
            )
        return ast.FilterOp(operator, str(written), operand, states, **_pos(keyword))

    def single_expression(self, children: list[ast.Expr]) -> ast.Expr:
        return children[0]

    # models ------------------------------------------------------------------------------

    def model(self, children: list[Any]) -> ast.ModelFile:
        model = ast.ModelFile()
        for item in children:
            if isinstance(item, ast.ModelType):
                model.types.append(item)
            elif isinstance(item, ast.ConstantDecl):
                model.constants.append(item)
            elif isinstance(item, ast.FormulaDecl):
                model.formulas.append(item)
            elif isinstance(item, ast.LabelDecl):
                model.labels.append(item)
            elif isinstance(item, ast.VariableDecl):
                model.globals.append(item)
            elif isinstance(item, ast.Module | ast.RenamedModule):
                model.modules.append(item)
            elif isinstance(item, ast.RewardStruct):
                model.rewards.append(item)
            else:  # pragma: no cover - every item rule returns one of the above
                raise AssertionError(f"unexpected model item {item!r}")
        return model

    def model_type(self, children: list[Token]) -> ast.ModelType:
        keyword = children[0]
        if str(keyword) not in MDP_KEYWORDS:
            raise _model_type_error(keyword)
        return ast.ModelType(str(keyword), **_pos(keyword))

    def other_model_type(self, children: list[Token]) -> ast.ModelType:
        raise _model_type_error(children[0])

    def constant_kind(self, children: list[Any]) -> tuple[str, Token]:
        keyword = children[0]
        if keyword.type in ("RATE", "PROB"):
            return "double", keyword
        subtype = children[1] if len(children) > 1 else None
        return (str(subtype) if subtype is not None else "int"), keyword

    def constant(self, children: list[Any]) -> ast.ConstantDecl:
        (kind, _), name, value = children
        return ast.ConstantDecl(str(name), kind, value, **_pos(name))

    def formula(self, children: list[Any]) -> ast.FormulaDecl:
        _, name, value = children
        return ast.FormulaDecl(str(name), value, **_pos(name))

    def label(self, children: list[Any]) -> ast.LabelDecl:
        _, name, value = children
        return ast.LabelDecl(str(name)[1:-1], value, **_pos(name))

    def unquoted_label(self, children: list[Any]) -> ast.LabelDecl:
        name = children[1]
        raise _refuse(name, f'label names must be in double quotes: label "{name}" = ...')

    def global_variable(self, children: list[Any]) -> ast.VariableDecl:
        return children[1]

    def declaration(self, children: list[Any]) -> ast.VariableDecl:
        name, (low, high), _, init = children
        return ast.VariableDecl(str(name), low, high, init, **_pos(name))

    def range_type(self, children: list[Any]) -> tuple[ast.Expr, ast.Expr]:
        return children[1], children[2]

    def bool_type(self, children: list[Token]) -> tuple[None, None]:
        return None, None

    def clock_type(self, children: list[Token]) -> tuple[None, None]:
        raise _refuse(children[0], "clock variables are not supported (they belong to PTAs)")

    def int_type(self, children: list[Token]) -> tuple[None, None]:
        raise _refuse(
            children[0],
            "unbounded integer variables are not supported",
            "give the variable a range, e.g. x : [0..10];",
        )

    def invariant(self, children: list[Any]) -> None:
        raise _refuse(
            children[0], "invariant ... endinvariant is not supported (it belongs to PTAs)"
        )

    def module(self, children: list[Any]) -> ast.Module:
        keyword, name, *rest = children
        rest = [item for item in rest if item is not None]
        variables = tuple(item for item in rest if isinstance(item, ast.VariableDecl))
        commands = tuple(item for item in rest if isinstance(item, ast.Command))
        return ast.Module(str(name), variables, commands, **_pos(keyword))

    def command(self, children: list[Any]) -> ast.Command:
        bracket, action, guard, updates = children
        return ast.Command(str(action or ""), guard, tuple(updates), **_pos(bracket))

    def single_update(self, children: list[Any]) -> list[ast.Update]:
        update = children[0]
        return [ast.Update(None, update.assignments, line=update.line, column=update.column)]

    def weighted_updates(self, children: list[Any]) -> list[ast.Update]:
        return children

    def weighted_update(self, children: list[Any]) -> ast.Update:
        probability, update = children
        return ast.Update(probability, update.assignments, **_pos(probability))

    def update(self, children: list[ast.Assignment]) -> ast.Update:
        return ast.Update(None, tuple(children), **_pos(children[0]))

    def no_change(self, children: list[Token]) -> ast.Update:
        return ast.Update(None, (), **_pos(children[0]))

    def assignment(self, children: list[Any]) -> ast.Assignment:
        variable, value = children
        return ast.Assignment(str(variable)[:-1], value, **_pos(variable))

    def renamed_module(self, children: list[Any]) -> ast.RenamedModule:
        keyword, name, base, *rest = children
        renamings = tuple(item for item in rest if isinstance(item, ast.Renaming))
        return ast.RenamedModule(
            str(name),
            str(base),
            renamings,
            base_line=base.line,
            base_column=base.column,
            **_pos(keyword),
        )

    def renaming(self, children: list[Token]) -> ast.Renaming:
        old, new = children
        return ast.Renaming(str(old), str(new), **_pos(old))

    def rewards(self, children: list[Any]) -> ast.RewardStruct:
        keyword, name, *rest = children
        items = tuple(item for item in rest if isinstance(item, ast.RewardItem))
        return ast.RewardStruct(None if name is None else str(name)[1:-1], items, **_pos(keyword))

    def reward_item(self, children: list[Any]) -> ast.RewardItem:
        action, guard, value = children
        if action is None:
            return ast.RewardItem(None, guard, value, **_pos(guard))
        token, name = action
        return ast.RewardItem(name, guard, value, **_pos(token))

    def reward_action(self, children: list[Any]) -> tuple[Token, str]:
        return children[0], str(children[1] or "")

    def init_block(self, children: list[Any]) -> None:
        raise _refuse(
            children[0],
            "init ... endinit blocks are not supported",
            "give each variable its initial value with 'init' in its declaration",
        )

    def system_block(self, children: list[Any]) -> None:
        raise _refuse(
            children[0],
            "system ... endsystem is not supported",
            "ridegen composes all modules in parallel, synchronising on shared actions",
        )

    def observables(self, children: list[Any]) -> None:
        raise _refuse(children[0], "observables are not supported (they belong to POMDPs)")

    def observable(self, children: list[Any]) -> None:
        raise _refuse(children[0], "observables are not supported (they belong to POMDPs)")

    # properties --------------------------------------------------------------------------

    def properties(self, children: list[Any]) -> ast.PropertiesFile:
        result = ast.PropertiesFile()
        for item in children:
            if isinstance(item, ast.PropertyDecl):
                result.properties.append(item)
            elif isinstance(item, ast.ConstantDecl):
                result.constants.append(item)
            elif isinstance(item, ast.LabelDecl):
                result.labels.append(item)
        return result

    def property(self, children: list[Any]) -> ast.PropertyDecl:
        name, value = children
        start = name if name is not None else value
        return ast.PropertyDecl(None if name is None else str(name)[1:-1], value, **_pos(start))


# the parser ---------------------------------------------------------------------------------


def _grammar_text() -> str:
    return resources.files("ridegen.prism").joinpath("prism.lark").read_text(encoding="utf-8")


@cache
def keywords() -> frozenset[str]:
    """The words PRISM reserves: the grammar's keyword terminals (``MDP: "mdp"``)."""
    found = re.findall(r'^[A-Z_]+:\s*"([A-Za-z]+)"\s*$', _grammar_text(), re.M)
    return frozenset(found)


@cache
def _parser() -> Lark:
    """The LALR parser; its tables are cached per user (lark checks the grammar's hash)."""
    options: dict[str, Any] = {
        "parser": "lalr",
        "lexer": "basic",
        "start": ["model", "properties", "single_expression"],
        "transformer": _ToAst(),
        "maybe_placeholders": True,
    }
    cache_file = _cache_file()
    if cache_file is not None:
        try:
            return Lark(_grammar_text(), cache=cache_file, **options)
        except (OSError, EOFError, pickle.UnpicklingError):
            pass
    return Lark(_grammar_text(), **options)


def _cache_file() -> str | None:
    if os.environ.get("RIDEGEN_NO_CACHE"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "ridegen")
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
    except OSError:
        return None
    return os.path.join(folder, f"prism-grammar-lark-{lark.__version__}.cache")


@cache
def _terminal_words() -> dict[str, str]:
    words = dict(_WORDS)
    for terminal in _parser().terminals:
        if terminal.name in words:
            continue
        if terminal.pattern.type == "str":
            words[terminal.name] = f"'{terminal.pattern.value}'"
    return words


@cache
def _model_item_starts() -> set[str]:
    """The terminals a model item can start with (a name is read as a model type there)."""
    return set(_parser().parse_interactive("", start="model").accepts())


@cache
def _after_model_item_name() -> int:
    """The parser's state after a name where a model item starts."""
    interactive = _parser().parse_interactive("", start="model")
    interactive.feed_token(Token("IDENT", "name"))
    return interactive.parser_state.position


def _describe_expected(expected: set[str]) -> str:
    names = set(expected)
    parts: list[str] = []
    if {"IDENT", "NUMBER"} <= names:
        names -= _EXPRESSION_START
        parts.append("an expression")
    if len(names & _OPERATORS) >= 3:
        names -= _OPERATORS
        parts.append("an operator")
    words = _terminal_words()
    order = {terminal.name: i for i, terminal in enumerate(_parser().terminals)}
    listed = [words.get(name, name) for name in sorted(names, key=lambda n: order.get(n, -1))]
    parts = listed + parts
    if not parts:
        return "something else"
    if len(parts) > 8:
        parts = [*parts[:7], "..."]
    if len(parts) == 1:
        return parts[0]
    return ", ".join(parts[:-1]) + " or " + parts[-1]


def _describe_found(token: Token) -> str:
    if token.type == "$END":
        return "the end of the input"
    text = str(token)
    if token.type == "IDENT":
        return f"the name '{text}'"
    if token.type == "IDENTPRIME":
        return f"the primed name '{text}'"
    if token.type == "NUMBER":
        return f"the number {text}"
    if token.type == "QUOTED":
        return f"the label {text}"
    if text.isidentifier():
        return f"the keyword '{text}'"
    return f"'{text}'"


def _end_position(source: SourceText) -> tuple[int, int]:
    return source.position_of(len(source.text.rstrip()))


def _acceptable(error: UnexpectedToken) -> set[str]:
    """The terminals the parser could take here, given its whole stack.

    LALR shares one state among contexts, so ``error.expected`` lists tokens that are only valid
    elsewhere; lark's interactive parser replays each terminal against the real stack instead.
    """
    try:
        accepted = set(error.interactive_parser.accepts())
    except Exception:  # the replay can fail where the grammar refuses a construct
        return set(error.expected)
    return accepted or set(error.expected)


_CALL_IN_BOUND = (
    "a name in a step bound is never a function call (F<=k (b) is k steps to b, as in "
    "PRISM): put a call in parentheses, e.g. F<=(floor(k/2))"
)


def _time_bound_hint(error: UnexpectedToken) -> str | None:
    """A hint where a step bound was meant to call a function: F<=floor(k/2), C<=floor(k)."""
    try:
        stack = list(error.interactive_parser.parser_state.value_stack)
    except Exception:
        return None
    # C<=floor(k) or I=floor(k): a name ends a reward bound, and "(" cannot follow it.
    kinds = [item.type if isinstance(item, Token) else None for item in stack[-3:]]
    if (
        error.token.type == "LPAR"
        and kinds[:2] in (["C", "LE"], ["I", "EQ"])
        and isinstance(stack[-1], ast.Ident)
    ):
        return _CALL_IN_BOUND
    # F<=floor(k/2) "b": the name was the bound, and (k/2) became the operand.
    for at in range(len(stack) - 2, max(len(stack) - 4, -1), -1):
        bound = stack[at]
        if isinstance(bound, ast.TimeBound):
            value = bound.high if bound.high is not None else bound.low
            after = stack[at + 1]
            opened = isinstance(after, ast.Paren) or (
                isinstance(after, Token) and after.type == "LPAR"
            )
            return _CALL_IN_BOUND if isinstance(value, ast.Ident) and opened else None
    return None


def _name_before(error: UnexpectedToken) -> Token | None:
    """The name a model item started with, where the token after it cannot follow it: the name
    is at fault (``x : [0..1];`` outside a module), not what follows."""
    try:
        state = error.interactive_parser.parser_state
        top = state.value_stack[-1] if state.value_stack else None
        position = state.position
    except Exception:
        return None
    if isinstance(top, Token) and top.type == "IDENT" and position == _after_model_item_name():
        return top
    return None


def _syntax_error(source: SourceText, error: UnexpectedInput) -> RidegenError:
    if isinstance(error, UnexpectedToken):
        name = _name_before(error)
        if name is not None:
            return located(source, _model_type_error(name))
        token = error.token
        expected = _describe_expected(_acceptable(error))
        if token.type == "$END":
            line, column = _end_position(source)
            return source.error(
                f"syntax error: unexpected end of input, expected {expected}", line, column
            )
        found = _describe_found(token)
        hint = _time_bound_hint(error)
        if token.type == "RENAME":
            hint = (
                "'<-' is one token, as in PRISM (renaming in a system block): for less than "
                "a negative number, write x < -1"
            )
        return source.error(
            f"syntax error: found {found}, expected {expected}", token.line, token.column, hint
        )
    if isinstance(error, UnexpectedCharacters):
        char = source.text[error.pos_in_stream] if error.pos_in_stream < len(source.text) else ""
        shown = repr(char) if not char.isprintable() or char in "'\"" else f"'{char}'"
        hint = None
        if char == '"':
            hint = 'labels are written "name", with a letter or _ first, and no spaces'
        elif char == "#":
            hint = "PRISM's #...# preprocessor is not supported"
        return source.error(
            f"syntax error: unexpected character {shown}", error.line, error.column, hint
        )
    return source.error(
        f"syntax error: {error}", getattr(error, "line", None), getattr(error, "column", None)
    )


def _parse(source: SourceText, start: str) -> Any:
    try:
        return _parser().parse(source.text, start=start)
    except UnexpectedInput as e:
        raise _syntax_error(source, e) from None
    except ast.LocatedError as e:
        raise source.error(e.message, e.line, e.column, e.hint) from None


def parse_model(source: SourceText) -> ast.ModelFile:
    """Parse a model file (``.nm``/``.prism``) into its syntax tree."""
    return _parse(source, "model")


_properties_trees: weakref.WeakKeyDictionary[SourceText, ast.PropertiesFile] = (
    weakref.WeakKeyDictionary()
)


def parse_properties_file(source: SourceText) -> ast.PropertiesFile:
    """Parse a properties file (``.pctl``/``.props``) or a ``--prop`` text, once per source:
    a check reads it for its constants, for the states it settles and for its properties, in
    each run of an experiment."""
    tree = _properties_trees.get(source)
    if tree is None:
        tree = _properties_trees[source] = _parse(source, "properties")
    return tree


def parse_expression(source: SourceText) -> ast.Expr:
    """Parse a lone expression, e.g. the value of a ``--const``."""
    return _parse(source, "single_expression")


def located(source: SourceText, error: ast.LocatedError) -> RidegenError:
    """The RidegenError for an error found at a position of ``source``."""
    return source.error(error.message, error.line, error.column, error.hint)
