"""Independent references shared by the tests: QVBS index.json values, Storm's results.

Storm (stormpy) is a test-only dependency; ridegen itself never imports it.
"""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import stormpy
from conftest import REFERENCE

QVBS = REFERENCE / "qvbs"

QVBS_FILES = {
    "consensus": "consensus.2",
    "pacman": "pacman",
    "csma": "csma.2-2",
    "wlan": "wlan.0",
    "firewire_abst": "firewire_abst",
    "philosophers-mdp": "philosophers-mdp.3",
}


def qvbs_reference(folder: str, constants: dict[str, str]) -> dict[str, Fraction | bool | float]:
    """The reference results of one QVBS instance (exact fractions where index.json has them)."""
    index = json.loads((QVBS / folder / "index.json").read_text())
    for file in index["files"]:
        if not file["file"].startswith(QVBS_FILES[folder]):
            continue
        for instance in file["open-parameter-values"]:
            given = {v["name"]: str(v["value"]) for v in instance.get("values", [])}
            if given == constants and "results" in instance:
                return {r["property"]: _value(r["value"]) for r in instance["results"]}
    raise AssertionError(f"no reference instance of {folder} with {constants}")


def _value(value: object) -> Fraction | bool | float:
    if isinstance(value, dict):
        return Fraction(value["num"], value["den"])
    if isinstance(value, bool):
        return value
    return Fraction(str(value)) if isinstance(value, int) else float(value)  # type: ignore[arg-type]


def policy_iteration(precision: float = 1e-12) -> stormpy.Environment:
    """Storm's policy iteration, with policy evaluation precise enough for 1e-9 comparisons.

    With its default precision (1e-6) Storm's policy iteration is off by 2.5e-9 on RIDE.
    """
    environment = stormpy.Environment()
    min_max = environment.solver().min_max()
    min_max.method = type(min_max.method).POLICY_ITERATION
    min_max.precision = stormpy.Rational(precision)
    return environment


def storm_values_by_valuation(
    model_file: Path,
    prop: str,
    exact: bool = False,
    constants: dict[str, int] | None = None,
) -> dict[tuple, Fraction | float]:
    """Storm's value of one property in every state, keyed by the state's valuation as sorted
    (name, value) pairs, so ridegen's states can look theirs up (see :func:`valuation_key`).
    Storm leaves out variables that never change; they cannot tell states apart."""
    program = stormpy.parse_prism_program(str(model_file))
    properties = stormpy.parse_properties(prop, program)
    if constants:
        program, properties = stormpy.instantiate_constants(program, constants, properties)
    # build_full: all reachable states, as ridegen builds them (with the properties, Storm
    # would stop exploring at states that already decide them).
    options = stormpy.BuilderOptions(build_full=True)
    options.set_build_state_valuations()
    if exact:
        built = stormpy.build_model[stormpy.Rational](program, options=options)
        environment = stormpy.Environment()
    else:
        built = stormpy.build_model(program, options=options)
        environment = policy_iteration()
    result = stormpy.model_checking(built, properties[0], environment=environment)
    values: dict[tuple, Fraction | float] = {}
    for state in range(built.nr_states):
        valuation = json.loads(str(built.state_valuations.to_json(state)))
        key = tuple(sorted((name, int(value)) for name, value in valuation.items()))
        value = result[state]
        if isinstance(value, bool):
            values[key] = value
        else:
            text = str(value.value) if exact else None
            if text == "inf":  # an infinite expected reward
                values[key] = float("inf")
            else:
                values[key] = Fraction(text) if text is not None else float(value.value)
    return values


def valuation_key(names: list[str], values: list[int], like: tuple) -> tuple:
    """ridegen's state as the key of :func:`storm_values_by_valuation` (``like``: any key)."""
    present = {name for name, _ in like}
    return tuple(sorted((n, int(v)) for n, v in zip(names, values, strict=True) if n in present))
