"""Exact rational values: Fig. 3's 14/25, Storm's exact engine, exact improvement."""

from __future__ import annotations

import re
from fractions import Fraction

import numpy as np
import pytest
from check_models import (
    big_random_mdp,
    chain_mdp,
    fig3,
    fig3_sets,
    gamblers_ruin,
    grid_walk,
    random_mdp,
    random_sets,
    storm_mdp,
    storm_values,
    to_fraction,
)

from ridegen.check.exact import (
    AUTO_EXACT_BUDGET,
    AUTO_EXACT_STATES,
    ExactTooCostly,
    exact_rows,
    solve_chain_exact,
    solve_exact,
)
from ridegen.check.graph import prob0a, prob1e
from ridegen.check.policy import maybe_system
from ridegen.check.reach import until
from ridegen.errors import RidegenError

F = Fraction


def prism_exact_results(reference) -> list[str]:
    text = (reference / "prism-logs" / "fig3.exact.log").read_text()
    return re.findall(r"Result: (\S+) \(exact\)", text)


def test_fig3_is_exactly_14_25(reference) -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    result = until(mdp, phi, psi, maximize=True)  # exact=None: small and exact, so exact
    assert result.exact_values == [F(14, 25), F(14, 25), F(1), F(0)]
    assert result.precision.kind == "exact"
    assert result.values.tolist() == [0.56, 0.56, 1.0, 0.0]
    # PRISM -exact: "Result: 14/25 (exact)" for the first property, "0" for Pmin
    results = prism_exact_results(reference)
    assert Fraction(results[0]) == result.exact_values[mdp.initial_state]
    minimum = until(mdp, phi, psi, maximize=False)
    assert Fraction(results[1]) == minimum.exact_values[mdp.initial_state] == 0


@pytest.mark.parametrize("maximize", [True, False])
def test_against_storm_exact(maximize: bool) -> None:
    rng = np.random.default_rng(41 if maximize else 42)
    for case in range(30):
        n = int(rng.integers(2, 120))
        mdp = random_mdp(rng, n)
        phi, psi = random_sets(rng, n, eventually=case % 2 == 0)
        expected = [to_fraction(v) for v in storm_values(storm_mdp(mdp, phi, psi, True), maximize)]
        for method in ("lp", "vi"):
            result = until(mdp, phi, psi, maximize, method=method, exact=True)
            assert result.exact_values == expected
            np.testing.assert_array_equal(result.values, [float(v) for v in expected])


def test_exact_improves_a_float_policy_that_is_not_optimal() -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    yes, no = prob1e(mdp, phi, psi), prob0a(mdp, phi, psi)
    system = maybe_system(mdp, yes, ~yes & ~no)
    # q1 -> a2 is proper but worth only 5/9
    solution = solve_exact(mdp, yes, system, np.array([0, 1]), maximize=True)
    assert solution.values == [F(14, 25), F(14, 25)]
    assert solution.rows.tolist() == [0, 2]
    assert solution.improvements == 1


def test_an_improper_policy_is_an_internal_error() -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    yes, no = prob1e(mdp, phi, psi), prob0a(mdp, phi, psi)
    system = maybe_system(mdp, yes, ~yes & ~no)
    rows = exact_rows(mdp, yes, system)
    with pytest.raises(ValueError, match="does not leave"):
        solve_chain_exact(rows, [0, 3], 2)  # a4 at q1: never leaves {q0, q1}


def test_gamblers_ruin_exactly() -> None:
    n, p = 30, F(2, 5)
    mdp, phi, psi = chain_mdp(n, 0.4)
    result = until(mdp, phi, psi, maximize=True, exact=True)
    r = (1 - p) / p
    expected = [
        sum((r**j for j in range(i)), F(0)) / sum((r**j for j in range(n)), F(0))
        for i in range(n + 1)
    ]
    assert result.exact_values == expected


def test_automatic_exactness_is_bounded() -> None:
    """exact=None: the size of the numbers decides, not the number of states."""
    n = 400
    for forward in (0.5, 0.499):  # values i/n; values with ~10 more bits per state
        mdp, phi, psi = chain_mdp(n, forward)
        automatic = until(mdp, phi, psi, maximize=True)
        assert automatic.exact_values is not None
        np.testing.assert_allclose(automatic.values, gamblers_ruin(n, forward), atol=1e-12)
    # a 64 x 64 grid walk with weights out of thousands: far too many bits
    mdp, phi, psi = grid_walk(64, np.random.default_rng(0))
    automatic = until(mdp, phi, psi, maximize=True)
    assert automatic.exact_values is None
    assert automatic.precision.kind == "verified"
    assert str(AUTO_EXACT_BUDGET) in automatic.stats["exact_skipped"]
    floats = until(mdp, phi, psi, maximize=True, exact=False)
    assert floats.exact_values is None and "exact_skipped" not in floats.stats


def test_a_hopeless_exact_solve_stops_early() -> None:
    """The exact solve of a 64 x 64 grid walk is predicted (from the determinant's size, which
    the float LU gives) to cost far more than its budget: it stops before lifting, saying so,
    and the same grid with a budget it can meet (6 x 6) is still solved exactly."""
    mdp, phi, psi = grid_walk(64, np.random.default_rng(0))
    automatic = until(mdp, phi, psi, maximize=True)
    skipped = automatic.stats["exact_skipped"]
    assert re.search(r"predicted for a chain of \d+ states whose determinant has \d+ bits", skipped)
    assert automatic.stats["exact_seconds"] < 1.0
    mdp, phi, psi = grid_walk(6, np.random.default_rng(1))
    assert until(mdp, phi, psi, maximize=True).exact_values is not None


def test_a_solve_over_its_budget_stops_where_it_is() -> None:
    """A 24 x 24 grid walk is predicted within four budgets of 2e7 bits, so it starts, and
    stops once the bits it has counted exceed the budget: the same place every time."""
    mdp, phi, psi = grid_walk(24, np.random.default_rng(0))
    yes, no = prob1e(mdp, phi, psi), prob0a(mdp, phi, psi)
    system = maybe_system(mdp, yes, ~yes & ~no)
    rows = until(mdp, phi, psi, True, exact=False).policy[system.states]
    local = np.searchsorted(system.choices, rows)
    messages = []
    for _ in range(2):
        with pytest.raises(ExactTooCostly, match=r"\(stopped (lifting|reconstructing) ") as e:
            solve_exact(mdp, yes, system, local, True, budget=20_000_000)
        messages.append(str(e.value))
    assert messages[0] == messages[1]


def test_the_budget_and_insisting() -> None:
    mdp, phi, psi = grid_walk(6, np.random.default_rng(1))
    yes, no = prob1e(mdp, phi, psi), prob0a(mdp, phi, psi)
    system = maybe_system(mdp, yes, ~yes & ~no)
    rows = until(mdp, phi, psi, True, exact=False).policy[system.states]
    local = np.searchsorted(system.choices, rows)
    with pytest.raises(ExactTooCostly):
        solve_exact(mdp, yes, system, local, True, budget=10_000)
    unlimited = solve_exact(mdp, yes, system, local, True)
    insisted = until(mdp, phi, psi, True, exact=True)
    assert [insisted.exact_values[s] for s in system.states] == unlimited.values
    model = storm_mdp(mdp, phi, psi, exact=True)
    assert insisted.exact_values == [to_fraction(v) for v in storm_values(model, True)]


def test_exact_is_not_tried_on_large_models() -> None:
    n = AUTO_EXACT_STATES + 100
    mdp, phi, psi = chain_mdp(n, 0.5)
    result = until(mdp, phi, psi, maximize=True)
    assert result.exact_values is None and "exact_seconds" not in result.stats
    assert result.stats["exact_skipped"] == (
        f"{n - 1} maybe states, more than the {AUTO_EXACT_STATES} the default tries exactly "
        "(--exact computes them anyway)"
    )
    assert "exact_skipped" not in until(mdp, phi, psi, maximize=True, exact=False).stats


def test_exact_needs_exact_probabilities() -> None:
    mdp = big_random_mdp(np.random.default_rng(0), 50)
    phi, psi = random_sets(np.random.default_rng(1), 50, eventually=True)
    with pytest.raises(RidegenError, match="exact transition probabilities"):
        until(mdp, phi, psi, maximize=True, exact=True)
    floats = until(mdp, phi, psi, maximize=True)
    assert floats.exact_values is None and "exact_skipped" not in floats.stats
