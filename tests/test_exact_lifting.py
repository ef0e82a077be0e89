"""The exact chain solver by numeric lifting against Fraction elimination and Storm's exact
engine: random sparse chains, stiff chains, road maps, consensus, rewards."""

from __future__ import annotations

import json
import random
from fractions import Fraction

import numpy as np
import pytest
from check_models import storm_dtmc, storm_mdp, storm_values, to_fraction
from click.testing import CliRunner
from references import QVBS, storm_values_by_valuation

from ridegen.check import exact as exact_solver
from ridegen.check.checker import Options, check_property
from ridegen.check.exact import (
    Budget,
    ChainValues,
    IntegerChain,
    LiftingStalled,
    Progress,
    convergent,
    integer_rows,
    lift,
    solve_chain,
    solve_chain_exact,
)
from ridegen.check.graph import prob0a, prob1e
from ridegen.check.policy import maybe_system
from ridegen.check.reach import until
from ridegen.cli import cli
from ridegen.environment import format_road_map, parse_environment
from ridegen.errors import SourceText
from ridegen.files import read_source
from ridegen.mdp import MDP
from ridegen.pctl import parse_property_text
from ridegen.prism import load_model
from ridegen.regions import build_mdp
from ridegen.synthetic import grid_road_map, synthetic_road_map

F = Fraction


def random_chain(rng: np.random.Generator, n: int, weight: int = 1000) -> MDP:
    """A transient chain over states 0..n-1 (one choice each) with rational probabilities;
    state n is the goal, n + 1 a sink. Every state leads on to the next, so all are transient."""
    choices = []
    for s in range(n):
        successors = {min(s + 1, n)} | {int(t) for t in rng.integers(0, n, size=3)}
        if s == 0 or rng.random() < 0.3:
            successors.add(n + 1)
        weights = {t: int(rng.integers(1, weight)) for t in sorted(successors)}
        total = sum(weights.values())
        choices.append((s, "go", {t: F(w, total) for t, w in weights.items()}))
    choices += [(n, "stay", {n: F(1)}), (n + 1, "stay", {n + 1: F(1)})]
    return MDP.from_choices(n + 2, choices, initial_state=0)


def stiff_chain(n: int, leave: Fraction) -> MDP:
    """A walk that stays put with probability 1 - leave, on to the goal n or back to the sink
    n + 1: expected steps near n / leave, so the floating LU loses about log2(n / leave) bits."""
    choices = []
    for s in range(n):
        back = s - 1 if s else n + 1
        choices.append((s, "go", {s: 1 - leave, s + 1: leave * F(2, 3), back: leave / 3}))
    choices += [(n, "stay", {n: F(1)}), (n + 1, "stay", {n + 1: F(1)})]
    return MDP.from_choices(n + 2, choices, initial_state=0)


def reach_rows(mdp: MDP, goal: int):
    """The integer rows of P=? [ F goal ], the only policy of a one-choice model (rows 0..n-1),
    and the maybe system."""
    phi = np.ones(mdp.n_states, dtype=bool)
    psi = np.zeros(mdp.n_states, dtype=bool)
    psi[goal] = True
    yes, no = prob1e(mdp, phi, psi), prob0a(mdp, phi, psi)
    system = maybe_system(mdp, yes, ~yes & ~no)
    rows = integer_rows(mdp, yes, system)
    return rows, np.arange(system.n_states, dtype=np.int64), system


def storm_chain_values(mdp: MDP, goal: int) -> list[Fraction]:
    """Storm's exact P=? [ F goal ] on a one-choice model, from the model's own numbers."""
    distributions = [mdp.exact_distribution(s) for s in range(mdp.n_states)]
    psi = np.zeros(mdp.n_states, dtype=bool)
    psi[goal] = True
    model = storm_dtmc(distributions, np.ones(mdp.n_states, dtype=bool), psi)
    return [to_fraction(v) for v in storm_values(model, True)]


def eliminated(rows, chosen: np.ndarray) -> list[Fraction]:
    return solve_chain_exact(rows.fractions(), chosen.tolist(), len(chosen))


def lifted(rows, chosen: np.ndarray) -> list[Fraction]:
    chain = IntegerChain(rows, chosen, len(chosen))
    return lift(chain, Budget(None), Progress(False)).fractions()


def test_random_sparse_chains_equal_the_elimination() -> None:
    rng = np.random.default_rng(7)
    for case in range(60):
        n = int(rng.integers(1, 50))
        mdp = random_chain(rng, n, weight=[3, 1000, 10**6][case % 3])
        rows, chosen, _ = reach_rows(mdp, n)
        assert len(chosen), case
        assert lifted(rows, chosen) == eliminated(rows, chosen), case


def test_larger_random_chains_equal_storms_exact_values() -> None:
    """Chains of 60..120 states against Storm's exact engine."""
    rng = np.random.default_rng(8)
    for case in range(4):
        n = int(rng.integers(60, 120))
        mdp = random_chain(rng, n)
        rows, chosen, system = reach_rows(mdp, n)
        expected = storm_chain_values(mdp, n)
        values = lifted(rows, chosen)
        assert [expected[s] for s in system.states] == values, case


@pytest.mark.parametrize("leave", [F(1, 10**6), F(1, 2**40), F(3, 7 * 10**11)])
def test_stiff_chains_are_lifted_exactly(leave: Fraction) -> None:
    """Probabilities 1 - 1e-6 .. 1 - 4e-12 of staying: the LU gives fewer bits per step (cond
    up to 1e14), and the lifting is still exact."""
    mdp = stiff_chain(60, leave)
    rows, chosen, _ = reach_rows(mdp, 60)
    assert lifted(rows, chosen) == eliminated(rows, chosen)


def test_a_chain_beyond_double_precision_falls_back() -> None:
    """Staying with probability 1 - 1e-20 over 40 states: no float solve has a correct bit, the
    lifting says so, and the Fraction elimination answers instead."""
    mdp = stiff_chain(40, F(1, 10**20))
    rows, chosen, _ = reach_rows(mdp, 40)
    with pytest.raises(LiftingStalled):
        lift(IntegerChain(rows, chosen, len(chosen)), Budget(None), Progress(False))
    assert solve_chain(rows, chosen).fractions() == eliminated(rows, chosen)


def test_huge_denominators_take_python_integers() -> None:
    """Probabilities over 3^45 (beyond int64): the residual update runs in Python integers."""
    rng = random.Random(3)
    denominator = 3**45
    choices = []
    n = 30
    for s in range(n):
        a, b = sorted(rng.randrange(1, denominator) for _ in range(2))
        choices.append(
            (
                s,
                "go",
                {
                    s: F(a, denominator),
                    min(s + 1, n): F(b - a, denominator),
                    n + 1: 1 - F(b, denominator),
                },
            )
        )
    choices += [(n, "stay", {n: F(1)}), (n + 1, "stay", {n + 1: F(1)})]
    mdp = MDP.from_choices(n + 2, choices, initial_state=0)
    rows, chosen, system = reach_rows(mdp, n)
    assert rows.data.dtype == object
    chain = IntegerChain(rows, chosen, n)
    assert not chain.small
    values = lifted(rows, chosen)
    assert values == eliminated(rows, chosen)
    assert values == [storm_chain_values(mdp, n)[s] for s in system.states]


def test_numbers_beyond_doubles_go_to_the_elimination() -> None:
    """Probabilities over 3^330 (523 bits): no double holds them, so no lifting."""
    denominator = 3**330
    n = 6
    choices = [
        (s, "go", {s: F(denominator // 3 + s, denominator), s + 1: F(1, 2),
                   n + 1: F(1, 2) - F(denominator // 3 + s, denominator)})
        for s in range(n)
    ]  # fmt: skip
    choices += [(n, "stay", {n: F(1)}), (n + 1, "stay", {n + 1: F(1)})]
    mdp = MDP.from_choices(n + 2, choices, initial_state=0)
    rows, chosen, system = reach_rows(mdp, n)
    with pytest.raises(LiftingStalled, match="beyond doubles"):
        lift(IntegerChain(rows, chosen, n), Budget(None), Progress(False))
    values = solve_chain(rows, chosen).fractions()
    assert values == [storm_chain_values(mdp, n)[s] for s in system.states]


def test_verification_rejects_a_wrong_candidate() -> None:
    rng = np.random.default_rng(11)
    mdp = random_chain(rng, 25)
    rows, chosen, _ = reach_rows(mdp, 25)
    chain = IntegerChain(rows, chosen, 25)
    right = lift(chain, Budget(None), Progress(False))
    assert chain.verify(right)
    numerators = list(right.numerators)
    numerators[7] += 1
    assert not chain.verify(ChainValues(numerators, right.denominator))
    assert not chain.verify(ChainValues(right.numerators, right.denominator + 1))


def test_premature_candidates_are_rejected_and_lifting_goes_on(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """With no confidence margin the first convergents are taken at once, and are wrong: the
    exact verification rejects them and the lifting goes on to the right values."""
    rng = np.random.default_rng(5)
    mdp = random_chain(rng, 60)
    rows, chosen, _ = reach_rows(mdp, 60)
    expected = eliminated(rows, chosen)
    chain = IntegerChain(rows, chosen, 60)
    rejected = []
    verify = IntegerChain.verify

    def counting(self: IntegerChain, values: ChainValues) -> bool:
        ok = verify(self, values)
        rejected.append(not ok)
        return ok

    monkeypatch.setattr(exact_solver, "CONFIDENCE_BITS", 0)
    monkeypatch.setattr(IntegerChain, "verify", counting)
    assert lift(chain, Budget(None), Progress(False)).fractions() == expected
    assert any(rejected) and not rejected[-1]


def test_the_hadamard_bound_decides_without_early_termination(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Were no convergent ever confident, the lifting stops at the Hadamard bound, where the
    best approximations within it are the values."""
    monkeypatch.setattr(exact_solver, "CONFIDENCE_BITS", 10**9)
    rng = np.random.default_rng(9)
    for n in (1, 4, 12):
        mdp = random_chain(rng, n)
        rows, chosen, _ = reach_rows(mdp, n)
        assert lifted(rows, chosen) == eliminated(rows, chosen)


def test_convergents() -> None:
    shift = 200
    for value in (F(14, 25), F(-3, 7), F(0), F(123456789, 987654321), F(5, 1)):
        approximation = round(value * 2**shift)
        assert convergent(approximation, shift, None) == (value.numerator, value.denominator)
        assert convergent(approximation, shift, 10**9) == (value.numerator, value.denominator)
    # 2^-40 bits are not enough to tell a 30-bit denominator with confidence
    value = F(1, 3**19)
    assert convergent(round(value * 2**40), 40, None) is None
    # with a bound, the best approximation below it: 22/7 for pi below 10
    assert convergent(round(F(314159265, 10**8) * 2**64), 64, 10) == (22, 7)


def test_an_improper_policy_is_refused_before_lifting() -> None:
    """Pmax of reaching 2: looping between 0 and 1 is improper (never leaves), "go" is not."""
    mdp = MDP.from_choices(
        4,
        [
            (0, "loop", {1: F(1)}),
            (0, "go", {2: F(1, 2), 3: F(1, 2)}),
            (1, "back", {0: F(1)}),
            (2, "stay", {2: F(1)}),
            (3, "stay", {3: F(1)}),
        ],
        initial_state=0,
    )
    rows, _, system = reach_rows(mdp, 2)
    assert system.states.tolist() == [0, 1]
    with pytest.raises(ValueError, match="does not leave"):
        IntegerChain(rows, np.array([0, 2]), 2).require_proper()  # on the graph, before an LU
    IntegerChain(rows, np.array([1, 2]), 2).require_proper()
    with pytest.raises(ValueError, match="does not leave"):
        solve_chain(rows, np.array([0, 2]))
    assert solve_chain(rows, np.array([1, 2])).fractions() == [F(1, 2), F(1, 2)]


@pytest.mark.parametrize("maximize", [True, False])
def test_an_improvement_round_takes_the_best_choice(maximize: bool) -> None:
    """State 0 reaches the goal 2 at once with 1/4, 1/20 or 9/20 (and may retry through state
    1): from the worst choice, the exact improvement switches straight to the best (one round),
    not to the first better one (the middle)."""
    mdp = MDP.from_choices(
        4,
        [
            (0, "middle", {1: F(1, 2), 2: F(1, 4), 3: F(1, 4)}),
            (0, "low", {1: F(1, 2), 2: F(1, 20), 3: F(9, 20)}),
            (0, "high", {1: F(1, 2), 2: F(9, 20), 3: F(1, 20)}),
            (1, "back", {0: F(1, 2), 3: F(1, 2)}),
            (2, "stay", {2: F(1)}),
            (3, "stay", {3: F(1)}),
        ],
        initial_state=0,
    )
    rows, _, system = reach_rows(mdp, 2)
    worst = 1 if maximize else 2
    solution = exact_solver.improve_exact(rows, system, np.array([worst, 3]), maximize)
    best = 2 if maximize else 1  # x0 = p / (1 - 1/4)
    assert solution.rows.tolist() == [best, 3]
    assert solution.improvements == 1
    assert solution.values[0] == (F(9, 20) if maximize else F(1, 20)) / (1 - F(1, 4))


# ----------------------------------------------------------------------------------------------
# Whole models against Storm


def road_map_mdp(k: int) -> MDP:
    text = format_road_map(synthetic_road_map(grid_road_map(k, k + 1)), "grid")
    return build_mdp(parse_environment(SourceText(text, "grid.yaml")))


@pytest.mark.parametrize("maximize", [True, False])
def test_road_maps_equal_storms_exact_values(maximize: bool) -> None:
    mdp = road_map_mdp(6)  # 336 states, denominators of 1,500 bits
    phi, psi = mdp.labels["is_S"], mdp.labels["is_D"]
    result = until(mdp, phi, psi, maximize, exact=True)
    expected = [to_fraction(v) for v in storm_values(storm_mdp(mdp, phi, psi, True), maximize)]
    assert result.exact_values == expected
    assert max(v.denominator for v in expected).bit_length() > 1000


def test_a_road_map_of_thousands_of_states_is_exact_and_verified() -> None:
    """2,176 states (the size that took 272 s in Fractions): the lifted values agree with the
    floats to their precision and satisfy every equation exactly (verification) and the
    optimality check (a result at all)."""
    mdp = road_map_mdp(16)
    phi, psi = mdp.labels["is_S"], mdp.labels["is_D"]
    result = until(mdp, phi, psi, True, exact=True)
    floats = until(mdp, phi, psi, True, exact=False)
    assert result.exact_values is not None and result.precision.kind == "exact"
    np.testing.assert_allclose(result.values, floats.values, atol=1e-12)
    assert max(v.denominator for v in result.exact_values).bit_length() > 10_000


def test_consensus_against_storm_exact() -> None:
    path = QVBS / "consensus" / "consensus.2.prism"
    model = load_model(read_source(path), {"K": "8"})
    for text in ('Pmin=? [ F "finished"&"all_coins_equal_1" ]', 'R{"steps"}max=? [ F "finished" ]'):
        prop = parse_property_text(text, model)[0]
        result = check_property(prop, Options(exact=True))
        assert result.error is None and result.exact_values is not None
        theirs = storm_values_by_valuation(path, text, exact=True, constants={"K": 8})
        names = [v.name for v in model.mdp.variables]
        like = next(iter(theirs))
        present = {name for name, _ in like}
        for state in range(model.mdp.n_states):
            values = model.mdp.state_values[state].tolist()
            key = tuple(
                sorted((n, int(v)) for n, v in zip(names, values, strict=True) if n in present)
            )
            assert result.exact_values[state] == theirs[key], (text, state)


# ----------------------------------------------------------------------------------------------
# The default's limits, and progress


def test_the_default_is_exact_on_small_road_maps_and_bounded_on_large_ones() -> None:
    small = road_map_mdp(6)  # 336 states
    automatic = until(small, small.labels["is_S"], small.labels["is_D"], True)
    assert automatic.precision.kind == "exact"
    large = road_map_mdp(20)  # 3,360 states: seconds of exact work, beyond the budget
    automatic = until(large, large.labels["is_S"], large.labels["is_D"], True)
    assert automatic.exact_values is None
    assert str(exact_solver.AUTO_EXACT_BUDGET) in automatic.stats["exact_skipped"]
    again = until(large, large.labels["is_S"], large.labels["is_D"], True)
    assert again.stats["exact_skipped"] == automatic.stats["exact_skipped"]


def test_a_long_forced_exact_solve_reports_progress(
    tmp_path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(exact_solver, "PROGRESS_AFTER", 0.0)
    text = format_road_map(synthetic_road_map(grid_road_map(4, 5)), "grid")
    environment = tmp_path / "grid.yaml"
    environment.write_text(text)
    model = tmp_path / "grid.nm"
    runner = CliRunner()
    exported = runner.invoke(cli, ["export", str(environment), "-o", str(model)])
    assert exported.exit_code == 0, exported.stderr
    args = ["check", str(model), "-p", 'Pmax=? [ "is_S" U "is_D" ]', "--json", "-"]
    forced = runner.invoke(cli, [*args, "--exact"])
    assert forced.exit_code == 0, forced.stderr
    assert "ridegen: exact values: a chain of" in forced.stderr
    assert "bits lifted" in forced.stderr
    monkeypatch.setattr(exact_solver, "PROGRESS_AFTER", 10**9)
    quiet = runner.invoke(cli, [*args, "--exact"])
    assert quiet.stderr == ""
    assert _without_times(forced.stdout) == _without_times(quiet.stdout)


def _without_times(text: str) -> dict:
    data = json.loads(text)

    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if "seconds" not in k}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return strip(data)
