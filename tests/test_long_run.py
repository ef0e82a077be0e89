"""Long-run average rewards ``R{"r"}max=? [ S ]`` and ``R{"r"}min=? [ S ]``: against Storm's
exact engine on generated models, within the stated bound, and each policy's own long-run
average on its chain, computed here from the chain's bottom components."""

from __future__ import annotations

import random
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from generators import random_reward_model
from references import storm_values_by_valuation, valuation_key
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from test_temporal import checked, judged_strategy
from test_total import sparse_reward_model, with_rewards

from ridegen.cli import cli
from ridegen.files import read_source
from ridegen.mdp import MDP
from ridegen.prism import load_model

MODELS = 40
EXACT_STATES = 120
STORM_STATES = 1000  # Storm took more than a minute for 2,048 (in doubles)


def chain_long_run(mdp: MDP, policy: np.ndarray, rewards: np.ndarray) -> np.ndarray:
    """The long-run average reward of each state in the policy's chain: each bottom
    component's stationary distribution times its rewards, weighted by the probabilities of
    ending in it (dense linear algebra: small models only)."""
    n = mdp.n_states
    p = np.zeros((n, n))
    for state in range(n):
        c = int(policy[state])
        for k in range(mdp.transition_start[c], mdp.transition_start[c + 1]):
            p[state, mdp.transition_target[k]] += mdp.transition_probability[k]
    gain = rewards[policy]
    _, component = connected_components(csr_matrix(p), directed=True, connection="strong")
    values = np.zeros(n)
    bottom = np.zeros(n, dtype=bool)
    for label in np.unique(component):
        members = np.flatnonzero(component == label)
        if p[members][:, np.setdiff1d(np.arange(n), members)].sum() > 0:
            continue
        bottom[members] = True
        block = p[np.ix_(members, members)]
        # pi (P - I) = 0, sum pi = 1
        system = np.vstack([(block - np.eye(len(members))).T, np.ones(len(members))])
        rhs = np.zeros(len(members) + 1)
        rhs[-1] = 1.0
        pi = np.linalg.lstsq(system, rhs, rcond=None)[0]
        values[members] = pi @ gain[members]
    transient = np.flatnonzero(~bottom)
    if transient.size:
        inner = p[np.ix_(transient, transient)]
        into = p[np.ix_(transient, np.flatnonzero(bottom))] @ values[bottom]
        values[transient] = np.linalg.solve(np.eye(len(transient)) - inner, into)
    return values


@pytest.mark.parametrize("seed", range(MODELS))
def test_long_run_rewards_against_storm_and_their_chains(seed: int, tmp_path: Path) -> None:
    rng = random.Random(9100 + seed)
    path = tmp_path / f"s{seed}.nm"
    text = sparse_reward_model(rng) if seed % 2 else random_reward_model(rng)
    model, _, _, rewards = with_rewards(path, text)
    mdp = model.mdp
    names = [v.name for v in mdp.variables]
    for optimum in ("max", "min"):
        text = f'R{{"r"}}{optimum}=? [ S ]'
        result = checked(model, text)
        bound = result.precision.bound
        # the stated bound is the gains' certificate plus Pmax's on the quotient, which may be
        # loose (5e-8 where its expected steps are not bounded); the values must be closer
        assert result.precision.kind == "verified" and bound is not None and bound <= 1e-6
        if mdp.n_states > STORM_STATES:
            continue
        # Storm's exact engine took minutes on 256 states (and 0.1 s on 117): exact where the
        # model is small, else Storm in doubles, which computes long-run averages to 1e-6 of
        # their size
        exact = mdp.n_states <= EXACT_STATES
        storm = storm_values_by_valuation(path, text, exact=exact)
        like = next(iter(storm))
        for state in range(mdp.n_states):
            expected = storm[valuation_key(names, mdp.state_values[state].tolist(), like)]
            if exact:
                error = abs(Fraction(float(result.values[state])) - expected)
                assert error <= min(bound + 1e-15, 1e-9), (text, state, float(error), bound)
            else:
                within = 1e-6 * max(1.0, abs(float(expected)))  # Storm's relative precision
                assert abs(float(result.values[state]) - float(expected)) <= within, (text, state)
        theirs = chain_long_run(mdp, result.policy, rewards)
        assert np.abs(theirs - result.values).max() <= 1e-8, text


CYCLES = """mdp
module m
  x : [0..4] init 0;
  [stay] x=0 -> (x'=0);
  [go]   x=0 -> 0.5:(x'=1) + 0.5:(x'=3);
  [on]   x=1 -> (x'=2);
  [back] x=2 -> (x'=1);
  [out]  x=2 -> (x'=0);
  [rest] x=3 -> (x'=3);
  [jump] x=3 -> (x'=4);
  [wait] x=4 -> (x'=3);
endmodule
rewards "r"
  [stay] true : 1;
  x=1 : 1;
  x=2 : 3;
  [rest] true : 2.5;
  x=4 : 4;
endrewards
"""


@pytest.mark.parametrize(
    "prop, values",
    [
        # x=1 and x=2 alternate (rewards 1 and 3): 2 a step; x=3 and x=4 alternate (0 and 4)
        # for 2, or x=3 rests for 2.5, which every state can reach surely
        ('R{"r"}max=? [ S ]', [2.5, 2.5, 2.5, 2.5, 2.5]),
        ('R{"r"}min=? [ S ]', [1.0, 1.0, 1.0, 2.0, 2.0]),
    ],
)
def test_long_run_rewards_by_hand(tmp_path: Path, prop: str, values: list[float]) -> None:
    """x=2 leads back to x=0, so x=0, x=1 and x=2 form an end component, and x=3 and x=4
    another. Rmax: from x=0, go reaches x=1 or x=3; from x=1 the robot returns to x=0 and
    tries again, until x=3, where it rests for 2.5 a step. Rmin: x=3 and x=4 cannot leave, for
    2 at least (jump and wait), while x=0's stay gives 1."""
    path = tmp_path / "cycles.nm"
    path.write_text(CYCLES)
    result = checked(load_model(read_source(path)), prop)
    assert np.abs(result.values - np.array(values)).max() <= 1e-12, result.values


def test_long_run_report_and_strategy(tmp_path: Path) -> None:
    path, strategy = tmp_path / "cycles.nm", tmp_path / "s.strat"
    path.write_text(CYCLES)
    out = CliRunner().invoke(cli, ["check", str(path), "--prop", 'R{"r"}max=? [ S ]',
                                   "--export-strategy", str(strategy)])  # fmt: skip
    assert out.exit_code == 0, out.output
    assert "value = long-run average reward under it" in out.output
    assert "Note: floating point only: long-run averages are computed in floating point" in (
        out.output
    )
    assert "(3)=rest" in strategy.read_text()
    out = CliRunner().invoke(cli, ["check", str(path), "--exact", "--prop", 'R{"r"}max=? [ S ]'])
    assert out.exit_code == 2 and "computed in floating point only" in out.output


def test_a_prism_strategy_for_a_long_run_reward_is_judged_by_its_chain(tmp_path: Path) -> None:
    """Jumping at x=3 instead of resting: 2 a step instead of 2.5."""
    path, props, log = tmp_path / "cycles.nm", tmp_path / "s.props", tmp_path / "s.log"
    path.write_text(CYCLES)
    props.write_text('"s": R{"r"}max=? [ S ];\n')
    log.write_text("Result: 2.5 (exact floating point)\n")
    for action, verdict in (("rest", "agree"), ("jump", "DIFFER")):
        strategy = tmp_path / f"{action}.strat"
        strategy.write_text(f"(0)=go\n(1)=on\n(2)=out\n(3)={action}\n(4)=wait\n")
        output = judged_strategy([path, props, log], strategy, verdict)
    assert "(x=3): PRISM jump, ridegen rest; value under PRISM's 2.0" in output, output
