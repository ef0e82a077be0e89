"""The syntax tree of PRISM models and properties, as the parser produces it.

Nodes are immutable and compared by identity, so one expression may be shared by several
parents (formula expansion does this) and traversals can memoise on the node itself. Every
node carries the 1-based line and column of the text it came from, so later stages can point
at the source in their errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

Value = bool | int | Fraction | float
"""A constant's value: Fractions are exact doubles, floats inexact ones."""


class LocatedError(Exception):
    """An error at a position in a text this code does not hold; the API makes it a RidegenError."""

    def __init__(
        self,
        message: str,
        line: int | None = None,
        column: int | None = None,
        hint: str | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.line = line
        self.column = column
        self.hint = hint

    @staticmethod
    def at(node: Node, message: str, hint: str | None = None) -> LocatedError:
        return LocatedError(message, node.line or None, node.column or None, hint)


@dataclass(frozen=True, eq=False, slots=True)
class Node:
    line: int = field(default=0, kw_only=True)
    column: int = field(default=0, kw_only=True)


# expressions ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, slots=True)
class Expr(Node):
    """An expression; subclasses below."""


@dataclass(frozen=True, eq=False, slots=True)
class Literal(Expr):
    value: Value
    text: str


@dataclass(frozen=True, eq=False, slots=True)
class Ident(Expr):
    name: str


@dataclass(frozen=True, eq=False, slots=True)
class Unary(Expr):
    op: str  # '-' or '!'
    operand: Expr


@dataclass(frozen=True, eq=False, slots=True)
class Binary(Expr):
    op: str  # + - * / < > <= >= = != & | => <=>
    left: Expr
    right: Expr


@dataclass(frozen=True, eq=False, slots=True)
class Ite(Expr):
    condition: Expr
    then: Expr
    otherwise: Expr


@dataclass(frozen=True, eq=False, slots=True)
class Call(Expr):
    name: str
    args: tuple[Expr, ...]


@dataclass(frozen=True, eq=False, slots=True)
class Paren(Expr):
    inner: Expr


@dataclass(frozen=True, eq=False, slots=True)
class LabelRef(Expr):
    """A label in double quotes, as properties use them: ``"goal"``, ``"init"``."""

    name: str


@dataclass(frozen=True, eq=False, slots=True)
class TimeBound(Node):
    """A temporal operator's bound: ``<=k`` (op '<='), ``<k``, ``>=k``, ``>k``, ``=k``, ``[a,b]``"""

    op: str
    low: Expr | None
    high: Expr | None


@dataclass(frozen=True, eq=False, slots=True)
class TemporalUnary(Expr):
    op: str  # 'F', 'G' or 'X'
    operand: Expr
    bound: TimeBound | None


@dataclass(frozen=True, eq=False, slots=True)
class TemporalBinary(Expr):
    op: str  # 'U', 'W' or 'R'
    left: Expr
    right: Expr
    bound: TimeBound | None


@dataclass(frozen=True, eq=False, slots=True)
class ProbabilityOp(Expr):
    """``P>=p [ path ]`` (relation and bound set) or ``Pmax=? [ path ]`` (query 'max'/'min'/'=')."""

    relation: str | None
    bound: Expr | None
    query: str | None
    path: Expr


@dataclass(frozen=True, eq=False, slots=True)
class RewardPath(Node):
    """The contents of ``R[...]`` other than ``F b``: 'C' (with or without bound), 'I', 'S'."""

    kind: str
    bound: Expr | None


@dataclass(frozen=True, eq=False, slots=True)
class RewardOp(Expr):
    """``R{"name"}min=? [ F b ]`` and its bounded forms; index None means the first structure."""

    index: Expr | None
    relation: str | None
    bound: Expr | None
    query: str | None
    path: Expr | RewardPath


@dataclass(frozen=True, eq=False, slots=True)
class FilterOp(Expr):
    """``filter(op, operand, states)``: PRISM's filter, which reduces the operand's values over
    the states satisfying ``states`` (all states when None) to one result. ``written`` is the
    operator as given (``+``, ``&``, ``|`` are ``sum``, ``forall``, ``exists``)."""

    operator: str
    written: str
    operand: Expr
    states: Expr | None


@dataclass(frozen=True, eq=False, slots=True)
class MultiOp(Expr):
    """``multi(objective, ...)``: PRISM's multi-objective query, each objective a P operator
    (one or two of them may be queries, Pmax=? or Pmin=?; the others are bounds)."""

    objectives: tuple[Expr, ...]


@dataclass(frozen=True, eq=False, slots=True)
class Unsupported(Expr):
    """A construct of the PRISM language that ridegen parses only to refuse it by name."""

    what: str
    hint: str | None = None


# models -------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, slots=True)
class ConstantDecl(Node):
    name: str
    type: str  # 'int', 'double' or 'bool'
    value: Expr | None


@dataclass(frozen=True, eq=False, slots=True)
class FormulaDecl(Node):
    name: str
    value: Expr


@dataclass(frozen=True, eq=False, slots=True)
class LabelDecl(Node):
    name: str
    value: Expr


@dataclass(frozen=True, eq=False, slots=True)
class VariableDecl(Node):
    name: str
    low: Expr | None  # None for a Boolean variable
    high: Expr | None
    init: Expr | None


@dataclass(frozen=True, eq=False, slots=True)
class Assignment(Node):
    variable: str
    value: Expr


@dataclass(frozen=True, eq=False, slots=True)
class Update(Node):
    probability: Expr | None  # None: the single update of a command, probability 1
    assignments: tuple[Assignment, ...]


@dataclass(frozen=True, eq=False, slots=True)
class Command(Node):
    action: str  # '' for an unlabelled command
    guard: Expr
    updates: tuple[Update, ...]


@dataclass(frozen=True, eq=False, slots=True)
class Module(Node):
    name: str
    variables: tuple[VariableDecl, ...]
    commands: tuple[Command, ...]


@dataclass(frozen=True, eq=False, slots=True)
class Renaming(Node):
    old: str
    new: str


@dataclass(frozen=True, eq=False, slots=True)
class RenamedModule(Node):
    name: str
    base: str
    renamings: tuple[Renaming, ...]
    base_line: int = 0
    base_column: int = 0


@dataclass(frozen=True, eq=False, slots=True)
class RewardItem(Node):
    action: str | None  # None: a state reward; '' for ``[]``
    guard: Expr
    value: Expr


@dataclass(frozen=True, eq=False, slots=True)
class RewardStruct(Node):
    name: str | None
    items: tuple[RewardItem, ...]


@dataclass(frozen=True, eq=False, slots=True)
class ModelType(Node):
    keyword: str


@dataclass(eq=False)
class ModelFile:
    """A parsed model file, its parts in file order."""

    types: list[ModelType] = field(default_factory=list)
    constants: list[ConstantDecl] = field(default_factory=list)
    formulas: list[FormulaDecl] = field(default_factory=list)
    labels: list[LabelDecl] = field(default_factory=list)
    globals: list[VariableDecl] = field(default_factory=list)
    modules: list[Module | RenamedModule] = field(default_factory=list)
    rewards: list[RewardStruct] = field(default_factory=list)


# properties ---------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, slots=True)
class PropertyDecl(Node):
    name: str | None
    value: Expr


@dataclass(eq=False)
class PropertiesFile:
    properties: list[PropertyDecl] = field(default_factory=list)
    constants: list[ConstantDecl] = field(default_factory=list)
    labels: list[LabelDecl] = field(default_factory=list)
