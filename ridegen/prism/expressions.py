"""Typing, constant folding and evaluation of PRISM expressions.

Every traversal here is iterative (post-order over an explicit stack) and visits a shared node
once, so expressions of any depth, and formulas expanded many times over, cost no recursion.
Three evaluators share that traversal:

- typing with PRISM's rules (int, double, bool), errors pointing at the offending operator;
- scalar evaluation, exact where PRISM's exact engine is: ints stay ints, doubles from decimal
  literals are Fractions (0.1 is 1/10), and only ``log``, ``pow`` with a fractional exponent and
  the like fall back to floats; used for constants, bounds and constant folding;
- vectorised evaluation over many states at once with numpy, for guards, updates, labels and
  rewards. ``? :``, ``&``, ``|`` and ``=>`` evaluate both sides over all states, so an error that
  PRISM would only meet on the side it evaluates (``floor`` of infinity, ``mod`` by zero) is
  carried as a mask and raised only where that side is actually used.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from fractions import Fraction
from typing import Any

import numpy as np

from ridegen.prism import ast
from ridegen.prism.ast import Expr, LocatedError, Value

INT = "int"
DOUBLE = "double"
BOOL = "bool"

FUNCTIONS = ("min", "max", "floor", "ceil", "pow", "mod", "log")
_ARITY = {"min": (2, None), "max": (2, None), "floor": (1, 1), "ceil": (1, 1), "pow": (2, 2),
          "mod": (2, 2), "log": (2, 2)}  # fmt: skip
_BIG = float(1 << 62)
MAX_EXACT_EXPONENT = 4096


# traversal ------------------------------------------------------------------------------------


def children(node: Expr) -> tuple[Expr, ...]:
    """The sub-expressions of a node, in evaluation order."""
    kind = type(node)
    if kind is ast.Binary:
        return (node.left, node.right)
    if kind is ast.Unary:
        return (node.operand,)
    if kind is ast.Paren:
        return (node.inner,)
    if kind is ast.Ite:
        return (node.condition, node.then, node.otherwise)
    if kind is ast.Call:
        return node.args
    if kind is ast.TemporalUnary:
        return (node.operand,)
    if kind is ast.TemporalBinary:
        return (node.left, node.right)
    return ()


def postorder(root: Expr) -> list[Expr]:
    """All nodes below and including root, children before parents, each shared node once."""
    order: list[Expr] = []
    seen: set[int] = set()
    stack: list[tuple[Expr, bool]] = [(root, False)]
    while stack:
        node, expanded = stack.pop()
        if expanded:
            order.append(node)
            continue
        if id(node) in seen:
            continue
        seen.add(id(node))
        stack.append((node, True))
        for child in reversed(children(node)):
            if id(child) not in seen:
                stack.append((child, False))
    return order


def with_children(node: Expr, kids: list[Expr]) -> Expr:
    """A copy of node with new children (node itself if they are the same objects)."""
    old = children(node)
    if len(old) == len(kids) and all(a is b for a, b in zip(old, kids, strict=True)):
        return node
    pos = {"line": node.line, "column": node.column}
    kind = type(node)
    if kind is ast.Binary:
        return ast.Binary(node.op, kids[0], kids[1], **pos)
    if kind is ast.Unary:
        return ast.Unary(node.op, kids[0], **pos)
    if kind is ast.Paren:
        return ast.Paren(kids[0], **pos)
    if kind is ast.Ite:
        return ast.Ite(kids[0], kids[1], kids[2], **pos)
    if kind is ast.Call:
        return ast.Call(node.name, tuple(kids), **pos)
    if kind is ast.TemporalUnary:
        return ast.TemporalUnary(node.op, kids[0], node.bound, **pos)
    if kind is ast.TemporalBinary:
        return ast.TemporalBinary(node.op, kids[0], kids[1], node.bound, **pos)
    raise AssertionError(f"{kind.__name__} has no children")


def transform(root: Expr, visit: Callable[[Expr, list[Expr]], Expr]) -> Expr:
    """Rebuild bottom-up: visit(original node, its rebuilt children) gives the new node."""
    done: dict[int, Expr] = {}
    for node in postorder(root):
        done[id(node)] = visit(node, [done[id(c)] for c in children(node)])
    return done[id(root)]


def substitute(root: Expr, replacement: Callable[[ast.Ident], Expr | None]) -> Expr:
    """Replace identifiers (formulas, renamed variables, constants) by expressions."""

    def visit(node: Expr, kids: list[Expr]) -> Expr:
        if type(node) is ast.Ident:
            new = replacement(node)
            return node if new is None else new
        return with_children(node, kids)

    return transform(root, visit)


def identifiers(root: Expr) -> set[str]:
    return {node.name for node in postorder(root) if type(node) is ast.Ident}


def strip_parens(node: Expr) -> Expr:
    while type(node) is ast.Paren:
        node = node.inner
    return node


def start_of(root: Expr) -> Expr:
    """The node where an expression's text begins (a binary node's position is its operator)."""
    node = root
    while True:
        if type(node) is ast.Binary:
            node = node.left
        elif type(node) is ast.Ite:
            node = node.condition
        else:
            return node


def conjuncts(root: Expr) -> list[Expr]:
    """The operands of a top-level chain of '&' (through parentheses), left to right."""
    result: list[Expr] = []
    stack = [root]
    while stack:
        node = strip_parens(stack.pop())
        if type(node) is ast.Binary and node.op == "&":
            stack.append(node.right)
            stack.append(node.left)
        else:
            result.append(node)
    return result


# values ----------------------------------------------------------------------------------------


def type_of_value(value: Value) -> str:
    if isinstance(value, bool | np.bool_):
        return BOOL
    if isinstance(value, int):
        return INT
    return DOUBLE


def is_exact(value: Value) -> bool:
    return not isinstance(value, float)


def format_value(value: Value) -> str:
    """A value as PRISM would print it (doubles as decimals where that is exact)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, Fraction):
        as_float = float(value)
        if math.isfinite(as_float) and Fraction(as_float) == value:
            return repr(as_float)
        return f"{value.numerator}/{value.denominator}"
    return repr(value)


def literal(value: Value, at: ast.Node) -> ast.Literal:
    """A folded value as a literal (its text is only for messages, so kept cheap)."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, Fraction):
        text = (
            str(value.numerator)
            if value.denominator == 1
            else f"{value.numerator}/{value.denominator}"
        )
    else:
        text = repr(value) if isinstance(value, float) else str(value)
    return ast.Literal(value, text, line=at.line, column=at.column)


def as_double(value: Value) -> Fraction | float:
    if isinstance(value, bool):
        raise TypeError("a Boolean is not a number")
    if isinstance(value, int):
        return Fraction(value)
    return value


# typing ---------------------------------------------------------------------------------------


def _numeric(node: Expr, what: str, found: str) -> None:
    if found == BOOL:
        raise LocatedError.at(node, f"type error: {what} must be a number, found a Boolean")


def _boolean(node: Expr, what: str, found: str) -> None:
    if found != BOOL:
        raise LocatedError.at(node, f"type error: {what} must be Boolean, found {_a(found)}")


def _a(type_name: str) -> str:
    return {INT: "an int", DOUBLE: "a double", BOOL: "a Boolean"}[type_name]


_ARITHMETIC = {"+", "-", "*"}
_RELATIONS = {"<", ">", "<=", ">="}
_EQUALITY = {"=", "!="}
_LOGIC = {"&", "|", "=>", "<=>"}


def _type_step(node: Expr, kids: list[str], ident_type: Callable[[ast.Ident], str]) -> str:
    kind = type(node)
    if kind is ast.Literal:
        return type_of_value(node.value)
    if kind is ast.Ident:
        return ident_type(node)
    if kind is ast.LabelRef:
        return BOOL
    if kind is ast.Paren:
        return kids[0]
    if kind is ast.Unary:
        if node.op == "!":
            _boolean(node, "the operand of '!'", kids[0])
            return BOOL
        _numeric(node, "the operand of unary '-'", kids[0])
        return kids[0]
    if kind is ast.Binary:
        op = node.op
        left, right = kids
        if op in _ARITHMETIC or op == "/" or op in _RELATIONS:
            _numeric(node, f"the left operand of '{op}'", left)
            _numeric(node, f"the right operand of '{op}'", right)
            if op in _RELATIONS:
                return BOOL
            if op == "/":
                return DOUBLE
            return INT if left == INT and right == INT else DOUBLE
        if op in _EQUALITY:
            if (left == BOOL) != (right == BOOL):
                raise LocatedError.at(
                    node, f"type error: '{op}' compares {_a(left)} with {_a(right)}"
                )
            return BOOL
        if op in _LOGIC:
            _boolean(node, f"the left operand of '{op}'", left)
            _boolean(node, f"the right operand of '{op}'", right)
            return BOOL
        raise AssertionError(f"unknown operator {op}")
    if kind is ast.Ite:
        condition, then, otherwise = kids
        _boolean(node, "the condition of '? :'", condition)
        if (then == BOOL) != (otherwise == BOOL):
            raise LocatedError.at(
                node, f"type error: the branches of '? :' are {_a(then)} and {_a(otherwise)}"
            )
        if then == BOOL:
            return BOOL
        return INT if then == INT and otherwise == INT else DOUBLE
    if kind is ast.Call:
        return _type_call(node, kids)
    raise LocatedError.at(node, f"{_describe(node)} cannot appear here")


def _type_call(node: ast.Call, kids: list[str]) -> str:
    name = node.name
    if name not in _ARITY:
        raise LocatedError.at(
            node, f"unknown function '{name}'", "PRISM's functions are " + ", ".join(FUNCTIONS)
        )
    low, high = _ARITY[name]
    if len(kids) < low or (high is not None and len(kids) > high):
        wanted = f"{low}" if low == high else f"at least {low}"
        raise LocatedError.at(node, f"{name}() takes {wanted} arguments, found {len(kids)}")
    for i, kid in enumerate(kids):
        _numeric(node, f"argument {i + 1} of {name}()", kid)
    if name in ("min", "max"):
        return INT if all(k == INT for k in kids) else DOUBLE
    if name in ("floor", "ceil"):
        return INT
    if name == "pow":
        return INT if kids == [INT, INT] else DOUBLE
    if name == "mod":
        for i, kid in enumerate(kids):
            if kid != INT:
                raise LocatedError.at(
                    node, f"type error: argument {i + 1} of mod() must be an int, found {_a(kid)}"
                )
        return INT
    return DOUBLE  # log


def type_of(root: Expr, ident_type: Callable[[ast.Ident], str]) -> str:
    """The type of an expression; ident_type gives (or refuses) each identifier's type."""
    types: dict[int, str] = {}
    for node in postorder(root):
        types[id(node)] = _type_step(node, [types[id(c)] for c in children(node)], ident_type)
    return types[id(root)]


def _describe(node: Expr) -> str:
    kind = type(node)
    if kind is ast.ProbabilityOp:
        return "the P operator"
    if kind is ast.RewardOp:
        return "the R operator"
    if kind in (ast.TemporalUnary, ast.TemporalBinary):
        return f"the temporal operator {node.op}"
    if kind is ast.Unsupported:
        return node.what
    if kind is ast.FilterOp:
        return "filter(...)"
    if kind is ast.MultiOp:
        return "multi(...)"
    if kind is ast.LabelRef:
        return f'the label "{node.name}"'
    return kind.__name__


def check_state_expression(root: Expr, context: str, *, labels: bool) -> None:
    """Refuse, by name, what cannot appear in an expression over one state.

    context says where the expression is ("in a model", "in a state formula"); labels says
    whether quoted labels may be used (in properties, not in models).
    """
    for node in postorder(root):
        _check_node(node, context, labels)


WHOLE_PROPERTIES: dict[type, tuple[str, str]] = {
    ast.MultiOp: ("multi(...)", 'for example multi(Pmax=? [ F "goal" ], P>=0.99 [ G !"crash" ])'),
    ast.FilterOp: ("filter(...)", 'for example filter(max, Pmax=? [ F "goal" ], "start")'),
}
"""Operators that only a whole property may be: their name and an example."""


def _check_node(node: Expr, context: str, labels: bool) -> None:
    kind = type(node)
    if kind is ast.Unsupported:
        raise LocatedError.at(node, f"{node.what} is not supported", node.hint)
    if kind in WHOLE_PROPERTIES:
        name, example = WHOLE_PROPERTIES[kind]
        if context == "in a model":
            raise LocatedError.at(node, f"{name} cannot be used in a model")
        raise LocatedError.at(
            node, f"{name} cannot be used {context}: it must be a whole property", example
        )
    if kind in (ast.ProbabilityOp, ast.RewardOp):
        if context == "in a model":
            raise LocatedError.at(node, f"{_describe(node)} cannot be used in a model")
        raise LocatedError.at(
            node,
            f"{node_operator(node)} operators cannot be used {context}",
            "a property's path formula may contain bounded ones: Pmax=? [ F P>=0.9 [ G a ] ]",
        )
    if kind in (ast.TemporalUnary, ast.TemporalBinary):
        if context == "in a model":
            raise LocatedError.at(node, f"{_describe(node)} cannot be used in a model")
        raise LocatedError.at(
            node,
            f"{_describe(node)} can only appear directly inside P[ ] or R[ ]",
            "LTL-style nesting of temporal operators is not supported",
        )
    if kind is ast.LabelRef and not labels:
        raise LocatedError.at(
            node,
            f'labels ("{node.name}") cannot be used {context}',
            "use the label's expression, or a formula",
        )


def analyse(
    root: Expr,
    ident_type: Callable[[ast.Ident], str],
    constant: Callable[[ast.Ident], Value | None],
    context: str,
    *,
    labels: bool = False,
) -> tuple[str, Expr]:
    """Check, type and fold an expression in one pass: (its type, its folded form)."""
    if type(root) is ast.Literal:
        return type_of_value(root.value), root
    types: dict[int, str] = {}
    folded: dict[int, Expr] = {}
    top = children(root)
    if all(type(k) is ast.Literal or type(k) is ast.Ident for k in top):
        nodes = [*top, root]  # one level (most guards and updates): no traversal needed
    else:
        nodes = postorder(root)
    for node in nodes:
        _check_node(node, context, labels)
        kids = children(node)
        types[id(node)] = _type_step(node, [types[id(c)] for c in kids], ident_type)
        folded[id(node)] = _fold_step(node, [folded[id(c)] for c in kids], constant)
    return types[id(root)], folded[id(root)]


def node_operator(node: Expr) -> str:
    return "P" if type(node) is ast.ProbabilityOp else "R"


# scalar evaluation ---------------------------------------------------------------------------


class _Poison:
    """The result of an operation PRISM would refuse, kept until it is known to be used."""

    __slots__ = ("message", "node")

    def __init__(self, message: str, node: Expr) -> None:
        self.message = message
        self.node = node


def _first_poison(values: Iterable[Any]) -> _Poison | None:
    for value in values:
        if isinstance(value, _Poison):
            return value
    return None


def _arith(op: str, a: Value, b: Value) -> Value:
    if type(a) is int and type(b) is int:
        if op == "+":
            return a + b
        if op == "-":
            return a - b
        return a * b
    if isinstance(a, float) or isinstance(b, float):
        x, y = float(a), float(b)
    else:
        x, y = Fraction(a), Fraction(b)
    if op == "+":
        return x + y
    if op == "-":
        return x - y
    return x * y


def _divide(a: Value, b: Value) -> Value:
    if type(a) is int and type(b) is int and b != 0:
        return Fraction(a, b)
    if isinstance(a, float) or isinstance(b, float) or b == 0:
        x, y = float(a), float(b)
        if y == 0:
            if x == 0 or math.isnan(x):
                return math.nan
            return math.copysign(math.inf, x) * (math.copysign(1.0, y))
        return x / y
    return Fraction(a) / Fraction(b)


def _call(node: ast.Call, args: list[Value]) -> Value | _Poison:
    name = node.name
    if name in ("min", "max"):
        pick = min if name == "min" else max
        result = pick(args)
        if any(isinstance(a, float) for a in args):
            return float(result)
        if any(not isinstance(a, int) for a in args):
            return Fraction(result)
        return result
    if name in ("floor", "ceil"):
        x = args[0]
        if isinstance(x, float) and not math.isfinite(x):
            return _Poison(f"cannot take {name}() of {x}", node)
        return math.floor(x) if name == "floor" else math.ceil(x)
    if name == "pow":
        base, exponent = args
        if type(base) is int and type(exponent) is int:
            if exponent < 0:
                return _Poison(
                    "negative exponent in an integer pow()", node
                )  # PRISM: use pow(2.0, -1) for a double
            if exponent > MAX_EXACT_EXPONENT and abs(base) > 1:
                return _Poison(f"pow({base}, {exponent}) is too large", node)
            return base**exponent
        if (
            not isinstance(base, float)
            and not isinstance(exponent, float)
            and Fraction(exponent).denominator == 1
            and abs(exponent) <= MAX_EXACT_EXPONENT
            and not (base == 0 and exponent < 0)
        ):
            return Fraction(base) ** int(exponent)
        try:
            return math.pow(float(base), float(exponent))
        except (ValueError, OverflowError):
            return math.nan if base < 0 else math.inf
    if name == "mod":
        a, b = args
        if b <= 0:
            return _Poison(f"mod({a}, {b}) needs a positive divisor", node)
        return a % b
    # log
    x, b = (float(v) for v in args)
    try:
        return math.log(x) / math.log(b)
    except (ValueError, ZeroDivisionError):
        return math.nan


def _scalar_step(node: Expr, kids: list[Any], lookup: Callable[[ast.Ident], Value]) -> Any:
    kind = type(node)
    if kind is ast.Literal:
        return node.value
    if kind is ast.Ident:
        return lookup(node)
    if kind is ast.Paren:
        return kids[0]
    if kind is ast.Ite:
        condition, then, otherwise = kids
        if isinstance(condition, _Poison):
            return condition
        return then if condition else otherwise
    if kind is ast.Binary:
        op = node.op
        a, b = kids
        if op in ("&", "|", "=>"):  # PRISM evaluates these left to right, short-circuiting
            if isinstance(a, _Poison):
                return a
            if op == "&" and not a:
                return False
            if op == "|" and a:
                return True
            if op == "=>" and not a:
                return True
            return b
        poison = _first_poison((a, b))
        if poison is not None:
            return poison
        if op in _ARITHMETIC:
            return _arith(op, a, b)
        if op == "/":
            return _divide(a, b)
        if op == "<":
            return a < b
        if op == ">":
            return a > b
        if op == "<=":
            return a <= b
        if op == ">=":
            return a >= b
        if op == "=":
            return a == b
        if op == "!=":
            return a != b
        if op == "<=>":
            return bool(a) == bool(b)
        raise AssertionError(op)
    poison = _first_poison(kids)
    if poison is not None:
        return poison
    if kind is ast.Unary:
        return (not kids[0]) if node.op == "!" else -kids[0]
    if kind is ast.Call:
        return _call(node, kids)
    raise LocatedError.at(node, f"{_describe(node)} cannot be evaluated here")


def evaluate(root: Expr, lookup: Callable[[ast.Ident], Value]) -> Value:
    """The value of an expression, exact where possible; lookup gives each identifier's value."""
    values: dict[int, Any] = {}
    for node in postorder(root):
        values[id(node)] = _scalar_step(node, [values[id(c)] for c in children(node)], lookup)
    result = values[id(root)]
    if isinstance(result, _Poison):
        raise LocatedError.at(result.node, result.message)
    return result


def _no_lookup(node: ast.Ident) -> Value:
    raise AssertionError("folding evaluates only sub-expressions without identifiers")


def _fold_step(node: Expr, kids: list[Expr], constant: Callable[[ast.Ident], Value | None]) -> Expr:
    kind = type(node)
    if kind is ast.Ident:
        value = constant(node)
        return node if value is None else literal(value, node)
    if kind is ast.Literal or not kids:
        return node
    if kind is ast.Paren:
        return kids[0]
    if kind in (ast.Unary, ast.Binary, ast.Ite, ast.Call) and all(
        type(k) is ast.Literal for k in kids
    ):
        value = _scalar_step(node, [k.value for k in kids], _no_lookup)
        if not isinstance(value, _Poison):
            return literal(value, node)
    if kind is ast.Ite and type(kids[0]) is ast.Literal:
        return kids[1] if kids[0].value else kids[2]
    return with_children(node, kids)


def fold(root: Expr, constant: Callable[[ast.Ident], Value | None]) -> Expr:
    """Replace constants by their values and compute every sub-expression without variables."""
    return transform(root, lambda node, kids: _fold_step(node, kids, constant))


# vectorised evaluation -----------------------------------------------------------------------


class EvaluationError(Exception):
    """A vectorised evaluation met an error (e.g. floor of infinity) in the given row."""

    def __init__(self, message: str, node: Expr, row: int) -> None:
        super().__init__(message)
        self.message = message
        self.node = node
        self.row = row


Poison = tuple[Any, str, Expr]  # (mask, message, node)


def _merge(*poisons: Poison | None) -> Poison | None:
    present = [p for p in poisons if p is not None]
    if not present:
        return None
    if len(present) == 1:
        return present[0]
    mask = present[0][0]
    for p in present[1:]:
        mask = np.logical_or(mask, p[0])
    return (mask, present[0][1], present[0][2])


def _restrict(poison: Poison | None, where: Any) -> Poison | None:
    if poison is None:
        return None
    return (np.logical_and(poison[0], where), poison[1], poison[2])


def _numpy_literal(value: Value) -> Any:
    if isinstance(value, bool):
        return np.bool_(value)
    if isinstance(value, int):
        return np.int64(value)
    return np.float64(float(value))


def _is_int(x: Any) -> bool:
    return np.asarray(x).dtype.kind in "iu"


def _to_int(node: Expr, x: Any, name: str) -> tuple[Any, Poison | None]:
    bad = ~np.isfinite(x) | (np.abs(x) > _BIG)
    result = np.where(bad, 0, x).astype(np.int64)
    if np.any(bad):
        return result, (bad, f"cannot take {name}() of a non-finite or huge value", node)
    return result, None


class Vectorized:
    """An expression compiled for evaluation over many states at once.

    Calling it with a function giving each variable's column (and each label's array, for
    state formulas) returns the values as a numpy array of length n: int64, float64 or bool.
    """

    def __init__(self, root: Expr) -> None:
        self.root = root
        nodes = postorder(root)
        index = {id(node): i for i, node in enumerate(nodes)}
        self._nodes = nodes
        self._kids = [tuple(index[id(c)] for c in children(node)) for node in nodes]
        uses = [0] * len(nodes)
        for kids in self._kids:
            for k in kids:
                uses[k] += 1
        self._uses = uses
        self.variables = sorted({node.name for node in nodes if type(node) is ast.Ident})
        self.labels = sorted({node.name for node in nodes if type(node) is ast.LabelRef})
        self.constant = type(strip_parens(root)) is ast.Literal

    def __call__(
        self,
        variable: Callable[[str], np.ndarray],
        n: int,
        label: Callable[[str], np.ndarray] | None = None,
    ) -> np.ndarray:
        count = len(self._nodes)
        values: list[Any] = [None] * count
        poisons: list[Poison | None] = [None] * count
        remaining = list(self._uses)
        with np.errstate(all="ignore"):
            for i, node in enumerate(self._nodes):
                kids = self._kids[i]
                args = [values[k] for k in kids]
                arg_poisons = [poisons[k] for k in kids]
                values[i], poisons[i] = self._step(node, args, arg_poisons, variable, label)
                for k in kids:
                    remaining[k] -= 1
                    if remaining[k] == 0:
                        values[k] = None
                        poisons[k] = None
        result = np.broadcast_to(values[-1], (n,))
        poison = poisons[-1]
        if poison is not None:
            mask = np.broadcast_to(poison[0], (n,))
            if np.any(mask):
                row = int(np.argmax(mask))
                raise EvaluationError(poison[1], poison[2], row)
        return result

    @staticmethod
    def _step(
        node: Expr,
        args: list[Any],
        poisons: list[Poison | None],
        variable: Callable[[str], np.ndarray],
        label: Callable[[str], np.ndarray] | None,
    ) -> tuple[Any, Poison | None]:
        kind = type(node)
        if kind is ast.Literal:
            return _numpy_literal(node.value), None
        if kind is ast.Ident:
            return variable(node.name), None
        if kind is ast.LabelRef:
            if label is None:
                raise LocatedError.at(node, f'the label "{node.name}" cannot be used here')
            return label(node.name), None
        if kind is ast.Paren:
            return args[0], poisons[0]
        if kind is ast.Ite:
            c, a, b = args
            pc, pa, pb = poisons
            value = np.where(c, a, b)
            return value, _merge(pc, _restrict(pa, c), _restrict(pb, np.logical_not(c)))
        if kind is ast.Unary:
            if node.op == "!":
                return np.logical_not(args[0]), poisons[0]
            return np.negative(args[0]), poisons[0]
        if kind is ast.Binary:
            return _binary(node, args, poisons)
        if kind is ast.Call:
            return _vector_call(node, args, _merge(*poisons))
        raise LocatedError.at(node, f"{_describe(node)} cannot be evaluated here")


def _binary(
    node: ast.Binary, args: list[Any], poisons: list[Poison | None]
) -> tuple[Any, Poison | None]:
    a, b = args
    pa, pb = poisons
    op = node.op
    if op == "&":
        return np.logical_and(a, b), _merge(pa, _restrict(pb, a))
    if op == "|":
        return np.logical_or(a, b), _merge(pa, _restrict(pb, np.logical_not(a)))
    if op == "=>":
        return np.logical_or(np.logical_not(a), b), _merge(pa, _restrict(pb, a))
    poison = _merge(pa, pb)
    if op == "+":
        return np.add(a, b), poison
    if op == "-":
        return np.subtract(a, b), poison
    if op == "*":
        return np.multiply(a, b), poison
    if op == "/":
        return np.true_divide(np.asarray(a, dtype=np.float64), b), poison
    if op == "<":
        return np.less(a, b), poison
    if op == ">":
        return np.greater(a, b), poison
    if op == "<=":
        return np.less_equal(a, b), poison
    if op == ">=":
        return np.greater_equal(a, b), poison
    if op == "=":
        return np.equal(a, b), poison
    if op == "!=":
        return np.not_equal(a, b), poison
    if op == "<=>":
        return np.equal(a, b), poison
    raise AssertionError(op)


def _vector_call(
    node: ast.Call, args: list[Any], poison: Poison | None
) -> tuple[Any, Poison | None]:
    name = node.name
    if name in ("min", "max"):
        reduce = np.minimum if name == "min" else np.maximum
        result = args[0]
        for arg in args[1:]:
            result = reduce(result, arg)
        return result, poison
    if name in ("floor", "ceil"):
        x = args[0]
        if _is_int(x):
            return x, poison
        rounded = np.floor(x) if name == "floor" else np.ceil(x)
        result, bad = _to_int(node, rounded, name)
        return result, _merge(poison, bad)
    if name == "pow":
        base, exponent = args
        if _is_int(base) and _is_int(exponent):
            negative = np.less(exponent, 0)
            result = np.power(base, np.where(negative, 0, exponent))
            if np.any(negative):
                return result, _merge(
                    poison, (negative, "negative exponent in an integer pow()", node)
                )
            return result, poison
        return np.power(np.asarray(base, dtype=np.float64), exponent), poison
    if name == "mod":
        a, b = args
        bad = np.less_equal(b, 0)
        result = np.mod(a, np.where(bad, 1, b))
        if np.any(bad):
            return result, _merge(poison, (bad, "mod() needs a positive divisor", node))
        return result, poison
    x, b = args
    return np.log(np.asarray(x, dtype=np.float64)) / np.log(np.asarray(b, dtype=np.float64)), poison


# printing -------------------------------------------------------------------------------------


def _bound_text(bound: ast.TimeBound | None, text: Callable[[Expr], str]) -> str:
    if bound is None:
        return ""
    if bound.op == "[]":
        assert bound.low is not None and bound.high is not None
        return f"[{text(bound.low)},{text(bound.high)}]"
    value = bound.high if bound.op in ("<=", "<") else bound.low
    assert value is not None
    return f"{bound.op}{text(value)}"


def to_prism(root: Expr) -> str:
    """The expression as PRISM prints it (its logs show properties this way)."""
    texts: dict[int, str] = {}

    def text(node: Expr) -> str:
        if id(node) not in texts:
            texts[id(node)] = to_prism(node)
        return texts[id(node)]

    for node in postorder(root):
        kids = [texts[id(c)] for c in children(node)]
        kind = type(node)
        if kind is ast.Literal:
            out = node.text
        elif kind is ast.Ident:
            out = node.name
        elif kind is ast.LabelRef:
            out = f'"{node.name}"'
        elif kind is ast.Paren:
            out = f"({kids[0]})"
        elif kind is ast.Unary:
            out = f"{node.op}{kids[0]}"
        elif kind is ast.Binary:
            out = f"{kids[0]}{node.op}{kids[1]}"
        elif kind is ast.Ite:
            out = f"{kids[0]} ? {kids[1]} : {kids[2]}"
        elif kind is ast.Call:
            out = f"{node.name}({', '.join(kids)})"
        elif kind is ast.TemporalUnary:
            out = f"{node.op}{_bound_text(node.bound, text)} {kids[0]}"
        elif kind is ast.TemporalBinary:
            out = f"{kids[0]} {node.op}{_bound_text(node.bound, text)} {kids[1]}"
        elif kind is ast.ProbabilityOp:
            out = _operator_text("P", None, node, text)
        elif kind is ast.RewardOp:
            out = _operator_text("R", node.index, node, text)
        elif kind is ast.FilterOp:
            states = "" if node.states is None else f", {text(node.states)}"
            out = f"filter({node.written}, {text(node.operand)}{states})"
        elif kind is ast.MultiOp:
            out = f"multi({', '.join(text(o) for o in node.objectives)})"
        elif kind is ast.Unsupported:
            out = f"<{node.what}>"
        else:
            raise AssertionError(kind)
        texts[id(node)] = out
    return texts[id(root)]


def _operator_text(
    letter: str,
    index: Expr | None,
    node: ast.ProbabilityOp | ast.RewardOp,
    text: Callable[[Expr], str],
) -> str:
    head = letter
    if index is not None:
        head += "{" + text(index) + "}"
    if node.query is not None:
        head += "=?" if node.query == "=" else f"{node.query}=?"
    else:
        assert node.bound is not None
        head += f"{node.relation}{text(node.bound)}"
    path = node.path
    if isinstance(path, ast.RewardPath):
        inner = path.kind
        if path.bound is not None:
            inner += ("<=" if path.kind == "C" else "=") + text(path.bound)
    else:
        inner = text(path)
    return f"{head} [ {inner} ]"
