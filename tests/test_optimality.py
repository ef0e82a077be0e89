"""The floating bound covers the distance to the optimum, not only the policy's own values.

Each model hides a better choice below policy iteration's tolerance: it gains 2^-44 a step
(the relative tolerance is 1e-12) but stays put for 2^20 steps on average before moving to a
state better by 2^-24. Before the certificate, ridegen reported the worse value with an error
bound near 1e-16 (and so did the LP, which policy iteration polishes).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from ridegen.check.optimality import certify_optimality
from ridegen.check.policy import ChainSolver, maybe_system
from ridegen.check.reach import until
from ridegen.check.rewards import reachability_reward
from ridegen.mdp import MDP

STAY = 1.0 - 2.0**-20
LEAVE = 2.0**-20
BETTER = 2.0**-24


def dawdling_choice(better: float) -> MDP:
    """s0: go (goal or fail, 1/2 each) or wait (stay, else s1); s1: goal with 1/2 + better."""
    return MDP.from_choices(
        4,
        [
            (0, "go", {2: 0.5, 3: 0.5}),
            (0, "wait", {0: STAY, 1: LEAVE}),
            (1, "step", {2: 0.5 + better, 3: 0.5 - better}),
            (2, "done", {2: 1.0}),
            (3, "done", {3: 1.0}),
        ],
        initial_state=0,
        labels={"goal": [2]},
    )


@pytest.mark.parametrize("method", ["pi", "lp"])
@pytest.mark.parametrize("maximize", [True, False])
def test_a_gain_below_the_tolerance_is_taken_and_the_bound_holds(
    method: str, maximize: bool
) -> None:
    mdp = dawdling_choice(BETTER if maximize else -BETTER)
    goal = np.array([False, False, True, False])
    result = until(mdp, np.ones(4, dtype=bool), goal, maximize, method, exact=False)
    exact = Fraction(1, 2) + (Fraction(BETTER) if maximize else -Fraction(BETTER))
    value = result.values[0]
    bound = result.precision.bound
    assert result.precision.kind == "verified"
    assert "of the optimum" in result.precision.statement
    assert abs(Fraction(value) - exact) <= bound <= 1e-9
    assert mdp.actions[mdp.choice_action[result.policy[0]]] == "wait"


@pytest.mark.parametrize("maximize", [True, False])
def test_a_reward_gain_below_the_tolerance_is_taken_and_the_bound_holds(maximize: bool) -> None:
    """Rmin: go costs 1; wait costs nothing until it reaches s1, which costs 1 - 2^-27
    (gain 2^-44 a step); Rmax the mirror image."""
    better = 2.0**-27 if maximize else -(2.0**-27)
    mdp = MDP.from_choices(
        3,
        [
            (0, "go", {2: 1.0}),
            (0, "wait", {0: 1.0 - 2.0**-17, 1: 2.0**-17}),
            (1, "step", {2: 1.0}),
            (2, "done", {2: 1.0}),
        ],
        initial_state=0,
    )
    action_rewards = np.array([1.0, 0.0, 1.0 + better, 0.0])
    target = np.array([False, False, True])
    result = reachability_reward(mdp, np.zeros(3), action_rewards, target, maximize, exact=False)
    exact = 1 + Fraction(better)
    precision = result.precision
    assert precision.kind == "verified" and "of the optimum" in precision.statement
    assert abs(Fraction(result.values[0]) - exact) <= precision.bound <= 1e-9
    assert mdp.actions[mdp.choice_action[result.policy[0]]] == "wait"


def tied_routes() -> tuple[MDP, np.ndarray]:
    """s0 reaches the same coin flip directly (a) or one step later (b): an exact tie."""
    mdp = MDP.from_choices(
        5,
        [
            (0, "a", {1: 1.0}),
            (0, "b", {2: 1.0}),
            (1, "flip", {3: 0.5, 4: 0.5}),
            (2, "on", {1: 1.0}),
            (3, "done", {3: 1.0}),
            (4, "done", {4: 1.0}),
        ],
        initial_state=0,
    )
    return mdp, np.array([False, False, False, True, False])


def test_ties_weigh_the_longest_competing_route() -> None:
    """The certificate's steps are those of the longer tied route (3 steps, not the policy's
    2): the gain's rounding could be collected along either."""
    mdp, goal = tied_routes()
    result = until(mdp, np.ones(5, dtype=bool), goal, True, "pi", exact=False)
    assert result.values[0] == 0.5
    assert result.stats["optimality_steps"] == pytest.approx(3.0, rel=1e-9)
    assert result.precision.kind == "verified"


def test_without_the_solves_it_needs_value_iteration_bounds_the_optimum() -> None:
    """Capped below the one further solve the tie needs, the steps are not found: Pmax falls
    back to value iteration from 1 (three sweeps reach 1/2 here, then rounding); Rmax, which
    has no start above the optimum, covers the policy's values only, and the kind and report
    say so, unless every reward is positive: then the values are steps."""
    from dataclasses import replace

    from ridegen.check.iterate import optimality_precision

    mdp, goal = tied_routes()
    maybe = np.array([True, True, True, False, False])
    system = maybe_system(mdp, goal, maybe)
    rows = np.array([0, 2, 3])  # a, flip, on
    matrix, rhs = system.chain(rows)
    solver = ChainSolver(matrix, prefer_lu=True)
    x, _ = solver.solve(rhs)
    x, error = solver.certify(x, rhs)
    iterated = certify_optimality(system, x, rows, True, error, solver, max_solves=0)
    assert "further solves" in iterated.reason and iterated.sweeps > 0
    assert 0.0 <= iterated.bound < 1e-14  # the rounding of a few sweeps
    precision = optimality_precision("policy iteration", error, iterated)
    assert precision.kind == "verified" and "sweeps of value iteration" in precision.statement
    assert "the expected steps are not bounded" in precision.statement
    found = certify_optimality(system, x, rows, True, error, solver, max_solves=1)
    assert found.bound < 1e-15 and found.steps == pytest.approx(3.0, rel=1e-9)
    # Rmax where a costs 1 and b nothing, then 1 a step: the same tie, and no value iteration
    # to fall back on
    steps = replace(system, to_yes=np.array([1.0, 0.0, 1.0, 1.0]))
    matrix, rhs = steps.chain(rows)
    solver = ChainSolver(matrix, prefer_lu=True)
    x, _ = solver.solve(rhs)
    x, error = solver.certify(x, rhs)
    certificate = certify_optimality(steps, x, rows, True, error, solver, 0, rewards=True)
    assert certificate.bound == np.inf and "further solves" in certificate.reason
    precision = optimality_precision("policy iteration", error, certificate)
    assert precision.kind == "policy" and precision.bound == error
    assert "not bounded" in precision.statement
    # every reward positive (a costs 2, b 1, then 1 a step: the same tie, 3 both ways): the
    # values themselves are expected steps, with no solve
    positive = replace(system, to_yes=np.array([2.0, 1.0, 1.0, 1.0]))
    matrix, rhs = positive.chain(rows)
    solver = ChainSolver(matrix, prefer_lu=True)
    x, _ = solver.solve(rhs)
    x, error = solver.certify(x, rhs)
    assert list(x) == [3.0, 1.0, 2.0]
    certificate = certify_optimality(positive, x, rows, True, error, solver, 0, rewards=True)
    assert 0.0 <= certificate.bound < 1e-14
    assert certificate.steps == pytest.approx(3.0, rel=1e-9)  # the longer tied route's
    precision = optimality_precision("policy iteration", error, certificate)
    assert precision.kind == "verified" and "over at most 3 expected steps" in precision.statement


def test_the_report_claims_only_the_policy_values_without_a_certificate() -> None:
    from ridegen.check.iterate import Precision
    from ridegen.report import precision_claim

    class Result:
        precision = Precision("policy", 2e-16, "...")

    claim = precision_claim(Result())  # type: ignore[arg-type]
    assert claim == "policy's values: error <= 2.0e-16; optimum not bounded"


def test_rmin_through_a_loop_of_zero_reward_is_certified() -> None:
    """Rmin where s0 and s1 pass the robot back and forth for free (an end component of zero
    reward): s0 may go for 1, s1 may wait to reach s2, which costs 1 - 2^-27 (gain 2^-44 a
    step). The certificate collapses the loop and bounds the distance to the optimum."""
    mdp = MDP.from_choices(
        4,
        [
            (0, "go", {3: 1.0}),
            (0, "loop", {1: 1.0}),
            (1, "back", {0: 1.0}),
            (1, "wait", {1: 1.0 - 2.0**-17, 2: 2.0**-17}),
            (2, "step", {3: 1.0}),
            (3, "done", {3: 1.0}),
        ],
        initial_state=0,
    )
    action_rewards = np.array([1.0, 0.0, 0.0, 0.0, 1.0 - 2.0**-27, 0.0])
    target = np.array([False, False, False, True])
    result = reachability_reward(mdp, np.zeros(4), action_rewards, target, False, exact=False)
    precision = result.precision
    assert precision.kind == "verified" and "of the optimum" in precision.statement
    exact = 1 - Fraction(2) ** -27
    for state in (0, 1, 2):
        assert abs(Fraction(result.values[state]) - exact) <= precision.bound <= 1e-9
    assert [mdp.actions[mdp.choice_action[result.policy[s]]] for s in (0, 1)] == ["loop", "wait"]


def test_a_reward_gain_counts_against_its_own_state_value() -> None:
    """A state worth 10^12 (a reward of 1 a step, left with probability 1e-12) beside one
    worth 10 with a choice 10^-5 cheaper: a tolerance relative to the largest value (1.0)
    would hide the cheaper choice, and the doubles' 1e-5 relative error in 1e-12 makes the
    values' error too large for the gain to count as sure."""
    mdp = MDP.from_choices(
        3,
        [
            (0, "go", {2: 1.0}),
            (0, "alt", {2: 1.0}),
            (1, "spin", {1: 1.0 - 1e-12, 2: 1e-12}),
            (2, "done", {2: 1.0}),
        ],
        initial_state=0,
    )
    action_rewards = np.array([10.0, 10.0 - 1e-5, 1.0, 0.0])
    target = np.array([False, False, True])
    result = reachability_reward(mdp, np.zeros(3), action_rewards, target, False, exact=False)
    assert mdp.actions[mdp.choice_action[result.policy[0]]] == "alt"
    assert result.values[0] == 10.0 - 1e-5


def test_pmin_on_a_road_map_is_bounded_by_value_iteration_from_below() -> None:
    """Pmin on road maps: tied choices dawdle for 10^5 steps, so the expected steps cost more
    solves than policy iteration took (from 2,176 states on: before, the result said
    "optimum not bounded"); value iteration from 0 bounds the optimum from below instead (the
    values span 10^-40 to 1: far from the destination they are tiny, near it they converge
    quickly). The bound holds in every state against the exact values (rational policy
    iteration, checked against Storm's in test_exact_lifting)."""
    from ridegen.environment import format_road_map, parse_environment
    from ridegen.errors import SourceText
    from ridegen.regions import build_mdp
    from ridegen.synthetic import grid_road_map, synthetic_road_map

    text = format_road_map(synthetic_road_map(grid_road_map(16, 17)), "grid")
    mdp = build_mdp(parse_environment(SourceText(text, "grid.yaml")))
    phi, psi = mdp.labels["is_S"], mdp.labels["is_D"]
    result = until(mdp, phi, psi, False, "pi", exact=False)
    precision = result.precision
    assert precision.kind == "verified" and "sweeps of value iteration" in precision.statement
    assert precision.bound is not None and precision.bound < 1e-13
    exact = until(mdp, phi, psi, False, exact=True).exact_values
    assert exact is not None
    for state, value in enumerate(exact):
        assert abs(Fraction(result.values[state]) - value) <= precision.bound


def test_a_guess_above_the_values_bounds_pmax_where_value_iteration_from_1_crawls() -> None:
    """s0 waits for s1 (worth 1/2) and leaves with probability 1e-6 a step, or gambles on 0.4:
    from 1, value iteration lowers s0's bound by a millionth a sweep, so a hundred sweeps
    leave it near 1/2 away. A guess a little above the values, proved by its Bellman step
    with every row rounded upwards, bounds the optimum at once (the fallback where the
    expected steps are not found: the fuzz's stiff model gave "error <= 1.0" before)."""
    from ridegen.check.optimality import _iterated_bound

    leave = 1e-6
    mdp = MDP.from_choices(
        4,
        [
            (0, "wait", {0: 1 - leave, 1: leave}),
            (0, "gamble", {2: 0.4, 3: 0.6}),
            (1, "step", {2: 0.5, 3: 0.5}),
            (2, "done", {2: 1.0}),
            (3, "done", {3: 1.0}),
        ],
        initial_state=0,
        labels={"goal": [2]},
    )
    goal = np.array([False, False, True, False])
    system = maybe_system(mdp, goal, np.array([True, True, False, False]))
    matrix, rhs = system.chain(np.array([0, 2]))  # wait, step
    solver = ChainSolver(matrix, prefer_lu=True)
    x, _ = solver.solve(rhs)
    x, _ = solver.certify(x, rhs)
    states = np.arange(2)
    bound, sweeps, guess = _iterated_bound(system, states, x, True, 100)
    assert guess is not None and 0 < sweeps <= 100
    assert abs(Fraction(float(x[0])) - Fraction(1, 2)) <= bound < 1e-7
    # values too low by 1e-3 (not the optimum's): no guess holds, and value iteration from 1
    # gives what it can, a bound above the distance
    bound, sweeps, guess = _iterated_bound(system, states, x - 1e-3, True, 100)
    assert guess is None and bound >= 1e-3
