"""Total expected rewards ``R{"r"}max=? [ C ]`` and ``R{"r"}min=? [ C ]``: against Storm's
exact engine on generated models, and each policy's own total on its chain, computed here
from the chain's bottom components."""

from __future__ import annotations

import random
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from generators import random_prism_model
from references import storm_values_by_valuation, valuation_key
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from test_temporal import checked, judged_strategy

from ridegen.check.rewards import choice_rewards
from ridegen.check.total import policy_total_values
from ridegen.cli import cli
from ridegen.files import read_source
from ridegen.mdp import MDP
from ridegen.prism import load_model
from ridegen.prism.model import Model

MODELS = 60


def sparse_reward_model(rng: random.Random) -> str:
    """A generated model with few rewards, so that totals are often finite. With a
    do-nothing command (no deadlocks) it has state rewards too; without one only labelled
    actions' rewards: at a deadlock, Storm drops the state's rewards, which the self-loop
    PRISM and ridegen add would collect for ever."""
    text = random_prism_model(rng, labels=1)
    actions = [a for a in "abc" if f"[{a}]" in text]
    items = [f"  [{a}] {rng.choice(['true', 'g=0', 'v0>1', 'f0'])} : {rng.choice([1, 2, 0.5])};"
             for a in actions]  # fmt: skip
    if rng.random() < 0.5 or not items:  # (Storm refuses a reward structure of no items)
        text = text.replace("endmodule", "  [] true -> true;\nendmodule", 1)
        items += [
            f"  v0={rng.randint(0, 3)} & g={rng.randint(0, 3)} : {rng.choice([1, 3])};",
            f"  [] v0>2 : {rng.choice([0, 1])};",
        ]
    chosen = rng.sample(items, rng.randint(1, len(items)))
    return f'{text}rewards "r"\n' + "\n".join(chosen) + "\nendrewards\n"


def chain_total(mdp: MDP, policy: np.ndarray, rewards: np.ndarray) -> np.ndarray:
    """The expected total reward of each state in the policy's chain: infinite where a bottom
    component with a positive reward is reached with positive probability, else the solution
    of x = r + P x that is 0 on the bottom components."""
    n = mdp.n_states
    assert (policy >= 0).all()
    rows, columns, weights = [], [], []
    for state in range(n):
        c = int(policy[state])
        for k in range(mdp.transition_start[c], mdp.transition_start[c + 1]):
            rows.append(state)
            columns.append(int(mdp.transition_target[k]))
            weights.append(float(mdp.transition_probability[k]))
    chain = csr_matrix((weights, (rows, columns)), shape=(n, n))
    _, component = connected_components(chain, directed=True, connection="strong")
    leaving = np.zeros(n, dtype=bool)
    for a, b in zip(rows, columns, strict=True):
        if component[a] != component[b]:
            leaving[component[a]] = True
    bottom = ~leaving[component]
    gain = rewards[policy]
    positive = np.zeros(n, dtype=bool)
    for label in np.unique(component[bottom]):
        members = component == label
        if (gain[members] > 0).any():
            positive |= members
    infinite = positive.copy()  # states reaching a positive bottom component
    while True:
        grown = infinite | (chain @ infinite.astype(float) > 0)
        if (grown == infinite).all():
            break
        infinite = grown
    solve = ~infinite & ~bottom
    values = np.where(infinite, np.inf, 0.0)
    if solve.any():
        index = np.flatnonzero(solve)
        matrix = np.eye(len(index)) - chain[index][:, index].toarray()
        values[index] = np.linalg.solve(matrix, gain[index])
    return values


def with_rewards(path: Path, text: str) -> tuple[Model, np.ndarray, np.ndarray, np.ndarray]:
    """The model of ``text`` (written to ``path``, for Storm), its reward structure "r" (state
    and action rewards) and the rewards of its choices."""
    path.write_text(text)
    model = load_model(read_source(path))
    state_rewards, action_rewards = model.rewards["r"]
    return model, state_rewards, action_rewards, choice_rewards(model.mdp, state_rewards,
                                                                action_rewards)  # fmt: skip


@pytest.mark.parametrize("seed", range(MODELS))
def test_total_rewards_against_storm_and_their_chains(seed: int, tmp_path: Path) -> None:
    rng = random.Random(8100 + seed)
    path = tmp_path / f"t{seed}.nm"
    model, state_rewards, action_rewards, rewards = with_rewards(path, sparse_reward_model(rng))
    mdp = model.mdp
    names = [v.name for v in mdp.variables]
    for optimum in ("max", "min"):
        text = f'R{{"r"}}{optimum}=? [ C ]'
        result = checked(model, text)
        storm = storm_values_by_valuation(path, text, exact=True)
        like = next(iter(storm))
        for state in range(mdp.n_states):
            expected = storm[valuation_key(names, mdp.state_values[state].tolist(), like)]
            ours = result.values[state]
            if expected == float("inf"):
                assert ours == np.inf, (text, state)
            else:
                assert abs(ours - float(expected)) <= 1e-9, (text, state, ours, expected)
                if result.exact_values is not None:
                    assert result.exact_values[state] == expected, (text, state)
        theirs = chain_total(mdp, result.policy, rewards)
        finite = np.isfinite(result.values)
        assert (np.isinf(theirs) == ~finite).all(), text
        assert np.abs(theirs[finite] - result.values[finite]).max(initial=0) <= 1e-8, text
        # what `ridegen diff --strategy` computes for a strategy, here ridegen's own
        ours = policy_total_values(mdp, state_rewards, action_rewards, result.policy)
        assert (np.isinf(ours) == ~finite).all(), text
        assert np.abs(ours[finite] - theirs[finite]).max(initial=0) <= 1e-8, text


HAND = """mdp
module m
  x : [0..4] init 0;
  [a] x=0 -> 0.5:(x'=1) + 0.5:(x'=2);
  [b] x=0 -> (x'=3);
  [c] x=1 -> (x'=0);
  [d] x=1 -> (x'=4);
  [e] x=2 -> (x'=2);
  [f] x=3 -> (x'=3);
  [g] x=4 -> (x'=4);
endmodule
rewards "r"
  [a] true : 1;
  [d] true : 3;
endrewards
rewards "loop"
  [f] true : 1;
  [a] true : 2;
endrewards
"""


@pytest.mark.parametrize(
    "prop, values",
    [
        # a pays 1 and reaches x=1 half the time, where d pays 3: 1 + 3/2; looping back by c
        # instead gives V = 1 + V/2, only 2
        ('R{"r"}max=? [ C ]', ["5/2", "3", "0", "0", "0"]),
        ('R{"r"}min=? [ C ]', ["0", "0", "0", "0", "0"]),
        # f loops at x=3 paying 1 a step: infinite wherever x=3 can be reached
        ('R{"loop"}max=? [ C ]', ["inf", "inf", "0", "inf", "0"]),
        ('R{"loop"}min=? [ C ]', ["2", "0", "0", "inf", "0"]),
    ],
)
def test_total_rewards_by_hand(tmp_path: Path, prop: str, values: list[str]) -> None:
    path = tmp_path / "hand.nm"
    path.write_text(HAND)
    result = checked(load_model(read_source(path)), prop)
    assert result.exact_values == [float("inf") if v == "inf" else Fraction(v) for v in values]


def test_total_reward_report_and_strategy(tmp_path: Path) -> None:
    path, strategy = tmp_path / "hand.nm", tmp_path / "total.strat"
    path.write_text(HAND)
    out = CliRunner().invoke(cli, ["check", str(path), "--prop", 'R{"r"}max=? [ C ]',
                                   "--export-strategy", str(strategy)])  # fmt: skip
    assert out.exit_code == 0, out.output
    assert "Result: 2.5 (exact: 5/2)" in out.output
    assert "value = expected total reward under it" in out.output
    # x=2, x=3 and x=4 loop for good; x=0 and x=1 form no end component (a leaves it)
    assert "Precomputation: staying = 3, inf = 0, maybe = 2" in out.output
    assert strategy.read_text().splitlines() == [
        "(0)=a", "(1)=d", "(2)=e", "(3)=f", "(4)=g"
    ]  # fmt: skip


def test_a_prism_strategy_for_a_total_reward_is_judged_by_its_chain(tmp_path: Path) -> None:
    """At x=1, c leads back to x=0, where a pays 1 again: V = 1 + V/2 = 2 instead of 5/2."""
    path, props, log = tmp_path / "hand.nm", tmp_path / "t.props", tmp_path / "t.log"
    path.write_text(HAND)
    props.write_text('"t": R{"r"}max=? [ C ];\n')
    log.write_text("Result: 2.5 (exact floating point)\n")
    for action, verdict in (("d", "agree"), ("c", "DIFFER")):
        strategy = tmp_path / f"{action}.strat"
        strategy.write_text(f"(0)=a\n(1)={action}\n(2)=e\n(3)=f\n(4)=g\n")
        output = judged_strategy([path, props, log], strategy, verdict)
    assert "(x=1): PRISM c, ridegen d; value under PRISM's 2.0, optimum 3.0" in output
