"""The assembly of the MDP from the expanded batches: each chunk's branches sorted by target and
merged where they are expanded, the choices placed in state order, the branches where their
choices are. Checked against the MDP made by hand from the raw expansions (every choice in the
order its batch found it, branches sorted and merged with Fractions), with layers split over
many batches so that states of one batch are far apart and batches' frontiers unsorted."""

from __future__ import annotations

import random
from fractions import Fraction

import numpy as np
import pytest
from generators import random_prism_model, slip_grid
from test_prism_builder import assert_same_model

from ridegen.errors import SourceText
from ridegen.prism import explore, load_model

# Repeated targets in choices of different sizes (updates of probability 0 dropped in some
# states), deadlocks, and a synchronisation whose products repeat targets.
MERGED = """mdp
const int N = 40;
module a
  x : [0..N] init 0;
  [] x<N -> 0.5:(x'=min(x+2,N)) + 0.25:(x'=min(x+2,N)) + 0.25:(x'=x);
  [] x>3 & x<N -> (x/N):(x'=x-1) + (1-x/N):(x'=min(x+1,N));
  [go] x<N-5 -> 0.5:(x'=x+1) + 0.5:(x'=x+5);
endmodule
module b
  y : [0..3] init 0;
  [go] true -> 0.5:(y'=mod(y+1,4)) + 0.5:(y'=y);
  [go] y=2 -> 1:(y'=0);
endmodule
"""

# Probabilities that are not exact (doubles), synchronised: each choice is scaled back to one;
# x=30 is a deadlock.
DOUBLES = """mdp
const double p = pow(2, -0.5);
module a
  x : [0..30] init 0;
  [s] x<30 -> p:(x'=x+1) + (1-p):(x'=min(x+3,30));
endmodule
module b
  y : [0..2] init 0;
  [s] true -> p:(y'=mod(y+1,3)) + (1-p):(y'=y);
endmodule
"""


def recorded_batches(monkeypatch: pytest.MonkeyPatch) -> list:
    """Per expanded batch: its states' values and the choice sets found there."""
    batches: list = []
    original = explore._Explorer._expand_batch

    def expand(self, values):
        expanded = original(self, values)
        batches.append((self.layout, values.copy(), expanded))
        return expanded

    monkeypatch.setattr(explore._Explorer, "_expand_batch", expand)
    return batches


def by_hand(mdp, batches: list) -> dict:
    """The MDP's arrays made from the raw expansions, one choice and branch at a time."""
    layout = batches[0][0]
    keys = layout.keys(layout.encode(np.asarray(mdp.state_values, dtype=np.int64))).tolist()
    state_of = {key: s for s, key in enumerate(keys)}
    choices: dict[int, list] = {s: [] for s in range(len(keys))}
    found_in: dict[int, int] = {}  # the batch a state's choices are from
    exact = True
    for number, (_, values, expanded) in enumerate(batches):
        words = layout.encode(values)
        row_keys = layout.keys(words).tolist()
        for cs, action in expanded:
            exact = exact and cs.num is not None
            for i, row in enumerate(cs.rows.tolist()):
                state = state_of.get(row_keys[row])
                if state is None:
                    continue  # not reachable: expanded with the whole product space
                if found_in.setdefault(state, number) != number:
                    # expanded again: the first expansion was discarded (whole space, window)
                    found_in[state] = number
                    choices[state] = []
                lo, hi = int(cs.bstart[i]), int(cs.bstart[i + 1])
                targets = layout.keys(words[[row] * (hi - lo)] + cs.delta[lo:hi]).tolist()
                branches = [
                    (
                        state_of[t],
                        float(cs.prob[j]),
                        Fraction(int(cs.num[j]), int(cs.den[j])) if cs.num is not None else None,
                    )
                    for t, j in zip(targets, range(lo, hi), strict=True)
                ]
                choices[state].append((action, branches))
    choice_start, choice_action, target, prob, fractions = [0], [], [], [], []
    for s in range(len(keys)):
        for action, branches in choices[s] or [(0, [(s, 1.0, Fraction(1))])]:
            merged: dict[int, list] = {}
            for t, p, f in sorted(branches, key=lambda b: b[0]):  # stable: updates' order
                if t in merged:
                    merged[t][0] += p
                    merged[t][1] = None if f is None or merged[t][1] is None else merged[t][1] + f
                else:
                    merged[t] = [p, f]
            choice_action.append(action)
            for t, (p, f) in merged.items():
                target.append(t)
                prob.append(p)
                fractions.append(f)
            choice_start.append(len(target))
        choice_start[-1:] = [len(target)]
    return {
        "choices": [len(c) or 1 for c in choices.values()],
        "actions": choice_action,
        "transition_start": choice_start,
        "target": target,
        "prob": prob,
        "fractions": fractions if exact else None,
    }


def assert_assembled_by_hand(mdp, batches: list, action_names: list[str]) -> None:
    expected = by_hand(mdp, batches)
    assert np.diff(mdp.choice_start).tolist() == expected["choices"]
    assert [mdp.actions[a] for a in mdp.choice_action] == [
        action_names[a] for a in expected["actions"]
    ]
    assert mdp.transition_start.tolist() == expected["transition_start"]
    assert mdp.transition_target.tolist() == expected["target"]
    if expected["fractions"] is not None:
        assert mdp.exact is not None
        ours = [
            Fraction(int(n), int(d))
            for n, d in zip(mdp.exact.numerator, mdp.exact.denominator, strict=True)
        ]
        assert ours == expected["fractions"]
        assert mdp.transition_probability.tolist() == [float(f) for f in expected["fractions"]]
    else:
        assert mdp.exact is None
        # the merged sums, each choice scaled back to one as the assembly does
        choice = np.repeat(np.arange(mdp.n_choices), np.diff(mdp.transition_start))
        scaled = explore._sum_to_one(np.array(expected["prob"]), choice, mdp.n_choices)
        assert np.array_equal(mdp.transition_probability, scaled)


def build_recorded(monkeypatch: pytest.MonkeyPatch, text: str, batch: int | None):
    """The model built breadth-first in batches of so many states (None: as the explorer
    chooses, with the whole product space or windows of keys), its batches, its actions."""
    with monkeypatch.context() as patch:
        if batch is not None:
            patch.setattr(explore, "ENUMERATE_LIMIT", 0)
            patch.setattr(explore, "WINDOW_MIN", 1 << 40)
            patch.setattr(explore, "_BATCH", batch)
        batches = recorded_batches(patch)
        names: list[list[str]] = []
        original = explore._Explorer._assemble

        def assemble(self, *args):
            names.append(self.action_names)
            return original(self, *args)

        patch.setattr(explore._Explorer, "_assemble", assemble)
        model = load_model(SourceText(text, "m.nm"), fast_path=False)
    return model, batches, names[0]


@pytest.mark.parametrize("batch", [1, 3, 1 << 18, None])
@pytest.mark.parametrize("seed", range(12))
def test_random_models_are_assembled_as_by_hand(
    monkeypatch: pytest.MonkeyPatch, seed: int, batch: int | None
) -> None:
    text = random_prism_model(random.Random(seed))
    model, batches, names = build_recorded(monkeypatch, text, batch)
    assert_assembled_by_hand(model.mdp, batches, names)


@pytest.mark.parametrize("batch", [1, 7, 1 << 18, None])
@pytest.mark.parametrize("text", [MERGED, DOUBLES], ids=["merged", "doubles"])
def test_repeated_targets_and_deadlocks_are_assembled_as_by_hand(
    monkeypatch: pytest.MonkeyPatch, text: str, batch: int | None
) -> None:
    model, batches, names = build_recorded(monkeypatch, text, batch)
    assert_assembled_by_hand(model.mdp, batches, names)
    mdp = model.mdp
    assert (mdp.exact is None) == (text is DOUBLES)
    # what the models are there for: merged repeats, and choices of several sizes
    raw = sum(len(cs.prob) for _, _, expanded in batches for cs, _ in expanded)
    assert mdp.n_transitions < raw
    assert len(set(np.diff(mdp.transition_start).tolist())) > 2
    deadlocked = set(mdp.state_values[mdp.deadlocks, 0].tolist())
    assert deadlocked == ({40} if text is MERGED else {30})  # no command is enabled there


def test_deadlocks_are_assembled_as_by_hand(monkeypatch: pytest.MonkeyPatch) -> None:
    text = """mdp
module m
  x : [0..9] init 0;
  [] x<9 & x!=4 -> 0.5:(x'=x+1) + 0.5:(x'=9);
endmodule
"""
    model, batches, names = build_recorded(monkeypatch, text, 2)
    assert model.mdp.deadlocks.tolist() == [4, 5]  # x=4 and x=9 of the states 0..4, 9
    assert_assembled_by_hand(model.mdp, batches, names)


# the branches of a chunk in order -----------------------------------------------------------


def reference_order(counts: np.ndarray, targets: np.ndarray) -> np.ndarray:
    choice = np.repeat(np.arange(len(counts)), counts)
    return np.lexsort((np.arange(len(targets)), targets, choice))


@pytest.mark.parametrize("seed", range(20))
def test_branch_order_sorts_each_choice_stably(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    uniform = seed % 3 == 0
    counts = np.full(n, int(rng.integers(1, 5))) if uniform else rng.integers(1, 6, size=n)
    if seed % 4 == 1:
        counts[rng.integers(0, n)] = 0  # a choice without branches still keeps its place
    bstart = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=bstart[1:])
    targets = rng.integers(0, 6 if seed % 2 else 10**15, size=int(bstart[-1]))  # repeats
    order = explore._branch_order(bstart, counts, targets, 1)
    expected = reference_order(counts, targets)
    if order is None:
        assert np.array_equal(expected, np.arange(len(targets)))
        assert np.all(np.diff(targets)[np.diff(np.repeat(np.arange(n), counts)) == 0] > 0)
    else:
        assert np.array_equal(order, expected)


def test_branch_order_of_sorted_choices_is_none() -> None:
    counts = np.array([3, 1, 2])
    bstart = np.array([0, 3, 4, 6])
    assert explore._branch_order(bstart, counts, np.array([1, 5, 9, 0, 2, 3]), 1) is None
    repeated = np.array([1, 5, 5, 0, 2, 3])
    assert explore._branch_order(bstart, counts, repeated, 1) is not None
    uniform = np.array([2, 2])
    assert explore._branch_order(np.array([0, 2, 4]), uniform, np.array([1, 2, 0, 7]), 1) is None
    order = explore._branch_order(np.array([0, 2, 4]), uniform, np.array([1, 2, 7, 0]), 1)
    assert order.tolist() == [0, 1, 3, 2]


@pytest.mark.parametrize("uniform", [True, False])
def test_branch_order_of_keys_of_several_words(uniform: bool) -> None:
    rng = np.random.default_rng(5)
    counts = np.full(30, 3) if uniform else rng.integers(1, 5, size=30)
    bstart = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=bstart[1:])
    words = rng.integers(0, 3, size=(int(bstart[-1]), 2))
    dtype = np.dtype([("w0", "<i8"), ("w1", "<i8")])
    keys = np.ascontiguousarray(words).view(dtype).ravel()
    order = explore._branch_order(bstart, counts, keys, 2)
    choice = np.repeat(np.arange(len(counts)), counts)
    expected = np.lexsort((np.arange(len(keys)), words[:, 1], words[:, 0], choice))
    assert np.array_equal(order, expected)


# where keys are among the states --------------------------------------------------------------


@pytest.mark.parametrize(
    "keys",
    [
        np.arange(0, 50, 2, dtype=np.int64),  # dense: a table
        np.array([3, 4, 10**15, 10**15 + 3], dtype=np.int64),  # sparse: searched
        np.array([-(2**62), -5, 0, 7], dtype=np.int64),
        np.array([7], dtype=np.int64),
    ],
)
def test_state_index_finds_keys_as_searching_does(keys: np.ndarray) -> None:
    index = explore._StateIndex(keys)
    assert (index.table is not None) == (keys[-1] - keys[0] < 100)
    found = np.random.default_rng(1).choice(keys, size=40)
    assert np.array_equal(index.of(found), np.searchsorted(keys, found))


GRID = slip_grid(24)


def test_a_grid_is_assembled_alike_expanded_whole_or_by_layers(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Expanded whole, a chunk holds a run of states; by layers, states far apart."""
    whole, batches, names = build_recorded(monkeypatch, GRID, None)
    assert len(batches) == 1  # the whole product space at once
    assert_assembled_by_hand(whole.mdp, batches, names)
    for batch in (1 << 18, 5):
        layered, batches, names = build_recorded(monkeypatch, GRID, batch)
        assert len(batches) >= 48  # a layer per distance from the corner, at least
        assert_assembled_by_hand(layered.mdp, batches, names)
        assert_same_model(whole, layered)


def test_a_model_of_deadlocks_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    text = "mdp\nmodule m\n  x : [0..1] init 0;\n  [] x=1 -> true;\nendmodule\n"
    for batch in (None, 1):
        model, batches, names = build_recorded(monkeypatch, text, batch)
        assert model.mdp.deadlocks.tolist() == [0] and model.mdp.n_transitions == 1
        assert_assembled_by_hand(model.mdp, batches, names)
