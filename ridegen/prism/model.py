"""A built PRISM model: its MDP, and the names properties refer to (labels, formulas, constants).

State formulas (``"goal" & x>2``) are checked and evaluated here, against the model's labels,
variables, formulas and constants, into boolean arrays over the MDP's states.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ridegen.errors import RidegenError, SourceText
from ridegen.mdp import MDP
from ridegen.prism import ast
from ridegen.prism import expressions as ex
from ridegen.prism.ast import Expr, LocatedError, Value
from ridegen.prism.parser import located, parse_expression


@dataclass(eq=False)
class Model:
    """A built PRISM model: the MDP and what properties need to refer to its parts.

    - ``mdp``: states numbered as PRISM does, with ``variables``/``state_values``, the model's
      labels, ``deadlocks`` (indices of the states given a self-loop) and exact probabilities
      when every probability is rational; ``state_names`` from ``// state N: NAME`` comments;
    - ``warnings``: what PRISM would warn about (deadlocks fixed, distributions normalised);
    - ``rewards``: name -> (reward of each state, reward of each choice), floats;
    - ``negative_rewards``: name -> the error for a property that uses a reward structure with
      a negative reward, placed at its reward item in the model file (PRISM builds such
      models; only checking them is refused);
    - ``constants``: every constant's value (int, bool, Fraction for an exact double, float).
    """

    mdp: MDP
    warnings: list[str]
    rewards: dict[str, tuple[np.ndarray, np.ndarray]]
    constants: dict[str, Value]
    source: SourceText
    negative_rewards: dict[str, RidegenError] = field(default_factory=dict)
    constant_types: dict[str, str] = field(default_factory=dict)
    formulas: dict[str, Expr] = field(default_factory=dict)
    label_expressions: dict[str, Expr] = field(default_factory=dict)
    variable_types: dict[str, str] = field(default_factory=dict)
    modules: tuple[str, ...] = ()
    synchs: tuple[str, ...] = ()
    terminal_states: int | None = None
    """Built with terminal states (``ridegen check --terminal-states``): how many states
    were made absorbing where the properties' outcome is settled; None: the whole model."""

    @property
    def reward_names(self) -> list[str]:
        return list(self.rewards)

    def deadlock_states(self) -> np.ndarray:
        array = np.zeros(self.mdp.n_states, dtype=bool)
        if self.mdp.deadlocks is not None:
            array[self.mdp.deadlocks] = True
        return array

    def initial_states(self) -> np.ndarray:
        array = np.zeros(self.mdp.n_states, dtype=bool)
        array[self.mdp.initial_state] = True
        return array

    def label_states(self, name: str) -> np.ndarray | None:
        """The states of a label of the model, or of the built-in "init" and "deadlock"."""
        if name == "init":
            return self.initial_states()
        if name == "deadlock":
            return self.deadlock_states()
        return self.mdp.labels.get(name)

    def column(self, name: str) -> np.ndarray:
        """The values of a variable over all states (bool for Boolean variables)."""
        assert self.mdp.state_values is not None
        index = [v.name for v in self.mdp.variables].index(name)
        values = self.mdp.state_values[:, index]
        if self.mdp.variables[index].is_bool:
            return values.astype(bool)
        return values.astype(np.int64)

    def resolve(
        self,
        expr: Expr,
        constants: Mapping[str, tuple[str, Value]] | None = None,
        labels: Mapping[str, np.ndarray] | None = None,
    ) -> Expr:
        """Check a state formula against the model and fold its constants (LocatedError if bad).

        constants and labels add the ones a properties file declares.
        """
        extra_constants = dict(constants or {})
        extra_labels = dict(labels or {})
        expr = ex.substitute(expr, lambda node: self.formulas.get(node.name))
        ex.check_state_expression(expr, "in a state formula", labels=True)
        for node in ex.postorder(expr):
            if type(node) is ast.LabelRef:
                name = node.name
                if name not in extra_labels and self.label_states(name) is None:
                    raise LocatedError.at(node, f'unknown label "{name}"', self._label_hint())

        def ident_type(node: ast.Ident) -> str:
            if node.name in self.variable_types:
                return self.variable_types[node.name]
            if node.name in extra_constants:
                return extra_constants[node.name][0]
            if node.name in self.constant_types:
                return self.constant_types[node.name]
            if self.label_states(node.name) is not None or node.name in extra_labels:
                hint = f'to use the label "{node.name}", write it in double quotes'
            else:
                hint = self._ident_hint()
            raise LocatedError.at(node, f"unknown identifier '{node.name}'", hint)

        found = ex.type_of(expr, ident_type)
        if found != ex.BOOL:
            raise LocatedError.at(expr, f"a state formula must be Boolean, found {ex._a(found)}")

        def constant(node: ast.Ident) -> Value | None:
            if node.name in self.variable_types:
                return None
            if node.name in extra_constants:
                return extra_constants[node.name][1]
            return self.constants.get(node.name)

        return ex.fold(expr, constant)

    def evaluate(self, expr: Expr, labels: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """A resolved state formula (see resolve) as a boolean array over the MDP's states."""
        extra = dict(labels or {})

        def label(name: str) -> np.ndarray:
            if name in extra:
                return extra[name]
            states = self.label_states(name)
            assert states is not None
            return states

        try:
            result = ex.Vectorized(expr)(self.column, self.mdp.n_states, label)
        except ex.EvaluationError as e:
            raise LocatedError.at(
                e.node, f"{e.message} in state {self.mdp.state_name(e.row)}"
            ) from None
        return np.array(result, dtype=bool)

    def states(self, expr: Expr | str, source: SourceText | None = None) -> np.ndarray:
        """The states satisfying a state formula (text or syntax tree), as a boolean array."""
        if isinstance(expr, str):
            source = SourceText(expr, "<state formula>")
            expr = parse_expression(source)
        try:
            return self.evaluate(self.resolve(expr))
        except LocatedError as e:
            if source is None:
                raise RidegenError(e.message, line=e.line, column=e.column, hint=e.hint) from None
            raise located(source, e) from None

    def _label_hint(self) -> str:
        names = ", ".join(f'"{n}"' for n in [*self.mdp.labels, "init", "deadlock"])
        return f"the model's labels are {names}"

    def _ident_hint(self) -> str:
        names = list(self.variable_types) + list(self.constant_types) + list(self.formulas)
        return "the model's variables, constants and formulas are " + ", ".join(names)
