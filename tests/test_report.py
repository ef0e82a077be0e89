"""What `ridegen check` reports beside the result: the witness policy of a bound, and the
neighbourhood of the route that --dot draws when the policy reaches too many states.

Every policy is followed on the Markov chain it induces, built here from the model's own
transitions and solved here (exactly, in fractions, where the model is exact)."""

from __future__ import annotations

import itertools
import json
import re
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pydot
import pytest
from check_models import STAY_OR_GO
from conftest import MODELS, PROJECT, check_json, run

from ridegen.files import read_source
from ridegen.mdp import MDP
from ridegen.prism import load_model
from ridegen.regions import build_mdp
from ridegen.report import DOT_STATES_MAX, json_text
from ridegen.synthetic import grid_road_map, synthetic_road_map


def model_of(path: Path) -> MDP:
    return load_model(read_source(str(path))).mdp


def outcomes(mdp: MDP, choice: int) -> dict[int, Fraction | float]:
    """The choice's successors and probabilities, repeated targets summed."""
    summed: dict[int, Fraction | float] = {}
    for k in range(int(mdp.transition_start[choice]), int(mdp.transition_start[choice + 1])):
        target = int(mdp.transition_target[k])
        p = mdp.exact.fraction(k) if mdp.exact is not None else float(
            mdp.transition_probability[k])  # fmt: skip
        summed[target] = summed.get(target, 0) + p
    return summed


def chosen(mdp: MDP, policy: list[dict]) -> dict[int, int]:
    """state -> choice, for the choices the policy's rows name by action."""
    index = {mdp.state_name(s): s for s in range(mdp.n_states)}
    choices = {}
    for row in policy:
        if row["action"] is None:
            continue
        state = index[row["state"]]
        (choice,) = [c for c in mdp.choices_of(state) if mdp.action_of(c) == row["action"]]
        choices[state] = choice
    return choices


def solve(
    rows: dict[int, dict[int, Fraction | float]], constant: dict[int, Fraction | float], exact: bool
) -> dict[int, Fraction | float]:
    """x = constant + rows x over the states of ``rows``, by Gauss-Jordan elimination (exact
    in fractions)."""
    states = sorted(rows)
    position = {s: i for i, s in enumerate(states)}
    n = len(states)
    zero = Fraction(0) if exact else 0.0
    matrix = [[zero] * (n + 1) for _ in states]
    for s in states:
        i = position[s]
        matrix[i][i] += 1
        for t, p in rows[s].items():
            matrix[i][position[t]] -= p
        matrix[i][n] += constant.get(s, 0)
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(matrix[r][col]))
        matrix[col], matrix[pivot] = matrix[pivot], matrix[col]
        lead = matrix[col][col]
        matrix[col] = [v / lead for v in matrix[col]]
        for r in range(n):
            if r != col and matrix[r][col] != 0:
                factor = matrix[r][col]
                matrix[r] = [a - factor * b for a, b in zip(matrix[r], matrix[col], strict=True)]
    return {s: matrix[position[s]][n] for s in states}


def chain_probability(
    mdp: MDP, choices: dict[int, int], left: np.ndarray, right: np.ndarray, exact: bool = True
) -> dict[int, Fraction | float]:
    """The probability of ``left U right`` from every state in the chain the choices induce."""
    successors = {s: outcomes(mdp, c) for s, c in choices.items() if left[s] and not right[s]}
    can_reach = {int(s) for s in np.flatnonzero(right)}
    grew = True
    while grew:
        grew = False
        for s, succ in successors.items():
            if s not in can_reach and can_reach.intersection(succ):
                can_reach.add(s)
                grew = True
    unknown = {s: succ for s, succ in successors.items() if s in can_reach}
    rows = {s: {t: p for t, p in succ.items() if t in unknown} for s, succ in unknown.items()}
    constant = {s: sum(p for t, p in succ.items() if right[t]) for s, succ in unknown.items()}
    values = {int(s): 1 for s in np.flatnonzero(right)}
    values.update(solve(rows, constant, exact and mdp.exact is not None) if rows else {})
    return {s: values.get(s, 0) for s in range(mdp.n_states)}


def chain_route_probability(mdp: MDP, choices: dict[int, int], route: list[str]) -> float:
    """The probability of one path in the induced chain; every step follows the policy."""
    index = {mdp.state_name(s): s for s in range(mdp.n_states)}
    probability = 1.0
    for a, b in itertools.pairwise(route):
        probability *= float(outcomes(mdp, choices[index[a]])[index[b]])
    return probability


def label(mdp: MDP, name: str) -> np.ndarray:
    return mdp.labels[name]


# ---------------------------------------------------------------------------------------------
# the witness of a bound


def witness_entry(model: Path, prop: str, *more: str) -> dict:
    (entry,) = check_json(str(model), "--prop", prop, *more)["properties"]
    return entry


def optimum_entry(model: Path, prop: str) -> dict:
    (entry,) = check_json(str(model), "--prop", prop)["properties"]
    return entry


FIG3 = MODELS / "fig3.nm"
RIDE = MODELS / "ride.nm"
RIDE_PATH = '("is_S" | "is_R") U "is_D"'


@pytest.mark.parametrize(
    ("bound", "optimum", "holds", "role"),
    [
        ('P<0.5 [ !"is_R3" U "is_R2" ]', "Pmax", False, "counterexample"),
        ('P<=0.56 [ !"is_R3" U "is_R2" ]', "Pmax", True, "worst case"),
        ('P>0 [ !"is_R3" U "is_R2" ]', "Pmin", False, "counterexample"),
        ('P>=0 [ !"is_R3" U "is_R2" ]', "Pmin", True, "worst case"),
    ],
)
def test_fig3_bound_witness_attains_the_optimum(
    bound: str, optimum: str, holds: bool, role: str
) -> None:
    """Fig. 3: Pmax = 14/25 (q0 a1, q1 a3), Pmin = 0 (q1 a4 returns to q0 forever)."""
    entry = witness_entry(FIG3, bound)
    query = optimum_entry(FIG3, f'{optimum}=? [ !"is_R3" U "is_R2" ]')
    assert entry["result"] is holds
    witness = entry["witness"]
    assert witness["role"] == role and witness["optimum"] == optimum
    assert witness["holds"] is holds and witness["stationary"] is True
    assert witness["initial_state"] == "q0"
    assert witness["value_exact"] == query["result_exact"]
    assert entry["policy"] == query["policy"]
    mdp = model_of(FIG3)
    left, right = ~label(mdp, "is_R3"), label(mdp, "is_R2")
    values = chain_probability(mdp, chosen(mdp, entry["policy"]), left, right)
    assert [str(values[s]) for s in range(4)] == entry["values_exact"]
    assert values[mdp.initial_state] == Fraction(witness["value_exact"])
    if optimum == "Pmax":
        assert entry["route"] == ["q0", "q1", "q2"] and entry["route_probability"] == 0.56
        assert "failure_route" not in entry
    else:  # the target is never reached under the witness: the initial state is lost already
        assert "route" not in entry
        assert entry["failure_route"] == ["q0"] and entry["failure_route_probability"] == 1


def test_fig3_bound_witness_in_text() -> None:
    code, out, err = run("check", str(FIG3), "--prop", 'P<0.5 [ F "is_R2" ]',
                         "--prop", 'P>=0.5 [ F "is_R2" ]')  # fmt: skip
    assert code == 0, err
    fails, holds_not = out.split("Model checking: ")[1:]
    assert (
        "Counterexample: the policy attaining Pmax; under it the probability is 14/25 >= 0.5 "
        "in the initial state q0, so P<0.5 fails there.\n"
        "Policy (maximising; all states, in the model's order; value = probability under it):\n"
        "  state  action  value\n"
        "  q0     a1      0.560000\n"
        "  q1     a3      0.560000\n"
    ) in fails
    assert "Route (most likely path under the policy): q0 -> q1 -> q2  (probability of this " \
        "path 0.560000)" in fails  # fmt: skip
    assert (
        "Counterexample: the policy attaining Pmin; under it the probability is 0 < 0.5 in the "
        "initial state q0, so P>=0.5 fails there.\n"
    ) in holds_not
    assert "  q1     a4      0.000000\n" in holds_not
    assert "Route (" not in holds_not
    assert holds_not.endswith(
        "Route to failure (most likely path under the policy to a state from which it never "
        "satisfies the path formula): none needed: it never does from the initial state q0\n"
    )
    code, out, _ = run("check", str(FIG3), "--prop", 'P<=0.6 [ F "is_R2" ]')
    assert code == 0
    assert (
        "Worst case: the policy attaining Pmax; under it the probability is 14/25 <= 0.6 in the "
        "initial state q0, which meets P<=0.6 there, as every policy does.\n"
    ) in out
    code, out, _ = run("check", str(FIG3), "--prop", 'P<=0.6 [ F "is_R2" ]', "--policy", "none")
    assert code == 0 and "Worst case" not in out and "Policy" not in out


@pytest.mark.parametrize(("relation", "threshold"), [(">=", "0.5"), (">", "0.001"),
                                                     ("<=", "0.7"), ("<", "0.8")])  # fmt: skip
def test_ride_bound_witness_attains_the_optimum(relation: str, threshold: str) -> None:
    """The shipped ride.nm, spec2's path: Pmin = 0.00114..., Pmax = 0.71138... (exact)."""
    bound = f"P{relation}{threshold} [ {RIDE_PATH} ]"
    entry = witness_entry(RIDE, bound)
    optimum = "Pmin" if relation.startswith(">") else "Pmax"
    query = optimum_entry(RIDE, f"{optimum}=? [ {RIDE_PATH} ]")
    value = Fraction(query["result_exact"])
    bound_value = Fraction(threshold)
    holds = {">=": value >= bound_value, ">": value > bound_value,
             "<=": value <= bound_value, "<": value < bound_value}[relation]  # fmt: skip
    assert entry["result"] is holds
    assert holds is (relation in (">", "<"))  # two of each
    witness = entry["witness"]
    assert witness["optimum"] == optimum and witness["holds"] is holds
    assert witness["role"] == ("worst case" if holds else "counterexample")
    assert witness["initial_state"] == "R1-I2"
    assert Fraction(witness["value_exact"]) == value
    mdp = model_of(RIDE)
    left = label(mdp, "is_S") | label(mdp, "is_R")
    choices = chosen(mdp, entry["policy"])
    values = chain_probability(mdp, choices, left, label(mdp, "is_D"))
    assert [Fraction(v) for v in entry["values_exact"]] == [values[s] for s in range(34)]
    assert values[mdp.initial_state] == value
    # the route is a path of the induced chain, from the initial state to the Destination
    route = entry["route"]
    assert route[0] == "R1-I2" and route[-1].endswith("-R9")
    probability = chain_route_probability(mdp, choices, route)
    assert entry["route_probability"] == pytest.approx(probability, rel=1e-12)
    if optimum == "Pmin":
        assert_failure_route(mdp, choices, entry["failure_route"], values)
        assert entry["failure_route"] == ["R1-I2", "I2-R6"]  # R6 is Unsafe
        assert entry["failure_route_probability"] == pytest.approx(
            chain_route_probability(mdp, choices, entry["failure_route"]), rel=1e-12
        )
    else:
        assert "failure_route" not in entry
    code, out, _ = run("check", str(RIDE), "--prop", bound)
    assert code == 0
    failure_line = (
        "Route to failure (most likely path under the policy to a state from which it never "
        f"satisfies the path formula): R1 I2 R6  (probability of this path "
        f"{entry.get('failure_route_probability', 0):.6f})"
    )
    assert (failure_line in out) is (optimum == "Pmin")
    sentence = witness["description"]
    assert f"{witness['role'].capitalize()}: {sentence}.\n" in out
    relation_shown = relation if holds else {">=": "<", ">": "<=", "<=": ">", "<": ">="}[relation]
    assert "in the initial state R1-I2" in sentence
    assert f" {relation_shown} {threshold} in the initial state" in sentence
    # the deciding value has a 40-odd digit fraction: its double is printed, the fraction is
    # in --json
    decided = f"{float(value)!r} (exact in --json)"
    assert f"is {decided} {relation_shown} {threshold}" in sentence
    assert f"({optimum} = {decided} in the initial state)" in out
    assert policy_table(out) == {
        row["state"]: (row["action"] or "-", f"{row['value']:.6f}") for row in entry["policy"]
    }


def policy_table(out: str) -> dict[str, tuple[str, str]]:
    """The text report's policy rows: state -> (action, value as printed)."""
    lines = out.split("  state  ", 1)[1].splitlines()[1:]
    end = lines.index("") if "" in lines else len(lines)
    rows = [line.split() for line in lines[:end]]
    return {row[0]: (row[1], row[2]) for row in rows}


def grid_model(tmp_path: Path, k: int, seed: int = 2010) -> Path:
    """A generated k x (k+1) grid (8 k (k+1) states) in PRISM language, as ridegen exports it."""
    from ridegen.export.prism import render_prism

    mdp = build_mdp(synthetic_road_map(grid_road_map(k, k + 1), seed=seed))
    path = tmp_path / f"grid{k}.nm"
    path.write_text("".join(render_prism(mdp, [f"grid {k} x {k + 1}"])))
    return path


@pytest.mark.parametrize("relation", [">=", "<="])
def test_generated_model_counterexample_attains_the_optimum(tmp_path: Path, relation: str) -> None:
    """A 6 x 7 grid (336 states): P>=0.5 fails by Pmin, P<=0.5 by Pmax; the witness, followed
    on its own chain, violates the bound in the initial state."""
    model = grid_model(tmp_path, 6)
    bound = f'P{relation}0.5 [ "is_S" U "is_D" ]'
    entry = witness_entry(model, bound, "--no-exact")
    witness = entry["witness"]
    assert entry["result"] is False and witness["role"] == "counterexample"
    assert witness["optimum"] == ("Pmin" if relation == ">=" else "Pmax")
    mdp = model_of(model)
    choices = chosen(mdp, entry["policy"])
    assert len(entry["policy"]) == mdp.n_states
    values = chain_probability(mdp, choices, label(mdp, "is_S"), label(mdp, "is_D"), exact=False)
    reached = float(values[mdp.initial_state])
    bound_error = entry["precision_bound"]
    assert reached == pytest.approx(witness["value"], abs=max(bound_error, 1e-14))
    assert (reached < 0.5) if relation == ">=" else (reached > 0.5)
    assert max(abs(float(values[s]) - v) for s, v in enumerate(entry["values"])) <= 1e-9
    if relation == "<=":  # the counterexample reaches the Destination too often
        route = entry["route"]
        assert label(mdp, "is_D")[model_index(mdp, route[-1])] and "failure_route" not in entry
    else:  # it misses the Destination: on this route to a state it never reaches it from
        route = entry["failure_route"]
        assert_failure_route(mdp, choices, route, values)
    assert route[0] == mdp.state_name(mdp.initial_state)
    key = "route_probability" if relation == "<=" else "failure_route_probability"
    assert chain_route_probability(mdp, choices, route) == pytest.approx(entry[key], rel=1e-12)
    code, out, _ = run("check", str(model), "--prop", bound, "--no-exact")
    assert code == 0
    assert f"Counterexample: {witness['description']}.\n" in out
    # text lists the states reachable under the witness (240 > 100 states)
    assert "Policy (" + ("minimising" if relation == ">=" else "maximising") in out
    assert "states reachable under the policy from the initial state" in out


def assert_failure_route(
    mdp: MDP, choices: dict[int, int], route: list[str], values: dict[int, Fraction | float]
) -> None:
    """A path of the chain whose last state, and no other, has probability 0 of the formula."""
    states = [model_index(mdp, name) for name in route]
    assert values[states[-1]] == 0
    assert all(values[s] > 0 for s in states[:-1])
    assert chain_route_probability(mdp, choices, route) > 0


def model_index(mdp: MDP, name: str) -> int:
    return next(s for s in range(mdp.n_states) if mdp.state_name(s) == name)


def test_reward_bound_witnesses(tmp_path: Path) -> None:
    """Rmax = Infinity (stay forever) refutes R<=3; Rmin = 1 (go) is the worst case of R>=1."""
    model = tmp_path / "stay.nm"
    model.write_text(STAY_OR_GO)
    mdp = model_of(model)
    target = np.array([s == 1 for s in range(4)])
    entry = witness_entry(model, 'R{"r"}<=3 [ F s=1 ]')
    witness = entry["witness"]
    assert witness["role"] == "counterexample" and witness["optimum"] == "Rmax"
    assert witness["value"] == "Infinity" and "value_exact" not in witness
    choices = chosen(mdp, entry["policy"])
    # an infinite expected reward: the target is missed with positive probability
    assert chain_probability(mdp, choices, np.ones(4, bool), target)[0] < 1
    assert witness["description"] == (
        "the policy attaining Rmax; under it the expected reward is Infinity > 3 in the initial "
        'state (s=0), so R{"r"}<=3 fails there'
    )
    entry = witness_entry(model, 'R{"r"}>=1 [ F s=1 ]')
    witness = entry["witness"]
    assert witness["role"] == "worst case" and witness["value_exact"] == "1"
    choices = chosen(mdp, entry["policy"])
    assert chain_probability(mdp, choices, np.ones(4, bool), target)[0] == 1
    path = [0]
    while path[-1] != 1:  # the reward of state 0 is collected once on the way
        (path_next,) = outcomes(mdp, choices[path[-1]])
        path.append(path_next)
    assert path == [0, 1] and entry["route"] == ["(s=0)", "(s=1)"]


def backward_induction(mdp: MDP, right: np.ndarray, steps: int, maximize: bool) -> list[list]:
    """Values with 0, 1, ..., steps steps to go of P[ F<=steps right ], in fractions."""
    values = [[Fraction(int(v)) for v in right]]
    pick = max if maximize else min
    for _ in range(steps):
        last = values[-1]
        values.append([
            Fraction(1) if right[s] else pick(
                sum(p * last[t] for t, p in outcomes(mdp, c).items()) for c in mdp.choices_of(s))
            for s in range(mdp.n_states)
        ])  # fmt: skip
    return values


def test_step_bounded_witness_is_the_first_choice_and_has_no_route() -> None:
    """The witness of P>=0.6 [ F<=3 R2 ] depends on the steps left: its first choices are
    reported, as for the query, and no route or strategy file (no stationary policy)."""
    bound = 'P>0.5 [ F<=3 "is_R2" ]'
    entry = witness_entry(FIG3, bound)
    query = optimum_entry(FIG3, 'Pmin=? [ F<=3 "is_R2" ]')
    witness = entry["witness"]
    assert witness["stationary"] is False and witness["role"] == "counterexample"
    assert entry["policy"] == query["policy"] and "route" not in entry
    mdp = model_of(FIG3)
    right = label(mdp, "is_R2")
    values = backward_induction(mdp, right, 3, maximize=False)
    first = chosen(mdp, entry["policy"])
    for state, choice in first.items():
        ahead = sum(p * values[2][t] for t, p in outcomes(mdp, choice).items())
        assert ahead == values[3][state] == Fraction(entry["values"][state])
    assert Fraction(witness["value"]) == values[3][mdp.initial_state]
    code, out, _ = run("check", str(FIG3), "--prop", bound)
    assert code == 0
    assert (
        "Counterexample: the policy (depending on the steps left) attaining Pmin; under it the "
        "probability within 3 steps is 0 <= 0.5 in the initial state q0, so P>0.5 fails "
        "there.\n"
    ) in out
    assert "value = minimal probability within 3 steps" in out and "Route" not in out
    code, _, err = run("check", str(FIG3), "--prop", bound, "--export-strategy", "-")
    assert code == 2 and "needs exactly one property with a policy, found 0" in err


def test_bound_witness_in_the_strategy_file_and_a_real_process(tmp_path: Path) -> None:
    strategy = tmp_path / "witness.strat"
    code, _, err = run("check", str(FIG3), "--prop", 'P<0.5 [ F "is_R2" ]',
                       "--export-strategy", str(strategy))  # fmt: skip
    assert code == 0, err
    entry = witness_entry(FIG3, 'P<0.5 [ F "is_R2" ]')
    mdp = model_of(FIG3)
    listed = {mdp.state_tuple(model_index(mdp, r["state"])): r["action"]
              for r in entry["policy"] if r["action"] is not None}  # fmt: skip
    assert strategy.read_text() == "".join(f"{s}={a}\n" for s, a in listed.items())
    finished = subprocess.run(
        [sys.executable, "-m", "ridegen", "check", str(FIG3), "--prop", 'P>=0.5 [ F "is_R2" ]'],
        capture_output=True, text=True, cwd=PROJECT, check=False,
    )  # fmt: skip
    assert finished.returncode == 0, finished.stderr
    assert "Counterexample: the policy attaining Pmin; under it the probability is 0 < 0.5" in (
        finished.stdout
    )


def test_threshold_texts() -> None:
    from ridegen.report import _threshold_text

    assert _threshold_text(Fraction(1, 2)) == "0.5"
    assert _threshold_text(Fraction(1, 10)) == "0.1"
    assert _threshold_text(Fraction(3)) == "3"
    assert _threshold_text(Fraction(1, 3)) == "1/3"
    assert _threshold_text(Fraction(1, 10**9)) == "0.000000001"
    assert _threshold_text(Fraction(123456789123456789, 10**10)) == "12345678.9123456789"


# ---------------------------------------------------------------------------------------------
# --dot beyond DOT_STATES_MAX: the neighbourhood of the route


def dot_graph(text: str) -> tuple[dict[str, dict], list[tuple[str, str, dict]], str]:
    """Nodes (name -> attributes), edges and the title of a DOT text, as pydot reads it."""
    (graph,) = pydot.graph_from_dot_data(text)
    nodes = {n.get_name(): n.get_attributes() for n in graph.get_nodes()}
    title = nodes.pop("graph", {}).get("label", "")
    nodes.pop("node", None)
    nodes.pop("edge", None)
    edges = [(e.get_source(), e.get_destination(), e.get_attributes()) for e in graph.get_edges()]
    return nodes, edges, title.strip('"').replace("\\n", " ")


def picture_states(
    text: str, mdp: MDP, choices: dict[int, int], limit: int = DOT_STATES_MAX
) -> tuple[set[int], list[tuple[str, str, dict]], str]:
    """The states a picture draws, after checking that it is the policy on them: each drawn
    choice's outcomes are the model's, those to undrawn states summed into its grey node, and
    together they sum to one."""
    nodes, edges, title = dot_graph(text)
    states = {int(name[1:]) for name in nodes if re.fullmatch(r"s\d+", name)}
    assert len(states) <= limit
    leaving_of: dict[str, list[tuple[str, dict]]] = {}
    for a, b, at in edges:
        leaving_of.setdefault(a, []).append((b, at))
    assert {a for a, _, _ in edges} | {b for _, b, _ in edges} <= set(nodes)
    assert all(re.fullmatch(r"[scm]\d+|start", name) for name in nodes)
    for state in states:
        assert nodes[f"s{state}"]["label"].strip('"').split("\\n")[0] == mdp.state_name(state)
        leaving = leaving_of.get(f"s{state}", [])
        model = outcomes(mdp, choices[state]) if state in choices else {}
        elsewhere = {t: p for t, p in model.items() if t not in states}
        summary = nodes.get(f"m{state}")
        if elsewhere:
            count = len(elsewhere)
            assert summary["label"] == f'"... {count} more state{"s" if count > 1 else ""}"'
        else:
            assert summary is None
        if state not in choices:
            assert leaving == []
            continue
        ((head, attributes),) = leaving
        assert attributes["label"] == f'"{mdp.action_of(choices[state]) or "(unlabelled)"}"'
        if not head.startswith("c"):  # one arrow: a sure outcome, or all of them elsewhere
            assert (
                (model == {int(head[1:]): 1}) if head.startswith("s") else not (set(model) & states)
            )
            continue
        drawn: dict[int, Fraction] = {}
        summed = None
        for target, at in leaving_of[head]:
            probability = Fraction(at["label"].strip('"'))
            if target.startswith("m"):
                assert target == f"m{state}" and summed is None
                summed = probability
            else:
                drawn[int(target[1:])] = drawn.get(int(target[1:]), 0) + probability
        assert drawn == {t: p for t, p in model.items() if t in states}
        assert summed == (sum(elsewhere.values()) if elsewhere else None)
        assert sum(drawn.values()) + (summed or 0) == 1
    return states, edges, title


def reachable_count(mdp: MDP, choices: dict[int, int]) -> int:
    reached, frontier = {mdp.initial_state}, [mdp.initial_state]
    while frontier:
        state = frontier.pop()
        for target in outcomes(mdp, choices[state]) if state in choices else ():
            if target not in reached:
                reached.add(target)
                frontier.append(target)
    return len(reached)


def route_edges(edges: list[tuple[str, str, dict]]) -> set[tuple[str, str]]:
    return {(a, b) for a, b, at in edges if "penwidth" in at}


def test_large_policy_picture_is_the_neighbourhood_of_the_route(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 29 x 30 grid (6,960 states; the policy reaches 6,570): the whole most likely route,
    the states one, two, ... policy steps off it up to the limit, nothing else, and the model's
    outcomes out of each. (At 800 states, not 2,000: pydot reads 2,000 in 20 s.)"""
    import ridegen.report

    monkeypatch.setattr(ridegen.report, "DOT_STATES_MAX", 800)
    limit = 800
    model = grid_model(tmp_path, 29)
    picture = tmp_path / "grid.dot"
    prop = 'Pmax=? [ "is_S" U "is_D" ]'
    code, out, err = run("check", str(model), "--prop", prop, "--dot", str(picture), "--json",
                         "-")  # fmt: skip
    assert code == 0, err
    (entry,) = json.loads(out)["properties"]
    mdp = model_of(model)
    choices = chosen(mdp, entry["policy"])
    reached = reachable_count(mdp, choices)
    assert reached > limit
    states, edges, title = picture_states(picture.read_text(), mdp, choices)
    assert len(states) == limit
    index = {mdp.state_name(s): s for s in range(mdp.n_states)}
    route = [index[name] for name in entry["route"]]
    assert set(route) <= states
    layers, seen = [set(route)], set(route)
    while len(seen) < limit:
        successors = {t for s in layers[-1] if s in choices for t in outcomes(mdp, choices[s])}
        layers.append(successors - seen)
        seen |= layers[-1]
    assert len(layers) > 2  # more than one step off the route
    whole = set().union(*layers[:-1])
    assert whole <= states <= seen  # every layer but the last whole, the last in part
    chain = {(f"s{a}", f"s{b}") for a, b in itertools.pairwise(route)}
    for a, b in route_edges(edges):  # blue: the route's arrows, through their choice points
        assert (a, b) in chain or b.startswith("c") or a.startswith("c")
    assert all(
        (a, b) in route_edges(edges)
        or any((a, c) in route_edges(edges) and (c, b) in route_edges(edges) for c, _, _ in edges)
        for a, b in chain
    )
    off = len(states) - len(route)
    left_out = len(seen) - len(states)
    expected = (
        f"the most likely route to the target ({len(route)} states, probability "
        f"{entry['route_probability']:.3g}) and {off} states within {len(layers) - 1} policy "
        f"steps of it (the likeliest; {left_out} more left out)"
    )
    assert expected in title and f"the policy reaches {reached} states" in title
    assert err == (
        f"--dot: the policy reaches {reached} states from the initial state, more than the "
        f"{limit} a picture shows: it shows {expected}\n"
    )


@pytest.fixture
def limit(monkeypatch: pytest.MonkeyPatch) -> int:
    """A smaller DOT_STATES_MAX: pydot takes 20 s to read a picture of 2,000 states."""
    import ridegen.report

    monkeypatch.setattr(ridegen.report, "DOT_STATES_MAX", 100)
    return 100


def comb(length: int, teeth: int) -> str:
    """A route x = 0..length (each step 1/2) with ``teeth`` side states at every step (1/(2
    teeth) each) that lead back: more states one step off the route than a picture holds."""
    side = " + ".join(f"1/{2 * teeth}:(y'={k})" for k in range(1, teeth + 1))
    return f"""mdp
module m
  x : [0..{length}] init 0;
  y : [0..{teeth}] init 0;
  [go] x<{length} & y=0 -> 1/2:(x'=x+1) + {side};
  [back] y>0 -> (y'=0);
  [stay] x={length} & y=0 -> true;
endmodule
label "end" = x={length} & y=0;
"""


def test_picture_keeps_the_likeliest_steps_off_the_route_within_the_limit(
    tmp_path: Path, limit: int
) -> None:
    """10 route steps with 20 side states each: 200 states one step off the route, of which
    the picture takes the first along the route up to the limit in all."""
    model = tmp_path / "comb.nm"
    model.write_text(comb(10, 20))
    picture = tmp_path / "comb.dot"
    code, _, err = run("check", str(model), "--prop", 'Pmax=? [ F "end" ]', "--dot",
                       str(picture))  # fmt: skip
    assert code == 0, err
    mdp = model_of(model)
    entry = witness_entry(model, 'Pmax=? [ F "end" ]')
    choices = chosen(mdp, entry["policy"])
    states, _, title = picture_states(picture.read_text(), mdp, choices, limit)
    assert len(states) == limit
    route = [model_index(mdp, name) for name in entry["route"]]
    assert len(route) == 11 and set(route) <= states
    off = limit - 11
    assert f"and {off} states one policy step off it (the likeliest; {200 - off} more left " \
        "out)" in title  # fmt: skip
    # equally likely steps: those nearest the start of the route come first
    values = mdp.state_values
    assert values is not None
    rows = {int(values[s][0]) for s in states if values[s][1] > 0}
    assert rows == set(range(off // 20 + 1))


def test_picture_of_a_route_longer_than_the_limit_draws_its_start(
    tmp_path: Path, limit: int
) -> None:
    chain = tmp_path / "chain.nm"
    last = limit + 1
    chain.write_text(f"mdp module m x : [0..{last}]; [] x<{last} -> (x'=x+1); endmodule")
    picture = tmp_path / "chain.dot"
    code, _, err = run("check", str(chain), "--prop", f"Pmax=? [ F x={last} ]",
                       "--dot", str(picture))  # fmt: skip
    assert code == 0, err
    mdp = model_of(chain)
    choices = {s: s for s in range(last)}  # one choice per state, numbered as the states
    assert all(mdp.choices_of(s) == range(s, s + 1) for s in range(last))
    states, edges, title = picture_states(picture.read_text(), mdp, choices, limit)
    assert states == set(range(limit))
    assert (f"s{limit - 1}", f"m{limit - 1}") in {(a, b) for a, b, _ in edges}
    assert f"the first {limit} of the {last + 1} states of the most likely route" in title
    assert f"--dot: the policy reaches {last + 1} states" in err


def test_picture_without_a_route_draws_the_states_nearest_the_initial_state(
    tmp_path: Path, limit: int
) -> None:
    """No target is ever reached (P>=0.5 [ F x>last ] fails at once): breadth first, and the
    route to failure of length one (the initial state is lost) is not a route to draw."""
    chain = tmp_path / "chain.nm"
    last = limit + 5
    chain.write_text(
        f"mdp module m x : [0..{last}]; [a] x<{last} -> 1/2:(x'=x+1) + 1/2:(x'=min(x+2, {last}));"
        f" [] x={last} -> true; endmodule"
    )
    picture = tmp_path / "chain.dot"
    for prop in (f"Pmax=? [ F x>{last} ]", f"P>=0.5 [ F x>{last} ]"):
        code, _, err = run("check", str(chain), "--prop", prop, "--dot", str(picture))
        assert code == 0, err
        mdp = model_of(chain)
        choices = {s: next(iter(mdp.choices_of(s))) for s in range(mdp.n_states)}
        states, edges, title = picture_states(picture.read_text(), mdp, choices, limit)
        assert states == set(range(limit))
        assert not route_edges(edges)
        assert f"the {limit} states nearest the initial state (it reaches no target)" in (title)


def test_small_policy_pictures_are_whole_and_titled(tmp_path: Path) -> None:
    """Within the limit every reached state is drawn, without grey nodes; the title names the
    property, the witness of a bound and the model."""
    picture = tmp_path / "fig3.dot"
    code, _, err = run("check", str(FIG3), "--prop", 'P<0.5 [ F "is_R2" ]', "--dot",
                       str(picture))  # fmt: skip
    assert code == 0 and err == ""
    mdp = model_of(FIG3)
    entry = witness_entry(FIG3, 'P<0.5 [ F "is_R2" ]')
    states, _, title = picture_states(picture.read_text(), mdp, chosen(mdp, entry["policy"]))
    assert states == {0, 1, 2, 3}
    assert title.startswith('P<0.5 [ F \\"is_R2\\" ] Counterexample: the policy attaining Pmax;')
    assert title.endswith("fig3.nm: the 4 states the policy reaches from the initial state")


def test_a_long_routes_tiny_probability_is_not_printed_as_zero(tmp_path: Path) -> None:
    """40 steps forward with probability 1/2 each, else lost: the route's probability is
    2^-40, which six decimals would print as 0.000000."""
    model = tmp_path / "long.nm"
    model.write_text(
        "mdp\nmodule m\n  s : [0..41] init 0;\n"
        "  [go] s<40 -> 0.5:(s'=s+1) + 0.5:(s'=41);\n"
        "  [stay] s>=40 -> true;\nendmodule\n"
    )
    code, out, err = run("check", str(model), "--prop", "Pmax=? [ F s=40 ]")
    assert code == 0, err
    assert f"(probability of this path {2.0**-40:.3e})" in out
    assert "0.000000)" not in out


def test_step_bounded_policy_table_of_a_large_model_lists_the_states_within_the_bound(
    tmp_path: Path,
) -> None:
    """With 3 steps to go from s=0 a step-bounded policy meets s=0..3 (its choices depend on the
    steps left, so every state within the bound counts), not only the initial state."""
    model = tmp_path / "walk.nm"
    model.write_text(
        "mdp\nmodule m\n  s : [0..200] init 0;\n"
        "  [go] s<200 -> 0.5:(s'=s+1) + 0.5:(s'=s);\n"
        "  [back] s>0 & s<200 -> (s'=s-1);\n"
        "  [stay] s=200 -> true;\nendmodule\n"
    )
    code, out, err = run("check", str(model), "--prop", "Pmax=? [ F<=3 s=2 ]")
    assert code == 0, err
    assert "states reachable from the initial state within 3 steps" in out
    table = policy_table(out)
    assert sorted(table) == ["(s=0)", "(s=1)", "(s=2)", "(s=3)"], table
    assert table["(s=0)"] == ("go", "0.500000")  # two steps forward in three


def test_json_text_reads_back_as_the_data_with_one_line_per_state_list() -> None:
    """The JSON writer indents structure and puts each per-state list on one line; whatever
    the layout, the text reads back as the data, strings escaped, infinities as Python's."""
    data = {
        "model": {"state_names": ['a"b', "c\\d", "é", "\n"], "warnings": [], "empty": {}},
        "properties": [
            {
                "values": [0.1, 1e-300, float("inf"), -0.0, 3],
                "policy": [{"state": "x", "action": None, "value": 0.5}] * 3,
                "witness": {"holds": True, "route": ["x", "y"]},
                "precomputation": {"yes": 1},
            },
            {"error": "unknown label"},
        ],
        "experiment": [[1, 2], [3]],
    }
    text = json_text(data)
    assert json.loads(text) == data
    lines = text.splitlines()
    assert ' "properties": [' in lines and '   "precomputation": {' in lines
    assert any(line.startswith('   "values": [0.1, 1e-300, Infinity') for line in lines)
    assert any(line.startswith('   "policy": [{"state": "x"') for line in lines)
    assert text.endswith("}\n") and text.isascii()
    with pytest.raises(ValueError):
        json_text(data, allow_nan=False)
