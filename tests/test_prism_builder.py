"""The builder against Storm: same states, choices, transitions, labels and rewards."""

from __future__ import annotations

import json
import random
import re
from collections import Counter
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import stormpy
from generators import random_line_model, random_prism_model
from references import storm_values_by_valuation, valuation_key

from ridegen.check.checker import Options, check_property
from ridegen.errors import RidegenError, SourceText
from ridegen.files import read_source
from ridegen.pctl import parse_property_text
from ridegen.prism import ConstantOrigin, Model, explore, load_model
from ridegen.prism.encoding import merge_exact

QVBS = [
    ("consensus/consensus.2.prism", {"K": "2"}),
    ("consensus/consensus.2.prism", {"K": "4"}),
    ("csma/csma.2-2.prism", {}),
    ("pacman/pacman.nm", {"MAXSTEPS": "5"}),
    ("philosophers-mdp/philosophers-mdp.3.prism", {}),
    ("wlan/wlan.0.prism", {"COL": "0"}),
    ("firewire_abst/firewire_abst.prism", {"delay": "3"}),
    ("firewire_abst/firewire_abst.prism", {"delay": "36"}),
]


# Storm's view and ours, keyed by state valuations -------------------------------------------------

Valuation = tuple[tuple[str, object], ...]


def storm_build(path: Path, constants: dict[str, str]):
    program = stormpy.parse_prism_program(str(path))
    if constants:
        program, _ = stormpy.instantiate_constants(
            program, {k: int(v) for k, v in constants.items()}
        )
    return stormpy.build_model(program, options=stormpy.BuilderOptions(build_full=True))


def storm_valuations(storm) -> list[Valuation]:
    values = storm.state_valuations
    return [
        tuple(sorted(json.loads(str(values.to_json(s))).items())) for s in range(storm.nr_states)
    ]


def our_valuations(model: Model, only: set[str] | None = None) -> list[Valuation]:
    """Our states' valuations; only: the variables to keep (Storm drops constant ones)."""
    mdp = model.mdp
    names = [v.name for v in mdp.variables]
    result = []
    for row in mdp.state_values:
        pairs = (
            (n, bool(x) if v.is_bool else int(x))
            for n, x, v in zip(names, row, mdp.variables, strict=True)
        )
        result.append(tuple(sorted(p for p in pairs if only is None or p[0] in only)))
    return result


def storm_choices(storm) -> dict[Valuation, Counter]:
    vals = storm_valuations(storm)
    matrix, labels = storm.transition_matrix, storm.choice_labeling
    result: dict[Valuation, Counter] = {}
    for s in range(storm.nr_states):
        choices: Counter = Counter()
        for c in range(matrix.get_row_group_start(s), matrix.get_row_group_end(s)):
            names = labels.get_labels_of_choice(c)
            action = next(iter(names)) if names else ""
            choices[
                (action, frozenset((vals[e.column], round(e.value, 12)) for e in matrix.get_row(c)))
            ] += 1
        result[vals[s]] = choices
    return result


def our_choices(model: Model, only: set[str] | None = None) -> dict[Valuation, Counter]:
    mdp, vals = model.mdp, our_valuations(model, only)
    result: dict[Valuation, Counter] = {}
    for s in range(mdp.n_states):
        choices: Counter = Counter()
        for c in mdp.choices_of(s):
            dist = frozenset((vals[t], round(p, 12)) for t, p in mdp.distribution(c).items())
            choices[(mdp.action_of(c), dist)] += 1
        result[vals[s]] = choices
    return result


def assert_same_as_storm(model: Model, storm) -> None:
    mdp = model.mdp
    assert (mdp.n_states, mdp.n_choices, mdp.n_transitions) == (
        storm.nr_states,
        storm.nr_choices,
        storm.nr_transitions,
    )
    storm_vals = storm_valuations(storm)
    kept = {name for name, _ in storm_vals[0]}
    ours, theirs = our_choices(model, kept), storm_choices(storm)
    assert set(ours) == set(theirs)
    differing = [s for s in ours if ours[s] != theirs[s]]
    assert not differing, f"{len(differing)} states differ, e.g. {differing[0]}"
    ours_vals = our_valuations(model, kept)
    initial = storm_vals[storm.initial_states[0]]
    assert ours_vals[mdp.initial_state] == initial


# the reference models -----------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "constants"), [*QVBS, ("../prism-logs/fig3.nm", {})])
def test_reference_models_match_storm(reference, name: str, constants: dict[str, str]) -> None:
    path = reference / "qvbs" / name
    model = load_model(read_source(path), constants)
    storm = storm_build(path, constants)
    assert_same_as_storm(model, storm)
    # labels, as Storm evaluates them
    vals = our_valuations(model)
    storm_vals = storm_valuations(storm)
    for label, states in model.mdp.labels.items():
        theirs = {storm_vals[s] for s in storm.labeling.get_states(label)}
        assert {vals[s] for s in np.flatnonzero(states)} == theirs, label
    theirs_dead = {storm_vals[s] for s in storm.labeling.get_states("deadlock")}
    assert {vals[s] for s in model.mdp.deadlocks} == theirs_dead


STORM_COUNTED = [q for q in QVBS if not q[0].startswith("philosophers")]  # its count is mcsta's


@pytest.mark.parametrize(("name", "constants"), STORM_COUNTED)
def test_reference_state_counts(reference, name: str, constants: dict[str, str]) -> None:
    index = json.loads((reference / "qvbs" / name).parent.joinpath("index.json").read_text())
    model = load_model(read_source(reference / "qvbs" / name), constants)
    for file in index["files"]:
        if Path(name).name in file["original-file"]:
            for instance in file["open-parameter-values"]:
                given = {v["name"]: str(v["value"]) for v in instance.get("values", [])}
                if given == constants:
                    count = instance["states"][0]
                    assert count["note"] == "Storm"
                    assert model.mdp.n_states == count["number"]
                    return
    pytest.fail("instance not in index.json")


@pytest.mark.parametrize(
    ("name", "constants"),
    [
        q
        for q in QVBS
        if "consensus" in q[0] or "csma" in q[0] or "wlan" in q[0] or "firewire" in q[0]
    ],
)
def test_rewards_match_storm(reference, name: str, constants: dict[str, str]) -> None:
    path = reference / "qvbs" / name
    model = load_model(read_source(path), constants)
    storm = storm_build(path, constants)
    vals, storm_vals = our_valuations(model), storm_valuations(storm)
    where = {v: i for i, v in enumerate(vals)}
    mdp = model.mdp
    assert set(model.rewards) == set(storm.reward_models)
    for name_, (state, choice) in model.rewards.items():
        reward = storm.reward_models[name_]
        theirs_state = np.zeros(mdp.n_states)
        if reward.has_state_rewards:
            for s, r in enumerate(reward.state_rewards):
                theirs_state[where[storm_vals[s]]] = r
        np.testing.assert_allclose(state, theirs_state)
        # action rewards: per state, the multiset of (action, reward) pairs
        matrix, labels = storm.transition_matrix, storm.choice_labeling
        for s in range(storm.nr_states):
            ours_state = where[storm_vals[s]]
            theirs = Counter()
            for c in range(matrix.get_row_group_start(s), matrix.get_row_group_end(s)):
                names = labels.get_labels_of_choice(c)
                amount = reward.state_action_rewards[c] if reward.has_state_action_rewards else 0.0
                theirs[(next(iter(names)) if names else "", round(amount, 9))] += 1
            ours = Counter(
                (mdp.action_of(c), round(float(choice[c]), 9)) for c in mdp.choices_of(ours_state)
            )
            assert ours == theirs, (name_, storm_vals[s])


def test_states_are_numbered_as_prism_does(reference) -> None:
    model = load_model(
        read_source(reference / "qvbs" / "consensus" / "consensus.2.prism"), {"K": "2"}
    )
    values = model.mdp.state_values
    assert [v.name for v in model.mdp.variables] == ["counter", "pc1", "coin1", "pc2", "coin2"]
    as_tuples = [tuple(row) for row in values]
    assert as_tuples == sorted(as_tuples)  # lexicographic, globals first
    assert as_tuples[model.mdp.initial_state] == (6, 0, 0, 0, 0)
    # fig3.strat.txt numbers state (0) as q=0 and (1) as q=1
    fig3 = load_model(read_source(reference / "prism-logs" / "fig3.nm"))
    assert [int(row[0]) for row in fig3.mdp.state_values] == [0, 1, 2, 3]
    assert fig3.mdp.state_tuple(1) == "(1)"


def test_exact_probabilities(reference) -> None:
    fig3 = load_model(read_source(reference / "prism-logs" / "fig3.nm"))
    mdp = fig3.mdp
    assert mdp.exact is not None
    state1 = next(c for c in mdp.choices_of(1) if mdp.action_of(c) == "a3")
    assert mdp.exact_distribution(state1) == {2: Fraction(14, 25), 3: Fraction(11, 25)}
    pacman = load_model(read_source(reference / "qvbs" / "pacman" / "pacman.nm"), {"MAXSTEPS": "5"})
    assert pacman.mdp.exact is not None
    inexact = load_model(
        SourceText(
            "mdp\nmodule m x : [0..1]; [] x=0 -> log(2,4):(x'=1) + 0.5:(x'=0); endmodule", "t.nm"
        )
    )
    assert inexact.mdp.exact is None
    assert inexact.mdp.distribution(0) == {0: 0.5, 1: 0.5}


# random multi-module models -----------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(40))
def test_random_models_match_storm(seed: int, tmp_path: Path) -> None:
    text = random_prism_model(random.Random(seed))
    path = tmp_path / f"random{seed}.nm"
    path.write_text(text)
    model = load_model(read_source(path))
    assert_same_as_storm(model, storm_build(path, {}))


def test_renamed_modules_with_renamed_actions_and_state_dependent_probabilities(
    tmp_path: Path,
) -> None:
    text = """mdp
const int N = 4;
formula near = x >= N-1;
module first
  x : [0..N] init 0;
  [step] x<N -> x/N:(x'=x+1) + 1-x/N:(x'=max(x-1, 0));
  [go] near -> (x'=0);
  [] x=N -> 0.5:(x'=0) + 0.5:(x'=N);
endmodule
module second = first [x=y, step=walk] endmodule
module third
  z : [0..2] init 1;
  [go] true -> 1/3:(z'=0) + 2/3:(z'=2);
  [walk] z>0 -> (z'=z-1);
  [walk] z<2 -> (z'=z+1);
endmodule
"""
    path = tmp_path / "renamed.nm"
    path.write_text(text)
    model = load_model(read_source(path))
    assert_same_as_storm(model, storm_build(path, {}))
    assert model.mdp.exact is not None  # x/N is exact in PRISM's exact engine


def test_two_actions_may_be_renamed_to_one(tmp_path: Path) -> None:
    """Unlike two variables (tests/bad/model/rename_two_to_one.nm): both then synchronise as c."""
    text = """mdp
module m1
  x : [0..1];
  [a] x=0 -> (x'=1);
  [b] x=1 -> (x'=0);
endmodule
module m2 = m1 [x=z, a=c, b=c] endmodule
"""
    path = tmp_path / "actions.nm"
    path.write_text(text)
    model = load_model(read_source(path))
    assert_same_as_storm(model, storm_build(path, {}))
    assert model.mdp.actions == ("a", "b", "c")


def test_multiword_state_packing(tmp_path: Path) -> None:
    # 5 variables of 10^5 values each: 10^25 valuations, more than one int64 word holds.
    text = "mdp\nmodule m\n" + "".join(f"  x{i} : [0..99999] init {i};\n" for i in range(5))
    text += "  [] x0<5 -> 0.5:(x0'=x0+1) + 0.5:(x4'=min(x4+99000, 99999));\n"
    text += "  [] x0>=5 -> (x3'=99999);\nendmodule\n"
    path = tmp_path / "wide.nm"
    path.write_text(text)
    model = load_model(read_source(path))
    assert_same_as_storm(model, storm_build(path, {}))
    assert model.mdp.n_states == 21 and model.mdp.state_values[0].tolist() == [0, 1, 2, 3, 4]


# synchronised products: exact where the model is, sums of one either way -----------------------

SYNCHRONISED = {
    # 0.2 and 0.8 in two modules: 0.04 + 0.16 + 0.16 + 0.64 is above 1 in doubles
    "renamed copy": """mdp
module M1
 x : [0..1] init 0;
 [a] true -> 0.2:(x'=1) + 0.8:true;
endmodule
module M2 = M1 [x=y] endmodule
label "goal" = x=1 & y=1;
""",
    "three modules, repeated targets": """mdp
module M1
 x : [0..1] init 0;
 [a] true -> 0.1:(x'=1) + 0.2:(x'=1) + 0.7:true;
endmodule
module M2 = M1 [x=y] endmodule
module M3
 z : [0..1] init 0;
 [a] true -> 1/3:(z'=1) + 2/3:true;
endmodule
label "goal" = x=1 & y=1 & z=1;
""",
    "double constant and state-dependent": """mdp
const double p = 0.2;
module M1
 x : [0..2] init 0;
 [a] x<2 -> p:(x'=x+1) + 1-p:true;
 [a] x=2 -> x/10:(x'=0) + 0.1:(x'=0) + 1-x/10-0.1:true;
endmodule
module M2 = M1 [x=y] endmodule
module M3 = M1 [x=z] endmodule
label "goal" = x=2 & y=2 & z=2;
""",
    "floating point": """mdp
module M1
 x : [0..1] init 0;
 [a] true -> 0.4*log(2,4):(x'=1) + 0.8:true;
endmodule
module M2 = M1 [x=y] endmodule
module M3 = M1 [x=z] endmodule
label "goal" = x=1 & y=1 & z=1;
""",
}


@pytest.mark.parametrize("name", SYNCHRONISED)
def test_synchronised_products_sum_to_one(name: str, tmp_path: Path) -> None:
    path = tmp_path / "synchronised.nm"
    path.write_text(SYNCHRONISED[name])
    model = load_model(read_source(path))
    mdp = model.mdp
    assert_same_as_storm(model, storm_build(path, {}))
    assert (mdp.exact is None) == (name == "floating point")
    p = mdp.transition_probability
    assert np.all((p > 0) & (p <= 1))
    if mdp.exact is not None:
        # each float is its exact value rounded once
        assert p.tolist() == [
            float(Fraction(int(a), int(b)))
            for a, b in zip(mdp.exact.numerator, mdp.exact.denominator, strict=True)
        ]
    else:
        assert np.all(np.abs(np.add.reduceat(p, mdp.transition_start[:-1]) - 1) <= 1e-15)
    for text in ['Pmax=? [ F<=2 "goal" ]', 'Pmin=? [ F "goal" ]']:
        prop = parse_property_text(text, model)[0]
        result = check_property(prop, Options())
        assert result.error is None and result.values is not None
        theirs = storm_values_by_valuation(path, text, exact=mdp.exact is not None)
        names = [v.name for v in mdp.variables]
        like = next(iter(theirs))
        for state in range(mdp.n_states):
            key = valuation_key(names, mdp.state_values[state].tolist(), like)
            assert abs(result.values[state] - float(theirs[key])) <= 1e-12, (text, state)
            if result.exact_values is not None:
                assert result.exact_values[state] == theirs[key], (text, state)


def test_a_synchronised_distribution_that_is_wrong_is_still_refused() -> None:
    text = SYNCHRONISED["renamed copy"].replace("0.8:true", "0.9:true")
    with pytest.raises(RidegenError) as info:
        load_model(SourceText(text, "t.nm"))
    error = info.value
    assert (error.file, error.line, error.column) == ("t.nm", 4, 2)
    assert 'Probabilities in command 1 of module "M1" sum to more than one' in error.message


# exporter output ----------------------------------------------------------------------------------


FLAT = """// exported by ridegen
mdp
module robot
  s : [0..3] init 0;
  // state 0: R1-I2
  [GoRight] s=0 -> 431/500:(s'=1) + 69/500:(s'=2);
  [GoLeft] s=0 -> 1:(s'=3);
  // state 1: I2-R3
  [Stop] s=1 -> 1:(s'=1);
  // state 2: I3-R4
  [Stop] s=2 -> 1:(s'=0);
  // state two: malformed, ignored
  // state 9: out of range, ignored
endmodule
label "is_S" = s=0 | s=3;
"""


def test_exporter_output_with_state_names(tmp_path: Path) -> None:
    model = load_model(SourceText(FLAT, "ride.nm"))
    mdp = model.mdp
    assert mdp.state_names == ["R1-I2", "I2-R3", "I3-R4", "(s=3)"]  # unnamed: its valuation
    assert mdp.labels["is_S"].tolist() == [True, False, False, True]
    assert mdp.exact_distribution(0) == {1: Fraction(431, 500), 2: Fraction(69, 500)}
    assert [mdp.action_of(c) for c in mdp.choices_of(0)] == ["GoRight", "GoLeft"]
    assert mdp.deadlocks.tolist() == [3]
    assert model.warnings and "deadlocks in 1 state" in model.warnings[0]
    path = tmp_path / "flat.nm"
    path.write_text(FLAT)
    assert_same_as_storm(model, storm_build(path, {}))


def test_a_larger_flat_model() -> None:
    states = 3000
    lines = ["mdp", "module robot", f"  s : [0..{states - 1}] init 0;"]
    for s in range(states):
        lines.append(f"  [go] s={s} -> 1/2:(s'={(s + 1) % states}) + 1/2:(s'={(s * 7) % states});")
        lines.append(f"  [stay] s={s} -> (s'={s});")
    lines.append("endmodule")
    model = load_model(SourceText("\n".join(lines), "big.nm"))
    mdp = model.mdp
    assert mdp.n_states == states and mdp.n_choices == 2 * states
    assert mdp.distribution(mdp.choices_of(5)[0]) == {6: 0.5, 35: 0.5}


# PRISM's errors, deadlocks, limits ----------------------------------------------------------------


def test_bad_sum_has_prisms_message_and_position(reference) -> None:
    path = reference / "prism-logs" / "bad_sum.nm"
    with pytest.raises(RidegenError) as info:
        load_model(read_source(path))
    error = info.value
    assert (error.line, error.column) == (4, 2)
    assert (
        'Probabilities in command 1 of module "m" sum to less than one (e.g. 0.9) for some states'
        in error.message
    )
    assert error.file == str(path)


def test_probabilities_within_prisms_tolerance_are_normalised() -> None:
    text = (
        "mdp\nmodule m x : [0..2];\n"
        "[] x=0 -> 0.3333333:(x'=0) + 0.3333333:(x'=1) + 0.3333333:(x'=2);\nendmodule"
    )
    model = load_model(SourceText(text, "t.nm"))
    assert "normalised" in " ".join(model.warnings)
    assert model.mdp.exact_distribution(0) == {
        0: Fraction(1, 3),
        1: Fraction(1, 3),
        2: Fraction(1, 3),
    }


def test_negative_rewards_are_kept_with_the_position_of_their_item() -> None:
    text = (
        "mdp\nmodule m x : [0..2]; [go] x<2 -> (x'=x+1); endmodule\n"
        'rewards "r"\n  x>0 : 1;\n  x=1 : 1-x*3;\nendrewards\n'
        'rewards "fine" [go] true : 1; endrewards\n'
    )
    model = load_model(SourceText(text, "r.nm"))
    assert model.rewards["r"][0].tolist() == [0.0, -1.0, 1.0]  # built as PRISM builds it
    error = model.negative_rewards["r"]
    assert (error.file, error.line, error.column) == ("r.nm", 5, 9)
    assert 'reward structure "r" gives the state reward -1 in state (x=1)' in error.message
    assert "fine" not in model.negative_rewards


def test_deadlocks_get_self_loops() -> None:
    text = "mdp\nmodule m x : [0..3] init 0; [a] x<2 -> 0.5:(x'=x+1) + 0.5:(x'=x+2); endmodule"
    model = load_model(SourceText(text, "t.nm"))
    mdp = model.mdp
    assert mdp.deadlocks.tolist() == [2, 3]
    assert [mdp.distribution(c) for c in mdp.choices_of(2)] == [{2: 1.0}]
    assert mdp.action_of(mdp.choices_of(3)[0]) == ""
    assert "deadlocks in 2 states ((x=2), (x=3))" in model.warnings[0]


def test_max_states_limit_without_huge_allocation() -> None:
    text = (
        "mdp\nmodule m x : [0..1000000000000] init 0;\n"
        "[] x<1000000000000 -> 0.5:(x'=x+1) + 0.5:(x'=x+2);\nendmodule"
    )
    with pytest.raises(RidegenError, match="more than 500 reachable states"):
        load_model(SourceText(text, "t.nm"), max_states=500)


def test_synchronisation_blocks_when_a_module_has_no_enabled_command() -> None:
    text = """mdp
module a x : [0..1]; [s] x=0 -> (x'=1); endmodule
module b y : [0..1]; [s] y=1 -> (y'=0); [] y=0 -> (y'=1); endmodule
"""
    mdp = load_model(SourceText(text, "t.nm")).mdp
    # (0,0): only b's unlabelled command; (0,1): s combines both; (1,*) : a is stuck on s
    actions = {
        mdp.state_tuple(s): sorted(mdp.action_of(c) for c in mdp.choices_of(s))
        for s in range(mdp.n_states)
    }
    assert actions == {"(0,0)": [""], "(0,1)": ["s"], "(1,0)": [""], "(1,1)": [""]}


def test_duplicate_targets_are_merged() -> None:
    text = "mdp\nmodule m x : [0..1]; [] x=0 -> 0.25:(x'=1) + 0.25:(x'=0) + 0.5:(x'=1); endmodule"
    mdp = load_model(SourceText(text, "t.nm")).mdp
    assert mdp.exact_distribution(0) == {0: Fraction(1, 4), 1: Fraction(3, 4)}


# constants ----------------------------------------------------------------------------------------


MODEL_WITH_CONSTANTS = """mdp
const int K;
const double p;
const bool b;
const int L = K + 1;
module m x : [0..L] init 0; [] x<K & b -> p:(x'=x+1) + 1-p:(x'=0); endmodule
"""


def test_constants_are_typed_by_their_declaration() -> None:
    model = load_model(
        SourceText(MODEL_WITH_CONSTANTS, "c.nm"), {"K": "3", "p": "0.25", "b": "true"}
    )
    assert model.constants == {"K": 3, "p": Fraction(1, 4), "b": True, "L": 4}
    assert model.mdp.n_states == 4


@pytest.mark.parametrize(
    ("given", "message"),
    [
        ({"K": "3", "p": "0.5"}, "Undefined constants: b"),
        ({}, "Undefined constants: K, p, b"),
        ({"K": "3", "p": "0.5", "b": "true", "Z": "1"}, "the model declares no constant Z"),
        ({"K": "3.5", "p": "0.5", "b": "true"}, "constant K is declared int, found a double"),
        ({"K": "3", "p": "true", "b": "true"}, "constant p is declared double, found a Boolean"),
        ({"K": "x", "p": "0.5", "b": "true"}, "must be a literal value"),
        (
            {"K": "2:2:6", "p": "0.5", "b": "true"},
            "ranges of values (PRISM experiments) are not supported",
        ),
        (
            {"K": "3", "p": "0.5", "b": "true", "L": "2"},
            "constant L already has a value in the model",
        ),
        ({"K": "3", "p": "0.5", "b": "1 +"}, "syntax error"),
    ],
)
def test_constant_errors(given: dict[str, str], message: str) -> None:
    with pytest.raises(RidegenError) as info:
        load_model(SourceText(MODEL_WITH_CONSTANTS, "c.nm"), given)
    assert message in info.value.message


@pytest.mark.parametrize(
    ("given", "name", "reason"),
    [
        ({"K": "3", "p": "0.5", "b": "true", "Z": "1"}, "Z", "the model declares no constant Z"),
        ({"K": "3.5", "p": "0.5", "b": "true"}, "K", "type error: constant K is declared int"),
        ({"K": "x", "p": "0.5", "b": "true"}, "K", "its value must be a literal value"),
        ({"K": "1 +", "p": "0.5", "b": "true"}, "K", "syntax error: unexpected end of input"),
        (
            {"K": "3", "p": "0.5", "b": "true", "L": "2"},
            "L",
            "constant L already has a value in the model (at c.nm:5)",
        ),
    ],
)
def test_constant_errors_are_raised_where_the_value_was_given(
    given: dict[str, str], name: str, reason: str
) -> None:
    """Every constant here comes from one line of a PRISM output: each error is said there."""
    output = SourceText("Model constants: K=3,p=0.5,b=true,L=2,Z=1\n", "prism.log")
    origins = {name: ConstantOrigin(output, 1, 18, text) for name, text in given.items()}
    with pytest.raises(RidegenError) as info:
        load_model(SourceText(MODEL_WITH_CONSTANTS, "c.nm"), given, origins=origins)
    error = info.value
    assert (error.file, error.line, error.column) == ("prism.log", 1, 18)
    assert error.message.startswith(f"PRISM's output gives the constant {name}={given[name]}: ")
    assert reason in error.message and "--const" not in error.message
    assert error.source_line == "Model constants: K=3,p=0.5,b=true,L=2,Z=1"
    with pytest.raises(RidegenError) as info:  # the same values on the command line
        load_model(SourceText(MODEL_WITH_CONSTANTS, "c.nm"), given)
    assert "--const" in info.value.format() and "PRISM" not in info.value.format()


def test_unknown_constants_can_be_left_for_the_properties() -> None:
    given = {"K": "3", "p": "0.5", "b": "true", "threshold": "2"}
    model = load_model(
        SourceText(MODEL_WITH_CONSTANTS, "c.nm"), given, ignore_unknown_constants=True
    )
    assert "threshold" not in model.constants


def test_state_formulas_over_the_model(reference) -> None:
    model = load_model(
        read_source(reference / "qvbs" / "consensus" / "consensus.2.prism"), {"K": "2"}
    )
    finished = model.states('"finished"')
    assert finished.tolist() == model.mdp.labels["finished"].tolist()
    both = model.states("pc1=3 & counter > left")
    values = model.mdp.state_values
    assert both.tolist() == ((values[:, 1] == 3) & (values[:, 0] > 2)).tolist()
    assert model.states('"init"').sum() == 1
    with pytest.raises(RidegenError, match="unknown label"):
        model.states('"nope"')


# bad inputs: each file's first line says what error to expect -------------------------------------

BAD_MODELS = sorted((Path(__file__).parent / "bad" / "model").glob("*.nm"))
EXPECT = re.compile(r"// expect: (\d+|-):(\d+|-): (.+)")


def expectation(path: Path) -> tuple[int | None, int | None, str]:
    match = EXPECT.match(path.read_text().splitlines()[0])
    assert match, f"{path.name}: the first line must be // expect: LINE:COLUMN: MESSAGE"
    line, column, message = match.groups()
    return (None if line == "-" else int(line)), (None if column == "-" else int(column)), message


@pytest.mark.parametrize("path", BAD_MODELS, ids=lambda p: p.stem)
def test_bad_models_are_refused_with_positions(path: Path) -> None:
    line, column, message = expectation(path)
    with pytest.raises(RidegenError) as info:
        load_model(read_source(path))
    error = info.value
    assert message in error.message
    assert (error.file, error.line, error.column) == (str(path), line, column)
    assert "Traceback" not in error.format()


def test_there_are_bad_models() -> None:
    assert len(BAD_MODELS) >= 50


def test_deep_expressions_build_without_recursion() -> None:
    guard = " | ".join(["x=5"] * 5000) + " | x<3"
    value = "(" * 3000 + "x+1" + ")" * 3000
    text = f"mdp\nmodule m x : [0..9];\n  [] {guard} -> (x'={value});\nendmodule\n"
    model = load_model(SourceText(text, "deep.nm"))
    assert model.mdp.n_states == 4  # x = 0, 1, 2, 3; x=3 deadlocks


# the whole product space at once, against breadth-first search ----------------------------------


def build_both(monkeypatch: pytest.MonkeyPatch, source: SourceText, constants=None):
    """The model by breadth-first search alone, and by expanding the product space at once."""
    with monkeypatch.context() as patch:
        patch.setattr(explore, "ENUMERATE_LIMIT", 0)
        searched = load_model(source, constants, fast_path=False)
    with monkeypatch.context() as patch:
        patch.setattr(explore, "LAYER_STATES", 1 << 40)
        calls = []
        original = explore._Explorer._enumerate_rest

        def counted(self, *args):
            calls.append(result := original(self, *args))
            return result

        patch.setattr(explore._Explorer, "_enumerate_rest", counted)
        enumerated = load_model(source, constants, fast_path=False)
    return searched, enumerated, calls


def assert_same_model(a: Model, b: Model) -> None:
    x, y = a.mdp, b.mdp
    for name in ("choice_start", "choice_action", "transition_start", "transition_target",
                 "transition_probability", "state_values", "deadlocks"):  # fmt: skip
        assert np.array_equal(getattr(x, name), getattr(y, name)), name
    assert (x.actions, x.initial_state, x.variables) == (y.actions, y.initial_state, y.variables)
    assert (x.exact is None) == (y.exact is None)
    if x.exact is not None:
        assert np.array_equal(x.exact.numerator, y.exact.numerator)
        assert np.array_equal(x.exact.denominator, y.exact.denominator)
    assert x.labels.keys() == y.labels.keys()
    assert all(np.array_equal(x.labels[k], y.labels[k]) for k in x.labels)
    assert a.rewards.keys() == b.rewards.keys()
    for k in a.rewards:
        assert all(np.array_equal(p, q) for p, q in zip(a.rewards[k], b.rewards[k], strict=True))
    assert a.warnings == b.warnings


@pytest.mark.parametrize(("name", "constants"), QVBS)
def test_product_space_expansion_is_breadth_first_search(
    monkeypatch: pytest.MonkeyPatch, reference, name: str, constants: dict[str, str]
) -> None:
    source = read_source(reference / "qvbs" / name)
    searched, enumerated, calls = build_both(monkeypatch, source, constants)
    assert_same_model(searched, enumerated)
    product = 1
    for v in searched.mdp.variables:
        product *= v.high - v.low + 1
    assert bool(calls) == (product <= explore.ENUMERATE_LIMIT)


@pytest.mark.parametrize("seed", range(20))
def test_product_space_expansion_on_random_models(
    monkeypatch: pytest.MonkeyPatch, seed: int
) -> None:
    source = SourceText(random_prism_model(random.Random(seed)), f"random{seed}.nm")
    searched, enumerated, calls = build_both(monkeypatch, source)
    assert_same_model(searched, enumerated)
    assert calls and calls[0] is not None


UNREACHABLE = {  # what x=5 does, and whether the product-space expansion must be discarded
    "an error": ("[] x=5 -> (x'=x+9);", True),
    "a division by zero": ("[] x=5 -> 1/(x-5):(x'=1) + 1-1/(x-5):(x'=2);", True),
    "a normalised distribution": (
        "[] x=5 -> x/15.0000003:(x'=1) + x/15.0000003:(x'=2) + x/15.0000003:true;",
        True,
    ),
    "inexact arithmetic": ("[] x=5 -> x/5*pow(2.0,-0.5):(x'=1) + 1-x/5*pow(2.0,-0.5):true;", True),
    "a deadlock": ("", False),
}


@pytest.mark.parametrize("what", sorted(UNREACHABLE))
def test_unreachable_states_change_nothing(monkeypatch: pytest.MonkeyPatch, what: str) -> None:
    """x=5 is never reached: what its commands do must not show, as in a search."""
    command, discarded = UNREACHABLE[what]
    text = (
        "mdp\nmodule m\n  x : [0..5] init 0;\n"
        "  [] x<4 -> 0.5:(x'=x+1) + 0.5:(x'=0);\n  [] x=4 -> true;\n"
        f"  {command}\nendmodule\n"
    )
    searched, enumerated, calls = build_both(monkeypatch, SourceText(text, "u.nm"))
    assert_same_model(searched, enumerated)
    assert searched.mdp.n_states == 5 and not searched.warnings
    assert searched.mdp.exact is not None
    assert len(calls) == 1 and (calls[0] is None) == discarded


def test_a_normalised_distribution_warns_after_a_discarded_expansion(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The expansion of the whole product space meets the warning first and is discarded; the
    search must still give it (the checked distribution is remembered, the warning is not)."""
    text = (
        "mdp\nmodule m\n  x : [0..5] init 0;\n  [] x<4 -> 0.5:(x'=x+1) + 0.5:(x'=0);\n"
        "  [] x=4 -> 0.3333334:(x'=0) + 0.3333334:(x'=1) + 0.3333334:(x'=x-2);\nendmodule\n"
    )
    searched, enumerated, calls = build_both(monkeypatch, SourceText(text, "n.nm"))
    assert_same_model(searched, enumerated)
    assert calls == [None] and len(searched.warnings) == 1


# windows of keys from small frontiers, against breadth-first search ------------------------------


def window_layers(
    monkeypatch: pytest.MonkeyPatch, source: SourceText, max_states: int
) -> list[int | None]:
    """The layers each window did (None: discarded), once the model (or its error) with windows
    of keys has been found equal to breadth-first search's alone."""
    results = []
    for window_min in (1 << 62, 1):
        calls: list[int | None] = []
        original = explore._Explorer._expand_window

        def counted(self, *args, original=original, calls=calls):
            result = original(self, *args)
            calls.append(None if result is None else result[1])
            return result

        with monkeypatch.context() as patch:
            patch.setattr(explore, "ENUMERATE_LIMIT", 0)
            patch.setattr(explore, "WINDOW_MIN", window_min)
            patch.setattr(explore._Explorer, "_expand_window", counted)
            try:
                results.append(load_model(source, max_states=max_states, fast_path=False))
            except RidegenError as e:
                results.append(e.format())
        results.append(calls)
    searched, search_calls, windowed, window_calls = results
    assert search_calls == []
    if isinstance(searched, str):
        assert windowed == searched
    else:
        assert_same_model(searched, windowed)
    return window_calls


COUNTER = "mdp\nmodule m\n  x : [0..{high}] init 0;\n{commands}\nendmodule\n"
DEEP = {  # commands over x, the state limit, and whether some windows are discarded
    "the state limit": ("[] x<N -> 0.5:(x'=x+1) + 0.5:(x'=x+2);", 30_000, False),
    "the end of the chain": ("[] x<7000 -> 0.5:(x'=x+1) + 0.5:(x'=x+3);", 10**6, False),
    "an error on the way": ("[] x<N -> 0.5:(x'=x+1) + 0.5:(x'=x+2);\n[] x=5000 -> (x'=x-N);",
                            10**6, True),
    "an error past the limit": ("[] x<N -> 0.5:(x'=x+1) + 0.5:(x'=x+2);\n[] x=9000 -> (x'=x-N);",
                                8000, True),
    "an error never reached": (
        "[] x<3000 -> 0.5:(x'=x+1) + 0.5:(x'=x+2);\n[] x=3005 -> (x'=x-N);", 10**6, True
    ),
    "a warning on the way": (
        "[] x<4000 & x!=2500 -> 0.5:(x'=x+1) + 0.5:(x'=x+2);\n"
        "[] x=2500 -> 0.3333334:(x'=x+1) + 0.3333334:(x'=x+2) + 0.3333334:(x'=x+3);", 10**6, True
    ),
    "a warning never reached": (
        "[] x<4000 -> 0.5:(x'=x+1) + 0.5:(x'=x+2);\n"
        "[] x=4005 -> 0.3333334:(x'=x+1) + 0.3333334:(x'=x+2) + 0.3333334:(x'=x+3);", 10**6, True
    ),
    "inexact arithmetic never reached": (
        "[] x<4000 -> 0.5:(x'=x+1) + 0.5:(x'=x+2);\n"
        "[] x=4010 -> x/4010*pow(2.0,-0.5):(x'=1) + 1-x/4010*pow(2.0,-0.5):true;", 10**6, True
    ),
    "back and forth": ("[] x<N -> 0.5:(x'=x+1) + 0.25:(x'=max(x-5, 0)) + 0.25:(x'=x+700);",
                       20_000, False),
}  # fmt: skip


@pytest.mark.parametrize("what", sorted(DEEP))
def test_windows_of_keys_are_breadth_first_search(
    monkeypatch: pytest.MonkeyPatch, what: str
) -> None:
    commands, max_states, discarded = DEEP[what]
    text = COUNTER.format(high=10**12, commands=commands.replace("N", str(10**12)))
    calls = window_layers(monkeypatch, SourceText(text, "w.nm"), max_states)
    assert any(c is not None and c > 1 for c in calls)  # windows did layers at once
    assert (None in calls) == discarded


# The counter y after a small variable that changes beside it: the frontier's keys lie 2^40
# apart (x is more significant), so a run of keys cannot hold it; a box of values can.
BESIDE = {  # commands, the state limit, whether some windows are discarded
    "a toggle": ("[c] true -> (y'=min(y+1,N));\n[d] true -> (x'=mod(x+1,2));", 30_000, False),
    "a random walk of x": (
        "[c] y<N -> 0.5:(y'=y+1) + 0.5:(y'=y+2);\n"
        "[a] x<3 -> 0.5:(x'=x+1) + 0.5:(x'=x);\n[b] x=3 -> (x'=0);", 40_000, False
    ),
    "counting down": ("[c] y>0 -> (y'=y-1);\n[d] true -> (x'=mod(x+1,2));", 10**6, False),
    "an error on the way": (
        "[c] y<N -> (y'=y+1);\n[d] true -> (x'=mod(x+1,2));\n[e] y=3000 & x=1 -> (y'=y-N);",
        10**6,
        True,
    ),
}  # fmt: skip
BESIDE_COUNTER = """mdp
module m
  x : [0..3] init 0;
  y : [0..1099511627776] init {init};
{commands}
endmodule
"""


# Counters that move together or at different rates lie on a line through the product space: a
# box of values around the frontier holds a few layers of it, a tube along its way holds many.
TUBES = {  # commands over x, y (both to 2^40), c (0..9) and w (0..99), the state limit, discards
    "together": ("[a] x<N -> 0.5:(x'=x+1)&(y'=y-1) + 0.5:true;", 10**6, False),
    "at different rates": (
        "[a] x<N -> 0.5:(x'=x+1)&(c'=mod(c+1,10))&(y'=c=9?y+1:y) + 0.5:true;\n"
        "[b] x<N -> (x'=x+1)&(c'=mod(c+1,10))&(y'=c=9?y+1:y);", 10**6, False
    ),
    "wrapping": ("[a] x<N -> 0.5:(x'=x+1)&(w'=mod(w+1,100)) + 0.5:true;", 10**6, False),
    "a small counter that stops wrapping": (
        "[a] x<N -> 0.5:(x'=x+1)&(c'=x<5000?mod(c+1,10):c) + 0.5:true;", 10**6, False
    ),
    "two ways at once": ("[a] x<N -> 0.5:(x'=x+1)&(y'=y-1) + 0.5:(x'=x+2)&(y'=y-2);",
                         10**6, False),
    "past an error beside the way": (  # c toggles 0, 1: windows hold c=2 too
        "[a] x<N -> 0.5:(x'=x+1)&(y'=y-1)&(c'=mod(c+1,2)) + 0.5:true;\n"
        "[e] x=3000 & c=2 -> (x'=x-N);",
        10**6, True
    ),
    "a warning on the way": (
        "[a] x<N & x!=3000 -> 0.5:(x'=x+1)&(y'=y-1) + 0.5:true;\n"
        "[b] x=3000 -> 0.3333334:(x'=x+1)&(y'=y-1) + 0.3333334:(x'=x+2)&(y'=y-2) "
        "+ 0.3333334:true;", 10**6, True
    ),
}  # fmt: skip
TUBE_COUNTERS = """mdp
module m
  x : [0..1099511627776] init 0;
  y : [0..1099511627776] init 1000000;
  c : [0..9] init 0;
  w : [0..99] init 0;
{commands}
endmodule
"""


WINDOWS = {  # the model, the state limit, discards, and whether the search passes them
    **{
        f"box: {what}": (
            BESIDE_COUNTER.format(
                init=5000 if what == "counting down" else 0,
                commands=commands.replace("N", str(2**40)),
            ),
            max_states,
            discarded,
            False,
        )
        for what, (commands, max_states, discarded) in BESIDE.items()
    },
    **{
        f"tube: {what}": (
            TUBE_COUNTERS.format(commands=commands.replace("N", "20000")),
            max_states,
            discarded,
            True,
        )
        for what, (commands, max_states, discarded) in TUBES.items()
    },
}


@pytest.mark.parametrize("what", sorted(WINDOWS))
def test_windows_do_many_layers_at_once(monkeypatch: pytest.MonkeyPatch, what: str) -> None:
    text, max_states, discarded, passed = WINDOWS[what]
    calls = window_layers(monkeypatch, SourceText(text, "w.nm"), max_states)
    assert (None in calls) == discarded
    # after a discard too, where the search gets past what discarded it
    after = calls[calls.index(None) + 1 :] if discarded and passed else calls
    assert max(c or 0 for c in after) > 1000


@pytest.mark.parametrize("what", ["together", "at different rates", "wrapping"])
def test_tubes_follow_small_counters(monkeypatch: pytest.MonkeyPatch, what: str) -> None:
    """A counter modulo 10 stepping with x is shifted along the tube, not taken over all its
    values (then a window of 2^16 states held 1,588 layers at different rates): the tube
    holds a few states a layer, most of them reached."""
    commands, max_states, _ = TUBES[what]
    text = TUBE_COUNTERS.format(commands=commands.replace("N", "20000"))
    calls = window_layers(monkeypatch, SourceText(text, "w.nm"), max_states)
    assert max(c or 0 for c in calls) > explore.WINDOW_MAX / 16


@pytest.mark.parametrize("seed", range(16))
def test_windows_on_random_lines(monkeypatch: pytest.MonkeyPatch, seed: int) -> None:
    """Random counters along lines, with errors and warnings on the way or beside it: the
    windows find what breadth-first search does."""
    source = SourceText(random_line_model(random.Random(seed)), f"line{seed}.nm")
    calls = window_layers(monkeypatch, source, 10**6)
    assert calls


@pytest.mark.parametrize("seed", range(20))
def test_windows_of_keys_on_random_models(monkeypatch: pytest.MonkeyPatch, seed: int) -> None:
    source = SourceText(random_prism_model(random.Random(seed)), f"random{seed}.nm")
    calls = window_layers(monkeypatch, source, 10**6)
    assert calls


@pytest.mark.parametrize("limit", [1, 40, 140, 10**6])
def test_windows_of_keys_within_the_state_limit(
    monkeypatch: pytest.MonkeyPatch, limit: int
) -> None:
    source = SourceText(random_prism_model(random.Random(3)), "random3.nm")
    window_layers(monkeypatch, source, limit)


def fraction_sums(num: np.ndarray, den: np.ndarray, starts: np.ndarray) -> list[Fraction]:
    ends = np.append(starts[1:], len(num))
    return [
        sum((Fraction(int(num[i]), int(den[i])) for i in range(s, e)), Fraction(0))
        for s, e in zip(starts, ends, strict=True)
    ]


@pytest.mark.parametrize(
    "denominators",
    [[1, 2, 3, 7, 10, 1 << 20, 999_983], [5, (1 << 30) + 3, (1 << 30) + 5], [(1 << 40) + 3, 3]],
)
def test_merge_exact_sums_as_fractions(denominators: list[int]) -> None:
    """In numpy where it is safe, with Fractions where not, None where a sum overflows."""
    rng = np.random.default_rng(len(denominators))
    size = 5000
    den = rng.choice(np.array(denominators, dtype=np.int64), size)
    num = rng.integers(0, 1 << 20, size) % den
    common = np.gcd(num, den)
    num, den = num // common, den // common  # reduced, as the builder's fractions are
    starts = np.flatnonzero(np.r_[True, rng.random(size - 1) < 0.4])
    got_num, got_den = merge_exact(num, den, starts)
    totals = fraction_sums(num, den, starts)
    if any(t.denominator >= 1 << 62 or t.numerator >= 1 << 62 for t in totals):
        assert got_num is None and got_den is None
        return
    assert got_num is not None and got_den is not None
    assert [(int(a), int(b)) for a, b in zip(got_num, got_den, strict=True)] == [
        (t.numerator, t.denominator) for t in totals
    ]


def test_a_sparse_product_space_is_not_expanded_whole_while_windows_advance(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """8,001 reachable states of a million: windows take the search's layers thousands at a
    time; expanding the whole space would hold a million states' choices in memory."""
    text = (
        "mdp\nmodule m\n  x : [0..999999] init 0;\n"
        "  [a] x<8000 -> 0.5:(x'=x+1) + 0.5:(x'=max(x-1,0));\n  [b] x>=8000 -> true;\nendmodule\n"
    )
    calls = []
    original = explore._Explorer._enumerate_rest
    monkeypatch.setattr(
        explore._Explorer,
        "_enumerate_rest",
        lambda self, *args: calls.append(1) or original(self, *args),
    )
    model = load_model(SourceText(text, "sparse.nm"), fast_path=False)
    assert model.mdp.n_states == 8001 and calls == []
