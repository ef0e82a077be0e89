"""MDP.validate: every structural invariant it checks, each with its message, and the same
verdicts as a check written choice by choice, on random MDPs with random defects."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from fractions import Fraction as F

import numpy as np
import pytest
from check_models import random_mdp

from ridegen import mdp as mdp_module
from ridegen.errors import SourceText
from ridegen.mdp import MDP, ExactProbabilities, Variable
from ridegen.prism import load_model


def base() -> MDP:
    """Three states (x=0..2), four choices, six transitions, exact probabilities."""
    return MDP.from_choices(
        3,
        [
            (0, "a", {1: F(1, 2), 2: F(1, 2)}),
            (0, "b", {0: F(1)}),
            (1, "a", {0: F(1, 3), 2: F(2, 3)}),
            (2, "b", {2: F(1)}),
        ],
        initial_state=0,
        labels={"goal": [2]},
        variables=(Variable("x", 0, 2),),
        state_values=np.array([[0], [1], [2]]),
    )


def exact_of(mdp: MDP, fractions: list[F]) -> None:
    """Replace the probabilities, floats and exact ones alike."""
    mdp.transition_probability = np.array([float(f) for f in fractions])
    mdp.exact = ExactProbabilities.from_fractions(fractions)


def set_(name: str, value: object) -> Callable[[MDP], None]:
    return lambda mdp: setattr(mdp, name, np.asarray(value) if isinstance(value, list) else value)


def at(name: str, index: int, value: object) -> Callable[[MDP], None]:
    def change(mdp: MDP) -> None:
        array = getattr(mdp, name).copy()
        array[index] = value
        setattr(mdp, name, array)

    return change


def exact_at(part: str, index: int, value: int) -> Callable[[MDP], None]:
    def change(mdp: MDP) -> None:
        assert mdp.exact is not None
        num, den = mdp.exact.numerator.copy(), mdp.exact.denominator.copy()
        (num if part == "numerator" else den)[index] = value
        mdp.exact = ExactProbabilities(num, den)

    return change


def floats_only(change: Callable[[MDP], None]) -> Callable[[MDP], None]:
    def both(mdp: MDP) -> None:
        mdp.exact = None
        change(mdp)

    return both


def no_states(mdp: MDP) -> None:
    mdp.choice_start = np.zeros(1, dtype=np.int64)


def swap_targets(mdp: MDP) -> None:
    mdp.transition_target = np.array([2, 1, 0, 0, 2, 2])


def exact_shorter(mdp: MDP) -> None:
    assert mdp.exact is not None
    mdp.exact = ExactProbabilities(mdp.exact.numerator[:-1], mdp.exact.denominator[:-1])


BIG = 1 << 30  # denominators beyond a table of the distinct ones; 1/BIG within 1e-9
PRIME_A, PRIME_B = 2**61 - 1, 2**31 - 1  # their lcm does not fit in int64


DEFECTS: list[tuple[str, Callable[[MDP], None], str]] = [
    ("no state", no_states, "an MDP needs at least one state"),
    ("initial state too large", set_("initial_state", 3), "initial state 3 out of range"),
    ("initial state negative", set_("initial_state", -1), "initial state -1 out of range"),
    ("choices not covered", at("choice_start", -1, 5), "choice_start does not cover the choices"),
    ("choices not from 0", at("choice_start", 0, 1), "choice_start does not cover the choices"),
    ("a state without choice", set_("choice_start", [0, 2, 2, 4]), r"state \(x=1\) has no choice"),
    (
        "choice starts decreasing",
        set_("choice_start", [0, 3, 2, 4]),
        r"state \(x=1\) has no choice",
    ),
    (
        "transitions not covered",
        at("transition_start", -1, 7),
        "transition_start does not cover the transitions",
    ),
    (
        "transition starts of too few choices",
        set_("transition_start", [0, 2, 3, 6]),
        "transition_start does not cover the transitions",
    ),
    (
        "an empty distribution",
        set_("transition_start", [0, 2, 3, 3, 6]),
        "a choice has an empty distribution",
    ),
    (
        "probabilities shorter",
        set_("transition_probability", [0.5, 0.5, 1.0, 1 / 3, 2 / 3]),
        "transition arrays differ in length",
    ),
    ("target negative", at("transition_target", 0, -1), "a transition target is out of range"),
    ("target too large", at("transition_target", 5, 3), "a transition target is out of range"),
    ("action negative", at("choice_action", 0, -1), "a choice action is out of range"),
    ("action too large", at("choice_action", 3, 2), "a choice action is out of range"),
    ("targets unsorted", swap_targets, "targets of a choice must be sorted and distinct"),
    (
        "a target repeated",
        at("transition_target", 1, 1),
        "targets of a choice must be sorted and distinct",
    ),
    (
        "a zero probability",
        at("transition_probability", 0, 0.0),
        r"a transition probability is outside \(0, 1\]",
    ),
    (
        "a negative probability",
        at("transition_probability", 3, -0.5),
        r"a transition probability is outside \(0, 1\]",
    ),
    (
        "a probability above one",
        at("transition_probability", 2, 1.5),
        r"a transition probability is outside \(0, 1\]",
    ),
    (
        "a probability not a number",
        at("transition_probability", 4, math.nan),
        r"a transition probability is outside \(0, 1\]",
    ),
    (
        "floats not summing to one",
        floats_only(at("transition_probability", 0, 0.4)),
        r"^choice 0 sums to 0\.9, not 1$",
    ),
    (
        "the worst sum named",
        floats_only(
            lambda mdp: setattr(
                mdp, "transition_probability", np.array([0.5, 0.4, 1.0, 0.25, 0.5, 1.0])
            )
        ),
        r"^choice 2 sums to 0\.75, not 1$",
    ),
    ("exact shorter", exact_shorter, "exact probabilities differ in length from the floats"),
    ("exact numerator zero", exact_at("numerator", 0, 0), "an exact probability is not positive"),
    (
        "exact denominator negative",
        exact_at("denominator", 4, -3),
        "an exact probability is not positive",
    ),
    (
        "exact sum off",
        exact_at("denominator", 0, 3),
        r"^choice 0 sums to 5/6, not exactly 1$",
    ),
    (
        "exact sum off, large denominators",
        lambda mdp: exact_of(
            mdp, [F(1, BIG), F(BIG - 2, BIG), F(1), F(1, 3 * BIG), F(3 * BIG - 1, 3 * BIG), F(1)]
        ),
        rf"^choice 0 sums to {BIG - 1}/{BIG}, not exactly 1$",
    ),
    (
        "exact sum off, the lcm beyond int64",
        lambda mdp: exact_of(
            mdp, [F(1, 2), F(1, 2), F(1), F(1, PRIME_A), F(PRIME_B - 2, PRIME_B), F(1)]
        ),
        rf"^choice 2 sums to {PRIME_B * 1 + PRIME_A * (PRIME_B - 2)}/{PRIME_A * PRIME_B}, "
        "not exactly 1$",
    ),
    (
        "exact sum off, beyond int64",
        lambda mdp: exact_of(
            mdp,
            [F(1, 10**20), F(10**20 - 1, 10**20), F(1), F(1, 3), F(2, 3) + F(1, 10**20), F(1)],
        ),
        rf"^choice 2 sums to {10**20 + 1}/{10**20}, not exactly 1$",
    ),
    (
        "a label of integers",
        lambda mdp: mdp.labels.__setitem__("goal", np.array([0, 0, 1])),
        "label 'goal' is not a boolean array over the states",
    ),
    (
        "a label too short",
        lambda mdp: mdp.labels.__setitem__("goal", np.array([False, True])),
        "label 'goal' is not a boolean array over the states",
    ),
    (
        "state names too few",
        set_("state_names", ["q0", "q1"]),
        "state_names has the wrong length",
    ),
    (
        "state values of another shape",
        set_("state_values", np.zeros((3, 2), dtype=np.int64)),
        "state_values has the wrong shape",
    ),
]


def test_the_base_mdp_is_valid() -> None:
    base().validate()


@pytest.mark.parametrize(
    ("change", "message"), [d[1:] for d in DEFECTS], ids=[d[0] for d in DEFECTS]
)
def test_each_defect_is_refused_with_its_message(
    change: Callable[[MDP], None], message: str
) -> None:
    mdp = base()
    change(mdp)
    with pytest.raises(ValueError, match=message):
        mdp.validate()


@pytest.mark.parametrize(
    "fractions",
    [
        [F(1, BIG), F(BIG - 1, BIG), F(1), F(1, 3 * BIG), F(3 * BIG - 1, 3 * BIG), F(1)],
        [F(1, 2), F(1, 2), F(1), F(1, PRIME_A), F(PRIME_A - 1, PRIME_A), F(1)],
        [F(1, 2), F(1, 2), F(1), F(1, PRIME_A * PRIME_B), 1 - F(1, PRIME_A * PRIME_B), F(1)],
        [F(1, 10**20), F(10**20 - 1, 10**20), F(1), F(1, 3), F(2, 3), F(1)],
    ],
    ids=["large denominators", "lcm beyond int64", "sum beyond int64", "beyond int64"],
)
def test_exact_sums_of_one_are_valid_however_large(fractions: list[F]) -> None:
    mdp = base()
    exact_of(mdp, fractions)
    mdp.validate()


def test_floats_within_the_tolerance_are_valid() -> None:
    mdp = base()
    mdp.exact = None
    mdp.transition_probability = mdp.transition_probability.copy()
    mdp.transition_probability[3] += 5e-10
    mdp.validate()


def test_validate_leaves_no_derived_arrays_behind() -> None:
    mdp = base()
    mdp.validate()
    assert "transition_choice" not in mdp.__dict__


# choice by choice, as the invariants are stated ---------------------------------------------


def problem_by_choice(mdp: MDP) -> bool:
    """Whether the arrays break an invariant, checked one state and one choice at a time."""
    n, m = mdp.n_states, mdp.n_choices
    cs, ts = mdp.choice_start.tolist(), mdp.transition_start.tolist()
    if len(cs) - 1 != n or cs[0] != 0 or cs[-1] != m or len(ts) != m + 1 or ts[0] != 0:
        return True
    if ts[-1] != mdp.n_transitions or len(mdp.transition_probability) != mdp.n_transitions:
        return True
    if any(cs[s + 1] <= cs[s] for s in range(n)):
        return True
    for c in range(m):
        if not 0 <= mdp.choice_action[c] < len(mdp.actions):
            return True
        lo, hi = ts[c], ts[c + 1]
        targets = mdp.transition_target[lo:hi].tolist()
        probabilities = mdp.transition_probability[lo:hi].tolist()
        if not targets or targets != sorted(set(targets)):
            return True
        if any(not 0 <= t < n for t in targets) or any(not 0 < p <= 1 for p in probabilities):
            return True
        if abs(sum(probabilities) - 1) > 1e-9:
            return True
        if mdp.exact is not None:
            exact = [mdp.exact.fraction(k) for k in range(lo, hi)]
            if any(f <= 0 for f in exact) or sum(exact) != 1:
                return True
    return False


def random_defect(mdp: MDP, rng: np.random.Generator) -> None:
    """One random change to one array entry (which may or may not break an invariant)."""
    kind = rng.integers(6)
    k = int(rng.integers(mdp.n_transitions))
    if kind == 0:
        mdp.transition_target = mdp.transition_target.copy()
        mdp.transition_target[k] += rng.choice([-2, -1, 1, 2])
    elif kind == 1:
        mdp.transition_start = mdp.transition_start.copy()
        c = int(rng.integers(1, mdp.n_choices))
        mdp.transition_start[c] += rng.choice([-1, 1])
    elif kind == 2:
        mdp.choice_start = mdp.choice_start.copy()
        s = int(rng.integers(1, mdp.n_states))
        mdp.choice_start[s] += rng.choice([-1, 1])
    elif kind == 3:
        mdp.choice_action = mdp.choice_action.copy()
        mdp.choice_action[int(rng.integers(mdp.n_choices))] = rng.choice([-1, len(mdp.actions)])
    elif kind == 4:
        assert mdp.exact is not None
        num = mdp.exact.numerator.copy()
        num[k] += rng.choice([-1, 1])
        mdp.exact = ExactProbabilities(num, mdp.exact.denominator)
    else:
        mdp.transition_probability = mdp.transition_probability.copy()
        mdp.transition_probability[k] *= rng.choice([0.0, 0.5, 1 + 1e-6, 1 + 1e-12])


@pytest.mark.parametrize("table", [True, False], ids=["common multiple", "lcm per choice"])
@pytest.mark.parametrize("seed", range(6))
def test_verdicts_agree_with_a_check_choice_by_choice(
    seed: int, table: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not table:
        monkeypatch.setattr(mdp_module, "_DENOMINATOR_TABLE", 0)
    rng = np.random.default_rng(seed)
    outcomes = {True: 0, False: 0}
    for _ in range(40):
        mdp = random_mdp(rng, int(rng.integers(2, 30)))
        mdp.validate()
        random_defect(mdp, rng)
        expected = problem_by_choice(mdp)
        try:
            mdp.validate()
        except ValueError:
            refused = True
        else:
            refused = False
        assert refused == expected
        outcomes[refused] += 1
    assert outcomes[True] and outcomes[False]


# the int64 sums, and where they give way to Fractions ---------------------------------------

PRIMES = [1048573, 1048571, 1048559, 1048549]  # below 2^20; their lcm is far beyond int64


def two_way(denominators: list[int], numerators: list[int] | None = None) -> MDP:
    """One state, one choice per denominator d: 1/d to state 0, the rest to state 1."""
    choices = [(0, "a", {0: F(1, d), 1: 1 - F(1, d)}) for d in denominators]
    mdp = MDP.from_choices(2, [*choices, (1, "b", {1: F(1)})], initial_state=0)
    if numerators is not None:
        assert mdp.exact is not None
        mdp.exact = ExactProbabilities(np.array(numerators), mdp.exact.denominator)
    return mdp


def test_many_small_denominators_beyond_one_common_multiple() -> None:
    two_way(PRIMES).validate()
    mdp = two_way(PRIMES)
    assert mdp.exact is not None
    mdp.exact.numerator[4] += 1  # choice 2: 2/p + (p-1)/p
    with pytest.raises(ValueError, match=rf"^choice 2 sums to {PRIMES[2] + 1}/{PRIMES[2]},"):
        mdp.validate()


@pytest.mark.parametrize("denominator", [3, 2**61 - 1], ids=["small", "large"])
def test_sums_wrapping_around_int64_are_not_mistaken_for_one(denominator: int) -> None:
    """Numerators summing to 2^64 + d over d: 1 after int64 wraps around, about 9 exactly."""
    third = (2**64 + denominator) // 3
    numerators = [third, third, 2**64 + denominator - 2 * third]
    mdp = MDP.from_choices(
        3,
        [(0, "a", {0: F(1, 4), 1: F(1, 4), 2: F(1, 2)}), (1, "a", {1: F(1)}), (2, "a", {2: F(1)})],
        0,
    )
    mdp.exact = ExactProbabilities(
        np.array([*numerators, 1, 1], dtype=np.int64),
        np.array([denominator] * 3 + [1, 1], dtype=np.int64),
    )
    with pytest.raises(ValueError, match=r"^choice 0 sums to .*, not exactly 1$"):
        mdp.validate()


@pytest.mark.parametrize("table", [True, False], ids=["common multiple", "lcm per choice"])
def test_ordinary_models_are_decided_in_int64(table: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    if not table:
        monkeypatch.setattr(mdp_module, "_DENOMINATOR_TABLE", 0)
    rng = np.random.default_rng(7)
    for _ in range(10):
        mdp = random_mdp(rng, 40)
        assert mdp.exact is not None
        undecided = mdp_module._undecided_exact_sums(
            mdp.exact.numerator,
            mdp.exact.denominator,
            mdp.transition_start,
            np.zeros(mdp.n_choices, dtype=bool),
        )
        assert not undecided.any()


def test_one_common_multiple_where_it_fits() -> None:
    found = mdp_module._common_multiple(np.array([PRIMES[0], PRIMES[1], PRIMES[0]]), 2)
    assert found is not None
    common, scale = found
    assert common == PRIMES[0] * PRIMES[1]
    assert scale[PRIMES[0]] == PRIMES[1] and scale[PRIMES[1]] == PRIMES[0]
    assert mdp_module._common_multiple(np.array(PRIMES), 1) is None
    assert mdp_module._common_multiple(np.array([2, 3]), 2**62) is None
    assert mdp_module._common_multiple(np.array([2**21]), 1) is None


def test_state_names_of_are_each_states_name() -> None:
    """Names at once, of all states or of some, as one state at a time gives them: region
    names, valuations of integer (negative too) and Boolean variables, numbers."""
    text = """mdp
module m
  x : [-2..2] init -2;
  b : bool init false;
  [] x<2 -> 0.5:(x'=x+1) + 0.5:(b'=!b);
  [] x=2 -> true;
endmodule
"""
    mdp = load_model(SourceText(text, "names.nm")).mdp
    names = mdp.state_names_of()
    assert names == [mdp.state_name(s) for s in range(mdp.n_states)]
    assert "(x=-2,b=false)" in names and "(x=2,b=true)" in names
    named = replace(mdp, state_names=[f"r{s}" for s in range(mdp.n_states)])
    assert named.state_names_of() == [f"r{s}" for s in range(mdp.n_states)]
    bare = replace(mdp, state_values=None, variables=())
    assert bare.state_names_of() == [str(s) for s in range(mdp.n_states)]
    some = np.array([7, 0, 3])
    for each in (mdp, named, bare):
        assert each.state_names_of(some) == [each.state_name(s) for s in some.tolist()]
        assert each.state_names_of(some[:0]) == []
