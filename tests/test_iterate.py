"""Value iteration, interval iteration (with end components collapsed), policy iteration."""

from __future__ import annotations

import time
from dataclasses import replace
from fractions import Fraction as F

import numpy as np
import pytest
import stormpy
from check_models import (
    big_random_mdp,
    chain_mdp,
    fig3,
    fig3_sets,
    gamblers_ruin,
    random_mdp,
    random_sets,
    restricted,
    storm_mdp,
    storm_values,
)
from check_models import to_fraction as fraction
from generators import slip_grid

from ridegen.check import iterate
from ridegen.check.graph import prob0a, prob0e, prob1a, prob1e
from ridegen.check.iterate import (
    CycleGuard,
    interval_iteration,
    policy_iteration,
    value_iteration,
)
from ridegen.check.policy import (
    collapse_end_components,
    end_components,
    maybe_system,
    reaching_yes,
    verify_policy,
)
from ridegen.mdp import MDP


def system_of(mdp, phi, psi, maximize: bool):
    if maximize:
        no, yes = prob0a(mdp, phi, psi), prob1e(mdp, phi, psi)
    else:
        no, yes = prob0e(mdp, phi, psi), prob1a(mdp, phi, psi)
    return maybe_system(mdp, yes, ~yes & ~no), yes


def full_values(mdp, yes, system, solution) -> np.ndarray:
    values = yes.astype(float)
    values[system.states] = solution.values
    return values


def full_policy(mdp, phi, psi, yes, no, system, rows, maximize) -> np.ndarray:
    from ridegen.check.policy import qualitative_policy

    policy = qualitative_policy(mdp, phi, psi, yes, no, maximize)
    policy[system.states] = system.choices[rows]
    return policy


# ----------------------------------------------------------------------------------------------
# end components


def partition(labels: np.ndarray) -> set[frozenset[int]]:
    return {frozenset(np.flatnonzero(labels == c).tolist()) for c in set(labels.tolist()) - {-1}}


def storm_partition(model) -> set[frozenset[int]]:
    decomposition = stormpy.analysis.get_maximal_end_components(model)
    return {frozenset(state for state, _ in mec) for mec in decomposition}


def test_fig3_end_components() -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    system, _ = system_of(mdp, phi, psi, True)
    # in Q? = {q0, q1}: a1 and a4 keep the robot there forever
    assert partition(end_components(system)) == {frozenset({0, 1})}
    quotient = collapse_end_components(system)
    assert quotient.n_components == 1 and quotient.system.n_states == 1
    # the collapsed state keeps the ways out: a2 (with its self-loop 0.1) and a3
    assert sorted(mdp.action_of(int(c)) for c in quotient.system.choices) == ["a2", "a3"]
    np.testing.assert_allclose(quotient.system.matrix.toarray().ravel(), [0.1, 0.0])


def test_end_components_against_storm() -> None:
    """On whole models (every state "maybe"), the decomposition equals Storm's."""
    rng = np.random.default_rng(11)
    for _ in range(60):
        n = int(rng.integers(1, 60))
        mdp = random_mdp(rng, n, max_choices=int(rng.integers(1, 4)))
        everything = np.ones(n, dtype=bool)
        system = maybe_system(mdp, np.zeros(n, dtype=bool), everything)
        ours = partition(end_components(system))
        assert ours == storm_partition(storm_mdp(mdp, everything, everything))
        # the quotient of Q? for Pmax has no end component left (rows staying in Q? stay marked)
        phi, psi = random_sets(rng, n, eventually=False)
        maybe_part, _ = system_of(mdp, phi, psi, True)
        quotient = collapse_end_components(maybe_part)
        assert not np.any(end_components(quotient.system) >= 0)


def test_end_components_of_some_rows_against_storm() -> None:
    """With only some rows allowed (Rmin's certificate collapses the loops of reward 0), the
    components are Storm's on the model that has only those rows, less the states left without
    any (a self-loop there, each its own component for Storm). Chains of states that lose
    their rows one after the other are dropped frontier by frontier, not by one decomposition
    each."""
    rng = np.random.default_rng(12)
    for case in range(80):
        n = int(rng.integers(1, 80))
        if case % 4 == 0:  # a chain whose end has no row: its states lose theirs in turn,
            # up to one that may wait
            waits = rng.random(n) < 0.1
            choices = [(i, "next", {i + 1: 1.0}) for i in range(n)]
            choices += [(i, "wait", {i: 1.0}) for i in np.flatnonzero(waits).tolist()]
            choices = [*sorted(choices, key=lambda c: c[0]), (n, "stop", {n: 1.0})]
            mdp = MDP.from_choices(n + 1, choices, initial_state=0)
            allowed = mdp.choice_state < n
        else:
            mdp = random_mdp(rng, n, max_choices=int(rng.integers(1, 4)))
            allowed = rng.random(mdp.n_choices) < rng.uniform(0.3, 1.0)
        everything = np.ones(mdp.n_states, dtype=bool)
        system = maybe_system(mdp, np.zeros(mdp.n_states, dtype=bool), everything)
        ours = partition(end_components(replace(system, closed=allowed[system.choices])))
        model = restricted(mdp, allowed)
        stuck = ~np.isin(np.arange(mdp.n_states), mdp.choice_state[allowed])
        theirs = storm_partition(storm_mdp(model, everything, everything))
        assert ours == {c for c in theirs if not (len(c) == 1 and stuck[next(iter(c))])}


def test_upper_bound_sticks_without_collapsing() -> None:
    """Why the quotient: iterating the upper bound on Fig. 3 itself never leaves 1."""
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    system, _ = system_of(mdp, phi, psi, True)
    upper = np.ones(system.n_states)
    for _ in range(1000):
        upper = np.minimum(upper, system.best(system.q(upper), True))
    np.testing.assert_array_equal(upper, [1.0, 1.0])
    solution = interval_iteration(system, True, 1e-12)
    assert solution.stats["end_components"] == 1
    assert solution.lower is not None and solution.upper is not None
    assert np.all(solution.lower <= 0.56) and np.all(solution.upper >= 0.56 - 1e-16)
    np.testing.assert_allclose(solution.values, [0.56, 0.56], atol=1e-12)
    assert [mdp.action_of(int(system.choices[r])) for r in solution.rows] == ["a1", "a3"]


# ----------------------------------------------------------------------------------------------
# all three methods on generated models


@pytest.mark.parametrize("maximize", [True, False])
def test_methods_against_storm_exact(maximize: bool) -> None:
    rng = np.random.default_rng(21 if maximize else 22)
    for case in range(40):
        n = int(rng.integers(2, 150))
        mdp = random_mdp(rng, n)
        phi, psi = random_sets(rng, n, eventually=case % 2 == 0)
        system, yes = system_of(mdp, phi, psi, maximize)
        if system.n_states == 0:
            continue
        no = prob0a(mdp, phi, psi) if maximize else prob0e(mdp, phi, psi)
        exact = np.array(
            [float(fraction(v)) for v in storm_values(storm_mdp(mdp, phi, psi, True), maximize)]
        )
        truth = exact[system.states]
        ii = interval_iteration(system, maximize, 1e-10)
        assert ii.converged
        # the interval is sound and the policy's value lies inside it
        assert np.all(ii.lower <= truth + 1e-15) and np.all(truth <= ii.upper + 1e-15)
        assert np.abs(ii.values - truth).max() <= ii.precision.bound + 1e-15
        policy = full_policy(mdp, phi, psi, yes, no, system, ii.rows, maximize)
        values = full_values(mdp, yes, system, ii)
        assert verify_policy(mdp, phi, psi, policy, values) <= ii.precision.bound + 1e-14
        pi = policy_iteration(system, maximize)
        np.testing.assert_allclose(pi.values, truth, rtol=0, atol=1e-12)
        policy = full_policy(mdp, phi, psi, yes, no, system, pi.rows, maximize)
        assert verify_policy(mdp, phi, psi, policy, full_values(mdp, yes, system, pi)) < 1e-12
        vi = value_iteration(system, maximize, 1e-10)
        assert vi.converged
        assert np.all(vi.values <= truth + 1e-15)  # lower bounds
        np.testing.assert_allclose(vi.values, truth, rtol=0, atol=1e-8)


def test_policy_iteration_from_a_poor_start() -> None:
    """Fig. 3 from q1 -> a2 (proper, value 5/9): one improvement to a3."""
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    system, _ = system_of(mdp, phi, psi, True)
    start = np.array([0, 1])  # a1, a2
    solution = policy_iteration(system, True, start)
    assert solution.stats["iterations"] == 2
    assert solution.rows.tolist() == [0, 2]
    np.testing.assert_allclose(solution.values, [0.56, 0.56], atol=1e-15)


def test_policy_iteration_does_not_cycle_on_ties() -> None:
    """Many choices with equal values: only strict improvements switch, so it ends at once."""
    choices = []
    for s in range(10):
        for a in range(4):
            choices.append((s, f"a{a}", {s + 1: 0.5, 11: 0.5}))
    choices += [(10, "stay", {10: 1.0}), (11, "stay", {11: 1.0})]
    mdp = MDP.from_choices(12, choices, initial_state=0)
    phi = np.ones(12, dtype=bool)
    psi = np.zeros(12, dtype=bool)
    psi[10] = True
    system, _ = system_of(mdp, phi, psi, True)
    solution = policy_iteration(system, True)
    assert solution.stats["iterations"] == 1
    np.testing.assert_allclose(solution.values, 0.5 ** (10 - system.states), atol=1e-15)


def test_policy_iteration_sees_a_small_gain_of_a_small_value() -> None:
    """Pmin from s0: "go" gives 1e-3, "wait" 1e-7 (it keeps s0 for 10^9 steps, leaving to the
    target with 1e-16 and to failure with 1e-9 - 1e-16). Started at "go", waiting beats it by
    only 1e-12 a step: an absolute tolerance of 1e-12 stopped there and claimed 0.001 with
    error <= 1.4e-18. Relative to the state's value the gain shows, and the bound holds."""
    wait = {1: F(1, 10**16), 2: F(1, 10**9) - F(1, 10**16), 0: 1 - F(1, 10**9)}
    choices = [
        (0, "go", {3: F(1)}),
        (0, "wait", wait),
        (1, "stay", {1: F(1)}),
        (2, "stay", {2: F(1)}),
        (3, "try", {1: F(1, 1000), 2: F(999, 1000)}),
    ]
    mdp = MDP.from_choices(4, choices, initial_state=0)
    phi = np.ones(4, dtype=bool)
    psi = np.array([False, True, False, False])
    system, yes = system_of(mdp, phi, psi, False)
    start = system.first_row(np.ones(system.n_rows, dtype=bool))  # the first choices
    assert mdp.action_of(int(system.choices[start[0]])) == "go"
    solution = policy_iteration(system, False, start)
    values = full_values(mdp, yes, system, solution)
    assert mdp.action_of(int(system.choices[solution.rows[0]])) == "wait"
    assert solution.precision.kind == "verified"
    exact = [F(1, 10**7), F(1), F(0), F(1, 1000)]
    for state, value in enumerate(exact):
        assert abs(F(values[state]) - value) <= F(solution.precision.bound), state


# ----------------------------------------------------------------------------------------------
# the chain that defeats naive value iteration


def naive_value_iteration(system, threshold: float = 1e-6) -> tuple[np.ndarray, int]:
    """PRISM's default stopping rule: relative change below 1e-6."""
    x = np.zeros(system.n_states)
    for iterations in range(1, 10**6):
        new = system.best(system.q(x), True)
        change = np.abs(new - x) / np.maximum(np.abs(new), 1e-300)
        x = new
        if change.max() < threshold:
            return x, iterations
    raise AssertionError("naive value iteration did not stop")


CHAIN = 100
FORWARD = 0.5


def test_chain_defeats_naive_value_iteration() -> None:
    mdp, phi, psi = chain_mdp(CHAIN, FORWARD)
    truth = gamblers_ruin(CHAIN, FORWARD)
    system, _ = system_of(mdp, phi, psi, True)
    naive, _ = naive_value_iteration(system)
    # stopped 10^5 times further from the answer than the 1e-9 asked of the checker
    assert np.abs(naive - truth[system.states]).max() > 1e-4


@pytest.mark.parametrize("method", ["pi", "ii", "vi"])
def test_chain_is_solved(method: str) -> None:
    mdp, phi, psi = chain_mdp(CHAIN, FORWARD)
    truth = gamblers_ruin(CHAIN, FORWARD)[1:CHAIN]
    system, _ = system_of(mdp, phi, psi, True)
    assert system.states.tolist() == list(range(1, CHAIN))
    if method == "pi":
        solution = policy_iteration(system, True)
    elif method == "ii":
        solution = interval_iteration(system, True, 1e-10)
    else:
        solution = value_iteration(system, True, 1e-10)
    error = np.abs(solution.values - truth).max()
    if method == "vi" and not solution.converged:
        assert "did NOT converge" in solution.precision.statement
    else:
        assert error < 1e-9
    assert all(mdp.action_of(int(c)) == "walk" for c in system.choices[solution.rows])


def test_value_iteration_says_when_it_gives_up() -> None:
    mdp, phi, psi = chain_mdp(CHAIN, FORWARD)
    system, _ = system_of(mdp, phi, psi, True)
    solution = value_iteration(system, True, 1e-10, max_iterations=500)
    assert not solution.converged
    assert solution.precision.kind == "none"
    assert "did NOT converge within 500 iterations" in solution.precision.statement
    truth = gamblers_ruin(CHAIN, FORWARD)[1:CHAIN]
    assert np.all(solution.values <= truth + 1e-15)  # still lower bounds


def test_interval_iteration_reports_an_unfinished_interval() -> None:
    mdp, phi, psi = chain_mdp(CHAIN, FORWARD)
    system, _ = system_of(mdp, phi, psi, True)
    solution = interval_iteration(system, True, 1e-10, max_iterations=300)
    assert not solution.converged
    assert "did NOT reach" in solution.precision.statement
    truth = gamblers_ruin(CHAIN, FORWARD)[1:CHAIN]
    assert np.all(solution.lower <= truth + 1e-15) and np.all(truth <= solution.upper + 1e-15)
    assert solution.precision.bound == pytest.approx((solution.upper - solution.lower).max() / 2)


# ----------------------------------------------------------------------------------------------
# size


@pytest.mark.parametrize("maximize", [True, False])
def test_large_random_models(maximize: bool, capsys) -> None:
    """10^5 states, 3 * 10^5 choices: all methods agree, policies verified; times printed."""
    rng = np.random.default_rng(31)
    n = 100_000
    mdp = big_random_mdp(rng, n)
    phi, psi = random_sets(rng, n, eventually=False)
    system, yes = system_of(mdp, phi, psi, maximize)
    no = prob0a(mdp, phi, psi) if maximize else prob0e(mdp, phi, psi)
    times = {}
    solutions = {}
    for name, run in (
        ("pi", lambda: policy_iteration(system, maximize)),
        ("ii", lambda: interval_iteration(system, maximize, 1e-10)),
        ("vi", lambda: value_iteration(system, maximize, 1e-10)),
    ):
        clock = time.perf_counter()
        solutions[name] = run()
        times[name] = time.perf_counter() - clock
    reference = solutions["pi"].values
    assert np.abs(solutions["ii"].values - reference).max() <= solutions["ii"].precision.bound
    assert np.abs(solutions["vi"].values - reference).max() <= 1e-8
    for name, solution in solutions.items():
        policy = full_policy(mdp, phi, psi, yes, no, system, solution.rows, maximize)
        values = full_values(mdp, yes, system, solution)
        assert verify_policy(mdp, phi, psi, policy, values) <= 1e-8, name
    with capsys.disabled():
        print(
            f"\n[{'Pmax' if maximize else 'Pmin'}, {mdp.summary()}, {system.n_states} maybe] "
            + ", ".join(f"{name} {seconds:.2f} s" for name, seconds in times.items())
        )


def grid_world(side: int) -> tuple[MDP, np.ndarray, np.ndarray]:
    """A robot on a side x side grid: each move succeeds with 0.8, slips sideways with 0.1 and
    stays with 0.1; some cells are unsafe, the goal is the far corner. The retry loops make
    plateaus of states whose choices are exactly tied (the same probability of success)."""
    choices = []
    for x in range(side):
        for y in range(side):
            here = x * side + y
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                if not (0 <= x + dx < side and 0 <= y + dy < side):
                    continue
                slip_x, slip_y = min(max(x + dy, 0), side - 1), min(max(y + dx, 0), side - 1)
                distribution: dict[int, F] = {}
                for cell, p in (
                    ((x + dx) * side + y + dy, F(8, 10)),
                    (slip_x * side + slip_y, F(1, 10)),
                    (here, F(1, 10)),
                ):
                    distribution[cell] = distribution.get(cell, F(0)) + p
                choices.append((here, f"m{dx}{dy}", distribution))
    mdp = MDP.from_choices(side * side, choices, initial_state=0)
    cell = np.arange(side * side)
    x, y = np.divmod(cell, side)
    phi = ~(((7 * x + 3 * y) % 11 == 0) & (x > 0))
    psi = cell == side * side - 1
    return mdp, phi, psi


def test_policy_iteration_crosses_plateaus_of_ties() -> None:
    """Rounding breaks the exact ties of a plateau at random; the look-ahead keeps a tied row
    instead of chasing the rounding-best ones in circles (9 rounds here before, 5 now)."""
    mdp, phi, psi = grid_world(60)
    system, yes = system_of(mdp, phi, psi, True)
    solution = policy_iteration(system, True)
    assert solution.converged and solution.stats["iterations"] <= 6
    truth = storm_values(storm_mdp(mdp, phi, psi, exact=True), True)
    values = full_values(mdp, yes, system, solution)
    error = max(abs(fraction(t) - F(float(v))) for t, v in zip(truth, values, strict=True))
    assert error <= solution.precision.bound
    no = prob0a(mdp, phi, psi)
    policy = full_policy(mdp, phi, psi, yes, no, system, solution.rows, True)
    assert verify_policy(mdp, phi, psi, policy, values) <= solution.precision.bound


def test_interval_iteration_bounds_its_rounding() -> None:
    """0.1 + 0.2 is 0.30000000000000004 in doubles: the interval closes on it at width 0, and
    the claimed error must still cover the true 3/10."""
    choices = [
        (0, "a", {1: F(1, 10), 2: F(2, 10), 3: F(7, 10)}),
        (1, "stay", {1: F(1)}),
        (2, "b", {1: F(1)}),
        (3, "stay", {3: F(1)}),
    ]
    mdp = MDP.from_choices(4, choices, initial_state=0)
    phi = np.ones(4, dtype=bool)
    psi = np.array([False, True, False, False])
    system, _ = system_of(mdp, phi, psi, True)
    solution = interval_iteration(system, True, 1e-10)
    value = float(solution.values[system.states.tolist().index(0)])
    assert abs(F(value) - F(3, 10)) <= solution.precision.bound


def test_a_policy_met_again_leaves_only_sure_gains() -> None:
    """Both policy iterations (probabilities and rewards) hash the policies they solve; the
    first repeat switches them to sure gains for good."""
    cycles = CycleGuard()
    first, second = np.array([0, 2, 5]), np.array([1, 2, 5])
    assert not cycles.visit(first) and not cycles.visit(second)
    assert cycles.visit(first.copy())
    assert cycles.visit(np.array([1, 3, 5]))  # new, but the iteration has already cycled


OBSTACLES = slip_grid(40, 'label "goal" = x=N & y=N;\nlabel "bad" = mod(x*7+y*3, 11)=0 & x>0;\n')


def test_a_look_ahead_that_loses_value_hands_one_round_to_the_classic_switch(
    monkeypatch,
) -> None:
    """A look-ahead policy that loses value somewhere (here made to, by one state taking its
    starting row back) is followed by one classic round, then the look-ahead again: given up
    for good, a grid with obstacles at 490,000 states took 92 rounds instead of 43, the
    classic switch carrying the gains one state further a round. The result is the same."""
    from ridegen.errors import SourceText
    from ridegen.prism import load_model

    mdp = load_model(SourceText(OBSTACLES, "obstacles.nm")).mdp
    phi, psi = ~mdp.labels["bad"], mdp.labels["goal"]
    system, _ = system_of(mdp, phi, psi, True)
    start = iterate.initial_policy(system, True)
    expected = policy_iteration(system, True, start)
    flags: list[bool] = []
    real = iterate._improved

    def improved(*args, **kwargs):
        flags.append(args[7])
        rows = real(*args, **kwargs)
        if len(flags) == 2:  # the second look-ahead: all but one state go back to the start
            for state in np.flatnonzero(rows != start):
                worse = start.copy()
                worse[state] = rows[state]
                if reaching_yes(system, worse).all():
                    return worse
        return rows

    monkeypatch.setattr(iterate, "_improved", improved)
    solution = policy_iteration(system, True, start)
    assert flags[:4] == [True, True, False, True], flags
    np.testing.assert_allclose(solution.values, expected.values, atol=1e-12)


def test_pmax_through_end_components_is_solved_on_their_quotient(tmp_path) -> None:
    """Pmax where the robot may wander among obstacles (end components: every state of one
    reaches every other surely, so they share the value of the best way out) is solved on the
    quotient, and the lifted policy needs one round on the model itself; policy iteration on
    the model alone carried the way out a look-ahead's reach a round (5 rounds here, 20 at
    90,601 states). The values are Storm's exact ones; the policy attains them."""
    from references import storm_values_by_valuation, valuation_key

    from ridegen.check.reach import until
    from ridegen.errors import SourceText
    from ridegen.prism import load_model

    mdp = load_model(SourceText(OBSTACLES, "obstacles.nm")).mdp
    phi, psi = ~mdp.labels["bad"], mdp.labels["goal"]
    result = until(mdp, phi, psi, True, method="pi", exact=False)
    assert result.stats["end_components"] > 0
    assert result.stats["quotient_states"] < result.maybe.sum() / 2
    assert result.stats["iterations"] == 1
    path = tmp_path / "obstacles.nm"
    path.write_text(OBSTACLES)
    theirs = storm_values_by_valuation(path, 'Pmax=? [ !"bad" U "goal" ]', exact=True)
    like = next(iter(theirs))
    names = [v.name for v in mdp.variables]
    storm = [float(theirs[valuation_key(names, row, like)]) for row in mdp.state_values.tolist()]
    np.testing.assert_allclose(result.values, storm, rtol=0, atol=1e-12)
    assert result.precision.bound <= 1e-10
    assert verify_policy(mdp, phi, psi, result.policy, result.values) <= result.precision.bound


def test_pmax_through_end_components_falls_back_where_no_lifted_policy_is_found(
    monkeypatch,
) -> None:
    """Where rounding leaves a state no row that keeps the lifted values (made so here), policy
    iteration runs on the model alone, with the same values."""
    from ridegen.errors import SourceText
    from ridegen.prism import load_model

    mdp = load_model(SourceText(OBSTACLES, "obstacles.nm")).mdp
    system, _ = system_of(mdp, ~mdp.labels["bad"], mdp.labels["goal"], True)
    lifted = iterate.quotient_policy_iteration(system)
    monkeypatch.setattr(iterate, "MONOTONE_SLACK", -1.0)
    alone = iterate.quotient_policy_iteration(system)
    assert "end_components" in lifted.stats and "end_components" not in alone.stats
    assert alone.stats["iterations"] > 1 and alone.precision.kind == "verified"
    np.testing.assert_allclose(alone.values, lifted.values, rtol=0, atol=1e-12)


def test_pmax_lifted_from_the_quotient_takes_the_most_probable_way_out() -> None:
    """The lifted policy leaves each region the most probable way: the breadth-first attractor
    took rows that progress only by a slip of 0.1, at state after state, and its chain's values
    were bounded within 2.0e-10 only at 10,201 states (1.2e-12 now)."""
    from ridegen.check.reach import until
    from ridegen.errors import SourceText
    from ridegen.prism import load_model

    text = OBSTACLES.replace("const int N = 40;", "const int N = 100;")
    mdp = load_model(SourceText(text, "obstacles.nm")).mdp
    phi, psi = ~mdp.labels["bad"], mdp.labels["goal"]
    result = until(mdp, phi, psi, True, method="pi", exact=False)
    assert result.stats["end_components"] > 0 and result.stats["iterations"] == 1
    assert result.precision.bound <= 1e-11
    assert verify_policy(mdp, phi, psi, result.policy, result.values) <= result.precision.bound
