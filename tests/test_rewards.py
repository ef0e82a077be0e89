"""Expected rewards R{r}max/min=? [ F b ], [ C<=k ], [ I=k ] against QVBS and Storm."""

from __future__ import annotations

import json
import random
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from check_models import CountingMatrix, wait_or_go
from conftest import FREE_REGION, ZERO_LOOP, run
from generators import random_reward_model
from references import QVBS, qvbs_reference, storm_values_by_valuation, valuation_key

from ridegen.check import iterate, optimality
from ridegen.check.bounded import cumulative_reward, instantaneous_reward
from ridegen.check.checker import Options, check_property
from ridegen.check.rewards import policy_reward_values
from ridegen.errors import SourceText
from ridegen.files import read_source
from ridegen.pctl import parse_property_text
from ridegen.prism import Model, load_model


@pytest.mark.parametrize(
    ("folder", "model", "props", "constants"),
    [
        ("consensus", "consensus.2.prism", "consensus.props", {"K": "2"}),
        ("consensus", "consensus.2.prism", "consensus.props", {"K": "4"}),
        ("csma", "csma.2-2.prism", "csma.props", {}),
        ("firewire_abst", "firewire_abst.prism", "firewire_abst.props", {"delay": "3"}),
        ("wlan", "wlan.0.prism", "wlan.props", {"COL": "0"}),
    ],
)
def test_qvbs_reward_references(folder: str, model: str, props: str, constants: dict) -> None:
    reference = qvbs_reference(folder, constants)
    options = [f"--const={k}={v}" for k, v in constants.items()]
    code, out, err = run("check", str(QVBS / folder / model), str(QVBS / folder / props),
                         *options, "--json", "-", "--policy", "none")  # fmt: skip
    assert code == 0, err
    checked = 0
    for prop in json.loads(out)["properties"]:
        if prop["kind"] != "reward":
            continue
        expected = float(reference[prop["name"]])
        assert prop["result"] == pytest.approx(expected, rel=1e-9), prop["name"]
        checked += 1
    assert checked >= 1


@pytest.mark.parametrize("seed", range(60))
def test_generated_rewards_against_storm(seed: int, tmp_path: Path) -> None:
    rng = random.Random(7000 + seed)
    path = tmp_path / f"rewards{seed}.nm"
    path.write_text(random_reward_model(rng))
    model = load_model(read_source(path))
    mdp = model.mdp
    names = [v.name for v in mdp.variables]
    target = rng.choice(['"goal"', '"l0"', '"goal" | "l0"'])
    properties = [
        f'R{{"r"}}max=? [ F {target} ]',
        f'R{{"r"}}min=? [ F {target} ]',
        'R{"r"}max=? [ C<=4 ]',
        'R{"r"}min=? [ C<=3 ]',
        'R{"r"}max=? [ I=2 ]',
    ]
    for text in properties:
        prop = parse_property_text(text, model)[0]
        result = check_property(prop, Options())
        assert result.error is None, result.error
        theirs = storm_values_by_valuation(path, text, exact=True)
        like = next(iter(theirs))
        if " F " in text and mdp.exact is not None:
            assert result.exact_values is not None, result.reward.stats  # type: ignore[union-attr]
        if result.reward is not None:  # the policy attains the values, on its own chain
            state_rewards, action_rewards = model.rewards["r"]
            attained = policy_reward_values(mdp, state_rewards, action_rewards,
                                            result.reward.target, result.reward.policy)  # fmt: skip
            finite = np.isfinite(result.values)
            np.testing.assert_allclose(attained[finite], result.values[finite], rtol=1e-9)
            # infinity too: Rmax's policy misses the target there, Rmin's cannot help it
            assert np.all(np.isinf(attained[~finite])), text
        for state in range(mdp.n_states):
            expected = theirs[valuation_key(names, mdp.state_values[state].tolist(), like)]
            ours = result.values[state]
            if not isinstance(expected, Fraction):  # Storm's infinity
                assert np.isinf(ours), (text, state)
            else:
                assert ours == pytest.approx(float(expected), rel=1e-9, abs=1e-12), (text, state)
                if result.exact_values is not None:
                    assert result.exact_values[state] == expected, (text, state)


def test_zero_reward_loops_do_not_trap_rmin() -> None:
    """Staying at x=0 costs nothing but never reaches "done": its reward is infinite, so the
    minimum must go through try (1) and pay (4) or x=2 (0): 1 + 0.5 * 4 / ... solved exactly."""
    model = load_model(SourceText(ZERO_LOOP, "loop.nm"))
    prop = parse_property_text('R{"cost"}min=? [ F "done" ]', model)[0]
    result = check_property(prop, Options())
    assert result.reward is not None
    # From x=0: try (1), then x=1 pays 4 or goes back (cost 0, retry): x0 = 1 + (x1 + x2)/2,
    # x1 = min(4, x0), x2 = 0 -> x0 = 1 + x0/2 (back) gives 2, less than 1 + 4/2 = 3.
    assert result.values[0] == pytest.approx(2.0, abs=1e-12)
    assert result.values[1] == pytest.approx(2.0, abs=1e-12)
    assert model.mdp.action_of(int(result.reward.policy[0])) == "try"
    prop = parse_property_text('R{"cost"}max=? [ F "done" ]', model)[0]
    result = check_property(prop, Options())
    assert np.isinf(result.values[0]) and result.values[2] == 0.0


# A and B may pass the robot back and forth for free, for ever. Starting from A: exit (2) and
# B: exit5 (5), the look-ahead finds 1 everywhere, and at B toA (first) ties with exit0 (1):
# taking the first tied row would make A -> B -> A a free loop that never reaches "goal". (With
# exit0 free, A and B would be worth 0, decided by the graph before any iteration.)
TIED_FREE_LOOP = """mdp
module m
  s : [0..2] init 0;
  [exit] s=0 -> (s'=2);
  [toB] s=0 -> (s'=1);
  [toA] s=1 -> (s'=0);
  [exit5] s=1 -> (s'=2);
  [exit0] s=1 -> (s'=2);
  [done] s=2 -> true;
endmodule
label "goal" = s=2;
rewards "r"
  [exit] true : 2;
  [exit5] true : 5;
  [exit0] true : 1;
endrewards
"""


def test_rmin_look_ahead_does_not_take_a_free_loop_for_a_tie() -> None:
    """Policy iteration's look-ahead in floating point: the tied rows that would loop are
    replaced by tied rows that reach the target, so the policy stays proper (else its chain
    would be singular), and the minimum 1 is attained by A -> B -> exit0."""
    model = load_model(SourceText(TIED_FREE_LOOP, "tied.nm"))
    prop = parse_property_text('R{"r"}min=? [ F "goal" ]', model)[0]
    result = check_property(prop, Options(method="pi", exact=False))
    assert result.error is None, result.error
    assert result.reward is not None and result.reward.stats["iterations"] >= 2
    assert result.values[0] == result.values[1] == 1.0
    policy = result.reward.policy
    assert [model.mdp.action_of(int(policy[s])) for s in (0, 1)] == ["toB", "exit0"]
    assert result.precision is not None and result.precision.kind == "verified"


# The loop s=1 -> 6 -> 3 -> 1 is left with probability 1e-7 per round. "slow" keeps s=6 for
# 1.4e9 steps a round (10^16 expected steps, beyond what doubles can solve); "fast" for about 1.
STIFF_LOOP = """mdp
module m
  s : [0..7] init 0;
  [a] s=0 -> 1e-7:(s'=3) + 1-1e-7:(s'=0);
  [a] s=1 -> 6e-7/11:(s'=5) + 5e-7/11:(s'=2) + 1-1e-7:(s'=6);
  [a] s=2 -> 0.201:(s'=1) + 0.799:(s'=4);
  [a] s=3 -> 2/7:(s'=1) + 5/7:(s'=3);
  [a] s=4 -> 2/7:(s'=4) + 5/7:(s'=7);
  [a] s=5 -> 2/7:(s'=6) + 5/7:(s'=5);
  [slow] s=6 -> 7e-10:(s'=3) + 1-7e-10:(s'=6);
  [fast] s=6 -> 0.93562358:(s'=3) + 1-0.93562358:(s'=6);
  [a] s=7 -> true;
endmodule
label "done" = s=7;
rewards "r"
  s=6 : 1/3;
endrewards
"""


def assert_within_of_storms_exact(
    path: Path, text: str, model: Model, values: np.ndarray, bound: float
) -> None:
    """Every state's value within ``bound`` of Storm's exact engine's, as Fractions."""
    theirs = storm_values_by_valuation(path, text, exact=True)
    like = next(iter(theirs))
    mdp = model.mdp
    names = [v.name for v in mdp.variables]
    for state in range(mdp.n_states):
        expected = theirs[valuation_key(names, mdp.state_values[state].tolist(), like)]
        assert abs(Fraction(float(values[state])) - expected) <= bound, state


def test_rmin_starts_from_a_policy_doubles_can_solve(tmp_path: Path) -> None:
    """Rmin's policy iteration started from the breadth-first attractor, which took "slow" at
    s=6 (the first choice closer to the target): its chain's solve gave -1.2e16, and the
    iteration never recovered ("error <= inf"). From the most probable paths ("fast") it
    finds the optimum within its stated bound, against Storm's exact value."""
    path = tmp_path / "stiff.nm"
    path.write_text(STIFF_LOOP)
    model = load_model(read_source(path))
    text = 'R{"r"}min=? [ F "done" ]'
    result = check_property(parse_property_text(text, model)[0], Options(exact=False))
    assert result.reward is not None and result.values is not None
    bound = result.reward.precision.bound
    assert result.reward.precision.kind == "verified" and bound < 1.0
    assert_within_of_storms_exact(path, text, model, result.values, bound)
    assert result.values[0] == pytest.approx(9809649.0, rel=1e-6)
    assert model.mdp.action_of(int(result.reward.policy[6])) == "fast"


# Where x2=0 nothing is paid, and at x0=0 or x1=0 the robot may wait for ever (the unlabelled
# [] and the [d] that needs x0>=1): those states' values are 0 in exact numbers, about 1e-15
# in the solve. Found by a differential fuzz against Storm.
ROUNDING_GAIN = """mdp
module M0
  x0 : [0..1] init 0;
  [b] x0<1 & mod(x0,2)=0 -> 1/2:(x0'=min(x0+1,1)) + 1/2:(x0'=0);
endmodule
module M1
  x1 : [0..2] init 1;
  [c] x1<2 -> 1/3:(x1'=min(x1+1,2)) + 1/3:(x1'=max(x1-1,0)) + 1/3:true;
  [] x1<2 -> true;
  [d] x1>=1 & x1<2 & x0>=1 -> 1/2:(x1'=min(x1+1,2)) + 1/2:(x1'=max(x1-1,0));
endmodule
module M2
  x2 : [0..3] init 1;
  [a] x2>=1 & x2<3 -> 1/2:(x2'=min(x2+1,3)) + 1/2:(x2'=max(x2-1,0));
endmodule
label "goal" = x1=2 & x0>0;
rewards "r"
  x2>0 : 2;
endrewards
"""


def test_rmin_gains_within_rounding_do_not_switch_into_a_free_loop(tmp_path: Path) -> None:
    """The classic switch took a "gain" of 6e-16 at a state worth 1e-15 (0 in exact numbers):
    a free loop that never reaches the goal, whose chain is singular ("cannot be computed in
    floating point"). The states that would lose the goal keep their rows."""
    path = tmp_path / "rounding.nm"
    path.write_text(ROUNDING_GAIN)
    model = load_model(read_source(path))
    text = 'R{"r"}min=? [ F "goal" ]'
    result = check_property(parse_property_text(text, model)[0], Options(exact=False))
    assert result.error is None, result.error
    assert result.reward is not None and result.values is not None
    bound = result.reward.precision.bound
    assert result.reward.precision.kind == "verified" and bound < 1e-9
    assert_within_of_storms_exact(path, text, model, result.values, bound)
    assert Fraction(float(result.values[model.mdp.initial_state])) == pytest.approx(
        Fraction(26, 3), abs=1e-12
    )
    state_rewards, action_rewards = model.rewards["r"]
    attained = policy_reward_values(model.mdp, state_rewards, action_rewards,
                                    result.reward.target, result.reward.policy)  # fmt: skip
    finite = np.isfinite(result.values)
    np.testing.assert_allclose(attained[finite], result.values[finite], rtol=1e-9)


def test_huge_step_bounds_stop_at_the_fixed_point() -> None:
    """C<=10^12 and I=10^12 on wait-or-go (reward 1 per step at s0, state reward 1 at s1): the
    values stop changing in doubles (Rmin C: 1 + 1/2 + ... = 2, Rmax I: 1 - 2^-k = 1), so the
    answer and first choice are those of 200 steps, at once."""
    mdp, _, _ = wait_or_go()
    at_start = np.array([1.0, 0.0, 0.0])
    at_goal = np.array([0.0, 1.0, 0.0])
    no_action_rewards = np.zeros(mdp.n_choices)
    cases = [
        (lambda steps: cumulative_reward(mdp, at_start, no_action_rewards, steps, False), 2.0),
        (lambda steps: instantaneous_reward(mdp, at_goal, steps, True), 1.0),
    ]
    for solve, value in cases:
        few = solve(200)
        mdp.matrix = CountingMatrix(mdp.matrix)
        many = solve(10**12)
        products = mdp.matrix.products
        mdp.matrix = mdp.matrix.matrix
        assert products < 200
        assert many.values.tolist() == few.values.tolist()
        assert many.values[0] == value
        assert many.first_choice.tolist() == few.first_choice.tolist()
        assert many.steps == 10**12
    rmin = cumulative_reward(mdp, at_start, no_action_rewards, 10**12, False)
    assert mdp.action_of(int(rmin.first_choice[0])) == "go"  # wait costs 1 + 2


def test_a_growing_cumulative_reward_takes_every_step() -> None:
    mdp, _, _ = wait_or_go()
    mdp.matrix = CountingMatrix(mdp.matrix)
    result = cumulative_reward(mdp, np.array([1.0, 0.0, 0.0]), np.zeros(4), 300, True)
    assert mdp.matrix.products == 300
    assert result.values[0] == 300.0  # Rmax: wait, one reward per step


def test_reward_output_and_bounds() -> None:
    consensus = [str(QVBS / "consensus" / "consensus.2.prism"), "--const", "K=2"]
    code, out, err = run("check", *consensus, "--prop", 'R{"steps"}max=? [ F "finished" ]')
    assert code == 0, err
    assert "Precomputation: target = 8, inf = 0, maybe = 264" in out  # PRISM's log says so
    assert "Result: 75.0 (exact: 75)" in out  # the QVBS reference value, certified exactly
    code, out, _ = run("check", *consensus, "--prop", 'R{"steps"}<=80 [ F "finished" ]')
    assert code == 0 and "Result: true" in out
    code, out, _ = run("check", *consensus, "--prop", 'R{"steps"}>=50 [ F "finished" ]')
    assert code == 0 and "Result: false" in out  # decided by the minimum, 48


def test_infinite_rewards_in_json(tmp_path: Path) -> None:
    model = tmp_path / "loop.nm"
    model.write_text(ZERO_LOOP)
    code, out, _ = run("check", str(model), "--prop", 'R{"cost"}max=? [ F "done" ]', "--json", "-")
    assert code == 0
    prop = json.loads(out)["properties"][0]
    assert prop["result"] == "Infinity" and prop["values"][2] == 0.0


def test_total_steps_of_consensus_are_infinite() -> None:
    """Every step, the finished states' self-loops too, costs 1: Storm gives infinity for both
    optima as well."""
    model = str(QVBS / "consensus" / "consensus.2.prism")
    for optimum in ("max", "min"):
        code, out, err = run("check", model, "--const", "K=2", "--policy", "none", "--prop",
                             f'R{{"steps"}}{optimum}=? [ C ]')  # fmt: skip
        assert code == 0, err
        assert "Precomputation: staying = 0, inf = 272, maybe = 0" in out
        assert "Result: Infinity (exact)" in out


def test_exact_rewards_where_rewards_are_decimals() -> None:
    model = load_model(SourceText(ZERO_LOOP.replace("[pay] true : 4", "[pay] true : 0.75"),
                                  "loop.nm"))  # fmt: skip
    prop = parse_property_text('R{"cost"}min=? [ F "done" ]', model)[0]
    result = check_property(prop, Options())
    assert result.reward is not None and result.reward.precision.kind == "exact"
    assert result.initial_exact == Fraction(11, 8)  # try, then pay: 1 + 0.5 * 0.75
    assert model.mdp.action_of(int(result.reward.policy[1])) == "pay"


def test_computed_rewards_stay_floating_point() -> None:
    model = load_model(SourceText(ZERO_LOOP.replace("[pay] true : 4", "[pay] true : 1/3"),
                                  "loop.nm"))  # fmt: skip
    prop = parse_property_text('R{"cost"}min=? [ F "done" ]', model)[0]
    result = check_property(prop, Options())
    assert result.reward is not None and result.exact_values is None
    assert result.reward.stats["exact_skipped"] == "a reward is not a short decimal"
    assert result.values[0] == pytest.approx(1 + 1 / 6, abs=1e-12)
    insisted = check_property(prop, Options(exact=True))
    assert insisted.error is not None and "decimals of at most six places" in str(insisted.error)


def test_negative_rewards_are_refused_at_the_reward_item(tmp_path: Path) -> None:
    """The property only asks for the structure: the error points at the item to change."""
    model = tmp_path / "negative.nm"
    model.write_text('mdp\nmodule m x : bool; [a] true -> (x\'=!x); endmodule\n'
                     'rewards "r"\n  true : 1;\n  x : 2-3*2;\nendrewards\n')  # fmt: skip
    code, _, err = run("check", str(model), "--prop", 'R{"r"}max=? [ F x ]')
    assert code == 2 and "Traceback" not in err
    expected = (f'{model}:5:7: error: negative rewards are not supported: reward structure "r" '
                "gives the state reward -3 in state (x=true)")  # fmt: skip
    assert err.startswith(expected), err
    model.write_text("mdp\nmodule m x : bool; [a] true -> (x'=!x); endmodule\n"
                     "rewards\n  [a] true : -2;\nendrewards\n")  # fmt: skip
    code, _, err = run("check", str(model), "--prop", "Rmax=? [ F x ]")
    assert code == 2 and err.startswith(f"{model}:4:14: error: "), err
    assert "the reward structure gives the reward -2 for action a in state (x=false)" in err
    # PRISM adds the items up: a negative item that others outweigh is no negative reward.
    model.write_text("mdp\nmodule m x : bool; [a] true -> (x'=!x); endmodule\n"
                     'rewards "r"\n  true : 2;\n  x : -1;\nendrewards\n')  # fmt: skip
    code, out, err = run("check", str(model), "--prop", 'R{"r"}max=? [ C<=2 ]')
    assert code == 0 and "Result: 3" in out, err
    # A model whose rewards are negative is built; only properties using them are refused.
    model.write_text("mdp\nmodule m x : bool; [a] true -> (x'=!x); endmodule\n"
                     'rewards "r"\n  x : -1;\nendrewards\n')  # fmt: skip
    code, _, err = run("check", str(model), "--prop", "Pmax=? [ F x ]")
    assert code == 0, err


# s0 and s1 can cycle by back/ret forever (Pmin(F done) = 0); go reaches done with probability
# 1/2 each time, so go/ret is finite although go has a successor of infinite Rmax. s2 can only
# head for that cycle (on) or finish (skip); s3 is finite under every policy; s5 only loops;
# s6 starts anywhere.
MISSING = """mdp
module m
  s : [0..6] init 6;
  [start] s=6 -> 1/5:(s'=0) + 1/5:(s'=2) + 1/5:(s'=3) + 1/5:(s'=4) + 1/5:(s'=5);
  [go]   s=0 -> 1/2:(s'=1) + 1/2:(s'=4);
  [back] s=0 -> (s'=1);
  [ret]  s=1 -> (s'=0);
  [skip] s=2 -> (s'=4);
  [on]   s=2 -> 1/2:(s'=0) + 1/2:(s'=4);
  [walk] s=3 -> (s'=4);
  [done] s=4 -> true;
  [trap] s=5 -> true;
  [wait] s=5 -> true;
endmodule
rewards "r"
  s=0 : 1;
  s=2 : 2;
  s=3 : 5;
  s=5 : 1;
endrewards
label "done" = s=4;
"""


@pytest.mark.parametrize("direction", ["max", "min"])
def test_infinite_rewards_get_a_policy_that_attains_them(direction: str, tmp_path: Path) -> None:
    """Every state but the target gets a choice, and its own chain gives the reported values,
    infinity included, which are Storm's."""
    path = tmp_path / "missing.nm"
    path.write_text(MISSING)
    model = load_model(read_source(path))
    mdp = model.mdp
    text = f'R{{"r"}}{direction}=? [ F "done" ]'
    result = check_property(parse_property_text(text, model)[0], Options())
    assert result.reward is not None
    policy = result.reward.policy
    assert np.all(policy[~result.reward.target] >= 0) and policy[4] == -1
    state_rewards, action_rewards = model.rewards["r"]
    attained = policy_reward_values(mdp, state_rewards, action_rewards, result.reward.target,
                                    policy)  # fmt: skip
    assert attained.tolist() == result.values.tolist()
    theirs = storm_values_by_valuation(path, text, exact=True)
    expected = [theirs[(("s", s),)] for s in range(mdp.n_states)]
    assert [v if isinstance(v, Fraction) else float("inf") for v in expected] == \
        result.values.tolist()  # fmt: skip
    actions = [mdp.action_of(int(c)) if c >= 0 else None for c in policy]
    if direction == "max":
        assert result.values.tolist() == [np.inf, np.inf, np.inf, 5.0, 0.0, np.inf, np.inf]
        # back/ret stay in the cycle; on heads for it; trap is the first choice staying put
        assert actions == ["back", "ret", "on", "walk", None, "trap", "start"]
    else:
        assert result.values.tolist() == [2.0, 2.0, 2.0, 5.0, 0.0, np.inf, np.inf]
        # s5 and s6 miss "done" whatever they do: their first choice
        assert actions == ["go", "ret", "skip", "walk", None, "trap", "start"]


@pytest.mark.parametrize(
    ("model", "target", "actions"),
    [
        # found by fuzzing: stay loops forever at reward 1
        ("[go] s=0 -> (s'=1);\n  [stay] s=0 -> (s'=0);\n  [done] s=1 -> true;", 1,
         ["stay", None]),
        # back/ret cycle; go reaches s=2 with probability 1/2
        ("[go] s=0 -> 1/2:(s'=1) + 1/2:(s'=2);\n  [back] s=0 -> (s'=1);\n"
         "  [ret] s=1 -> (s'=0);\n  [done] s=2 -> true;", 2, ["back", "ret", None]),
    ],
    ids=["loop", "cycle"],
)  # fmt: skip
def test_rmax_infinity_decided_by_the_graph_alone_has_a_policy(
    model: str, target: int, actions: list[str | None]
) -> None:
    """No state left to solve, yet the policy must miss the target where Rmax is infinite."""
    text = f"mdp\nmodule m\n  s : [0..{target}] init 0;\n  {model}\nendmodule\n" \
        'rewards "r"\n  s=0 : 1;\nendrewards\n'  # fmt: skip
    loaded = load_model(SourceText(text, "inf.nm"))
    mdp = loaded.mdp
    prop = parse_property_text(f'R{{"r"}}max=? [ F s={target} ]', loaded)[0]
    result = check_property(prop, Options())
    assert result.reward is not None and result.reward.method == "graph"
    policy = result.reward.policy
    assert [mdp.action_of(int(c)) if c >= 0 else None for c in policy] == actions
    state_rewards, action_rewards = loaded.rewards["r"]
    attained = policy_reward_values(mdp, state_rewards, action_rewards, result.reward.target,
                                    policy)  # fmt: skip
    assert np.isinf(attained[:-1]).all() and np.isinf(result.values[:-1]).all()


def test_policy_reward_values_needs_a_choice_outside_the_targets() -> None:
    model = load_model(SourceText(ZERO_LOOP, "loop.nm"))
    mdp = model.mdp
    state_rewards, action_rewards = model.rewards["cost"]
    target = mdp.labels["done"].copy()
    policy = np.where(target, -1, mdp.choice_start[:-1])
    values = policy_reward_values(mdp, state_rewards, action_rewards, target, policy)
    assert np.isinf(values[0]) and values[3] == 0.0  # stay at x=0 forever
    policy[1] = -1
    with pytest.raises(ValueError, match=r"no choice of state \(x=1\)"):
        policy_reward_values(mdp, state_rewards, action_rewards, target, policy)
    policy[1] = 0  # a choice of x=0
    with pytest.raises(ValueError, match=r"no choice of state \(x=1\)"):
        policy_reward_values(mdp, state_rewards, action_rewards, target, policy)


def free_region_rmin(**options) -> tuple[Model, object]:
    model = load_model(SourceText(FREE_REGION, "free.nm"))
    prop = parse_property_text('R{"r2"}min=? [ F "goal" ]', model)[0]
    return model, check_property(prop, Options(method="pi", exact=False, **options))


def test_rmin_leaves_gains_below_the_claimed_precision(monkeypatch) -> None:
    """On the free region the states far above the diagonal gain 1e-30 to 1e-74 a round: real
    gains, far below any precision claimed. Chasing them took 60 rounds, one state further
    each, into a policy that dawdles for 10^17 steps; left alone, a few rounds suffice."""
    _, result = free_region_rmin()
    assert result.reward is not None and result.reward.stats["iterations"] <= 10
    assert result.solved.precision.kind == "verified"
    monkeypatch.setattr(iterate, "NEGLIGIBLE_GAIN", 0.0)
    _, chased = free_region_rmin()
    assert chased.reward is not None and chased.reward.stats["iterations"] > 40
    assert np.max(np.abs(chased.values - result.values)) <= result.solved.precision.bound


def test_rmin_states_of_reward_zero_are_decided_by_the_graph() -> None:
    """The top row reaches the goal by free choices (east along it): Prob1E over the choices of
    reward 0 decides them, exactly 0, with choices of reward 0 that reach the goal."""
    model, result = free_region_rmin()
    reward = result.reward
    assert reward is not None and reward.zero is not None
    mdp = model.mdp
    names = [v.name for v in mdp.variables]
    top = (mdp.state_values[:, names.index("y")] == 100) & ~reward.target
    np.testing.assert_array_equal(reward.zero, top)
    assert np.all(result.values[top] == 0.0)
    state_rewards, action_rewards = model.rewards["r2"]
    attained = policy_reward_values(mdp, state_rewards, action_rewards, reward.target,
                                    reward.policy)  # fmt: skip
    chosen = reward.policy[top]
    assert np.all(state_rewards[top] + action_rewards[chosen] == 0.0)
    assert np.all(np.abs(attained[top]) <= 1e-15)
    assert np.max(np.abs(attained - result.values)) <= result.solved.precision.bound


def test_rmax_states_that_cannot_earn_are_decided_by_the_graph() -> None:
    """Rmax: from x=2 no choice of positive reward can be reached before the target."""
    model = load_model(SourceText(ZERO_LOOP.replace("[stay] x=0", "[stay] x=0 & false"), "m.nm"))
    prop = parse_property_text('R{"cost"}max=? [ F "done" ]', model)[0]
    result = check_property(prop, Options(exact=False))
    reward = result.reward
    assert reward is not None and reward.zero is not None
    assert np.flatnonzero(reward.zero).tolist() == [2] and result.values[2] == 0.0
    # x=0: try (1), then x=1 pays 4 (going back would be worth 2) or x=2 ends: 1 + (4 + 0) / 2
    assert result.values[0] == pytest.approx(3.0, abs=1e-12)


@pytest.mark.parametrize("path", ["steps", "guess"])
def test_rmin_certificate_clips_its_bound_at_zero(path: str, monkeypatch) -> None:
    """The certificate's lower bound v - c W, or a guess v - e, is clipped at 0, where no
    minimum lies below: the tiny states far above the diagonal, every choice within rounding
    of the best there, then need nothing (taking their choices into W made it infinite; a
    guess failed there). Each way alone certifies the free region; the steps without the
    clipping do not."""
    if path == "steps":  # no value iteration, no guesses: the steps must do
        monkeypatch.setattr(optimality, "_iterated_bound", lambda *a, **k: (np.inf, 0, None))
        monkeypatch.setattr(optimality, "_guessed_bound", lambda *a, **k: (None, 0.0, 0))
    else:  # no steps: the guess must do
        monkeypatch.setattr(optimality, "_most_steps", lambda *a, **k: "not found")
    _, result = free_region_rmin()
    precision = result.solved.precision
    assert precision.kind == "verified" and precision.bound < 1e-9, precision
    if path == "guess":
        assert "below the values" in str(precision) and "a lower bound" in str(precision)
        return
    most_steps = optimality._most_steps
    monkeypatch.setattr(optimality, "_most_steps", lambda *a: most_steps(*a[:6], room=None))
    _, unclipped = free_region_rmin()
    assert unclipped.solved.precision.kind == "policy"
