"""`ridegen check` end to end: the paper's examples against PRISM's logs and Storm."""

from __future__ import annotations

import json
import random
import re
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pydot
import pytest
from check_models import RARE_RUN, STAY_OR_GO
from conftest import FREE_REGION, MODELS, PROJECT, REFERENCE, check_json, run
from generators import random_reward_model, stiffen
from references import QVBS, qvbs_reference, storm_values_by_valuation, valuation_key

from ridegen.files import read_source
from ridegen.prism import load_model

LOGS = REFERENCE / "prism-logs"


def storm_values(model: Path, prop: str, exact: bool = False) -> list:
    """Storm's values per state of a ridegen export, in ridegen's order (by the value of s)."""
    values = storm_values_by_valuation(model, prop, exact)
    return [values[key] for key in sorted(values)]


# ---------------------------------------------------------------------------------------------
# Fig. 3


def test_fig3_value_and_policy() -> None:
    data = check_json(str(MODELS / "fig3.nm"), str(MODELS / "fig3.pctl"))
    prop = data["properties"][0]
    assert prop["result_exact"] == "14/25"
    assert prop["values_exact"] == ["14/25", "14/25", "1", "0"]
    assert prop["precomputation"] == {"yes": 1, "no": 1, "maybe": 2}
    policy = {row["state"]: row["action"] for row in prop["policy"]}
    assert policy["q0"] == "a1"
    assert policy["q1"] == "a3"  # a4 is tight in the LP but never reaches R2


def test_fig3_text_output() -> None:
    code, out, _ = run("check", str(MODELS / "fig3.nm"), str(MODELS / "fig3.pctl"))
    assert code == 0
    assert 'Model checking: "reach": Pmax=? [ !"is_R3" U "is_R2" ]' in out
    assert "Result: 0.56 (exact: 14/25)" in out
    lines = out.splitlines()
    assert any(line.split()[:2] == ["q1", "a3"] for line in lines)


def test_fig3_props_match_prism_logs() -> None:
    """Every property of PRISM's fig3.props gives PRISM's result (fig3.exact.log)."""
    data = check_json(str(LOGS / "fig3.nm"), str(LOGS / "fig3.props"))
    results = [p.get("result_exact", p.get("result")) for p in data["properties"]]
    # From fig3.exact.log (14/25, 0, 14/25, false, false) and fig3.default.log (U<=2: 0.56).
    assert results[0] == "14/25"
    assert results[1] == "0"
    assert results[2] == "14/25"
    assert results[3] == "14/25"  # PRISM's 0.56, exact
    assert results[4] is False and results[5] is False


def test_fig3_strategy_matches_prism_export(tmp_path: Path) -> None:
    target = tmp_path / "fig3.strat.txt"
    code, _, err = run(
        "check", str(LOGS / "fig3.nm"), str(LOGS / "fig3.props"), "--property", "1",
        "--export-strategy", str(target), "--policy", "none",
    )  # fmt: skip
    assert code == 0, err
    assert target.read_text() == (LOGS / "fig3.strat.txt").read_text()


# ---------------------------------------------------------------------------------------------
# RIDE


@pytest.fixture(scope="module")
def ride_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("ride") / "ride.nm"
    code, _, err = run("export", str(MODELS / "ride.yaml"), "-o", str(target))
    assert code == 0, err
    return target


SPECIFICATIONS = {
    "spec1": 'Pmax=? [ ("is_S" | ("is_R" & "is_M")) U "is_D" ]',
    "spec2": 'Pmax=? [ ("is_S" | "is_R") U "is_D" ]',
}


@pytest.mark.parametrize("name", sorted(SPECIFICATIONS))
def test_ride_matches_storm_in_every_state(ride_model: Path, name: str) -> None:
    data = check_json(str(ride_model), str(MODELS / "ride.pctl"), "--property", name)
    prop = data["properties"][0]
    ours = prop["values"]
    theirs = storm_values(ride_model, SPECIFICATIONS[name])
    assert len(ours) == len(theirs) == 34
    for state, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        assert abs(a - b) <= 1e-9, (state, a, b)
    exact = storm_values(ride_model, SPECIFICATIONS[name], exact=True)
    assert [Fraction(v) for v in prop["values_exact"]] == exact


@pytest.mark.parametrize("direction", ["max", "min"])
def test_a_random_city_matches_storm_and_its_policy_attains_the_values(
    tmp_path: Path, direction: str
) -> None:
    """An irregular road network (3- and 4-way intersections, dead ends), exported and checked
    as a user would: every state's value equals Storm's, exactly and in floating point, and the
    policy's own chain, solved by Storm, has those values."""
    from check_models import restricted, storm_mdp
    from check_models import storm_values as storm_mdp_values
    from references import policy_iteration

    from ridegen.environment import format_road_map
    from ridegen.synthetic import city_road_map, synthetic_road_map

    environment = tmp_path / "city.yaml"
    road_map = synthetic_road_map(city_road_map(60, seed=60), seed=61)
    environment.write_text(format_road_map(road_map, "a city of 60 intersections"))
    model = tmp_path / "city.nm"
    code, _, err = run("export", str(environment), "-o", str(model))
    assert code == 0, err
    prop = f'P{direction}=? [ "is_S" U "is_D" ]'
    result = check_json(str(model), "--prop", prop)["properties"][0]
    ours = result["values"]
    assert 0.05 < result["result"] < 0.95 if direction == "max" else result["result"] < 1e-6
    theirs = storm_values(model, prop)
    assert len(ours) == len(theirs) > 400
    assert max(abs(a - b) for a, b in zip(ours, theirs, strict=True)) <= 1e-9
    assert [Fraction(v) for v in result["values_exact"]] == storm_values(model, prop, exact=True)
    mdp = load_model(read_source(str(model))).mdp
    action = {row["state"]: row["action"] for row in result["policy"]}
    chosen = [action.get(mdp.state_name(s)) for s in mdp.choice_state.tolist()]
    allowed = np.array(
        [a is None or mdp.action_of(c) == a for c, a in enumerate(chosen)], dtype=bool
    )
    safe, goal = mdp.labels["is_S"], mdp.labels["is_D"]
    free = np.bincount(mdp.choice_state[allowed], minlength=mdp.n_states) > 1
    assert not np.any(free & safe & ~goal)  # a choice wherever the formula leaves one to make
    chain = storm_mdp(restricted(mdp, allowed), safe, goal)
    attained = storm_mdp_values(chain, direction == "max", environment=policy_iteration())
    assert max(abs(a - b) for a, b in zip(ours, attained, strict=True)) <= 1e-9


# The likeliest first step (to x=1, 0.6) leads to paths of at most 0.6 * 0.55 * 0.1; the most
# likely path goes through x=2 (0.4). Following likeliest steps from x=1 loops at x=3.
ROUTE_MODEL = """mdp
module m
  x : [0..4] init 0;
  [go] x=0 -> 0.6:(x'=1) + 0.4:(x'=2);
  [go] x=1 -> 0.45:(x'=4) + 0.55:(x'=3);
  [go] x=2 -> 1:(x'=4);
  [go] x=3 -> 0.9:(x'=3) + 0.1:(x'=4);
  [] x=4 -> true;
endmodule
label "goal" = x=4;
"""


def test_route_is_the_most_likely_path(tmp_path: Path) -> None:
    model = tmp_path / "route.nm"
    model.write_text(ROUTE_MODEL)
    data = check_json(str(model), "--prop", 'Pmax=? [ F "goal" ]')
    prop = data["properties"][0]
    assert prop["route"] == ["(x=0)", "(x=2)", "(x=4)"]
    assert prop["route_probability"] == 0.4
    # a path through x=1 and x=3 (0.6 * 0.55 * 0.1) is less likely than through x=1 (0.27)
    model.write_text(ROUTE_MODEL.replace("0.6:(x'=1) + 0.4:(x'=2)", "0.7:(x'=1) + 0.3:(x'=2)"))
    prop = check_json(str(model), "--prop", 'Pmax=? [ F "goal" ]')["properties"][0]
    assert prop["route"] == ["(x=0)", "(x=1)", "(x=4)"]
    assert abs(prop["route_probability"] - 0.7 * 0.45) < 1e-15


def test_ride_routes_are_the_papers(ride_model: Path) -> None:
    data = check_json(str(ride_model), str(MODELS / "ride.pctl"))
    routes = {p["name"]: p["route"] for p in data["properties"]}
    regions = {name: [route[0].split("-")[0]] + [s.split("-")[1] for s in route]
               for name, route in routes.items()}  # fmt: skip
    assert regions["spec2"] == ["R1", "I2", "R3", "I1", "R5", "I4", "R8", "I5", "R9"]
    assert regions["spec1"] == ["R1", "I2", "R4", "I3", "R7", "I5", "R9"]
    code, out, _ = run("check", str(ride_model), str(MODELS / "ride.pctl"))
    assert code == 0
    assert "Route (most likely path under the policy): R1 I2 R3 I1 R5 I4 R8 I5 R9" in out
    assert "  R1-I2  GoRight" in out


# ---------------------------------------------------------------------------------------------
# Benchmarks of the QVBS with reference values


@pytest.mark.parametrize(
    ("folder", "model", "props", "constants"),
    [
        ("consensus", "consensus.2.prism", "consensus.props", (("K", 2),)),
        ("consensus", "consensus.2.prism", "consensus.props", (("K", 4),)),
        ("pacman", "pacman.nm", "pacman.props", (("MAXSTEPS", 5),)),
    ],
)
def test_qvbs_reference_values(folder: str, model: str, props: str, constants: tuple) -> None:
    reference = qvbs_reference(folder, {k: str(v) for k, v in constants})
    options = [f"--const={k}={v}" for k, v in constants]
    code, out, err = run("check", str(QVBS / folder / model), str(QVBS / folder / props),
                         *options, "--json", "-")  # fmt: skip
    data = json.loads(out)
    checked = 0
    for prop in data["properties"]:
        expected = reference[prop["name"]]
        if prop["kind"] == "reward":  # floats from a linear solve (see test_rewards.py)
            assert prop["result"] == pytest.approx(float(expected), rel=1e-9), prop["name"]
            checked += 1
            continue
        value = prop.get("result_exact", prop["result"])
        if isinstance(expected, bool):
            assert value is expected, prop["name"]
        else:
            assert Fraction(value) == expected, prop["name"]
        checked += 1
    assert checked == len(data["properties"])
    assert code == 0, err


# ---------------------------------------------------------------------------------------------
# policies where every choice, or only some, attain the value


def test_infinite_reward_policy_in_table_json_and_strategy(tmp_path: Path) -> None:
    """Rmax = Infinity at s=0 is attained by stay (go gives 1, drop 1 or infinity); s=3 misses
    s=1 whatever it does. Every non-target state gets a choice in all three outputs."""
    model = tmp_path / "stay.nm"
    model.write_text(STAY_OR_GO)
    strategy = tmp_path / "stay.strat"
    prop = 'R{"r"}max=? [ F s=1 ]'
    code, out, err = run("check", str(model), "--prop", prop, "--export-strategy", str(strategy))
    assert code == 0, err
    assert "Result: Infinity (exact)" in out
    assert "  (s=0)  stay    Infinity\n" in out and "  (s=3)  lost    Infinity\n" in out
    assert strategy.read_text() == "(0)=stay\n(2)=left\n(3)=lost\n"
    entry = check_json(str(model), "--prop", prop)["properties"][0]
    assert [row["action"] for row in entry["policy"]] == ["stay", None, "left", "lost"]
    assert entry["values"] == ["Infinity", 0.0, 0.0, "Infinity"]
    # Rmin: s=0 goes (1); s=3 misses s=1 under any choice: its first
    code, out, err = run("check", str(model), "--prop", 'R{"r"}min=? [ F s=1 ]',
                         "--export-strategy", str(strategy))  # fmt: skip
    assert code == 0, err
    assert "  (s=3)  lost    Infinity\n" in out
    assert strategy.read_text() == "(0)=go\n(2)=left\n(3)=lost\n"


def test_probability_policy_where_every_choice_attains_the_value(tmp_path: Path) -> None:
    """Pmax = 0 at s=3 and Pmin = 1 at s=2 hold under any choice: the first is still given."""
    model = tmp_path / "stay.nm"
    model.write_text(STAY_OR_GO)
    entry = check_json(str(model), "--prop", "Pmax=? [ F s=1 ]")["properties"][0]
    assert entry["values"] == [1.0, 1.0, 1.0, 0.0]
    assert [row["action"] for row in entry["policy"]] == ["go", None, "left", "lost"]
    strategy = tmp_path / "pmin.strat"
    code, out, err = run("check", str(model), "--prop", "Pmin=? [ F s=1 ]",
                         "--export-strategy", str(strategy))  # fmt: skip
    assert code == 0, err
    assert "  (s=2)  left    1.000000\n" in out
    assert strategy.read_text() == "(0)=stay\n(2)=left\n(3)=lost\n"


def test_wording_of_reward_results_and_policy_headings(tmp_path: Path) -> None:
    model = tmp_path / "stay.nm"
    model.write_text(STAY_OR_GO)
    expected = {
        'R{"r"}<=3 [ F s=1 ]': "Result: false (Rmax = Infinity in the initial state)",
        'R{"r"}>=3 [ F s=1 ]': "Result: false (Rmin = 1 in the initial state)",
        "P>=1 [ F s=1 ]": "Result: false (Pmin = 0 in the initial state)",
        'R{"r"}max=? [ C<=3 ]': "value = maximal expected cumulative reward within 3 steps):",
        'R{"r"}min=? [ I=2 ]': "value = minimal expected instantaneous reward at step 2):",
        "Pmax=? [ F<=2 s=1 ]": "value = maximal probability within 2 steps):",
        'R{"r"}min=? [ F s=1 ]': "value = expected reward until the target under it):",
        "Pmax=? [ F s=1 ]": "value = probability under it):",
    }
    for prop, line in expected.items():
        code, out, err = run("check", str(model), "--prop", prop)
        assert code == 0, err
        assert line in out, (prop, out)
        if "step" in line:
            assert "steps to go is reported" in out, (prop, out)


# ---------------------------------------------------------------------------------------------
# errors and real processes


def test_parse_error_in_model_names_position(tmp_path: Path) -> None:
    code, _, err = run("check", str(LOGS / "syntax_error.nm"), "--prop", "Pmax=? [ F x=2 ]")
    assert code == 2
    assert "syntax_error.nm:4:30: error:" in err
    assert "^" in err and "Traceback" not in err


def test_bad_sum_is_prisms_error() -> None:
    code, _, err = run("check", str(LOGS / "bad_sum.nm"), "--prop", "Pmax=? [ F x=2 ]")
    assert code == 2
    assert "bad_sum.nm:4:2: error: Probabilities in command 1" in err


def test_property_errors(tmp_path: Path) -> None:
    code, _, err = run("check", str(LOGS / "fig3.nm"), "--prop", 'Pmax=? [ F "nowhere" ]')
    assert code == 2
    assert '--prop:1:12: error: unknown label "nowhere"' in err
    code, _, err = run("check", str(LOGS / "fig3.nm"), "--prop", "Pmax=? [ F y=2 ]")
    assert code == 2 and "unknown identifier 'y'" in err
    code, _, err = run("check", str(LOGS / "fig3.nm"), "--prop", "Pmax=? [ F q+1 ]")
    assert code == 2 and "Boolean" in err
    code, _, err = run("check", str(LOGS / "fig3.nm"), "--prop", "Pmax=? [ F q=1 ")
    assert code == 2
    assert "--prop:1:15: error: syntax error: unexpected end of input, expected ']'" in err


def test_undefined_constant() -> None:
    code, _, err = run("check", str(QVBS / "consensus" / "consensus.2.prism"),
                       str(QVBS / "consensus" / "consensus.props"))  # fmt: skip
    assert code == 2
    assert "K" in err and "Traceback" not in err


def test_missing_files_and_no_properties() -> None:
    code, _, err = run("check", "no-such-model.nm", "--prop", "Pmax=? [ F true ]")
    assert code == 2 and "does not exist" in err
    code, _, err = run("check", str(LOGS / "fig3.nm"))
    assert code == 2 and "no properties" in err


def test_real_process_exit_codes(tmp_path: Path) -> None:
    command = [sys.executable, "-m", "ridegen", "check"]
    ok = subprocess.run(
        [*command, str(MODELS / "fig3.nm"), str(MODELS / "fig3.pctl")],
        capture_output=True, text=True, cwd=PROJECT, check=False,
    )  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    assert "Result: 0.56 (exact: 14/25)" in ok.stdout
    bad = subprocess.run(
        [*command, str(LOGS / "syntax_error.nm"), "--prop", "P>=1 [ F true ]"],
        capture_output=True, text=True, cwd=PROJECT, check=False,
    )  # fmt: skip
    assert bad.returncode == 2
    assert "Traceback" not in bad.stderr
    assert bad.stderr.startswith(f"{LOGS / 'syntax_error.nm'}:4:30: error:")


def test_huge_step_bounds_answer_at_once(tmp_path: Path) -> None:
    """Step bounds of 10^9 in a real process: backward induction stops where the values stop
    changing (Fig. 3 after two steps, STAY_OR_GO after one) instead of running for hours."""
    model = tmp_path / "stay_or_go.nm"
    model.write_text(STAY_OR_GO)
    command = [sys.executable, "-m", "ridegen", "check", "--policy", "none"]
    fig3 = subprocess.run(
        [*command, str(MODELS / "fig3.nm"), "--prop", 'Pmax=? [ !"is_R3" U<=1000000000 "is_R2" ]'],
        capture_output=True, text=True, cwd=PROJECT, check=False, timeout=120,
    )  # fmt: skip
    assert fig3.returncode == 0, fig3.stderr
    assert "Result: 0.56 (exact: 14/25)" in fig3.stdout
    assert "no value changes after 2 steps" in fig3.stdout
    rewards = subprocess.run(
        [*command, str(model), "--prop", 'R{"r"}min=? [ C<=1000000000 ]',
         "--prop", 'R{"r"}max=? [ I=1000000000 ]'],
        capture_output=True, text=True, cwd=PROJECT, check=False, timeout=120,
    )  # fmt: skip
    assert rewards.returncode == 0, rewards.stderr
    assert re.findall(r"Result: (\S+)", rewards.stdout) == ["1.0", "1.0"]  # go; stay


def test_cli_constants_match_the_stages() -> None:
    """cli.py keeps copies so that `ridegen --help` need not import numpy and scipy."""
    import ridegen.cli
    from ridegen.check.reach import METHODS
    from ridegen.prism import DEFAULT_MAX_STATES

    assert ridegen.cli.METHODS == METHODS
    assert ridegen.cli.DEFAULT_MAX_STATES == DEFAULT_MAX_STATES


# ---------------------------------------------------------------------------------------------
# --dot: the policy as a picture


def dot_graph(text: str) -> tuple[dict[str, dict], list[tuple[str, str, dict]]]:
    """Nodes (name -> attributes) and edges of a DOT text, as Graphviz's grammar reads it."""
    (graph,) = pydot.graph_from_dot_data(text)
    nodes = {n.get_name(): n.get_attributes() for n in graph.get_nodes()}
    nodes.pop("graph", None)  # the title
    nodes.pop("node", None)
    nodes.pop("edge", None)
    edges = [(e.get_source(), e.get_destination(), e.get_attributes()) for e in graph.get_edges()]
    return nodes, edges


def test_fig3_policy_picture(tmp_path: Path) -> None:
    """Fig. 3's optimal policy: q0 -a1-> q1 -a3-> q2 (14/25) or q3 (11/25), the route in blue."""
    picture = tmp_path / "fig3.dot"
    code, _, err = run("check", str(MODELS / "fig3.nm"), str(MODELS / "fig3.pctl"),
                       "--dot", str(picture))  # fmt: skip
    assert code == 0, err
    nodes, edges = dot_graph(picture.read_text())
    assert nodes["s0"]["label"] == '"q0\\n0.560000 = 14/25"'
    assert nodes["s2"]["peripheries"] == "2" and nodes["s3"]["fillcolor"] == '"#f4cccc"'
    by_pair = {(a, b): attributes for a, b, attributes in edges}
    assert ("start", "s0") in by_pair
    assert by_pair[("s0", "s1")]["label"] == '"a1"'
    (choice,) = [b for a, b in by_pair if a == "s1"]
    assert by_pair[("s1", choice)]["label"] == '"a3"'
    assert by_pair[(choice, "s2")]["label"] == '"14/25"'
    assert by_pair[(choice, "s3")]["label"] == '"11/25"'
    route = {pair for pair, attributes in by_pair.items() if "penwidth" in attributes}
    assert route == {("s0", "s1"), ("s1", choice), (choice, "s2")}


def test_ride_policy_picture_is_the_policy(ride_model: Path, tmp_path: Path) -> None:
    """Every state the policy reaches, its chosen action, and its outcomes summing to one."""
    picture = tmp_path / "ride.dot"
    code, _, err = run("check", str(ride_model), str(MODELS / "ride.pctl"), "--property", "spec2",
                       "--dot", str(picture))  # fmt: skip
    assert code == 0, err
    entry = check_json(str(ride_model), str(MODELS / "ride.pctl"), "--property", "spec2")
    entry = entry["properties"][0]
    mdp = load_model(read_source(ride_model)).mdp
    action = {row["state"]: row["action"] for row in entry["policy"]}
    reached, frontier = {mdp.initial_state}, [mdp.initial_state]
    while frontier:
        state = frontier.pop()
        name = mdp.state_name(state)
        if action[name] is None:
            continue
        (choice,) = [c for c in mdp.choices_of(state) if mdp.action_of(c) == action[name]]
        for target in mdp.distribution(choice):
            if target not in reached:
                reached.add(target)
                frontier.append(target)
    nodes, edges = dot_graph(picture.read_text())
    states = {name for name in nodes if re.fullmatch(r"s\d+", name)}
    assert states == {f"s{s}" for s in reached}
    for name in states:
        state = int(name[1:])
        label = nodes[name]["label"].strip('"').split("\\n")
        assert label[0] == mdp.state_name(state)
        assert float(label[1].split(" = ")[0]) == pytest.approx(entry["values"][state], abs=5e-7)
        out = [(b, attributes) for a, b, attributes in edges if a == name]
        if action[label[0]] is None:
            assert out == []
            continue
        ((head, attributes),) = out
        assert attributes["label"] == f'"{action[label[0]]}"'
        if head.startswith("c"):
            outcomes = [Fraction(at["label"].strip('"')) for a, _, at in edges if a == head]
            assert sum(outcomes) == 1


def test_policy_picture_errors(tmp_path: Path) -> None:
    fig3 = str(MODELS / "fig3.nm")
    code, _, err = run("check", fig3, "--prop", 'Pmax=? [ F "is_R2" ]', "--prop",
                       'Pmin=? [ F "is_R2" ]', "--dot", str(tmp_path / "p.dot"))  # fmt: skip
    assert code == 2 and "--dot needs exactly one property with a policy, found 2" in err
    code, _, err = run("check", fig3, "--prop", 'Pmax=? [ F "is_R2" ]', "--dot", "-",
                       "--json", "-")  # fmt: skip
    assert code == 2 and "--json and --dot both write to standard output" in err
    # larger policies are drawn around their route: tests/test_report.py


def test_policy_outputs_that_cannot_be_written_are_refused_before_checking(
    tmp_path: Path,
) -> None:
    fig3 = str(MODELS / "fig3.nm")
    both = ["--prop", 'Pmax=? [ F "is_R2" ]', "--prop", 'Pmin=? [ F "is_R2" ]']
    stepped = ["--prop", 'Pmax=? [ F "is_R2" ]', "--prop", 'Pmax=? [ F<=3 "is_R2" ]']
    for props, found in [(both, 2), (stepped[2:], 0)]:
        for option in ("--export-strategy", "--dot"):
            json_file = tmp_path / "all.json"
            code, out, err = run("check", fig3, *props, "--json", str(json_file), option,
                                 str(tmp_path / "policy"))  # fmt: skip
            assert code == 2 and f"{option} needs exactly one property with a policy, " in err
            assert f"found {found}" in err and "Result" not in out
            assert not json_file.exists() and not (tmp_path / "policy").exists()
    code, out, _ = run("check", fig3, *stepped, "--export-strategy", str(tmp_path / "s"))
    assert code == 0 and out.count("Result") == 2 and (tmp_path / "s").exists()
    constant = tmp_path / "constant.nm"
    constant.write_text((MODELS / "fig3.nm").read_text() + "const int K;\n")
    code, out, err = run("check", str(constant), *both[:2], "-c", "K=1:1:2", "--dot",
                         str(tmp_path / "d"))  # fmt: skip
    assert code == 2 and "--dot needs one run" in err and "Result" not in out
    # a property that has a policy but fails in the check: refused after it
    negative = tmp_path / "negative.nm"
    negative.write_text((MODELS / "fig3.nm").read_text() + 'rewards "r" true : -1; endrewards\n')
    code, out, err = run("check", str(negative), "--prop", 'R{"r"}max=? [ F "is_R2" ]',
                         "--export-strategy", str(tmp_path / "r"))  # fmt: skip
    assert code == 2 and "negative rewards are not supported" in err
    assert "--export-strategy needs exactly one property with a policy, found 0" in err


def test_policy_picture_to_standard_output_replaces_the_text_report(tmp_path: Path) -> None:
    """A file name with a line break stays inside its comment: it cannot inject DOT."""
    model = tmp_path / "fig\n3 -> s9.nm"
    model.write_text((MODELS / "fig3.nm").read_text())
    code, out, err = run("check", str(model), str(MODELS / "fig3.pctl"), "--dot", "-")
    assert code == 0, err
    assert out.startswith("// ridegen") and "Result:" not in out
    nodes, _ = dot_graph(out)
    assert sorted(nodes) == ["c2", "s0", "s1", "s2", "s3", "start"]
    assert all(line.startswith(("//", "digraph", "  ", "}")) for line in out.splitlines())


def test_strategy_to_standard_output_is_the_strategy_alone() -> None:
    code, out, err = run("check", str(LOGS / "fig3.nm"), str(LOGS / "fig3.props"),
                         "--property", "1", "--export-strategy", "-")  # fmt: skip
    assert code == 0, err
    assert out == (LOGS / "fig3.strat.txt").read_text()


def test_an_experiment_as_json_on_standard_output_is_json_alone() -> None:
    model = str(REFERENCE / "qvbs" / "consensus" / "consensus.2.prism")
    code, out, err = run("check", model, "--prop", 'Pmin=? [ F "finished" ]', "--const",
                         "K=2:2:4", "--json", "-")  # fmt: skip
    assert code == 0, err
    runs = json.loads(out)["experiment"]
    assert [run["constants"] for run in runs] == [{"K": "2"}, {"K": "4"}]


def test_experiment_errors_name_their_run_and_ranges_their_fault(tmp_path: Path) -> None:
    model = tmp_path / "k.nm"
    model.write_text(
        "mdp\nconst int K;\nmodule m\n  x : [0..3] init 0;\n  [a] x<3 -> (x'=x+1);\n"
        "  [b] x=3 -> (x'=min(K,3));\nendmodule\n"
    )
    prop = ["--prop", "Pmax=? [ F x=3 ]"]
    code, out, err = run("check", str(model), *prop, "-c", "K=3:-2:-3")
    assert code == 2 and "Result: 1" in out  # K=3 and K=1 ran
    assert "outside x's range [0..3] in state (x=3) (in the run with K=-1)" in err, err
    code, _, err = run("check", str(model), *prop, "-c", "K=1:0:3")
    assert code == 2 and "K=1:0:3: the step of a range low:step:high must not be 0" in err
    code, _, err = run("check", str(model), *prop, "-c", "K=3:1:1")
    assert code == 2 and "K=3:1:1: the range 3:1:1 is empty" in err
    code, _, err = run("check", str(model), *prop, "-c", "K=-1")  # one run: no run named
    assert code == 2 and err.count("(in the run") == 0 and "outside x's range" in err


def test_a_property_chosen_by_its_quoted_name() -> None:
    for key in ('"reach"', "reach", "1"):
        code, out, err = run("check", str(LOGS / "fig3.nm"), str(LOGS / "fig3.props"), "-P", key)
        assert code == 0 and out.count("Result") == 1 and "reach" in out, (key, err)


def test_floating_results_on_dyadic_models_are_the_rounded_fractions() -> None:
    """consensus K=16 with --no-exact: its probabilities are halves, so the doubles are the
    model's numbers, and the refinement in extended precision gives each result as the double
    nearest the exact fraction, with a bound to match (3.7e-12 with double residuals alone,
    an error of 2 units in the last place). The bound also covers the distance to the optimum:
    each choice's Bellman gain, known to about 1e-18 in extended precision, over the 3,000
    expected steps of the competing choices, within 2e-14."""
    model = str(QVBS / "consensus" / "consensus.2.prism")
    props = str(QVBS / "consensus" / "consensus.props")
    results = {}
    for exact in ("--exact", "--no-exact"):
        code, out, err = run("check", model, props, "--const", "K=16", exact, "--policy",
                             "none", "--json", "-")  # fmt: skip
        assert code == 0, err
        results[exact] = {p["name"]: p for p in json.loads(out)["properties"]}
    floating = 0
    for name, prop in results["--no-exact"].items():
        if prop.get("precision_kind") != "verified":
            continue
        floating += 1
        exact = Fraction(results["--exact"][name]["result_exact"])
        assert prop["result"] == float(exact), name
        assert abs(Fraction(prop["result"]) - exact) <= prop["precision_bound"], name
        assert prop["precision_bound"] <= 2e-14 * max(1.0, float(exact)), name
    assert floating >= 3


def test_other_tools_model_types_are_refused_by_name_and_stay_names(tmp_path: Path) -> None:
    automaton = tmp_path / "ma.nm"
    automaton.write_text("// a Storm model\nma\nmodule m\n  s : [0..1] init 0;\nendmodule\n")
    code, out, err = run("check", str(automaton), "--prop", "Pmax=? [ F s=1 ]")
    assert code == 2 and out == ""
    assert err.startswith(
        f"{automaton}:2:1: error: only MDPs are supported: this model is declared 'ma', "
        "a Markov automaton (a Storm model type)\n    2 | ma\n      | ^\nhint: ridegen checks "
        "Markov decision processes"
    ), err
    game = tmp_path / "game.nm"
    game.write_text("smg\nplayer p1 m endplayer\nmodule m s : bool; endmodule\n")
    finished = subprocess.run(
        [sys.executable, "-m", "ridegen", "check", str(game), "--prop", "Pmax=? [ F s ]"],
        capture_output=True, text=True, cwd=PROJECT, check=False,
    )  # fmt: skip
    assert finished.returncode == 2 and "Traceback" not in finished.stderr
    assert finished.stderr.startswith(
        f"{game}:1:1: error: only MDPs are supported: this model is declared 'smg', a stochastic "
        "multi-player game"
    )
    named = tmp_path / "named.nm"
    named.write_text(
        "mdp\nmodule m\n  ma : [0..2] init 0;\n  lts : bool;\n"
        "  [smg] ma<2 -> 0.5:(ma'=ma+1) + 0.5:(lts'=true);\nendmodule\n"
    )
    data = check_json(str(named), "--prop", "Pmax=? [ F ma=2 & !lts ]")
    assert data["properties"][0]["result_exact"] == "1/4"


def test_exact_results_beyond_4300_digits_are_printed(tmp_path: Path) -> None:
    """1500 steps of probability 1/1000: the value 10^-4500 has a 4501-digit denominator, which
    Python refuses to print by default (an internal error until ridegen lifted the limit)."""
    model = tmp_path / "thin.nm"
    model.write_text(
        "mdp\nmodule m\n  x : [0..1501] init 0;\n"
        "  [a] x<1500 -> 1/1000:(x'=x+1) + 999/1000:(x'=1501);\n"
        "  [b] x>=1500 -> true;\nendmodule\n"
    )
    prop = "Pmax=? [ F x=1500 ]"
    code, out, err = run("check", str(model), "--prop", prop, "--exact", "--policy", "none")
    assert code == 0, err
    assert "(exact: a fraction with a 4501-digit denominator (see --json))" in out
    code, out, err = run("check", str(model), "--prop", prop, "--exact", "--json", "-")
    assert code == 0, err
    assert Fraction(json.loads(out)["properties"][0]["result_exact"]) == Fraction(1, 1000**1500)
    log = tmp_path / "thin.log"
    log.write_text(f"PRISM\n=====\n\nModel checking: {prop}\n\nResult: 1/{1000**1500} (exact)\n")
    props = tmp_path / "thin.props"
    props.write_text(prop + "\n")
    code, out, err = run("diff", str(model), str(props), str(log))
    assert code == 0 and "1 agree" in out, out + err


def test_why_an_exact_model_got_floating_results_is_noted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the default does not try exact values on a model with exact probabilities (too
    many maybe states, or over its budget), the report says so and how to insist; a forced
    mode, and a model of floating probabilities, get no such note."""
    from ridegen.check import exact as exact_solver

    prop = 'Pmax=? [ !"is_R3" U "is_R2" ]'
    model = str(MODELS / "fig3.nm")
    code, out, _ = run("check", model, "--prop", prop)
    assert code == 0 and "exact:" in out and "floating point only" not in out
    monkeypatch.setattr(exact_solver, "AUTO_EXACT_STATES", 1)
    code, out, _ = run("check", model, "--prop", prop)
    assert code == 0, out
    maybe = int(re.search(r"maybe = (\d+)", out).group(1))  # type: ignore[union-attr]
    note = (
        f"Note: floating point only: {maybe} maybe states, more than the 1 the default tries "
        "exactly (--exact computes them anyway)\n"
    )
    assert note in out and "(exact:" not in out
    entry = check_json(model, "--prop", prop)["properties"][0]
    assert entry["notes"] == [note[len("Note: ") : -1]] and "result_exact" not in entry
    code, out, _ = run("check", model, "--prop", prop, "--exact")
    assert code == 0 and "floating point only" not in out and "(exact:" in out
    code, out, _ = run("check", model, "--prop", prop, "--no-exact")
    assert code == 0 and "floating point only" not in out
    monkeypatch.setattr(exact_solver, "AUTO_EXACT_STATES", 10**6)
    monkeypatch.setattr(exact_solver, "AUTO_EXACT_BUDGET", 1)
    code, out, _ = run("check", model, "--prop", prop)
    assert code == 0 and "Note: floating point only: exact values would need more than 1 bit" in out
    assert "(--exact computes them anyway)" in out
    floats = tmp_path / "floats.nm"
    floats.write_text(
        "mdp\nmodule m\n  x : [0..2] init 0;\n  [a] x=0 -> 0.3:(x'=1) + 0.7:(x'=2);\n"
        '  [] x>0 -> true;\nendmodule\nlabel "is_R2" = x=1;\nlabel "is_R3" = false;\n'.replace(
            "0.3", "pow(0.09, 0.5)"
        ).replace("0.7", "1-pow(0.09, 0.5)")
    )
    code, out, err = run("check", str(floats), "--prop", prop)
    assert code == 0, err
    assert "floating-point probabilities" in out and "floating point only" not in out


SYNCHRONISED_DECIMALS = """mdp
module a
  x : [0..1] init 0;
  [go] x=0 -> 0.0000001:(x'=1) + 0.9999999:(x'=0);
endmodule
module b
  y : [0..1] init 0;
  [go] y=0 -> 0.0000001:(y'=1) + 0.9999999:(y'=0);
endmodule
module c
  z : [0..1] init 0;
  [go] z=0 -> 0.000001:(z'=1) + 0.999999:(z'=0);
  [done] z=1 -> true;
endmodule
label "goal" = x=1 & y=1 & z=1;
"""


@pytest.mark.parametrize(
    ("text", "reason", "storm"),
    [
        # 1e-7 * 1e-7 * 1e-6: a denominator of 10^20, beyond int64
        (SYNCHRONISED_DECIMALS, "exact ones would need integers beyond 64 bits", True),
        (
            SYNCHRONISED_DECIMALS.replace("0.000001:", "log(4,2)/2000000:"),
            "some probability is not a rational number",
            False,
        ),
    ],
)
def test_why_a_model_has_floating_point_probabilities_is_said(
    tmp_path: Path, text: str, reason: str, storm: bool
) -> None:
    """The summary and --exact's refusal say why (decimals are exact, so "this model has
    none" would mislead), and point to Storm's exact engine where its integers would do."""
    model = tmp_path / "m.nm"
    model.write_text(text)
    prop = 'Pmax=? [ F "goal" ]'
    code, out, err = run("check", str(model), "--prop", prop, "--policy", "none")
    assert code == 0, out + err
    assert f"floating-point probabilities ({reason}" in out
    code, out, err = run("check", str(model), "--prop", prop, "--exact")
    assert code == 2 and "internal error" not in err
    assert f"this model's are floating-point: {reason}" in out + err
    assert ("storm --exact" in out + err) == storm
    if storm:  # the decimals are exact: three synchronised modules fit in int64 with 1e-6 each
        model.write_text(text.replace("0.0000001:", "0.000001:").replace("0.9999999", "0.999999"))
        code, out, err = run("check", str(model), "--prop", prop, "--policy", "none")
        assert code == 0 and "exact probabilities" in out, out + err


def test_stiff_models_beyond_int64_are_not_sent_to_the_exact_mode(tmp_path: Path) -> None:
    """Where the exact mode cannot take a model (its exact numbers beyond the builder's
    integers), a chain beyond what doubles can bound is not answered with "use the exact
    mode" alone: the refusal names Storm's exact engine, the unbounded result both."""
    model = tmp_path / "stiff.nm"
    model.write_text(stiffen(random_reward_model(random.Random(9000 + 3472))))
    prop = 'R{"r"}min=? [ F "goal" | "l0" ]'
    code, out, err = run("check", str(model), "--prop", prop, "--policy", "none")
    assert code == 2 and "internal error" not in err, out + err
    assert "too ill-conditioned for doubles" in out
    assert "hint: the exact mode cannot take this model" in out and "storm --exact" in out
    # all three coins at once: 1e-20 a step, 10^20 expected steps
    coins = "".join(
        f"module {m}\n  {v} : [0..1] init 0;\n"
        f"  [go] {v}=0 -> {p}:({v}'=1) + 1-{p}:({v}'=0);\n  [go] {v}=1 -> ({v}'=0);\nendmodule\n"
        for m, v, p in (("a", "x", "0.0000001"), ("b", "y", "0.0000001"), ("c", "z", "0.000001"))
    )
    model.write_text(
        "mdp\n" + coins + 'label "goal" = x=1 & y=1 & z=1;\nrewards "r"\n  true : 1;\nendrewards\n'
    )
    code, out, err = run("check", str(model), "--prop", 'Rmin=? [ F "goal" ]', "--policy", "none")
    assert code == 0, out + err
    assert "(exact ones would need integers beyond 64 bits" in out
    assert "(error not bounded)" in out and "else storm --exact)" in out


def test_a_chain_that_doubles_make_singular_is_a_clear_error(tmp_path: Path) -> None:
    """1 - 1e-17 is 1 as a double: the state that leaves with probability 1e-17 becomes
    absorbing, the chain singular. The property gets a message saying so (exit 2), not an
    internal error; the other properties are still checked."""
    model = tmp_path / "stiff.nm"
    model.write_text(
        "mdp\nmodule m\n  s : [0..1] init 0;\n"
        "  [a] s=0 -> 1e-17:(s'=1) + 1-1e-17:(s'=0);\n  [] s>0 -> true;\nendmodule\n"
        'rewards "r"\n  s=0 : 1/3;\nendrewards\nlabel "goal" = s=1;\n'
    )
    for method in ("auto", "pi", "lp"):
        code, out, err = run(
            "check", str(model), "--prop", 'Rmin=? [ F "goal" ]', "--prop",
            'Pmax=? [ F "goal" ]', "--method", method, "--policy", "none",
        )  # fmt: skip
        assert code == 2, (method, out, err)
        assert (
            "Error: the values cannot be computed in floating point: under the chosen policy "
            "some states leave with a probability that doubles round away (1 - 1e-17 is 1 as "
            "a double), which makes the chain singular"
        ) in out, out
        assert "internal error" not in err and "Result: 1.0 (exact: 1)" in out
    # with a decimal reward the exact mode solves it: 1 per step for 10^17 expected steps
    model.write_text(model.read_text().replace("1/3", "1"))
    for direction in ("min", "max"):
        prop = f'R{direction}=? [ F "goal" ]'
        code, out, err = run("check", str(model), "--prop", prop)
        assert code == 0, (out, err)
        storm = storm_values_by_valuation(model, prop, exact=True)[(("s", 0),)]
        assert storm == 10**17 and f"Result: 1e+17 (exact: {storm})" in out
        assert "the chain of pi's policy cannot be solved in doubles (a probability rounds" in out
    code, out, _ = run("check", str(model), "--prop", 'Rmin=? [ F "goal" ]', "--no-exact")
    assert code == 2 and "which makes the chain singular" in out


def test_a_probability_whose_chain_doubles_make_singular_is_solved_exactly(
    tmp_path: Path,
) -> None:
    """Leaving with 1e-17 to the goal and 1e-17 to a dead end: Pmax is 1/2, but the chain of
    LP's or policy iteration's policy is singular in doubles. Where the model is exact, exact
    policy iteration solves it from a proper starting policy; with --no-exact the property is a
    clear error."""
    model = tmp_path / "stiff.nm"
    model.write_text(
        "mdp\nmodule m\n  s : [0..2] init 0;\n"
        "  [a] s=0 -> 1e-17:(s'=1) + 1e-17:(s'=2) + 1-2e-17:(s'=0);\n  [] s>0 -> true;\n"
        'endmodule\nlabel "goal" = s=1;\n'
    )
    prop = 'Pmax=? [ F "goal" ]'
    assert storm_values_by_valuation(model, prop, exact=True)[(("s", 0),)] == Fraction(1, 2)
    for method in ("auto", "lp", "pi"):
        code, out, err = run("check", str(model), "--prop", prop, "--method", method)
        assert code == 0, (method, out, err)
        assert "Result: 0.5 (exact: 1/2)" in out and "Method: exact; exact:" in out
        chain = f"the chain of {'lp' if method == 'auto' else method}'s policy cannot be solved"
        assert chain in out and "(a probability rounds away next to 1)" in out
    minimum = prop.replace("max", "min")
    assert storm_values_by_valuation(model, minimum, exact=True)[(("s", 0),)] == Fraction(1, 2)
    code, out, err = run("check", str(model), "--prop", minimum)
    assert code == 0 and "Result: 0.5 (exact: 1/2)" in out, (out, err)
    code, out, _ = run("check", str(model), "--prop", prop, "--no-exact")
    assert code == 2 and "which makes the chain singular" in out and "Result:" not in out


# s0 waits a billion steps for s1, which returns to s0 but for 2e-9: 5e17 expected steps, so
# I - P has determinant 2e-18 where its entries are rounded by 1e-16. No probability rounds
# away, but the LU's values are noise: the certificate cannot bound them (it said "verified,
# error <= inf" and printed a negative expected reward on a queue model).
ILL_CONDITIONED = """mdp
module m
  s : [0..3] init 0;
  [a] s=0 -> 1e-9:(s'=1) + 1-1e-9:(s'=0);
  [b] s=1 -> 1e-9:(s'=2) + 1e-9:(s'=3) + 1-2e-9:(s'=0);
  [] s>=2 -> true;
endmodule
label "goal" = s=2;
label "done" = s>=2;
rewards "r"
  s<2 : 1;
endrewards
"""


def test_a_chain_too_ill_conditioned_for_doubles_is_solved_exactly_or_bounded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from ridegen.check import reach

    model = tmp_path / "ill.nm"
    model.write_text(ILL_CONDITIONED)
    note = "policy cannot be solved in doubles (its expected steps are beyond what doubles can"
    for prop in ('Pmax=? [ F "goal" ]', 'R{"r"}min=? [ F "done" ]'):
        expected = storm_values_by_valuation(model, prop, exact=True)[(("s", 0),)]
        code, out, err = run("check", str(model), "--prop", prop, "--policy", "none")
        assert code == 0, (out, err)
        assert f"(exact: {expected})" in out and note in out
    assert expected == 500000000500000000
    # in doubles alone: no values for the expected reward, sound bounds for the probability
    code, out, _ = run("check", str(model), "--prop", 'R{"r"}min=? [ F "done" ]', "--no-exact")
    assert code == 2 and "Result:" not in out
    assert "the chain of the chosen policy is too ill-conditioned for doubles" in out
    monkeypatch.setattr(reach, "FALLBACK_ITERATIONS", 1000)
    code, out, _ = run("check", str(model), "--prop", 'Pmax=? [ F "goal" ]', "--no-exact")
    found = re.search(r"Result: ([0-9.e+-]+) \(error <= ([0-9.e+-]+)\)", out)
    assert code == 0 and found is not None, out
    assert "Method: ii; interval iteration" in out and "did NOT reach" in out
    assert abs(float(found.group(1)) - 0.5) <= float(found.group(2))
    assert note in out and "interval iteration bounded the values instead" in out


def test_a_policy_doubles_cannot_solve_hands_over_to_the_lps_policy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from ridegen.check import reach

    model = tmp_path / "rare.nm"
    model.write_text(RARE_RUN)
    prop = 'Pmin=? [ F "goal" ]'
    expected = storm_values_by_valuation(model, prop, exact=True)[(("c", 0),)]
    assert expected == Fraction(1, 5)
    ill = "(its expected steps are beyond what doubles can bound)"
    code, out, err = run("check", str(model), "--prop", prop, "--method", "pi", "--no-exact")
    assert code == 0, (out, err)
    assert "Method: lp; LP (HiGHS), then values of the returned policy" in out
    assert (
        f"Note: the chain of pi's policy cannot be solved in doubles {ill}: the LP proposed a "
        "policy whose chain they can solve"
    ) in out
    found = re.search(r"Result: ([0-9.e+-]+) \(error <= ([0-9.e+-]+)\)", out)
    assert found is not None and float(found.group(1)) == 0.2, out
    assert re.search(r"\(c=0\) +quit", out)  # the policy that attains 1/5
    # the LP on its own: its proposal takes the way out among the tied rows
    code, out, _ = run("check", str(model), "--prop", prop, "--method", "lp", "--no-exact")
    assert code == 0 and "Method: lp;" in out and "Result: 0.2 (" in out, out
    assert "cannot be solved in doubles" not in out
    assert "Note: the LP's first tied choices make a chain that doubles cannot solve" in out
    # with exact numbers exact policy iteration comes first
    code, out, _ = run("check", str(model), "--prop", prop, "--method", "pi")
    assert code == 0 and "Result: 0.2 (exact: 1/5)" in out, out
    assert f"pi's policy cannot be solved in doubles {ill}: exact policy iteration" in out
    # beyond the LP's size: interval iteration's sound bounds
    monkeypatch.setattr(reach, "LP_FALLBACK_STATES", 0)
    monkeypatch.setattr(reach, "FALLBACK_ITERATIONS", 1000)
    code, out, _ = run("check", str(model), "--prop", prop, "--method", "pi", "--no-exact")
    found = re.search(r"Result: ([0-9.e+-]+) \(error <= ([0-9.e+-]+)\)", out)
    assert code == 0 and found is not None, out
    assert abs(float(found.group(1)) - 0.2) <= float(found.group(2))
    assert f"{ill}: interval iteration bounded the values instead" in out


def test_rmin_through_a_free_region_is_certified(tmp_path: Path) -> None:
    """Rmin through a free region (reward 1 only where x > y): the states far from the
    diagonal are worth 1e-30 to 1e-74 (the chance of ever slipping across it), and every
    choice there is within rounding of the best. Policy iteration chased those gains one state
    a round for 60 rounds, into a policy that dawdles for 10^17 steps, whose values' error
    doubles could not bound ("error not bounded"). Now such gains are negligible, the top row
    (free, leading to the goal) is decided by the graph, and the certificate clips its bound
    at 0: verified, and Storm's values everywhere."""
    model = tmp_path / "free.nm"
    model.write_text(FREE_REGION)
    prop = 'R{"r2"}min=? [ F "goal" ]'
    code, out, err = run("check", str(model), "--prop", prop, "--policy", "none", "--json", "-")
    assert code == 0, err
    entry = json.loads(out)["properties"][0]
    assert entry["precision_kind"] == "verified" and entry["precision_bound"] < 1e-9
    assert entry["precomputation"] == {"target": 1, "inf": 0, "maybe": 10200, "zero": 100}
    mdp = load_model(read_source(str(model))).mdp
    assert mdp.state_values is not None
    names = [v.name for v in mdp.variables]
    theirs = storm_values_by_valuation(model, prop)
    like = next(iter(theirs))
    values = entry["values"]
    for row, value in zip(mdp.state_values.tolist(), values, strict=True):
        expected = theirs[valuation_key(names, row, like)]
        assert abs(value - expected) <= entry["precision_bound"] + 1e-12 * max(expected, 1.0)
    top = mdp.state_values[:, names.index("y")] == 100
    assert all(values[s] == 0.0 for s in np.flatnonzero(top))


@pytest.mark.parametrize("epsilon", ["0", "1", "inf", "nan", "NaN", "-1e-3", "x"])
def test_epsilon_outside_the_open_unit_interval_is_refused(epsilon: str) -> None:
    code, out, err = run("check", str(MODELS / "fig3.nm"), str(MODELS / "fig3.pctl"),
                         f"--epsilon={epsilon}")  # fmt: skip
    assert code == 2 and "Invalid value for '--epsilon'" in err and "Result" not in out


def test_epsilon_sets_the_precision_of_interval_iteration() -> None:
    answers = []
    for epsilon in ("1e-4", "1e-12"):
        code, out, _ = run("check", str(MODELS / "ride.nm"), "--prop",
                           'Pmax=? [ !"is_U" U "is_D" ]', "--method", "ii", "--no-exact",
                           f"--epsilon={epsilon}")  # fmt: skip
        found = re.search(r"Result: ([0-9.e+-]+) \(error <= ([0-9.e+-]+)\)", out)
        assert code == 0 and found is not None, out
        value, error = float(found.group(1)), float(found.group(2))
        assert 0 < error <= float(epsilon)
        answers.append((value, error))
    (coarse, coarse_error), (fine, fine_error) = answers
    assert fine_error < 1e-3 * coarse_error  # the coarse run stopped early
    assert abs(coarse - fine) <= coarse_error + fine_error


def test_outputs_that_cannot_be_written_are_refused_before_checking(tmp_path: Path) -> None:
    fig3, props = str(MODELS / "fig3.nm"), str(MODELS / "fig3.pctl")
    for option in ("--json", "--export-strategy", "--dot"):
        for output, message in [(tmp_path, "names a folder"),
                                (tmp_path / "missing" / "x", "does not exist")]:  # fmt: skip
            code, out, err = run("check", fig3, props, "-P", "1", option, str(output))
            assert code == 2 and message in err and "Result" not in out, (option, err)


@pytest.mark.parametrize("properties", ["", "// only a comment\n", ";", " ; \n;"])
def test_no_property_to_check_is_an_error(properties: str, tmp_path: Path) -> None:
    path = tmp_path / "none.pctl"
    path.write_text(properties)
    code, out, err = run("check", str(MODELS / "fig3.nm"), str(path))
    assert code == 2 and "no properties to check: " in err and "none.pctl has none" in err
    code, _, err = run("check", str(MODELS / "fig3.nm"), "--prop", properties)
    assert code == 2 and "no properties to check: --prop has none" in err
    code, out, _ = run("check", str(MODELS / "fig3.nm"), str(path), "--prop",
                       'Pmax=? [ F "is_R2" ]')  # fmt: skip
    assert code == 0 and out.count("Result") == 1


def test_model_and_properties_both_from_standard_input_are_refused() -> None:
    done = subprocess.run([sys.executable, "-m", "ridegen", "check", "-", "-"],
                          input=(MODELS / "fig3.nm").read_text(), capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2 and "cannot both be read from standard input" in done.stderr
