"""``ridegen check --terminal-states``: no exploration past the states where the properties'
outcome is settled, with the same values in the initial state as the whole model's."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest
import stormpy
from click.testing import CliRunner
from generators import random_prism_model, random_reward_model
from references import QVBS
from test_differential import random_properties
from test_temporal import ATOMS

from ridegen.check.checker import Options, check_properties
from ridegen.cli import cli
from ridegen.errors import SourceText
from ridegen.pctl.properties import settled_states
from ridegen.prism.parser import parse_properties_file
from ridegen.run import build_run, model_loader

PACMAN = QVBS / "pacman"


def both(path: Path, prop: str, constants: dict[str, str] | None = None):
    """The whole model and the one with terminal states, each with its checked property."""
    load = model_loader(str(path), 10**7)
    sources = [SourceText(prop, "--prop")]
    runs = []
    for terminal_for in (None, []):
        model, properties = build_run(load, sources, constants or {}, terminal_for=terminal_for)
        [result] = check_properties(properties, Options(exact=False))
        assert result.error is None, result.error
        runs.append((model, result))
    return runs


def initial_value(model, result) -> float:
    return float(result.values[model.mdp.initial_state])


def negated_properties(rng: random.Random) -> list[str]:
    """G, W and R, which settle where the until they negate does."""
    a, b = rng.sample(ATOMS, 2)
    return [
        f"Pmax=? [ G {a} ]", f"Pmin=? [ G<=3 {a} ]", f"Pmin=? [ {a} W {b} ]",
        f"Pmax=? [ {a} R {b} ]",
    ]  # fmt: skip


@pytest.mark.parametrize("seed", range(40))
def test_random_models_keep_their_initial_values(tmp_path: Path, seed: int) -> None:
    rng = random.Random(7000 + seed)
    path = tmp_path / f"m{seed}.nm"
    path.write_text(random_prism_model(rng, labels=2))
    for prop in random_properties(rng) + negated_properties(rng):
        (whole, full), (cut, reduced) = both(path, prop)
        assert cut.mdp.n_states <= whole.mdp.n_states
        assert cut.terminal_states is not None and whole.terminal_states is None
        assert initial_value(cut, reduced) == pytest.approx(initial_value(whole, full), abs=1e-12)


@pytest.mark.parametrize("seed", range(15))
def test_random_rewards_keep_their_initial_values(tmp_path: Path, seed: int) -> None:
    rng = random.Random(8000 + seed)
    path = tmp_path / f"r{seed}.nm"
    path.write_text(random_reward_model(rng))
    for prop in ['R{"r"}max=? [ F "goal" ]', 'R{"r"}min=? [ F "goal" | "l0" ]']:
        (whole, full), (cut, reduced) = both(path, prop)
        assert cut.mdp.n_states <= whole.mdp.n_states
        assert initial_value(cut, reduced) == pytest.approx(
            initial_value(whole, full), rel=1e-12, abs=1e-12
        )


def test_pacman_is_built_as_far_as_storm_builds_it() -> None:
    """Storm's builder given the property makes the same states terminal: 77,111 states at
    MAXSTEPS=20 of the whole model's 882,686. Here at MAXSTEPS=8."""
    prop = 'Pmin=? [ F "Crash" ]'
    (whole, full), (cut, reduced) = both(PACMAN / "pacman.nm", prop, {"MAXSTEPS": "8"})
    program = stormpy.parse_prism_program(str(PACMAN / "pacman.nm"))
    program, _ = stormpy.instantiate_constants(program, {"MAXSTEPS": 8})
    storm = stormpy.build_model(program, stormpy.parse_properties(prop, program))
    assert cut.mdp.n_states == storm.nr_states < whole.mdp.n_states
    assert cut.terminal_states > 0
    assert initial_value(cut, reduced) == pytest.approx(initial_value(whole, full), abs=1e-12)


MODEL = """mdp
module m
  x : [0..4] init 0;
  b : bool init false;
  [] x<4 -> 0.5:(x'=x+1) + 0.5:(b'=!b);
  [] x=4 & b -> (x'=0);
endmodule
label "four" = x=4;
"""


@pytest.mark.parametrize(
    "prop",
    [
        'Pmax=? [ X "four" ]',
        'Pmax=? [ F "deadlock" ]',
        'Pmax=? [ F "init" ]',
        'Pmax=? [ F (P>0.5 [ F "four" ]) ]',
        'Pmax=? [ F>=2 "four" ]',
        'Pmax=? [ G>=2 "four" ]',
        'Pmax=? [ F[1,3] "four" ]',
        'R{"r"}max=? [ C<=3 ]',
        '1 - Pmax=? [ F "four" ]',
    ],
)
def test_other_properties_settle_no_state(prop: str) -> None:
    decls = parse_properties_file(SourceText(prop, "p")).properties
    assert settled_states(decls) is None
    both = parse_properties_file(SourceText(f"Pmax=? [ F x=3 ]\n{prop}", "p")).properties
    assert settled_states(both) is None


def test_labels_of_the_properties_file_build_the_whole_model(tmp_path: Path) -> None:
    path = tmp_path / "m.nm"
    path.write_text(MODEL)
    load = model_loader(str(path), 10**7)
    text = 'label "here" = x=2;\nPmax=? [ F "here" ]\n'
    model, _ = build_run(load, [SourceText(text, "p")], {}, terminal_for=[])
    assert model.terminal_states is None
    assert model.mdp.n_states == 10
    model, _ = build_run(load, [SourceText('Pmax=? [ F "four" ]', "p")], {}, terminal_for=[])
    assert model.terminal_states == 2


@pytest.mark.parametrize(
    "target, terminal",
    [("x/(x-2) > 1", None), ("pow(2, x) = 8", None), ("mod(x, 3) = 1", 2), ("max(x, 2) = 3", 2)],
)
def test_targets_that_may_fail_somewhere_build_the_whole_model(
    tmp_path: Path, target: str, terminal: int | None
) -> None:
    """x/(x-2) divides by zero at x=2, where the search would not look if x=3 ended it: a
    formula that may fail is left to the properties, which see it on the whole model."""
    path = tmp_path / "m.nm"
    path.write_text(MODEL)
    load = model_loader(str(path), 10**7)
    text = f"Pmax=? [ F {target} ]"
    model, _ = build_run(load, [SourceText(text, "p")], {}, terminal_for=[])
    assert model.terminal_states == terminal


def test_terminal_states_are_not_deadlocks(tmp_path: Path) -> None:
    """x=4 with b false has no command: a deadlock still, reported; x=4 with b true is a
    target (absorbing), not one."""
    path = tmp_path / "m.nm"
    path.write_text(MODEL)
    load = model_loader(str(path), 10**7)
    model, _ = build_run(load, [SourceText("Pmax=? [ F x=3 ]", "p")], {}, terminal_for=[])
    assert model.terminal_states == 2  # x=3, b either way
    assert model.mdp.n_states == 8  # x=4 is never reached
    model, _ = build_run(load, [SourceText("Pmax=? [ !b U x=4 ]", "p")], {}, terminal_for=[])
    # settled: x=4, or b (before x=4): the states of b true are absorbing
    assert model.terminal_states == 5
    assert not any("deadlock" in w for w in model.warnings)
    whole, _ = build_run(load, [SourceText("Pmax=? [ F x=3 ]", "p")], {})
    assert any("deadlocks in 1 state" in w for w in whole.warnings)


def test_only_the_chosen_properties_settle_states(tmp_path: Path) -> None:
    path = tmp_path / "m.nm"
    path.write_text(MODEL)
    props = tmp_path / "p.pctl"
    props.write_text('"three": Pmax=? [ F x=3 ]\n"deadlocked": Pmax=? [ F "deadlock" ]\n')
    load = model_loader(str(path), 10**7)
    sources = [SourceText(props.read_text(), str(props))]
    assert build_run(load, sources, {}, terminal_for=[])[0].terminal_states is None
    assert build_run(load, sources, {}, terminal_for=["three"])[0].terminal_states == 2
    assert build_run(load, sources, {}, terminal_for=["1"])[0].terminal_states == 2
    assert build_run(load, sources, {}, terminal_for=["2"])[0].terminal_states is None


def test_check_says_it_and_writes_it_in_json(tmp_path: Path) -> None:
    path = tmp_path / "m.nm"
    path.write_text(MODEL)
    runner = CliRunner()
    args = ["check", str(path), "--prop", "Pmax=? [ F x=3 ]", "--terminal-states"]
    result = runner.invoke(cli, [*args, "--json", str(tmp_path / "r.json")])
    assert result.exit_code == 0, result.output
    assert "Terminal states: 2, where the properties' outcome is settled" in result.output
    assert json.loads((tmp_path / "r.json").read_text())["model"]["terminal_states"] == 2
    result = runner.invoke(cli, ["check", str(path), "--prop", 'Pmax=? [ F "deadlock" ]',
                                 "--terminal-states"])  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "--terminal-states: the whole model is built" in result.output
    assert "Terminal states" not in result.output
