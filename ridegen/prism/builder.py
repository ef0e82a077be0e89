"""PRISM syntax tree + constants -> a checked, compiled program -> the model and its MDP.

The builder does what PRISM's "tidy up" does: expands formulas (before module renaming, as PRISM
does), copies renamed modules, resolves constants (from their definitions or ``--const``),
declares variables in PRISM's order (globals, then each module's), type-checks every
expression, and folds constants away. ``explore`` then builds the reachable state space.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from fractions import Fraction

from ridegen.errors import RidegenError, SourceText
from ridegen.prism import ast
from ridegen.prism import expressions as ex
from ridegen.prism.ast import Expr, LocatedError, Value
from ridegen.prism.encoding import StateVariable
from ridegen.prism.explore import (
    CompiledCommand,
    CompiledUpdate,
    Program,
    RewardItems,
    explore,
    reward_arrays,
)
from ridegen.prism.flat import FlatModel, build_flat, parse_flat
from ridegen.prism.model import Model
from ridegen.prism.parser import located, parse_expression, parse_model

DEFAULT_MAX_STATES = 10_000_000


def load_model(
    source: SourceText,
    constants: Mapping[str, str] | None = None,
    max_states: int = DEFAULT_MAX_STATES,
    *,
    ignore_unknown_constants: bool = False,
    fast_path: bool = True,
    origins: Mapping[str, ConstantOrigin] | None = None,
    terminal: Expr | None = None,
) -> Model:
    """Parse and build a PRISM model (an MDP) from its text.

    constants are the values given for undefined constants (``--const K=2`` -> {"K": "2"}),
    typed by their declarations; origins say where a value was given, if not on the command
    line (a PRISM output), so that an error about it is said there. With
    ignore_unknown_constants, names the model does not declare are left for a properties file
    instead of being refused. The flat form ``ridegen export`` writes is read by
    :mod:`ridegen.prism.flat` unless fast_path is False; everything else by lark.
    ``terminal`` (a state formula over the model's variables, constants, formulas and labels,
    from :func:`ridegen.pctl.properties.settled_states`) makes the states where it holds
    absorbing, not explored further (the flat reader builds the whole model).
    """
    if fast_path and not constants:
        flat = parse_flat(source)
        model = build_fast(source, flat, max_states) if flat is not None else None
        if model is not None:
            return model
    tree = parse_model(source)
    try:
        return _Builder(
            source,
            tree,
            dict(constants or {}),
            max_states,
            ignore_unknown_constants,
            dict(origins or {}),
            terminal,
        ).build()
    except LocatedError as e:
        raise located(source, e) from None


def _cannot_fail(node: Expr) -> bool:
    """Whether evaluating this node can give no error in any state (no division, pow or log;
    mod by a positive literal only): the terminal states' formula is evaluated in states the
    properties never look at, where an error would be the builder's alone."""
    if isinstance(node, ast.Binary):
        return node.op != "/"
    if isinstance(node, ast.Call):
        if node.name == "mod":
            divisor = ex.strip_parens(node.args[1])
            return (
                isinstance(divisor, ast.Literal)
                and type(divisor.value) is int
                and divisor.value > 0
            )
        return node.name in ("min", "max", "floor", "ceil")
    return True


def build_fast(source: SourceText, flat: FlatModel, max_states: int) -> Model | None:
    """The model of a parsed flat export, with the reward structures after it; None where
    the general path must read the text."""
    model = build_flat(flat, max_states)
    if model is not None and flat.rewards_text is not None:
        model = _with_rewards(source, flat, model, max_states)
    return model


def _with_rewards(
    source: SourceText, flat: FlatModel, model: Model, max_states: int
) -> Model | None:
    """The flat model with the reward structures after it, read by lark from a text of their
    own (:meth:`FlatModel.rewards_program`) and evaluated over the flat model's states as the
    general path does; None where that text holds more than reward structures (labels after
    them, say): the general path reads the whole file then."""
    text = flat.rewards_program()
    if text is None:
        return None
    tree = parse_model(SourceText(text, source.name))
    if tree.labels or tree.formulas or tree.constants or tree.globals or len(tree.modules) != 1:
        return None
    try:
        program = _Builder(source, tree, {}, max_states, False, {}).program()
        rewards, negative = reward_arrays(program, model.mdp)
    except LocatedError as e:
        raise located(source, e) from None
    negative_rewards = {name: located(source, e) for name, e in negative.items()}
    return replace(model, rewards=rewards, negative_rewards=negative_rewards)


def map_module(
    module: ast.Module,
    expression: Callable[[Expr | None], Expr | None],
    rename: Callable[[str], str] = lambda name: name,
    name: str | None = None,
    at: ast.Node | None = None,
) -> ast.Module:
    """A copy of a module with every expression mapped (formula expansion) and its variables
    and actions renamed (module renaming); positions stay those of the original text."""
    variables = tuple(
        ast.VariableDecl(
            rename(v.name),
            expression(v.low),
            expression(v.high),
            expression(v.init),
            line=v.line,
            column=v.column,
        )
        for v in module.variables
    )
    commands = tuple(
        ast.Command(
            rename(c.action) if c.action else "",
            expression(c.guard),
            tuple(
                ast.Update(
                    expression(u.probability),
                    tuple(
                        ast.Assignment(
                            rename(a.variable), expression(a.value), line=a.line, column=a.column
                        )
                        for a in u.assignments
                    ),
                    line=u.line,
                    column=u.column,
                )
                for u in c.updates
            ),
            line=c.line,
            column=c.column,
        )
        for c in module.commands
    )
    where = at or module
    return ast.Module(
        name or module.name, variables, commands, line=where.line, column=where.column
    )


@dataclass(frozen=True)
class ConstantOrigin:
    """Where the value of a constant the model leaves undefined was given: on the command line
    (``--const``, when ``output`` is None) or in a PRISM output at a line, which gives the
    value as ``text``. Errors about the value are said where it was given, in its words."""

    output: SourceText | None = None
    line: int | None = None
    column: int | None = None
    text: str | None = None

    def error(
        self,
        name: str,
        text: str | None,
        reason: str,
        hint: str | None = None,
        *,
        file: str | None = None,
        at: tuple[SourceText, int | None, int | None] | None = None,
    ) -> RidegenError:
        """The error ``reason`` about constant ``name`` given as ``text`` (None: not shown
        after --const); ``at`` is the place in the model or properties it concerns."""
        if self.output is None:
            said = f"--const {name}={text}" if text is not None else f"--const {name}"
            if at is not None:
                return at[0].error(f"{said}: {reason}", at[1], at[2], hint)
            return RidegenError(f"{said}: {reason}", file=file, hint=hint)
        if at is not None and at[1] is not None:
            reason += f" (at {at[0].name}:{at[1]})"
        return self.output.error(
            f"PRISM's output gives the constant {name}={self.text}: {reason}",
            self.line,
            self.column,
            "PRISM's output must come from the same model and properties files",
        )

    def the_value(self, name: str) -> str:
        """How a message names the value: the user typed --const, PRISM's output did not."""
        return "its value" if self.output is not None else f"the value of --const {name}"


COMMAND_LINE = ConstantOrigin()


def parse_constant_value(
    name: str, text: str, declared: str, origin: ConstantOrigin = COMMAND_LINE
) -> Value:
    """A constant's given value, checked against the constant's declared type."""
    if ":" in text:
        raise origin.error(
            name,
            text,
            "ranges of values (PRISM experiments) are not supported",
            "give one value per run",
        )
    source = SourceText(text, f"--const {name}")
    try:
        expr = parse_expression(source)
    except RidegenError as e:
        if origin.output is None:
            raise
        raise origin.error(name, text, e.message) from None
    try:
        for node in ex.postorder(expr):
            if type(node) is ast.Ident:
                raise LocatedError.at(node, f"{origin.the_value(name)} must be a literal value")
        ex.check_state_expression(expr, "in --const", labels=False)
        found = ex.type_of(expr, lambda node: ex.INT)
        return _conform(ex.evaluate(expr, lambda node: 0), found, declared, name)
    except LocatedError as e:
        if e.line is not None and origin.output is None:
            raise located(source, e) from None
        raise origin.error(name, text, e.message, e.hint) from None


def _conform(value: Value, found: str, declared: str, name: str) -> Value:
    """A constant's value in its declared type (an int is a fine double)."""
    if declared == ex.DOUBLE and found in (ex.INT, ex.DOUBLE):
        return ex.as_double(value)
    if declared == found:
        return value
    raise LocatedError(f"type error: constant {name} is declared {declared}, found {ex._a(found)}")


# the builder ------------------------------------------------------------------------------------


class _Builder:
    def __init__(
        self,
        source: SourceText,
        tree: ast.ModelFile,
        constants: dict[str, str],
        max_states: int,
        ignore_unknown_constants: bool,
        origins: dict[str, ConstantOrigin],
        terminal: Expr | None = None,
    ) -> None:
        self.terminal = terminal
        self.source = source
        self.tree = tree
        self.given = constants
        self.origins = origins
        self.max_states = max_states
        self.ignore_unknown = ignore_unknown_constants
        self.warnings: list[str] = []
        self.declared: dict[str, tuple[str, ast.Node]] = {}  # identifier -> (kind, declaration)

    # declarations ---------------------------------------------------------------------------

    def _declare(self, name: str, kind: str, node: ast.Node) -> None:
        if name in self.declared:
            other_kind, other = self.declared[name]
            raise LocatedError.at(
                node,
                f"'{name}' is declared twice: as a {other_kind} (line {other.line}) "
                f"and as a {kind}",
            )
        self.declared[name] = (kind, node)

    def build(self) -> Model:
        program = self.program()
        mdp, rewards, negative, terminal_states = explore(program, self.max_states, self.warnings)
        return Model(
            mdp=mdp,
            warnings=self.warnings,
            rewards=rewards,
            negative_rewards={name: located(self.source, e) for name, e in negative.items()},
            constants=self.constants,
            source=self.source,
            constant_types=self.constant_types,
            formulas=self.formulas,
            label_expressions=self.labels,
            variable_types={v.name: v.type for v in self.variables},
            modules=tuple(m.name for m in self.modules),
            synchs=tuple(self.synchs),
            terminal_states=terminal_states if program.terminal is not None else None,
        )

    def program(self) -> Program:
        """The model's declarations checked and compiled, ready to explore."""
        self._check_model_type()
        self._expand_formulas()
        self._expand_modules()
        self._evaluate_constants()
        self._declare_variables()
        self._prepare_commands()
        self._prepare_labels()
        self._prepare_rewards()
        return Program(
            source=self.source,
            variables=self.variables,
            variable_index=self.variable_index,
            module_names=[m.name for m in self.modules],
            commands=self.commands,
            synchs=self.synchs,
            alphabets=self.alphabets,
            labels=self.labels,
            reward_items=self.reward_items,
            terminal=self._terminal(),
        )

    def _terminal(self) -> Expr | None:
        """The terminal states' formula over the variables; None (the whole model) where it
        names what the model does not define (a properties file's constant or label) or could
        fail in some state (see :func:`_cannot_fail`)."""
        if self.terminal is None:
            return None

        def label(node: Expr) -> Expr | None:
            if isinstance(node, ast.LabelRef):
                if node.name not in self.labels:
                    raise LocatedError.at(node, f'"{node.name}" is not a label of the model')
                return self.labels[node.name]
            return None

        try:
            expr = ex.transform(
                self.terminal, lambda node, kids: label(node) or ex.with_children(node, kids)
            )
            expanded = self._expand(expr)
            assert expanded is not None
            folded = self._model_expression(expanded, ex.BOOL, "the terminal states")
        except LocatedError:
            return None
        return folded if all(_cannot_fail(node) for node in ex.postorder(folded)) else None

    def _check_model_type(self) -> None:
        types = self.tree.types
        if len(types) > 1:
            raise LocatedError.at(types[1], "the model type is declared more than once")
        if not types:
            self.warnings.append("no model type given: reading the model as an mdp, as PRISM does")

    def _expand_formulas(self) -> None:
        decls: dict[str, ast.FormulaDecl] = {}
        for decl in self.tree.formulas:
            self._declare(decl.name, "formula", decl)
            decls[decl.name] = decl
        self.formula_decls = decls
        expanded: dict[str, Expr] = {}
        for name in decls:
            if name in expanded:
                continue
            # Depth-first over formula references, with an explicit stack for long chains.
            path: list[str] = []
            stack: list[tuple[str, bool]] = [(name, False)]
            while stack:
                current, done = stack.pop()
                if done:
                    path.pop()
                    body = decls[current].value
                    expanded[current] = ast.Paren(
                        ex.substitute(body, lambda node: expanded.get(node.name)),
                        line=body.line,
                        column=body.column,
                    )
                    continue
                if current in expanded:
                    continue
                if current in path:
                    cycle = " -> ".join([*path[path.index(current) :], current])
                    raise LocatedError.at(
                        decls[current], f"formulas refer to each other in a cycle: {cycle}"
                    )
                path.append(current)
                stack.append((current, True))
                for dep in sorted(ex.identifiers(decls[current].value) & decls.keys()):
                    if dep not in expanded:
                        stack.append((dep, False))
        self.formulas = expanded

    def _expand(self, expr: Expr | None) -> Expr | None:
        if expr is None or not self.formulas:
            return expr
        return ex.substitute(expr, lambda node: self.formulas.get(node.name))

    def _expand_module(self, module: ast.Module) -> ast.Module:
        if not self.formulas:
            return module
        return map_module(module, self._expand)

    def _expand_modules(self) -> None:
        modules: list[ast.Module] = []
        by_name: dict[str, ast.Module] = {}
        self.renamed: dict[int, ast.RenamedModule] = {}
        # per renamed module, its variables' new names -> the renamings that gave them
        self.variable_renamings: dict[str, dict[str, ast.Renaming]] = {}
        for item in self.tree.modules:
            if item.name in by_name:
                raise LocatedError.at(item, f"there are two modules named '{item.name}'")
            if isinstance(item, ast.Module):
                module = self._expand_module(item)
            else:
                base = by_name.get(item.base)
                if base is None:
                    raise LocatedError(
                        f"module {item.name} renames module '{item.base}', "
                        "which is not defined before it",
                        item.base_line,
                        item.base_column,
                    )
                module = self._rename(base, item)
                self.renamed[len(modules)] = item
            modules.append(module)
            by_name[item.name] = module
        if not modules:
            raise LocatedError("the model has no module", 1, 1)
        self.modules = modules

    def _rename(self, base: ast.Module, renamed: ast.RenamedModule) -> ast.Module:
        mapping: dict[str, str] = {}
        variables = {v.name for v in base.variables}
        renamed_to = self.variable_renamings.setdefault(renamed.name, {})
        for r in renamed.renamings:
            if r.old in mapping:
                raise LocatedError.at(r, f"'{r.old}' is renamed twice in module {renamed.name}")
            if r.old in variables:
                # Two variables cannot become one; actions may (both synchronise as one).
                first = renamed_to.setdefault(r.new, r)
                if first is not r:
                    raise LocatedError.at(
                        r,
                        f"'{first.old}' and '{r.old}' are both renamed to '{r.new}' in module "
                        f"{renamed.name}: each variable of module {renamed.base} needs a name "
                        "of its own",
                    )
            if r.old in self.formula_decls:
                raise LocatedError.at(
                    r, f"formula '{r.old}' cannot be renamed: formulas are expanded before renaming"
                )
            mapping[r.old] = r.new

        def rename(expr: Expr | None) -> Expr | None:
            if expr is None:
                return None

            def replace(node: ast.Ident) -> Expr | None:
                new = mapping.get(node.name)
                return None if new is None else ast.Ident(new, line=node.line, column=node.column)

            return ex.substitute(expr, replace)

        return map_module(
            base, rename, lambda name: mapping.get(name, name), name=renamed.name, at=renamed
        )

    # constants ------------------------------------------------------------------------------

    def _evaluate_constants(self) -> None:
        decls: dict[str, ast.ConstantDecl] = {}
        for decl in self.tree.constants:
            self._declare(decl.name, "constant", decl)
            decls[decl.name] = decl
        given: dict[str, Value] = {}
        for name, text in self.given.items():
            decl = decls.get(name)
            origin = self.origins.get(name, COMMAND_LINE)
            if decl is None:
                if self.ignore_unknown:
                    continue
                known = ", ".join(decls) or "none"
                raise origin.error(
                    name,
                    text,
                    f"the model declares no constant {name}",
                    f"the model's constants are: {known}",
                    file=self.source.name,
                )
            if decl.value is not None:
                raise origin.error(
                    name,
                    text,
                    f"constant {name} already has a value in the model",
                    "--const only sets constants declared without a value",
                    at=(self.source, decl.line, decl.column),
                )
            given[name] = parse_constant_value(name, text, decl.type, origin)
        undefined = [d for d in decls.values() if d.value is None and d.name not in given]
        if undefined:
            names = ", ".join(d.name for d in undefined)
            example = " ".join(f"--const {d.name}=..." for d in undefined)
            raise LocatedError.at(
                undefined[0], f"Undefined constants: {names}", f"give their values: {example}"
            )
        self.constant_types = {name: d.type for name, d in decls.items()}
        values: dict[str, Value] = dict(given)
        order = self._constant_order(decls)
        for name in order:
            if name in values:
                continue
            decl = decls[name]
            expr = self._expand(decl.value)
            assert expr is not None
            ex.check_state_expression(expr, "in a constant's definition", labels=False)

            def ident_type(node: ast.Ident, _decl: ast.ConstantDecl = decl) -> str:
                if node.name in self.constant_types:
                    return self.constant_types[node.name]
                raise LocatedError.at(
                    node,
                    f"the value of constant {_decl.name} must be constant, "
                    f"but it uses '{node.name}'",
                )

            found = ex.type_of(expr, ident_type)
            value = ex.evaluate(expr, lambda node: values[node.name])
            try:
                values[name] = _conform(value, found, decl.type, name)
            except LocatedError as e:
                raise LocatedError.at(decl, e.message) from None
        self.constants = {name: values[name] for name in decls}

    def _constant_order(self, decls: dict[str, ast.ConstantDecl]) -> list[str]:
        order: list[str] = []
        state: dict[str, int] = {}  # 1 visiting, 2 done
        for root in decls:
            stack: list[tuple[str, bool]] = [(root, False)]
            path: list[str] = []
            while stack:
                name, done = stack.pop()
                if done:
                    state[name] = 2
                    path.pop()
                    order.append(name)
                    continue
                if state.get(name) == 2:
                    continue
                if state.get(name) == 1:
                    cycle = " -> ".join([*path[path.index(name) :], name])
                    raise LocatedError.at(
                        decls[name], f"constants refer to each other in a cycle: {cycle}"
                    )
                state[name] = 1
                path.append(name)
                stack.append((name, True))
                value = decls[name].value
                if value is not None:
                    for dep in sorted(ex.identifiers(self._expand(value)) & decls.keys()):
                        if state.get(dep) != 2:
                            stack.append((dep, False))
        return order

    def _constant(self, node: ast.Ident) -> Value | None:
        if node.name in self.variable_index:
            return None
        return self.constants.get(node.name)

    # variables ------------------------------------------------------------------------------

    def _declare_variables(self) -> None:
        decls: list[tuple[ast.VariableDecl, int]] = [(g, -1) for g in self.tree.globals]
        for m, module in enumerate(self.modules):
            decls.extend((v, m) for v in module.variables)
        self.variable_index: dict[str, int] = {}
        variables: list[StateVariable] = []
        for decl, module in decls:
            renamed = self.renamed.get(module)
            if renamed is not None and decl.name in self.declared:
                into = self.variable_renamings[renamed.name].get(decl.name)
                if into is not None:
                    kind, other = self.declared[decl.name]
                    raise LocatedError.at(
                        into,
                        f"module {renamed.name} renames {into.old} to {into.new}, which is "
                        f"already declared as a {kind} (line {other.line})",
                    )
                raise LocatedError.at(
                    renamed,
                    f"module {renamed.name} copies module {renamed.base} "
                    f"without renaming its variable {decl.name}",
                    f"rename it too: module {renamed.name} = {renamed.base} "
                    f"[{decl.name}={decl.name}_2, ...]",
                )
            self._declare(decl.name, "variable", decl)
            if decl.low is None:
                low, high = 0, 1
            else:
                low = self._constant_int(self._expand(decl.low), f"the lower bound of {decl.name}")
                high = self._constant_int(
                    self._expand(decl.high), f"the upper bound of {decl.name}"
                )
                if low > high:
                    raise LocatedError.at(
                        decl, f"the range [{low}..{high}] of {decl.name} is empty"
                    )
            init = low
            if decl.init is not None:
                init_expr = self._expand(decl.init)
                assert init_expr is not None
                if decl.low is None:
                    found = ex.type_of(
                        init_expr, self._constant_type(f"the initial value of {decl.name}")
                    )
                    if found != ex.BOOL:
                        raise LocatedError.at(
                            init_expr,
                            f"type error: {decl.name} is Boolean, "
                            f"its initial value is {ex._a(found)}",
                        )
                    init = int(bool(ex.evaluate(init_expr, lambda node: self.constants[node.name])))
                else:
                    init = self._constant_int(init_expr, f"the initial value of {decl.name}")
                    if not low <= init <= high:
                        raise LocatedError.at(
                            init_expr,
                            f"the initial value {init} of {decl.name} "
                            f"is outside its range [{low}..{high}]",
                        )
            self.variable_index[decl.name] = len(variables)
            variables.append(
                StateVariable(decl.name, low, high, decl.low is None, init, module, decl)
            )
        if not variables:
            raise LocatedError("the model has no variable", 1, 1)
        self.variables = variables

    def _constant_type(self, what: str) -> Callable[[ast.Ident], str]:
        def ident_type(node: ast.Ident) -> str:
            if node.name in self.constant_types:
                return self.constant_types[node.name]
            raise LocatedError.at(node, f"{what} must be constant, but it uses '{node.name}'")

        return ident_type

    def _constant_int(self, expr: Expr, what: str) -> int:
        ex.check_state_expression(expr, "in a model", labels=False)
        found = ex.type_of(expr, self._constant_type(what))
        if found != ex.INT:
            raise LocatedError.at(expr, f"type error: {what} must be an int, found {ex._a(found)}")
        return int(ex.evaluate(expr, lambda node: self.constants[node.name]))

    def _ident_type(self, node: ast.Ident) -> str:
        index = self.variable_index.get(node.name)
        if index is not None:
            return self.variables[index].type
        if node.name in self.constant_types:
            return self.constant_types[node.name]
        raise LocatedError.at(node, f"unknown identifier '{node.name}'")

    def _model_expression(self, expr: Expr, expected: str, what: str) -> Expr:
        """Check an expression over one state, with the type the context needs; fold constants."""
        found, folded = ex.analyse(expr, self._ident_type, self._constant, "in a model")
        if expected == "number":
            if found == ex.BOOL:
                raise LocatedError.at(expr, f"type error: {what} must be a number, found a Boolean")
        elif expected != found and not (expected == ex.DOUBLE and found == ex.INT):
            raise LocatedError.at(
                expr, f"type error: {what} must be {ex._a(expected)}, found {ex._a(found)}"
            )
        return folded

    # commands -------------------------------------------------------------------------------

    def _prepare_commands(self) -> None:
        commands: list[CompiledCommand] = []
        synchs: list[str] = []
        for m, module in enumerate(self.modules):
            for number, command in enumerate(module.commands, start=1):
                where = f"command {number} of module {module.name}"
                guard = self._model_expression(command.guard, ex.BOOL, f"the guard of {where}")
                updates = [
                    self._prepare_update(m, module, command, i, update, where)
                    for i, update in enumerate(command.updates, start=1)
                ]
                fixed, rest, never = self._split_guard(guard)
                prepared = CompiledCommand(
                    len(commands),
                    m,
                    number,
                    command.action,
                    command,
                    fixed,
                    None if rest is None else ex.Vectorized(rest),
                    never,
                    updates,
                )
                prepared.table = (
                    rest is None
                    and not never
                    and all(u.vector is None for u in updates)
                    and all(vec is None for u in updates for _, _, vec, _ in u.assignments)
                )
                commands.append(prepared)
                if command.action and command.action not in synchs:
                    synchs.append(command.action)
        self.commands = commands
        self.synchs = synchs
        self.alphabets = [
            {c.action for c in commands if c.module == m and c.action}
            for m in range(len(self.modules))
        ]

    def _prepare_update(
        self,
        m: int,
        module: ast.Module,
        command: ast.Command,
        number: int,
        update: ast.Update,
        where: str,
    ) -> CompiledUpdate:
        probability = None
        constant: Value | None = 1
        vector = None
        if update.probability is not None:
            probability = self._model_expression(
                update.probability, "number", f"the probability of update {number} of {where}"
            )
            core = ex.strip_parens(probability)
            if type(core) is ast.Literal:
                constant = core.value
            else:
                constant = None
                vector = ex.Vectorized(probability)
        assignments: list[tuple[int, Expr, ex.Vectorized | None, ast.Assignment]] = []
        seen: set[str] = set()
        for a in update.assignments:
            index = self.variable_index.get(a.variable)
            if index is None:
                kind = self.declared.get(a.variable, ("", None))[0]
                if kind:
                    raise LocatedError.at(
                        a, f"'{a.variable}' is a {kind}, not a variable: updates assign variables"
                    )
                raise LocatedError.at(a, f"unknown variable '{a.variable}' in an update")
            var = self.variables[index]
            if var.module not in (m, -1):
                owner = self.modules[var.module].name
                raise LocatedError.at(
                    a,
                    f"module {module.name} cannot modify variable {a.variable}, "
                    f"which belongs to module {owner}",
                )
            if var.module == -1 and command.action:
                raise LocatedError.at(
                    a,
                    f"a synchronised command ([{command.action}]) "
                    f"cannot modify the global variable {a.variable}",
                    "PRISM allows global variables to change only in unlabelled commands",
                )
            if a.variable in seen:
                raise LocatedError.at(a, f"{a.variable} is assigned twice in one update")
            seen.add(a.variable)
            value = self._model_expression(a.value, var.type, f"the new value of {a.variable}")
            compiled = None if type(value) is ast.Literal else ex.Vectorized(value)
            assignments.append((index, value, compiled, a))
        return CompiledUpdate(update, number, probability, constant, vector, assignments)

    def _split_guard(self, guard: Expr) -> tuple[dict[int, int], Expr | None, bool]:
        """What a guard fixes (its ``x=3`` conjuncts), what else it needs, whether it is false."""
        fixed: dict[int, int] = {}
        rest: list[Expr] = []
        never = False
        for part in ex.conjuncts(guard):
            pair = self._fixed_value(part)
            if pair is None:
                if type(part) is ast.Literal:
                    if part.value:
                        continue
                    never = True
                rest.append(part)
                continue
            index, value = pair
            var = self.variables[index]
            if fixed.get(index, value) != value or not var.low <= value <= var.high:
                never = True
            fixed[index] = value
        if not rest:
            return fixed, None, never
        expr = rest[0]
        for part in rest[1:]:
            expr = ast.Binary("&", expr, part, line=part.line, column=part.column)
        return fixed, expr, never

    def _fixed_value(self, part: Expr) -> tuple[int, int] | None:
        if type(part) is not ast.Binary or part.op != "=":
            return None
        left, right = ex.strip_parens(part.left), ex.strip_parens(part.right)
        if type(left) is ast.Literal:
            left, right = right, left
        if type(left) is not ast.Ident or type(right) is not ast.Literal:
            return None
        index = self.variable_index.get(left.name)
        value = right.value
        if index is None:
            return None
        if isinstance(value, bool):
            return index, int(value)
        if isinstance(value, int):
            return index, value
        if (
            isinstance(value, Fraction)
            and value.denominator == 1
            and not self.variables[index].is_bool
        ):
            return index, int(value)
        return None

    # labels and rewards --------------------------------------------------------------------

    def _prepare_labels(self) -> None:
        self.labels: dict[str, Expr] = {}
        for decl in self.tree.labels:
            if decl.name in ("init", "deadlock"):
                raise LocatedError.at(
                    decl, f'"{decl.name}" is a built-in label and cannot be defined'
                )
            if decl.name in self.labels:
                raise LocatedError.at(decl, f'the label "{decl.name}" is defined twice')
            expr = self._expand(decl.value)
            assert expr is not None
            self.labels[decl.name] = self._model_expression(
                expr, ex.BOOL, f'the label "{decl.name}"'
            )

    def _prepare_rewards(self) -> None:
        self.reward_items: RewardItems = {}
        for struct in self.tree.rewards:
            name = struct.name if struct.name is not None else ""
            if name in self.reward_items:
                if name:
                    raise LocatedError.at(struct, f'the reward structure "{name}" is defined twice')
                raise LocatedError.at(
                    struct,
                    "only one unnamed reward structure is supported",
                    'name it: rewards "name" ... endrewards',
                )
            items = []
            for item in struct.items:
                if item.action and item.action not in self.synchs:
                    raise LocatedError.at(
                        item,
                        f"the reward item's action '{item.action}' is not an action of the model",
                    )
                guard = self._model_expression(
                    self._expand(item.guard), ex.BOOL, "a reward item's guard"
                )
                value = self._model_expression(self._expand(item.value), "number", "a reward")
                items.append((item.action, ex.Vectorized(guard), ex.Vectorized(value), item))
            self.reward_items[name] = items
