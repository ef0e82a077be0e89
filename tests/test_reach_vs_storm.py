"""The entry point against PRISM's logs (Fig. 3) and Storm (generated models).

Reference on generated models: Storm's exact engine (rational arithmetic), stronger than its
policy iteration. (Storm 2.0's float policy iteration did not terminate on some of these
models with end components under Pmax, so it is not used as the reference here.)
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
import stormpy
from check_models import (
    CountingMatrix,
    big_random_mdp,
    chain_mdp,
    fig3,
    fig3_sets,
    gamblers_ruin,
    random_mdp,
    random_sets,
    storm_mdp,
    storm_values,
    to_fraction,
    wait_or_go,
)

from ridegen.check.bounded import bounded_until
from ridegen.check.reach import AUTO_LP_STATES, METHODS, until, verify_policy
from ridegen.errors import RidegenError


def prism_sizes(reference) -> list[tuple[int, int, int]]:
    text = (reference / "prism-logs" / "fig3.default.log").read_text()
    return [
        tuple(int(g) for g in m.groups())
        for m in re.finditer(r"yes = (\d+), no = (\d+), maybe = (\d+)", text)
    ]


def prism_strategy(reference) -> dict[int, str]:
    text = (reference / "prism-logs" / "fig3.strat.txt").read_text()
    return {int(s): a for s, a in re.findall(r"\((\d+)\)=(\w+)", text)}


# ----------------------------------------------------------------------------------------------
# Fig. 3


@pytest.mark.parametrize("method", METHODS)
def test_fig3_every_method(method: str, reference) -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    result = until(mdp, phi, psi, maximize=True, method=method, exact=False)
    np.testing.assert_allclose(result.values, [0.56, 0.56, 1.0, 0.0], rtol=0, atol=1e-10)
    assert result.method == ("lp" if method == "auto" else method)
    # q0 -> a1, q1 -> a3 (never the tight a4): PRISM's exported strategy
    chosen = {s: mdp.action_of(int(c)) for s, c in enumerate(result.policy) if c >= 0}
    assert chosen == prism_strategy(reference) == {0: "a1", 1: "a3"}
    sizes = (int(result.yes.sum()), int(result.no.sum()), int(result.maybe.sum()))
    assert sizes == prism_sizes(reference)[0] == (1, 1, 2)
    assert verify_policy(mdp, phi, psi, result.policy, result.values) <= 1e-10
    assert result.exact_values is None


def test_fig3_minimum(reference) -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    result = until(mdp, phi, psi, maximize=False, exact=False)
    assert result.values.tolist() == [0.0, 0.0, 1.0, 0.0]  # PRISM: Result 0.0
    sizes = (int(result.yes.sum()), int(result.no.sum()), int(result.maybe.sum()))
    assert sizes == prism_sizes(reference)[1] == (1, 3, 0)
    assert result.method == "graph" and result.precision.kind == "exact"
    # Pmin's policy keeps probability 0: q1 must take a4 (back to q0)
    assert [mdp.action_of(int(c)) if c >= 0 else None for c in result.policy] == [
        "a1",
        "a4",
        None,
        None,
    ]
    assert verify_policy(mdp, phi, psi, result.policy, result.values) == 0.0


def test_fig3_eventually_and_exact() -> None:
    mdp = fig3()
    everything = np.ones(4, dtype=bool)
    result = until(mdp, everything, mdp.labels["R2"], maximize=True)  # Pmax=? [ F "R2" ]
    assert str(result.exact_values[0]) == "14/25"  # PRISM -exact: 14/25


def test_fig3_bounded(reference) -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    result = bounded_until(mdp, phi, psi, 2, maximize=True)
    assert result.values[0] == pytest.approx(0.56)  # PRISM: Pmax=? [ !"R3" U<=2 "R2" ] = 0.56
    assert mdp.action_of(int(result.first_choice[1])) == "a3"
    assert result.first_choice[2] == -1 and result.first_choice[3] == -1
    zero = bounded_until(mdp, phi, psi, 0, maximize=True)
    assert zero.values.tolist() == [0.0, 0.0, 1.0, 0.0]


def test_a_huge_step_bound_stops_at_the_fixed_point() -> None:
    """U<=10^12 on wait-or-go: after 54 steps 1 - 2^-k is 1.0 in doubles and no step changes
    the values again, so the answer and first choice are those of 100 steps, at once."""
    mdp, phi, psi = wait_or_go()
    for maximize in (True, False):
        few = bounded_until(mdp, phi, psi, 100, maximize)
        mdp.matrix = CountingMatrix(mdp.matrix)
        many = bounded_until(mdp, phi, psi, 10**12, maximize)
        products = mdp.matrix.products
        mdp.matrix = mdp.matrix.matrix
        assert products < 100
        assert many.values.tolist() == few.values.tolist()
        assert many.first_choice.tolist() == few.first_choice.tolist()
        assert many.steps == 10**12
    assert few.values.tolist() == [0.0, 1.0, 0.0]  # Pmin: wait forever
    assert bounded_until(mdp, phi, psi, 10**12, True).values.tolist() == [1.0, 1.0, 0.0]


def test_a_step_bound_short_of_the_fixed_point_takes_every_step() -> None:
    mdp, phi, psi = wait_or_go()
    mdp.matrix = CountingMatrix(mdp.matrix)
    result = bounded_until(mdp, phi, psi, 20, True)
    assert mdp.matrix.products == 20
    assert result.values[0] == 1 - 2.0**-20


# ----------------------------------------------------------------------------------------------
# generated models


CASES_PER_SEED = 42
SEEDS = range(5)


@pytest.mark.parametrize("seed", SEEDS)
def test_generated_models_against_storm(seed: int) -> None:
    """210 models (until and F, Pmax and Pmin): every method, every state, every policy."""
    rng = np.random.default_rng(100 + seed)
    for case in range(CASES_PER_SEED):
        n = int(rng.integers(1, 300 if case % 7 == 0 else 120))
        mdp = random_mdp(
            rng,
            n,
            max_choices=int(rng.integers(1, 5)),
            max_successors=int(rng.integers(1, 6)),
            absorbing=float(rng.uniform(0, 0.2)),
        )
        eventually = case % 2 == 0
        phi, psi = random_sets(rng, n, eventually)
        model = storm_mdp(mdp, phi, psi, exact=True)
        for maximize in (True, False):
            exact = [to_fraction(v) for v in storm_values(model, maximize, eventually)]
            truth = np.array([float(v) for v in exact])
            lp = until(mdp, phi, psi, maximize, method="lp", exact=False)
            for method in ("lp", "pi", "ii", "vi"):
                result = (
                    lp
                    if method == "lp"
                    else until(mdp, phi, psi, maximize, method=method, exact=False)
                )
                where = f"seed {seed} case {case} {method} {'max' if maximize else 'min'}"
                assert np.abs(result.values - truth).max() <= 1e-8, where
                assert np.all(result.policy[phi & ~psi] >= 0), where  # Pmax 0, Pmin 1 too
                deviation = verify_policy(mdp, phi, psi, result.policy, result.values)
                assert deviation <= 1e-8, where
                if result.precision.kind in ("verified", "sound", "exact"):
                    # agreement with the LP within the stated precision
                    bound = result.precision.bound + lp.precision.bound + 1e-14
                    assert np.abs(result.values - lp.values).max() <= bound, where
                    assert deviation <= result.precision.bound + 1e-12, where
            certified = until(mdp, phi, psi, maximize, exact=True)
            assert certified.exact_values == exact


@pytest.mark.parametrize("seed", range(2))
def test_bounded_until_against_storm(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    env = stormpy.Environment()
    for _ in range(20):
        n = int(rng.integers(2, 80))
        mdp = random_mdp(rng, n)
        phi, psi = random_sets(rng, n, eventually=False)
        model = storm_mdp(mdp, phi, psi)
        steps = int(rng.integers(0, 12))
        for maximize in (True, False):
            direction = "max" if maximize else "min"
            prop = stormpy.parse_properties(f'P{direction}=? [ "phi" U<={steps} "psi" ]')[0]
            expected = stormpy.model_checking(model, prop, environment=env).get_value_vector()
            result = bounded_until(mdp, phi, psi, steps, maximize)
            np.testing.assert_allclose(result.values, expected, rtol=0, atol=1e-12)


def test_yes_states_get_a_choice_that_reaches_psi() -> None:
    """Pmax = 1 at s0 only by "go" (see :func:`check_models.wait_or_go`)."""
    mdp, phi, psi = wait_or_go()
    result = until(mdp, phi, psi, maximize=True)
    assert result.values.tolist() == [1.0, 1.0, 0.0]
    assert mdp.action_of(int(result.policy[0])) == "go"
    assert verify_policy(mdp, phi, psi, result.policy, result.values) == 0.0


# ----------------------------------------------------------------------------------------------
# options and errors


def test_bad_options_are_user_errors() -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    with pytest.raises(RidegenError, match="unknown method 'simplex'") as error:
        until(mdp, phi, psi, True, method="simplex")
    assert "lp" in error.value.hint
    for epsilon in (0.0, -1e-3, 1.0, float("nan")):
        with pytest.raises(RidegenError, match="epsilon"):
            until(mdp, phi, psi, True, epsilon=epsilon)
    for steps in (-1, 1.5, True):
        with pytest.raises(RidegenError, match="step bound"):
            bounded_until(mdp, phi, psi, steps, True)


def test_auto_says_what_it_chose() -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    small = until(mdp, phi, psi, True)
    assert small.method == "lp" and "lp" in small.stats["auto_reason"]
    n = AUTO_LP_STATES + 500  # beyond the LP's range: policy iteration
    walk, phi, psi = chain_mdp(n, 0.5)
    large = until(walk, phi, psi, True, exact=False)
    assert large.method == "pi" and "pi" in large.stats["auto_reason"]
    np.testing.assert_allclose(large.values, gamblers_ruin(n, 0.5), rtol=0, atol=1e-9)


def test_the_chain_that_defeats_naive_value_iteration() -> None:
    n = 100
    mdp, phi, psi = chain_mdp(n, 0.5)
    truth = gamblers_ruin(n, 0.5)
    for method in ("lp", "pi", "ii"):
        result = until(mdp, phi, psi, True, method=method, exact=False)
        assert np.abs(result.values - truth).max() < 1e-9, method
    result = until(mdp, phi, psi, True, method="vi", exact=False)
    assert np.abs(result.values - truth).max() < 1e-9 or not result.converged


def test_a_long_chain() -> None:
    """2,000 states at p = 0.499: value iteration would need millions of sweeps."""
    n = 2000
    mdp, phi, psi = chain_mdp(n, 0.499)
    truth = gamblers_ruin(n, 0.499)
    for method in ("lp", "pi"):
        result = until(mdp, phi, psi, True, method=method, exact=False)
        assert np.abs(result.values - truth).max() < 1e-9, method
        assert verify_policy(mdp, phi, psi, result.policy, result.values) < 1e-9


def test_large_model_end_to_end(capsys) -> None:
    rng = np.random.default_rng(9)
    n = 100_000
    mdp = big_random_mdp(rng, n)
    phi, psi = random_sets(rng, n, eventually=False)
    lines = []
    for maximize in (True, False):
        clock = time.perf_counter()
        result = until(mdp, phi, psi, maximize)
        seconds = time.perf_counter() - clock
        assert verify_policy(mdp, phi, psi, result.policy, result.values) <= 1e-9
        lines.append(
            f"{'Pmax' if maximize else 'Pmin'} {result.method} {seconds:.2f} s "
            f"({result.stats['maybe']} maybe)"
        )
    with capsys.disabled():
        print(f"\n[until, auto, {mdp.summary()}] " + "; ".join(lines))
