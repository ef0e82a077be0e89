"""Prob0/Prob1 precomputation against PRISM's log on Fig. 3 and Storm's qualitative results."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from check_models import (
    big_random_mdp,
    chain_mdp,
    fig3,
    fig3_sets,
    random_mdp,
    random_sets,
    restricted,
    storm_mdp,
    storm_prob01,
)
from hypothesis import given
from hypothesis import strategies as st

from ridegen.check import graph
from ridegen.check.graph import (
    backward_reachable,
    concatenated_ranges,
    distinct,
    prob0a,
    prob0e,
    prob1a,
    prob1e,
)
from ridegen.mdp import MDP


def prism_sizes(reference, name: str) -> list[tuple[int, int, int]]:
    """The ``yes = .., no = .., maybe = ..`` lines of a PRISM log, in order."""
    text = (reference / "prism-logs" / name).read_text()
    return [
        tuple(int(g) for g in m.groups())
        for m in re.finditer(r"yes = (\d+), no = (\d+), maybe = (\d+)", text)
    ]


def test_fig3_max_sets_match_the_paper_and_prism(reference) -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    no, yes = prob0a(mdp, phi, psi), prob1e(mdp, phi, psi)
    assert np.flatnonzero(no).tolist() == [3]  # Qno = {q3}
    assert np.flatnonzero(yes).tolist() == [2]  # Qyes = {q2}
    maybe = ~yes & ~no
    assert np.flatnonzero(maybe).tolist() == [0, 1]  # Q? = {q0, q1}
    # PRISM's log of Pmax=? [ !"R3" U "R2" ]: the first precomputation printed
    assert prism_sizes(reference, "fig3.default.log")[0] == (
        int(yes.sum()),
        int(no.sum()),
        int(maybe.sum()),
    )


def test_fig3_min_sets_match_prism(reference) -> None:
    mdp = fig3()
    phi, psi = fig3_sets(mdp)
    no, yes = prob0e(mdp, phi, psi), prob1a(mdp, phi, psi)
    # q1 can loop with a4 through q0 forever: Pmin = 0 there, and at q0
    assert np.flatnonzero(no).tolist() == [0, 1, 3]
    assert np.flatnonzero(yes).tolist() == [2]
    # PRISM's second property, Pmin=? [ !"R3" U "R2" ]: yes = 1, no = 3, maybe = 0
    assert prism_sizes(reference, "fig3.default.log")[1] == (1, 3, 0)


@pytest.mark.parametrize("seed", range(6))
def test_against_storm_on_generated_models(seed: int) -> None:
    """50 models per seed, until and F, max and min: the four sets equal Storm's."""
    rng = np.random.default_rng(1000 + seed)
    for case in range(50):
        n = int(rng.integers(1, 80))
        mdp = random_mdp(rng, n, max_choices=int(rng.integers(1, 4)))
        phi, psi = random_sets(rng, n, eventually=case % 3 == 0)
        model = storm_mdp(mdp, phi, psi)
        zero, one = storm_prob01(model, phi, psi, maximize=True)
        np.testing.assert_array_equal(prob0a(mdp, phi, psi), zero)
        np.testing.assert_array_equal(prob1e(mdp, phi, psi), one)
        zero, one = storm_prob01(model, phi, psi, maximize=False)
        np.testing.assert_array_equal(prob0e(mdp, phi, psi), zero)
        np.testing.assert_array_equal(prob1a(mdp, phi, psi), one)


@pytest.mark.parametrize(("small", "wide"), [(0, 1024), (10**9, 10**9), (16, 2)])
def test_layers_in_numpy_and_entry_by_entry_agree_with_storm(
    monkeypatch, small: int, wide: int
) -> None:
    """Prob0E and Prob1E with every frontier in numpy (0), every one entry by entry, or
    switching between the two at almost every layer (16, 2)."""
    monkeypatch.setattr(graph, "SMALL_FRONTIER", small)
    monkeypatch.setattr(graph, "WIDE_FRONTIER", wide)
    rng = np.random.default_rng(2000 + small % 7)
    for case in range(40):
        n = int(rng.integers(1, 300))
        mdp = random_mdp(rng, n, max_choices=int(rng.integers(1, 5)))
        phi, psi = random_sets(rng, n, eventually=case % 3 == 0)
        model = storm_mdp(mdp, phi, psi)
        np.testing.assert_array_equal(
            prob1e(mdp, phi, psi), storm_prob01(model, phi, psi, maximize=True)[1]
        )
        np.testing.assert_array_equal(
            prob0e(mdp, phi, psi), storm_prob01(model, phi, psi, maximize=False)[0]
        )
    mdp, phi, psi = chain_mdp(3000, 0.45)
    stats: dict = {}
    one = prob1e(mdp, phi, psi, stats)
    # one search, the drops propagated to the end of the chain, one search to confirm
    assert stats["prob1e_iterations"] == 2 and stats["prob1e_layers"] == 3000
    np.testing.assert_array_equal(one, storm_prob01(storm_mdp(mdp, phi, psi), phi, psi, True)[1])


@pytest.mark.parametrize("seed", range(4))
def test_max_one_over_allowed_choices_is_that_of_the_restricted_model(seed: int) -> None:
    """Prob1E with ``allowed`` (Rmin's states of reward 0 use it) equals Prob1E of the model
    that has only those choices, whose own Prob1E the tests above compare with Storm's."""
    rng = np.random.default_rng(3000 + seed)
    for case in range(40):
        n = int(rng.integers(1, 120))
        mdp = random_mdp(rng, n, max_choices=int(rng.integers(1, 5)))
        phi, psi = random_sets(rng, n, eventually=case % 2 == 0)
        allowed = rng.random(mdp.n_choices) < rng.uniform(0.2, 1.0)
        expected = prob1e(restricted(mdp, allowed), phi, psi)
        np.testing.assert_array_equal(prob1e(mdp, phi, psi, allowed=allowed), expected)
        np.testing.assert_array_equal(
            prob1e(mdp, phi, psi, allowed=np.ones(mdp.n_choices, dtype=bool)),
            prob1e(mdp, phi, psi),
        )


def test_empty_and_full_sets() -> None:
    mdp = fig3()
    n = mdp.n_states
    none = np.zeros(n, dtype=bool)
    every = np.ones(n, dtype=bool)
    # nothing to reach: probability 0 everywhere, under every scheduler
    assert prob0a(mdp, every, none).all() and prob0e(mdp, every, none).all()
    assert not prob1e(mdp, every, none).any() and not prob1a(mdp, every, none).any()
    # everything is a target: probability 1 everywhere
    assert prob1a(mdp, none, every).all() and prob1e(mdp, none, every).all()
    # phi empty: only the psi states themselves
    psi = mdp.labels["R2"]
    np.testing.assert_array_equal(prob1e(mdp, none, psi), psi)
    np.testing.assert_array_equal(prob0a(mdp, none, psi), ~psi)


def test_max_one_needs_a_choice_that_stays() -> None:
    """Prob1E is a nested fixpoint: reaching psi is not enough when a choice may fall out."""
    # s0: "risky" reaches psi (s1) or the sink (s2); "safe" loops with s3, which reaches s1 surely
    mdp = MDP.from_choices(
        4,
        [
            (0, "risky", {1: 0.5, 2: 0.5}),
            (0, "safe", {3: 1.0}),
            (1, "stay", {1: 1.0}),
            (2, "stay", {2: 1.0}),
            (3, "go", {1: 1.0}),
        ],
        initial_state=0,
    )
    phi = np.array([True, False, False, True])
    psi = np.array([False, True, False, False])
    assert prob1e(mdp, phi, psi).tolist() == [True, True, False, True]
    assert prob1a(mdp, phi, psi).tolist() == [False, True, False, True]
    assert prob0e(mdp, phi, psi).tolist() == [False, False, True, False]


def test_wrong_sets_are_internal_errors() -> None:
    mdp = fig3()
    with pytest.raises(ValueError, match="boolean array"):
        prob0a(mdp, np.ones(4, dtype=int), np.zeros(4, dtype=bool))
    with pytest.raises(ValueError, match="4 states"):
        prob1e(mdp, np.ones(3, dtype=bool), np.zeros(3, dtype=bool))


def test_backward_reachable_respects_choices() -> None:
    mdp = fig3()
    through = np.ones(4, dtype=bool)
    target = np.array([False, False, True, False])
    # without a2 and a3 (choices 1, 2) q1 has no way to q2, and neither has q0
    allowed = np.ones(mdp.n_choices, dtype=bool)
    allowed[[1, 2]] = False
    assert backward_reachable(mdp, through, target, allowed).tolist() == [
        False,
        False,
        True,
        False,
    ]
    assert backward_reachable(mdp, through, target).tolist() == [True, True, True, False]


@given(st.lists(st.tuples(st.integers(0, 30), st.integers(0, 5)), max_size=20))
def test_concatenated_ranges(pairs: list[tuple[int, int]]) -> None:
    starts = np.array([a for a, _ in pairs], dtype=np.int64)
    stops = np.array([a + b for a, b in pairs], dtype=np.int64)
    expected = [i for a, b in pairs for i in range(a, a + b)]
    assert concatenated_ranges(starts, stops).tolist() == expected


@given(st.lists(st.integers(0, 40), max_size=60))
def test_distinct(values: list[int]) -> None:
    result = distinct(np.array(values, dtype=np.int64), np.zeros(41, dtype=np.int64))
    assert sorted(result.tolist()) == sorted(set(values))


def test_large_models_are_linear(capsys) -> None:
    """10^5 states: against Storm, and the times (printed, not asserted)."""
    rng = np.random.default_rng(7)
    n = 100_000
    mdp = big_random_mdp(rng, n)
    phi, psi = random_sets(rng, n, eventually=False)
    times = {}
    results = {}
    for function in (prob0a, prob1e, prob0e, prob1a):
        clock = time.perf_counter()
        results[function.__name__] = function(mdp, phi, psi)
        times[function.__name__] = time.perf_counter() - clock
    model = storm_mdp(mdp, phi, psi)
    zero, one = storm_prob01(model, phi, psi, maximize=True)
    np.testing.assert_array_equal(results["prob0a"], zero)
    np.testing.assert_array_equal(results["prob1e"], one)
    zero, one = storm_prob01(model, phi, psi, maximize=False)
    np.testing.assert_array_equal(results["prob0e"], zero)
    np.testing.assert_array_equal(results["prob1a"], one)
    with capsys.disabled():
        print(
            f"\n[graph, {mdp.summary()}] "
            + ", ".join(f"{name} {seconds:.3f} s" for name, seconds in times.items())
        )
