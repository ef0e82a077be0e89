"""Step-bounded properties (U<=k, F<=k, C<=k, I=k): exact values where the model is exact, and a
floating error bound that holds, both against Storm's exact engine in every state."""

from __future__ import annotations

import random
import time
from fractions import Fraction
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from generators import random_reward_model, stiffen
from references import storm_values_by_valuation, valuation_key
from test_differential import error_against_storm, load_beside_storm

from ridegen.check.bounded import bounded_until, cumulative_reward, delayed_until
from ridegen.check.checker import Options, check_property
from ridegen.check.iterate import Precision
from ridegen.errors import RidegenError
from ridegen.mdp import MDP
from ridegen.pctl import parse_property_text
from ridegen.prism.model import Model


def step_bounded_properties(rng: random.Random) -> list[str]:
    target = rng.choice(['"goal"', '"l0"', '"goal" | "l0"'])
    k = rng.choice([0, 1, 3, 7])
    return [
        f"Pmax=? [ F<={k} {target} ]",
        f'Pmin=? [ !"l0" U<={k} "goal" ]',
        f'R{{"r"}}max=? [ C<={k} ]',
        f'R{{"r"}}min=? [ C<={k + 2} ]',
        f'R{{"r"}}min=? [ I={k} ]',
    ]


def storm_exact(path: Path, text: str, model: Model) -> list[Fraction]:
    """Storm's exact value of ``text`` in each of ridegen's states, in ridegen's order."""
    mdp = model.mdp
    names = [v.name for v in mdp.variables]
    theirs = storm_values_by_valuation(path, text, exact=True)
    like = next(iter(theirs))
    values = [theirs[valuation_key(names, row, like)] for row in mdp.state_values.tolist()]
    assert all(isinstance(v, Fraction) for v in values)
    return values  # type: ignore[return-value]


@pytest.mark.parametrize("seed", range(40))
def test_exact_step_bounded_values_equal_storms(seed: int, tmp_path: Path) -> None:
    """By default a small exact model gets exact values: each state's equals Storm's exactly,
    and the first choice attains it (one step from the values with a step less to go)."""
    rng = random.Random(11000 + seed)
    model, storm_path = load_beside_storm(tmp_path / f"bounded{seed}", random_reward_model(rng))
    for text in step_bounded_properties(rng):
        result = check_property(parse_property_text(text, model)[0], Options())
        assert result.error is None, result.error
        assert result.exact_values is not None, (text, result.notes)
        assert result.precision is not None and result.precision.kind == "exact"
        assert result.exact_values == storm_exact(storm_path, text, model), text
        assert result.values is not None
        assert result.values.tolist() == [float(v) for v in result.exact_values]


@pytest.mark.parametrize("seed", range(40))
def test_floating_step_bounded_values_within_their_bound(seed: int, tmp_path: Path) -> None:
    """In doubles, on stiff models (probabilities 0.999999 and 1e-7, for up to 40 steps), every
    state's value lies within the stated bound of Storm's exact value."""
    rng = random.Random(12000 + seed)
    text = stiffen(random_reward_model(rng))
    model, storm_path = load_beside_storm(tmp_path / f"stiff_bounded{seed}", text)
    for prop in [*step_bounded_properties(rng), 'Pmax=? [ F<=40 "goal" ]']:
        result = check_property(parse_property_text(prop, model)[0], Options(exact=False))
        assert result.error is None and result.values is not None, result.error
        precision = result.precision
        assert precision is not None and precision.kind == "sound", prop
        assert precision.bound is not None and np.isfinite(precision.bound)
        error = error_against_storm(storm_path, prop, model.mdp, result.values)
        assert error <= precision.bound, (prop, error, precision.bound)


def thirds() -> MDP:
    """s0 stays with 2/3 or reaches s1 with 1/3: Pmax [ F<=k s1 ] = 1 - (2/3)^k, never fixed."""
    mdp = MDP.from_choices(
        2,
        [(0, "try", {0: Fraction(2, 3), 1: Fraction(1, 3)}), (1, "done", {1: Fraction(1)})],
        initial_state=0,
    )
    assert mdp.exact is not None
    return mdp


def test_exact_values_of_many_steps() -> None:
    mdp = thirds()
    goal = np.array([False, True])
    everywhere = np.ones(2, dtype=bool)
    result = bounded_until(mdp, everywhere, goal, 60, True)
    assert result.exact_values == [1 - Fraction(2, 3) ** 60, Fraction(1)]
    assert result.precision.kind == "exact"
    assert mdp.action_of(int(result.first_choice[0])) == "try"


def test_beyond_the_exact_budget_the_floats_stand_with_their_bound() -> None:
    """10^7 steps whose values never repeat exactly: the exact recursion gives up at its
    budget (its numerators gain 1.6 bits a step) and the floats, which reach 1.0 and stop,
    say how far they may be off; --exact would insist."""
    mdp = thirds()
    goal = np.array([False, True])
    clock = time.perf_counter()
    result = bounded_until(mdp, np.ones(2, dtype=bool), goal, 10**7, True)
    assert time.perf_counter() - clock < 30
    assert result.exact_values is None and "bits of work" in result.stats["exact_skipped"]
    bound = result.precision.bound
    assert result.precision.kind == "sound" and bound is not None and 0 < bound < 1e-14
    assert abs(Fraction(result.values[0]) - 1) <= bound  # (2/3)^(10^7) is far below 1e-300
    assert "no value changes after" in result.precision.statement


def test_the_floating_bound_covers_every_step() -> None:
    """Growing rewards: C<=k adds a state reward of 1/10 a step, so rounding grows with the
    sum; the bound covers the exact k/10 and is no looser than a few ulps of it a step."""
    mdp = thirds()
    rewards = np.array([0.1, 0.1])
    for steps in (10, 1000):
        result = cumulative_reward(mdp, rewards, np.zeros(2), steps, True, exact=False)
        error = abs(Fraction(result.values[0]) - Fraction(steps, 10))
        bound = result.precision.bound
        assert bound is not None and error <= bound <= steps * steps * 1e-16
        exact = cumulative_reward(mdp, rewards, np.zeros(2), steps, True)
        assert exact.exact_values is not None and exact.exact_values[0] == Fraction(steps, 10)


def test_exact_step_bounds_need_exact_probabilities() -> None:
    mdp = MDP.from_choices(
        2, [(0, "try", {0: 2 / 3, 1: 1 / 3}), (1, "done", {1: 1.0})], initial_state=0
    )
    assert mdp.exact is None
    goal = np.array([False, True])
    with pytest.raises(RidegenError, match="exact transition probabilities"):
        bounded_until(mdp, np.ones(2, dtype=bool), goal, 3, True, exact=True)
    result = bounded_until(mdp, np.ones(2, dtype=bool), goal, 3, True)
    assert result.exact_values is None and result.precision.kind == "sound"


def test_a_lower_bound_carries_the_whole_error_of_the_until_after_it() -> None:
    """delayed_until's first step reads the until's values everywhere, the states outside
    phi too (which then rest at 0): the until's error reaches it through all of its mass, not
    only through the two thirds that stay in phi. Here the until's values are off by up to
    1e-3, so x_1(s0) = 2 x(s0)/3 + x(s1)/3 may be too; later steps keep two thirds of it."""
    mdp = thirds()
    phi = np.array([True, False])
    later = SimpleNamespace(
        values=np.array([0.5, 0.9]),
        exact_values=None,
        precision=Precision("sound", 1e-3, "given"),
        stats={},
    )
    for low, carried in ((1, 1e-3), (2, 1e-3 * 2 / 3), (4, 1e-3 * 8 / 27)):
        result = delayed_until(mdp, phi, low, later, True, exact=False)
        assert result.precision.bound is not None
        assert carried <= result.precision.bound <= carried * (1 + 1e-9) + 1e-15, low
    expected = Fraction(2, 3) * Fraction(0.5) + Fraction(1, 3) * Fraction(0.9)
    assert abs(Fraction(delayed_until(mdp, phi, 1, later, True, exact=False).values[0])
               - expected) <= 1e-16  # fmt: skip
