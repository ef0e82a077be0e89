"""Differential tests: ridegen's whole pipeline against Storm on generated PRISM programs.

Each generated model has several modules synchronising on shared actions, a global variable,
integer and Boolean variables, random guards and random labels. ridegen parses, builds and
checks it (Pmax and Pmin, until and F) exactly as `ridegen check` does; Storm's exact engine
builds and checks the same text. Every state's value must agree to 1e-8 (states matched by
their variable values), and every policy's induced chain must attain the values.
"""

from __future__ import annotations

import random
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from generators import random_prism_model, random_reward_model, stiffen
from references import storm_values_by_valuation, valuation_key

from ridegen.check.checker import Options, PropertyResult, check_property
from ridegen.check.reach import ReachabilityResult, verify_policy
from ridegen.check.rewards import RewardResult
from ridegen.files import read_source
from ridegen.mdp import MDP
from ridegen.pctl import parse_property_text
from ridegen.prism import load_model
from ridegen.prism.model import Model

MODELS = 200


# State formulas over variables, for ridegen's properties; Storm's read the same formula as a
# label appended to the model (Storm would otherwise prune its state space by the property).
EXPRESSIONS = {"g>1": "e0", "v0<3": "e1", "g=0 & v0>0": "e2"}


def random_properties(rng: random.Random) -> list[str]:
    """Until and eventually, max and min, over labels and variable expressions."""
    left = rng.choice(['"l0"', '!"l1"', '"l0" | (g>1)', "true", '(v0<3) & !"l1"'])
    right = rng.choice(['"goal"', '"l1"', '"goal" | "l1"', "(g=0 & v0>0)", '"l0" & !"goal"'])
    return [
        f"Pmax=? [ {left} U {right} ]",
        f"Pmin=? [ {left} U {right} ]",
        f"Pmax=? [ F {right} ]",
        f"Pmin=? [ F {right} ]",
    ]


def for_storm(prop: str) -> str:
    for expression, label in EXPRESSIONS.items():
        prop = prop.replace(f"({expression})", f'"{label}"')
    return prop


@pytest.mark.parametrize("seed", range(MODELS))
def test_generated_model_against_storm(seed: int, tmp_path: Path) -> None:
    rng = random.Random(1000 + seed)
    path = tmp_path / f"generated{seed}.nm"
    text = random_prism_model(rng, labels=2)
    path.write_text(text)
    model = load_model(read_source(path))
    storm_path = tmp_path / f"generated{seed}.storm.nm"
    storm_path.write_text(text + "".join(f'label "{e}" = {x};\n' for x, e in EXPRESSIONS.items()))
    mdp = model.mdp
    names = [v.name for v in mdp.variables]
    method = ("auto", "lp", "pi", "ii")[seed % 4]
    for text in random_properties(rng):
        prop = parse_property_text(text, model)[0]
        storm_text = for_storm(text)
        assert "(" not in storm_text.split("[", 1)[1], storm_text
        result = check_property(prop, Options(method=method))
        assert result.error is None, result.error
        reach = result.reach
        assert reach is not None and result.values is not None
        theirs = storm_values_by_valuation(storm_path, storm_text, exact=True)
        assert len(theirs) == mdp.n_states, text
        like = next(iter(theirs))
        for state in range(mdp.n_states):
            key = valuation_key(names, mdp.state_values[state].tolist(), like)
            expected = float(theirs[key])
            assert abs(result.values[state] - expected) <= 1e-8, (text, method, state)
            if result.exact_values is not None:
                assert result.exact_values[state] == theirs[key], (text, state)
        deviation = verify_policy(mdp, prop.left_states, prop.right_states, reach.policy,
                                  reach.values)  # fmt: skip
        assert deviation <= 1e-8, (text, method, deviation)


def load_beside_storm(stem: Path, text: str) -> tuple[Model, Path]:
    """The model of ``text`` as ridegen loads it, and its file for Storm, with the state
    formulas of :data:`EXPRESSIONS` as labels."""
    path = stem.with_suffix(".nm")
    path.write_text(text)
    storm_path = stem.with_suffix(".storm.nm")
    storm_path.write_text(text + "".join(f'label "{e}" = {x};\n' for x, e in EXPRESSIONS.items()))
    return load_model(read_source(path)), storm_path


def check_in_doubles(
    text: str, model: Model, method: str
) -> tuple[PropertyResult, ReachabilityResult | RewardResult]:
    """The property ``text`` checked by ``method`` in floating point alone, with its solution."""
    prop = parse_property_text(text, model)[0]
    result = check_property(prop, Options(method=method, exact=False))
    assert result.error is None, result.error
    solved = result.solved
    assert result.values is not None and solved is not None
    return result, solved


def error_against_storm(
    storm_path: Path, prop: str, mdp: MDP, values: np.ndarray
) -> Fraction | float:
    """The largest distance, over all states, of ``values`` from Storm's exact values (an
    infinite expected reward is at distance 0 from infinity and infinitely far from the rest)."""
    names = [v.name for v in mdp.variables]
    theirs = storm_values_by_valuation(storm_path, for_storm(prop), exact=True)
    like = next(iter(theirs))
    error: Fraction | float = Fraction(0)
    for state, row in enumerate(mdp.state_values.tolist()):
        expected, ours = theirs[valuation_key(names, row, like)], float(values[state])
        if not isinstance(expected, Fraction) or np.isinf(ours):
            error = max(error, 0.0 if np.isinf(ours) and expected == ours else np.inf)
        else:
            error = max(error, abs(Fraction(ours) - expected))
    return error


FLOATING_MODELS = 60


# 3376: Pmax through an end component whose expected steps are not found, bounded by a guess
# beyond the values (9.4e-15 in doubles, 5.7e-16 in extended precision; the error is 2.5e-17)
@pytest.mark.parametrize("seed", [*range(FLOATING_MODELS), 3376])
def test_floating_results_within_their_stated_bound(seed: int, tmp_path: Path) -> None:
    """In doubles (no exact arithmetic), every method's stated bound holds against Storm's
    exact values in every state; where the probabilities are halves and quarters (the doubles
    are the model's numbers), LP's and policy iteration's bound is at the last digit."""
    rng = random.Random(5000 + seed)
    text = random_prism_model(rng, labels=2)
    dyadic = seed % 2 == 0
    if not dyadic:
        text = text.replace("0.25:", "0.3:").replace("0.75:", "0.7:")
    model, storm_path = load_beside_storm(tmp_path / f"floating{seed}", text)
    mdp = model.mdp
    if not any(f"{p}:" in text for p in (0.2, 0.3, 0.7)):
        assert mdp.dyadic_probabilities, text
    method = ("lp", "pi", "ii")[seed % 3]
    for text_of_prop in random_properties(rng):
        result, solved = check_in_doubles(text_of_prop, model, method)
        error = error_against_storm(storm_path, text_of_prop, mdp, result.values)
        bound = solved.precision.bound
        assert bound is not None and error <= bound, (text_of_prop, method, error, bound)
        if mdp.dyadic_probabilities and method != "ii" and solved.method != "graph":
            assert bound <= 1e-15, (text_of_prop, method, bound)


STIFF_MODELS = 200


@pytest.mark.parametrize("seed", range(STIFF_MODELS))
def test_stiff_floating_results_within_their_stated_bound_of_the_optimum(
    seed: int, tmp_path: Path
) -> None:
    """Choices that stay put with probability 1 - 1e-6 (or move on with it) hide gains far
    below policy iteration's tolerance; in doubles, LP's and policy iteration's bound still
    holds against Storm's exact optimum in every state, unless the result says it covers the
    policy's values only."""
    rng = random.Random(7000 + seed)
    text = stiffen(random_prism_model(rng, labels=2))
    model, storm_path = load_beside_storm(tmp_path / f"stiff{seed}", text)
    mdp = model.mdp
    method = ("lp", "pi")[seed % 2]
    for text_of_prop in random_properties(rng):
        result, solved = check_in_doubles(text_of_prop, model, method)
        if solved.precision.kind == "policy":
            continue
        assert solved.precision.kind in ("verified", "exact"), solved.precision
        error = error_against_storm(storm_path, text_of_prop, mdp, result.values)
        bound = solved.precision.bound
        assert bound is not None and error <= bound, (text_of_prop, method, error, bound)


STIFF_REWARD_MODELS = 150


@pytest.mark.parametrize("seed", range(STIFF_REWARD_MODELS))
def test_stiff_expected_rewards_within_their_stated_bound_of_the_optimum(
    seed: int, tmp_path: Path
) -> None:
    """The same for Rmax and Rmin in doubles, where zero rewards make loops the robot may
    take for free (end components of Rmin) and stiff choices make values up to 10^20."""
    rng = random.Random(9000 + seed)
    text = stiffen(random_reward_model(rng))
    model, storm_path = load_beside_storm(tmp_path / f"stiff_rewards{seed}", text)
    target = rng.choice(['"goal"', '"l0"', '"goal" | "l0"'])
    for text_of_prop in (f'R{{"r"}}max=? [ F {target} ]', f'R{{"r"}}min=? [ F {target} ]'):
        result, solved = check_in_doubles(text_of_prop, model, "auto")
        if solved.precision.kind == "policy":
            continue
        assert solved.precision.kind in ("verified", "exact"), solved.precision
        error = error_against_storm(storm_path, text_of_prop, model.mdp, result.values)
        bound = solved.precision.bound
        assert bound is not None and error <= bound, (text_of_prop, error, bound)
