"""The paper's LP: its constraints, HiGHS's answer, and the polish to the policy's own values."""

from __future__ import annotations

import numpy as np
import pytest
from check_models import fig3, fig3_sets, random_mdp, random_sets, storm_mdp, storm_values
from check_models import to_fraction as fraction
from test_iterate import grid_world

from ridegen.check.graph import prob0a, prob0e, prob1a, prob1e
from ridegen.check.lp import constraints, linear_program
from ridegen.check.policy import maybe_system
from ridegen.check.reach import until


def system_of(mdp, phi, psi, maximize: bool):
    if maximize:
        no, yes = prob0a(mdp, phi, psi), prob1e(mdp, phi, psi)
    else:
        no, yes = prob0e(mdp, phi, psi), prob1a(mdp, phi, psi)
    return maybe_system(mdp, yes, ~yes & ~no)


def test_fig3_constraints_are_the_papers() -> None:
    """x_i >= sum_j p x_j + p_yes for every action, as A_ub x <= b_ub."""
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    a_ub, b_ub = constraints(system_of(mdp, phi, psi, True), maximize=True)
    np.testing.assert_allclose(
        a_ub.toarray(),
        [
            [-1.0, 1.0],  # a1 at q0: x0 >= x1
            [0.0, 0.1 - 1.0],  # a2 at q1: x1 >= 0.1 x1 + 0.5
            [0.0, -1.0],  # a3 at q1: x1 >= 0.56
            [0.8, 0.2 - 1.0],  # a4 at q1: x1 >= 0.8 x0 + 0.2 x1
        ],
    )
    np.testing.assert_allclose(b_ub, [0.0, -0.5, -0.56, 0.0])


def test_fig3_lp_value_and_policy() -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    system = system_of(mdp, phi, psi, True)
    solution = linear_program(system, maximize=True)
    np.testing.assert_allclose(solution.values, [0.56, 0.56], atol=1e-15)
    assert [mdp.action_of(int(system.choices[r])) for r in solution.rows] == ["a1", "a3"]
    assert solution.stats["lp_status"] == 0
    assert solution.stats["lp_deviation"] < 1e-9
    assert solution.precision.kind == "verified"
    assert "HiGHS" in solution.precision.statement


@pytest.mark.parametrize("maximize", [True, False])
def test_lp_against_storm_exact(maximize: bool) -> None:
    """After the polish the values are the policy's own: within 1e-12 of Storm's fractions.

    HiGHS's own solution is only feasible to about 1e-10; the test records how far it was.
    """
    rng = np.random.default_rng(7 if maximize else 8)
    worst_lp = 0.0
    for case in range(40):
        n = int(rng.integers(2, 150))
        mdp = random_mdp(rng, n)
        phi, psi = random_sets(rng, n, eventually=case % 2 == 0)
        system = system_of(mdp, phi, psi, maximize)
        if system.n_states == 0:
            continue
        solution = linear_program(system, maximize)
        model = storm_mdp(mdp, phi, psi, exact=True)
        exact = np.array([float(fraction(v)) for v in storm_values(model, maximize)])
        np.testing.assert_allclose(solution.values, exact[system.states], rtol=0, atol=1e-12)
        worst_lp = max(worst_lp, solution.stats["lp_deviation"])
        assert solution.stats["bellman_residual"] <= 1e-12
    assert worst_lp < 1e-6


def test_min_lp_on_a_small_model() -> None:
    """Pmin: maximise the sum under x_i <= sum_j p x_j + p_yes; a hand-derived value."""
    from ridegen.mdp import MDP

    # s0: "a" reaches goal s1 with 1/2 else s2 (sink); "b" goes to s3, which reaches s1 w.p. 3/4
    mdp = MDP.from_choices(
        4,
        [
            (0, "a", {1: 0.5, 2: 0.5}),
            (0, "b", {3: 1.0}),
            (1, "stay", {1: 1.0}),
            (2, "stay", {2: 1.0}),
            (3, "c", {1: 0.75, 2: 0.25}),
        ],
        initial_state=0,
    )
    phi = np.array([True, False, False, True])
    psi = np.array([False, True, False, False])
    system = system_of(mdp, phi, psi, maximize=False)
    solution = linear_program(system, maximize=False)
    np.testing.assert_allclose(solution.values, [0.5, 0.75], atol=1e-15)
    assert mdp.action_of(int(system.choices[solution.rows[0]])) == "a"


def test_lp_policy_prefers_the_likely_move_among_tied_choices() -> None:
    """In the grid world most choices of a plateau tie; breadth-first progress took a 0.1 slip
    as readily as the 0.8 move, and the verifying solve of such a policy was badly conditioned
    (bound 1.1e-11 against policy iteration's 2.5e-13). The most probable tied row keeps the
    LP's bound within a few times policy iteration's, with the same values."""
    mdp, phi, psi = grid_world(40)
    lp = until(mdp, phi, psi, True, method="lp", exact=False)
    pi = until(mdp, phi, psi, True, method="pi", exact=False)
    assert lp.precision.bound <= 3 * pi.precision.bound
    assert np.abs(lp.values - pi.values).max() <= lp.precision.bound + pi.precision.bound
