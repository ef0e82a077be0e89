"""The explorer's indexes of commands by the values their guards fix: each command meets exactly
the frontier rows that have its values, so the model is the one built with every command
evaluated over every row (and Storm's)."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
from generators import random_odds_model, random_prism_model
from test_prism_builder import (
    DEEP,
    QVBS,
    assert_same_as_storm,
    assert_same_model,
    storm_build,
    window_layers,
)

from ridegen.errors import RidegenError, SourceText
from ridegen.files import read_source
from ridegen.prism import Model, explore, load_model
from ridegen.prism.encoding import Layout, StateVariable, unique_rows


def unindexed(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every command over every row, its fixed values compared there one by one."""
    original = explore._Explorer._make_index

    def make_index(self, fixed_vars, cmds):
        index = original(self, fixed_vars, cmds)
        none = np.zeros(0, dtype=np.int64)
        return explore._Index(
            vars=none,
            lows=none,
            strides=none,
            keys=np.zeros(len(index.commands), dtype=np.int64),
            commands=index.commands,
            beyond=[list(c.fixed.items()) for c in index.commands],
        )

    monkeypatch.setattr(explore._Explorer, "_make_index", make_index)


def build_both(
    monkeypatch: pytest.MonkeyPatch, source: SourceText, constants: dict[str, str] | None = None
) -> tuple[Model, Model]:
    indexed = load_model(source, constants, fast_path=False)
    with monkeypatch.context() as patch:
        unindexed(patch)
        plain = load_model(source, constants, fast_path=False)
    return indexed, plain


def recorded_indexes(monkeypatch: pytest.MonkeyPatch) -> list[explore._Index]:
    made: list[explore._Index] = []
    original = explore._Explorer._make_index

    def make_index(self, fixed_vars, cmds):
        made.append(index := original(self, fixed_vars, cmds))
        return index

    monkeypatch.setattr(explore._Explorer, "_make_index", make_index)
    return made


@pytest.mark.parametrize(("name", "constants"), QVBS)
def test_indexed_commands_give_the_reference_models(
    monkeypatch: pytest.MonkeyPatch, reference, name: str, constants: dict[str, str]
) -> None:
    source = read_source(reference / "qvbs" / name)
    assert_same_model(*build_both(monkeypatch, source, constants))


@pytest.mark.parametrize("seed", range(20))
def test_indexed_commands_give_random_models(monkeypatch: pytest.MonkeyPatch, seed: int) -> None:
    source = SourceText(random_prism_model(random.Random(seed), labels=2), f"random{seed}.nm")
    assert_same_model(*build_both(monkeypatch, source))


SHAPES = """mdp
global g : [0..2] init 0;
module m0
  x : [0..3] init 0;
  b : bool init false;
  [] x=0 & b=false -> 0.5:(x'=x+1) + 0.5:(x'=x+2);
  [] b=false & x=0 -> (b'=!b);
  [] x=1 -> (x'=3);
  [] x=1 & b=true -> 0.5:(g'=2) + 0.5:(x'=0);
  [] x=1 & g=0 -> (g'=g+1);
  [] (x=2) & x>=g -> (x'=0) & (b'=!b);
  [] 3=x & b -> (x'=x-1);
  [a] x=3 -> (x'=x-3);
  [a] true -> (b'=!b);
  [a] x=3 & x=3 -> (b'=false);
endmodule
module m1
  y : [0..2] init 0;
  [a] y=0 -> 0.3:(y'=y+1) + 0.7:(y'=2);
  [a] y=1 | y=2 -> (y'=0);
  [] y=2 & g=1 -> (y'=y-1);
  [] g=2 & y=2 -> (y'=0);
endmodule
"""


def test_guards_of_every_shape_against_storm(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """Fixed values in either order, repeated, a global's, beside the rest of a guard, with
    flat commands and unfixed ones in the same module and action, synchronised."""
    path = tmp_path / "shapes.nm"
    path.write_text(SHAPES)
    indexes = recorded_indexes(monkeypatch)
    model = load_model(read_source(path))
    assert_same_as_storm(model, storm_build(path, {}))
    assert sorted(len(i.vars) for i in indexes) == [0, 0, 1, 1, 1, 2, 2, 2]
    monkeypatch.undo()
    assert_same_model(*build_both(monkeypatch, read_source(path)))


def test_fixed_values_beyond_one_word(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Three variables of 2^30 values: a key holds two of them, the third is compared."""
    big = 2**30 - 1
    text = (
        "mdp\nmodule m\n"
        + "".join(f"  x{i} : [0..{big}] init 0;\n" for i in range(3))
        + f"  [] x0=0 & x1=0 & x2=0 -> 0.5:(x2'={big}) + 0.5:(x1'=7);\n"
        + f"  [] x0=0 & x1=0 & x2={big} -> (x0'=1);\n"
        + "  [] x0=0 & x1=7 & x2=0 -> (x0'=2) & (x2'=x2+1);\n"
        + "  [] x0=0 & x1=7 & x2=1 -> (x0'=3);\n"
        + "  [] x0=2 & x1=7 & x2=1 & x1>x2 -> (x1'=0);\n"
        + "endmodule\n"
    )
    path = tmp_path / "wide.nm"
    path.write_text(text)
    indexes = recorded_indexes(monkeypatch)
    model = load_model(read_source(path))
    assert_same_as_storm(model, storm_build(path, {}))
    assert model.mdp.n_states == 6
    assert any(len(i.vars) == 2 and all(len(b) == 1 for b in i.beyond) for i in indexes)
    monkeypatch.undo()
    assert_same_model(*build_both(monkeypatch, read_source(path)))


TWO_ERRORS = {
    "unfixed, then fixed": (
        "  [] true -> (x'=x+3);\n  [] x=0 -> (x'=x-1);\n",
        (5, 15, "value 3 of x' is outside x's range [0..2] in state (x=0,y=0)"),
    ),
    "indexed apart": (
        "  [] x=0 & y=0 -> (y'=y+1);\n  [] x=0 -> (x'=x-1);\n  [] x=0 & y=0 -> (x'=x+3);\n",
        (6, 14, "value -1 of x' is outside x's range [0..2] in state (x=0,y=0)"),
    ),
}


@pytest.mark.parametrize("what", sorted(TWO_ERRORS))
def test_of_two_errors_in_one_state_the_first_commands_is_given(what: str) -> None:
    """PRISM evaluates a state's commands in the model's order, and so stops at the first."""
    commands, expected = TWO_ERRORS[what]
    text = f"mdp\nmodule m\n  x : [0..2] init 0;\n  y : [0..2] init 0;\n{commands}endmodule\n"
    with pytest.raises(RidegenError) as caught:
        load_model(SourceText(text, "two.nm"))
    assert (caught.value.line, caught.value.column, caught.value.message) == expected


# exact state-dependent probabilities ----------------------------------------------------------

STATE_DEPENDENT = {
    "rising odds": """mdp
const int N = 30;
module m
  x : [0..N] init 0;
  y : [0..N] init 0;
  [e] x<N -> (1+x/N)/2:(x'=x+1) + (1-x/N)/4:(y'=min(y+1,N)) + (1-x/N)/4:true;
  [n] y<N -> (1+y/N)/2:(y'=y+1) + (1-y/N)/2:(x'=min(x+1,N));
  [w] x>0 -> 0.8:(x'=x-1) + 0.2:true;
endmodule
""",
    "normalised in some states": """mdp
const int N = 40;
module m
  x : [0..N] init 0;
  b : bool init false;
  [] x<N -> x/N/3:(x'=x+1) + (1 - x/N/3 + (b ? 1/1000000 : 0)):(b'=!b);
  [] x=N -> (x'=0);
endmodule
""",
    # p/2147483647 + q/2147483629 + r/(2147483647*2147483629): int64 sums could overflow
    # keys of (x, y) without the offsets would pass 2^63 between x=B and x=B+1
    "far from zero": """mdp
const int B = 2305843009213693951;
module m
  x : [B..B+3] init B;
  y : [-2..1] init 0;
  [] x<B+3 -> (x-B+1)/(y+7):(x'=x+1) + 1-(x-B+1)/(y+7):(y'=mod(y+3,4)-2);
  [] x=B+3 -> (x'=B) & (y'=max(y-1,-2));
endmodule
""",
    "conditions, mod and pow": """mdp
const int N = 30;
module m
  x : [0..N] init 0;
  y : [0..N] init 0;
  b : bool init false;
  [e] x<N -> (mod(x+y,3)=0 ? 3/4 : 1/4+(x+y)/(4*N)):(x'=x+1)
           + (mod(x+y,3)=0 ? 1/4 : 3/4-(x+y)/(4*N)):(y'=min(y+1,N));
  [n] y<N -> (y<N/2 & x>y | b ? 9/10 : pow(1/2, 1+mod(x,3))):(y'=y+1)&(b'=!b)
           + (y<N/2 & x>y | b ? 1/10 : 1-pow(1/2, 1+mod(x,3))):(x'=min(x+1,N));
  [w] true -> (x>0 => y/x < 1/2 ? 1/3 : 2/3):(x'=max(x-1,0)) + (x>0 => y/x < 1/2 ? 2/3 : 1/3):true;
endmodule
""",
    "large denominators": """mdp
const int N = 20;
module m
  x : [0..N] init 0;
  y : [0..N] init 0;
  [] x<N & y<N -> x/2147483647:(x'=x+1) + y/2147483629:(y'=y+1)
                + (1 - x/2147483647 - y/2147483629):(x'=x+1) & (y'=y+1);
  [] x=N | y=N -> (x'=0) & (y'=0);
endmodule
""",
}


def by_fractions(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every valuation evaluated afresh with Fractions, every distribution summed with them."""
    monkeypatch.setattr(explore._ExactMemo, "values", lambda self, rows, evaluate: evaluate(rows))
    monkeypatch.setattr(explore, "rational_arrays", lambda expr, column, n: None)
    monkeypatch.setattr(explore, "_SUM_LIMIT", 0.0)


def layer_by_layer(monkeypatch: pytest.MonkeyPatch) -> None:
    """Breadth-first search alone: neither the whole product space nor windows of keys."""
    monkeypatch.setattr(explore, "ENUMERATE_LIMIT", 0)
    monkeypatch.setattr(explore, "WINDOW_MIN", 1 << 40)


@pytest.mark.parametrize("layers", [False, True], ids=["at once", "layer by layer"])
@pytest.mark.parametrize("what", sorted(STATE_DEPENDENT))
def test_exact_state_dependent_probabilities_as_by_fractions(
    monkeypatch: pytest.MonkeyPatch, what: str, layers: bool
) -> None:
    if layers:
        layer_by_layer(monkeypatch)
    source = SourceText(STATE_DEPENDENT[what], f"{what}.nm")
    model = load_model(source)
    assert model.mdp.exact is not None
    normalised = [w for w in model.warnings if "normalised" in w]
    assert len(normalised) == (what == "normalised in some states")
    with monkeypatch.context() as patch:
        by_fractions(patch)
        assert_same_model(model, load_model(source))


@pytest.mark.parametrize("layers", [False, True], ids=["at once", "layer by layer"])
@pytest.mark.parametrize("what", ["rising odds", "conditions, mod and pow", "large denominators"])
def test_more_valuations_than_are_remembered_stay_exact(
    monkeypatch: pytest.MonkeyPatch, what: str, layers: bool
) -> None:
    """Past _EXACT_MEMO_LIMIT valuations in a batch, too many to evaluate one by one with
    Fractions, array arithmetic on fractions still gives the exact values; where it cannot
    ("large denominators": 2147483647 * 2147483629 passes int64 on the way), the model's
    probabilities are doubles, as they were."""
    if layers:  # layers of few valuations: the memo, full after the first ones
        layer_by_layer(monkeypatch)
    source = SourceText(STATE_DEPENDENT[what], f"{what}.nm")
    with monkeypatch.context() as patch:
        by_fractions(patch)
        reference = load_model(source)
    assert reference.mdp.exact is not None
    monkeypatch.setattr(explore, "_EXACT_MEMO_LIMIT", 3)
    model = load_model(source)
    if what != "large denominators":
        assert_same_model(model, reference)
    else:
        assert model.mdp.exact is None
    with monkeypatch.context() as patch:
        patch.setattr(explore, "rational_arrays", lambda expr, column, n: None)
        assert load_model(source).mdp.exact is None  # as before: doubles


@pytest.mark.parametrize("seed", range(20))
def test_random_state_dependent_odds_as_by_fractions(
    monkeypatch: pytest.MonkeyPatch, seed: int
) -> None:
    """Odds by conditions, mod and pow in random models: by array arithmetic on fractions (in
    batches past the memo's limit too), as by Fractions valuation by valuation."""
    text = random_odds_model(random.Random(seed))
    assert "?" in text or "pow" in text or "/" in text
    source = SourceText(text, f"odds{seed}.nm")
    with monkeypatch.context() as patch:
        by_fractions(patch)
        reference = load_model(source)
    assert reference.mdp.exact is not None
    assert_same_model(load_model(source), reference)
    monkeypatch.setattr(explore, "_EXACT_MEMO_LIMIT", 3)
    assert_same_model(load_model(source), reference)


@pytest.mark.parametrize("what", ["rising odds", "conditions, mod and pow"])
def test_exact_state_dependent_probabilities_against_storm(tmp_path: Path, what: str) -> None:
    path = tmp_path / "odds.nm"
    path.write_text(STATE_DEPENDENT[what])
    assert_same_as_storm(load_model(read_source(path)), storm_build(path, {}))


def test_valuations_are_evaluated_once(monkeypatch: pytest.MonkeyPatch) -> None:
    evaluated: list[int] = []
    original = explore._Explorer._exact_values

    def counted(self, u, deps, rows):
        evaluated.append(len(rows))
        return original(self, u, deps, rows)

    monkeypatch.setattr(explore._Explorer, "_exact_values", counted)
    monkeypatch.setattr(explore, "rational_arrays", lambda expr, column, n: None)  # Fractions
    layer_by_layer(monkeypatch)
    load_model(SourceText(STATE_DEPENDENT["rising odds"], "odds.nm"))
    # the probabilities of [e] (3 updates) read x, those of [n] (2) y: 30 values each
    assert sum(evaluated) == 5 * 30 and len(evaluated) > 5


@pytest.mark.parametrize("seed", range(6))
def test_unique_rows_as_numpy_gives_them(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cases = [
        rng.integers(0, 5, size=(200, 3)),
        rng.integers(-3, 3, size=(50, 1)),
        rng.choice([-(2**62), -1, 0, 2**62], size=(100, 3)),  # spans beyond a word, few values
        rng.integers(-(2**62), 2**62, size=(30, 2)),
        np.repeat(rng.integers(0, 9, size=(5, 4)), 7, axis=0),
        np.zeros((0, 3), dtype=np.int64),
        rng.integers(0, 4, size=(60, 2)) + np.array([2**61 - 1, -2]),
    ]
    for rows in cases:
        distinct, inverse = unique_rows(rows)
        expected, expected_inverse = np.unique(rows, axis=0, return_inverse=True)
        assert np.array_equal(distinct, expected)
        assert np.array_equal(inverse, expected_inverse.ravel())


# windows of keys over several words ----------------------------------------------------------

# Two variables of 2^40 values first: the counter x has the last of three words to itself.
WIDE_COUNTER = """mdp
module m
  w0 : [0..1099511627776] init 0;
  w1 : [0..1099511627776] init 5;
  x : [0..{high}] init {init};
{commands}
endmodule
"""
WIDE = {what: (*case, 10**12, 0) for what, case in DEEP.items()} | {
    # a target in the window's last words but of other upper words is outside it
    "the other words change": (
        "[] x<5000 -> 0.5:(x'=x+1) + 0.5:(x'=x+2);\n[] x=3000 & w1=5 -> (w1'=6);",
        10**6,
        False,
        10**12,
        0,
    ),
    "the end of the last word": (
        "[] x<N -> 0.5:(x'=x+1) + 0.5:(x'=min(x+2,N));\n[] x=N -> (w0'=1);",
        10**6,
        False,
        2**23,
        2**23 - 5000,
    ),
}


@pytest.mark.parametrize("what", sorted(WIDE))
def test_windows_of_keys_of_several_words_are_breadth_first_search(
    monkeypatch: pytest.MonkeyPatch, what: str
) -> None:
    words: list[int] = []
    original = explore._Window.__init__

    def init(self, layout):
        words.append(layout.k)
        original(self, layout)

    monkeypatch.setattr(explore._Window, "__init__", init)
    commands, max_states, discarded, high, init = WIDE[what]
    text = WIDE_COUNTER.format(high=high, init=init, commands=commands.replace("N", str(high)))
    calls = window_layers(monkeypatch, SourceText(text, "wide.nm"), max_states)
    assert set(words) == {3}
    assert any(c is not None and c > 1 for c in calls)  # windows did layers at once
    assert (None in calls) == discarded


@pytest.mark.parametrize("span", [1000, 2**40], ids=["one word over the bounds", "records"])
def test_window_places_of_keys_of_several_words(span: int) -> None:
    """A window's keys and places agree, whether searched through one word over the window's
    bounds or as records (bounds too wide for a word); keys outside it have no place."""
    layout = Layout(
        [StateVariable(f"v{i}", 0, 2**40, False, 0, 0, None) for i in range(3)]  # type: ignore[arg-type]
    )
    assert layout.k == 3
    rng = np.random.default_rng(span)
    values = unique_rows(rng.integers(0, span, size=(3000, 3)))[0]
    window = explore._Window(layout)
    window._hold(values[::2])
    assert (window.local is None) == (span > 10**6)
    keys = layout.keys(layout.encode(values))
    expected = np.where(np.arange(len(values)) % 2 == 0, np.arange(len(values)) // 2, -1)
    assert np.array_equal(window.offsets(keys), expected)
    assert np.array_equal(window.keys(np.arange(window.place())), keys[::2])
