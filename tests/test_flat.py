"""The fast path for ridegen's flat exports builds the same model as the lark path.

Every shipped and generated export is read both ways and compared array by array; texts that
leave the flat form, or are unusual in it, must fall back to lark (and get its result or its
error).
"""

from __future__ import annotations

import random
import re
import sys
from collections.abc import Callable

import numpy as np
import pytest
from conftest import MODELS
from hypothesis import given, settings
from hypothesis import strategies as st

from ridegen.errors import RidegenError, SourceText
from ridegen.export.prism import render_prism
from ridegen.mdp import MDP, Variable
from ridegen.prism import load_model
from ridegen.prism.explore import state_names_from_comments
from ridegen.prism.flat import command_patterns, read_flat
from ridegen.regions import build_mdp
from ridegen.synthetic import city_road_map, grid_road_map, synthetic_road_map

ARRAYS = (
    "choice_start",
    "choice_action",
    "transition_start",
    "transition_target",
    "transition_probability",
    "state_values",
    "deadlocks",
)


def assert_same_mdp(fast: MDP, general: MDP) -> None:
    for name in ARRAYS:
        a, b = getattr(fast, name), getattr(general, name)
        assert a.dtype == b.dtype, name
        assert np.array_equal(a, b), name
    assert fast.actions == general.actions
    assert fast.initial_state == general.initial_state
    assert fast.variables == general.variables
    assert fast.state_names == general.state_names
    assert (fast.exact is None) == (general.exact is None)
    if fast.exact is not None and general.exact is not None:
        assert np.array_equal(fast.exact.numerator, general.exact.numerator)
        assert np.array_equal(fast.exact.denominator, general.exact.denominator)
    assert list(fast.labels) == list(general.labels)
    for name in fast.labels:
        assert np.array_equal(fast.labels[name], general.labels[name]), name


def both_ways(text: str, name: str = "model.nm") -> tuple[object, object]:
    """(fast model or None, general model or the RidegenError it raised)."""
    source = SourceText(text, name)
    fast = read_flat(source, 10_000_000)
    try:
        general: object = load_model(source, fast_path=False)
    except RidegenError as e:
        general = e
    return fast, general


def assert_equivalent(text: str) -> bool:
    """The fast path either declines or agrees with lark; True if it took the text."""
    fast, general = both_ways(text)
    if fast is None:
        return False
    assert not isinstance(general, RidegenError), f"lark refuses what the fast path took: {general}"
    assert_same_mdp(fast.mdp, general.mdp)  # type: ignore[attr-defined]
    assert fast.warnings == general.warnings == []  # type: ignore[attr-defined]
    return True


def export_text(mdp: MDP) -> str:
    return "".join(render_prism(mdp, ["test model"]))


@pytest.mark.parametrize("name", ["ride.nm", "fig3.nm"])
def test_shipped_models(name: str) -> None:
    assert assert_equivalent((MODELS / name).read_text())


@pytest.mark.parametrize(("rows", "cols"), [(1, 1), (2, 3), (5, 4)])
def test_generated_grids(rows: int, cols: int) -> None:
    mdp = build_mdp(synthetic_road_map(grid_road_map(rows, cols), seed=rows * 10 + cols))
    assert assert_equivalent(export_text(mdp))


@pytest.mark.parametrize("intersections", [3, 40])
def test_generated_cities(intersections: int) -> None:
    mdp = build_mdp(synthetic_road_map(city_road_map(intersections, seed=intersections)))
    assert assert_equivalent(export_text(mdp))


@st.composite
def flat_models(draw: st.DrawFn) -> str:
    """Random one-variable models in the exported form, with some irregular choices."""
    n = draw(st.integers(1, 12))
    low = draw(st.integers(-3, 3))
    actions = draw(st.lists(st.sampled_from(["", "a", "b", "go", "stay"]), min_size=1, max_size=4))
    lines = [
        "mdp",
        "",
        "module m",
        f"  x : [{low}..{low + n - 1}] init {low + draw(st.integers(0, n - 1))};",
    ]
    for state in draw(st.permutations(range(n))):
        if draw(st.booleans()):
            lines.append(f"  // state {state + low}: q{state}")
        for _ in range(draw(st.sampled_from([1, 1, 1, 2, 2, 3, 0]))):
            action = draw(st.sampled_from(actions))
            k = draw(st.integers(1, min(3, n)))
            targets = draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k, unique=True))
            weights = draw(st.lists(st.integers(1, 9), min_size=k, max_size=k))
            total = sum(weights)
            style = draw(st.sampled_from(["fraction", "decimal", "bare"]))
            if k == 1 and style == "bare":
                terms = [f"(x'={targets[0] + low})"]
            elif style == "decimal" and total in (2, 4, 5, 8, 10, 16, 20, 25):
                terms = [
                    f"{w / total!r}:(x'={t + low})" for w, t in zip(weights, targets, strict=True)
                ]
            else:
                terms = [
                    f"{w}/{total}:(x'={t + low})" for w, t in zip(weights, targets, strict=True)
                ]
            lines.append(f"  [{action}] x={state + low} -> {' + '.join(terms)};")
    lines.append("endmodule")
    for label in draw(st.lists(st.sampled_from(["goal", "safe", "p_1"]), unique=True)):
        members = draw(st.lists(st.integers(0, n - 1), unique=True))
        if members:
            atoms = [f"x={m + low}" for m in members]
            if len(members) >= 3 and draw(st.booleans()):
                atoms = [f"(x>={min(members) + low} & x<={max(members) + low})"]
            expression = " | ".join(atoms)
            if draw(st.booleans()):
                expression = f"({expression})"
        else:
            expression = "false"
        lines.append(f'label "{label}" = {expression};')
    return "\n".join(lines) + "\n"


@settings(max_examples=300, deadline=None)
@given(flat_models())
def test_random_flat_models(text: str) -> None:
    """Read by the fast path unless lark warns (of a deadlock)."""
    fast, general = both_ways(text)
    if fast is None:
        assert isinstance(general, RidegenError) or general.warnings  # type: ignore[attr-defined]
    assert_equivalent(text)


MUTATIONS = [
    # Each keeps the text PRISM-like but leaves the regular flat form: lark must decide.
    ("s=0 ->", "s=0 & true ->"),
    ("17/20:", "0.85000001:"),
    ("17/20:", "17/21:"),
    ("(s'=21)", "(s'=34)"),
    ("mdp\n", "dtmc\n"),
    ("[GoRight] s=0", "[GoRight] s=0 | s=1"),
    ("module robot", "module robot\n  t : bool init false;"),
    ('label "is_D" = s=32;', 'label "is_D" = s=32 & s>1;'),
    ('label "is_D" = s=32;', 'label "init" = s=32;'),
    ('label "is_D" = s=32;', 'label "is_D" = t=32;'),
    ('label "is_D" = s=32;', 'label "is_D" = s=3 | (t>=1 & s<=4);'),
    ('label "is_D" = s=32;', 'label "is_D" = s=32;\nlabel "is_D" = s=1;'),
    ("[GoRight] s=0", "[module] s=0"),
    ("endmodule", 'endmodule\nrewards "r" true : 1; endrewards'),
    ("  // state 32: I5-R9\n  [FollowRoad] s=32 -> 1:(s'=16);", ""),
    ("[GoRight] s=0 -> 17/20:(s'=21)", "[GoRight] s=0 -> 17/20:(s'=21) + 0:(s'=5)"),
    ("-> 1:(s'=16);", "-> 1/2:(s'=16) + 1/2:(s'=16);"),
]


@pytest.mark.parametrize(("old", "new"), MUTATIONS)
def test_mutations_fall_back_or_agree(old: str, new: str) -> None:
    text = (MODELS / "ride.nm").read_text()
    assert old in text
    mutated = text.replace(old, new, 1)
    fast, general = both_ways(mutated)
    if fast is not None:
        assert not isinstance(general, RidegenError)
        assert_same_mdp(fast.mdp, general.mdp)  # type: ignore[attr-defined]


def test_unusual_flat_models_go_to_lark() -> None:
    """Errors and warnings come from the general path, in its words."""
    text = (MODELS / "ride.nm").read_text()
    out_of_range = text.replace("(s'=21)", "(s'=34)", 1)
    fast, general = both_ways(out_of_range)
    assert fast is None and isinstance(general, RidegenError)
    deadlock = text.replace("  [FollowRoad] s=32 -> 1:(s'=16);", "")
    fast, general = both_ways(deadlock)
    assert fast is None and general.warnings  # type: ignore[union-attr]


def test_random_line_shuffles_of_an_export() -> None:
    """Commands in any order, comments anywhere: still the same model."""
    lines = (MODELS / "ride.nm").read_text().splitlines()
    start = lines.index("module robot") + 2
    end = lines.index("endmodule")
    body = lines[start:end]
    rng = random.Random(7)
    for _ in range(5):
        rng.shuffle(body)
        text = "\n".join(lines[:start] + body + lines[end:]) + "\n"
        assert assert_equivalent(text)


def names_one_by_one(text: str, var: Variable, values: np.ndarray) -> list[str] | None:
    """state_names_from_comments as it was, a match at a time: the specification."""
    names: dict[int, str] = {}
    for match in re.finditer(
        r"^[ \t]*//[ \t]*state[ \t]+(\d+)[ \t]*:[ \t]*(\S(?:.*\S)?)[ \t]*$", text, re.M
    ):
        value = int(match.group(1))
        if var.low <= value <= var.high and value not in names:
            names[value] = match.group(2)
    if not names:
        return None
    return [names.get(int(x), f"({var.name}={var.show(int(x))})") for x in values[:, 0]]


@st.composite
def comment_lines(draw: st.DrawFn) -> str:
    """``// state N: NAME`` comments, some of them odd, and other lines, with any line ends."""
    lines = []
    for _ in range(draw(st.integers(0, 10))):
        odd = draw(st.integers(0, 3)) == 0
        blank = st.sampled_from(["", " ", "\t", "\xa0", "\x0b"] if odd else ["", " ", "\t"])
        value = str(draw(st.integers(-1, 7)))
        parts = [
            draw(blank),
            draw(st.sampled_from(["/", "[a] s=1 -> (s'=0); //"])) if odd else "//",
            draw(blank),
            "State" if odd and draw(st.booleans()) else "state",
            draw(st.sampled_from(["", " "])) if odd else draw(st.sampled_from([" ", "\t"])),
            draw(st.sampled_from(["07", "\u0663", "9" * 20, value])) if odd else value,
            draw(blank),
            ";" if odd and draw(st.booleans()) else ":",
            draw(blank),
            draw(st.sampled_from(["a", "a-b", "x y", "", "q 1 "])),
            draw(blank),
        ]
        lines.append("".join(parts))
        lines.append(draw(st.sampled_from(["\n", "\n", "\r\n", "\r", "\n\n"])))
    return "".join(lines)


@settings(max_examples=300, deadline=None)
@given(comment_lines(), st.integers(-2, 2))
def test_state_names_as_one_match_at_a_time(text: str, low: int) -> None:
    """First line, repeats, values out of range, other digits, other line ends."""
    var = Variable("s", low, low + 4)
    values = np.arange(low, low + 5, dtype=np.int64).reshape(-1, 1)
    assert state_names_from_comments(text, var, values) == names_one_by_one(text, var, values)
    some = values[[0, 2, 3]]
    assert state_names_from_comments(text, var, some) == names_one_by_one(text, var, some)


@pytest.fixture(scope="module")
def grid_export() -> str:
    """Hundreds of commands: an edit can fall at the start, in the middle or at the end."""
    return export_text(build_mdp(synthetic_road_map(grid_road_map(5, 4), seed=54)))


def _first_term(line: str) -> str:
    return line[line.index("->") + 3 : line.index(" + ")]


LINE_EDITS: dict[str, tuple[bool, Callable[[str], str]]] = {
    # name: (the fast path must refuse it, the edit of one command line with two updates or more)
    "semicolon between updates": (True, lambda line: line.replace(" + ", " ; ", 1)),
    "semicolon in the last update": (True, lambda line: line.replace(");", ";);")),
    "stray character": (True, lambda line: line.replace(":", ":#", 1)),
    "exponent with a plus": (True, lambda line: line.replace(_first_term(line), "1e+0:(s'=0)")),
    "update without probability": (True, lambda line: line.replace(" + ", " + (s'=0) + ", 1)),
    "empty update": (True, lambda line: line.replace(" + ", " + + ", 1)),
    "comment before the semicolon": (True, lambda line: line[:-1] + " //;"),
    "unparseable end": (True, lambda line: line[:-2] + "x);"),
    "text after the semicolon": (True, lambda line: line + " x"),
    "a slash after the semicolon": (True, lambda line: line + " / x"),
    "a statement on the next line": (True, lambda line: line + "\n  x;"),
    "other variable assigned": (True, lambda line: line.replace("(s'", "(t'", 1)),
    "other variable in the guard": (True, lambda line: line.replace("] s=", "] t=", 1)),
    "other variable throughout": (True, lambda line: line.replace("s=", "t=").replace("s'", "t'")),
    "keyword action": (True, lambda line: re.sub(r"\[\w*\]", "[endmodule]", line)),
    "split over two lines": (True, lambda line: line.replace("-> ", "->\n", 1)),
    "negative target": (True, lambda line: line.replace("(s'=", "(s'=-", 1)),
    "spaces and tabs": (False, lambda line: line.replace(" + ", "\t+", 1).replace(":(", " : ( ")),
    "no spaces": (False, lambda line: line.replace(" + ", "+").replace(" -> ", "->")),
    "comment after the command": (False, lambda line: line + " // a; b -> 1:(s'=0);"),
    "empty and comment lines around": (False, lambda line: f"\n \t\n// x\n{line}\n  // y;\n"),
}


@pytest.mark.parametrize("where", ["first", "middle", "last"])
@pytest.mark.parametrize("edit", list(LINE_EDITS))
def test_one_command_line_edited(grid_export: str, where: str, edit: str) -> None:
    """One odd line among many must be noticed wherever it is, and an odd but valid one read."""
    lines = grid_export.split("\n")
    commands = [k for k, line in enumerate(lines) if " + " in line]
    k = {"first": commands[0], "middle": commands[len(commands) // 2], "last": commands[-1]}[where]
    refused, change = LINE_EDITS[edit]
    lines[k] = change(lines[k])
    text = "\n".join(lines)
    if refused:
        fast, _ = both_ways(text)
        assert fast is None
    else:
        assert assert_equivalent(text)


def _break_last_update(text: str) -> str:
    """The file's last command with "x" after its last update."""
    end = text.index(");\nendmodule")
    return text[:end] + ")x" + text[end + 1 :]


TEXT_EDITS: dict[str, tuple[bool, Callable[[str], str]]] = {
    "a command after endmodule": (
        True,
        lambda t: t.replace("endmodule", "endmodule\n[a] s=0 -> (s'=1);"),
    ),
    "a statement before the commands": (
        True,
        lambda t: t.replace("\n\n  // state 0:", "\n  t : [0..1];\n\n  // state 0:"),
    ),
    "endmodule before the commands": (
        True,
        lambda t: t.replace("\n\n  // state 0:", "\nendmodule\n// state 0:"),
    ),
    "no endmodule": (True, lambda t: t[: t.index("endmodule")]),
    "a label among the commands": (
        True,
        lambda t: t.replace("\n\n  // state 1:", '\nlabel "a" = s=1;\n// state 1:'),
    ),
    "ends after the last command": (True, lambda t: t[: t.index("\nendmodule")]),
    "the last command's update unparseable": (True, lambda t: _break_last_update(t)),
    "ends after the last command, its update unparseable": (
        True,
        lambda t: _break_last_update(t).split("\nendmodule")[0],
    ),
    "CRLF line ends": (False, lambda t: t.replace("\n", "\r\n")),
    "CR line ends": (False, lambda t: t.replace("\n", "\r")),
    "no line end at the end": (False, lambda t: t.rstrip("\n")),
    "commands in one block": (False, lambda t: t.replace("\n\n  // state", "\n  // state")),
}


@pytest.mark.parametrize("edit", list(TEXT_EDITS))
def test_text_edited(grid_export: str, edit: str) -> None:
    refused, change = TEXT_EDITS[edit]
    text = change(grid_export)
    if refused:
        fast, _ = both_ways(text)
        assert fast is None
    else:
        assert assert_equivalent(text)


@pytest.mark.parametrize(
    "label",
    [
        "(s>=5 & s<=3) | (s>=2 & s<=8)",  # an empty interval within another
        "(s>=2 & s<=9) | (s>=4 & s<=12) | s=7 | s=9",  # overlapping ones
        "(s>=-5 & s<=1) | (s>=30 & s<=40) | s=-1 | s=99",  # beyond the variable's range
        "s=2147483647 | (s>=-2147483648 & s<=0)",  # far beyond
    ],
)
def test_label_intervals(label: str) -> None:
    old = 'label "is_D" = s=32;'
    text = (MODELS / "ride.nm").read_text().replace(old, f'label "is_D" = {label};')
    assert label in text
    assert assert_equivalent(text)


@pytest.mark.parametrize("name", ["se", "e", "s2", "x_1"])
def test_variable_names_and_exponents(name: str) -> None:
    """The variable's letters may be those of an exponent, or it may hold digits."""
    text = re.sub(r"\bs\b", name, (MODELS / "ride.nm").read_text())
    first = f"17/20:({name}'=21) + 39/500:({name}'=22) + 9/125:({name}'=23)"
    assert first in text
    text = text.replace(first, f"8.5e-1:({name}'=21) + 7.8E-2:({name}'=22) + 72e-3:({name}'=23)")
    assert assert_equivalent(text)


@st.composite
def command_lines(draw: st.DrawFn) -> str:
    """Command lines built from the pieces of the flat form, most of them well formed."""
    space = st.sampled_from(["", "", " ", "  ", "\t", "\xa0"])
    number = st.sampled_from(
        ["1", "25", "3/4", "007/10", ".5", "0.25", "1e-3", "2E-1", "1/0", "1e+3"]
    )
    target = st.sampled_from(["0", "3", "-2", "12", "01", "-0"])
    updates = []
    for _ in range(draw(st.integers(1, 3))):
        bare = f"({draw(space)}x'{draw(space)}={draw(space)}{draw(target)}{draw(space)})"
        if draw(st.integers(0, 5)):
            bare = f"{draw(number)}{draw(space)}:{draw(space)}{bare}"
        updates.append(f"{draw(space)}{bare}{draw(space)}")
    pieces = [
        draw(space),
        f"[{draw(space)}{draw(st.sampled_from(['', 'a', 'go2']))}{draw(space)}]",
        f"{draw(space)}{draw(st.sampled_from(['x', 'x', 'y']))}{draw(space)}={draw(target)}",
        f"{draw(space)}->{draw(space)}",
        draw(st.sampled_from(["+", "+", "+", " + ", ";", "+ +"])).join(updates),
        f"{draw(space)};{draw(space)}",
        draw(st.sampled_from(["", "", "// c; d", "/ x", "x"])),
    ]
    for _ in range(draw(st.integers(0, 2))):  # now and then a stray piece
        k = draw(st.integers(0, len(pieces)))
        pieces.insert(k, draw(st.sampled_from([" ", "+", ";", ":", "(", ")", "'", "=", "-", "."])))
    return "".join(pieces)


@pytest.mark.skipif(sys.version_info < (3, 11), reason="possessive repeats came in Python 3.11")
@settings(max_examples=500, deadline=None)
@given(st.lists(command_lines(), min_size=1, max_size=6), st.lists(st.sampled_from(["", "// c"])))
def test_possessive_patterns_are_the_plain_ones(lines: list[str], comments: list[str]) -> None:
    """Possessive repeats only save time: every line matches, and every text splits, the same."""
    plain, possessive = command_patterns("*"), command_patterns("*+")
    for line in lines:
        one, other = plain[0].fullmatch(line.strip()), possessive[0].fullmatch(line.strip())
        assert (one and one.groups()) == (other and other.groups())
    text = "\n".join(["mdp", *comments, *lines, "endmodule"])
    assert plain[1].split(text) == possessive[1].split(text)


def test_repeated_targets_give_the_model_the_fast_path_builds() -> None:
    """0.1 + 0.2 is 0.30000000000000004 in doubles: the general path merges the repeated
    target exactly, so its floats are those of the flat text with the sum written out."""
    merged = "mdp\nmodule m\n  s : [0..1] init 0;\n  [a] s=0 -> 3/10:(s'=1) + 7/10:(s'=0);\n"
    merged += "  [a] s=1 -> 1:(s'=0);\nendmodule\n"
    repeated = merged.replace("3/10:(s'=1)", "0.1:(s'=1) + 0.2:(s'=1)")
    fast, _ = both_ways(merged)
    declined, general = both_ways(repeated)
    assert fast is not None and declined is None
    assert not isinstance(general, RidegenError)
    assert_same_mdp(fast.mdp, general.mdp)  # type: ignore[attr-defined]


def test_sparse_state_values() -> None:
    """Values far apart (a table of them would be too large) are sorted instead."""
    big = 10**11
    text = f"mdp\nmodule m\n  s : [0..{2 * big}] init {big};\n"
    text += f"  [a] s={big} -> 1/2:(s'=0) + 1/2:(s'={2 * big});\n"
    text += f"  [a] s=0 -> 1:(s'={big});\n  [b] s={2 * big} -> 1:(s'={2 * big});\nendmodule\n"
    assert assert_equivalent(text)
    fast, _ = both_ways(text)
    assert fast.mdp.state_values[:, 0].tolist() == [0, big, 2 * big]  # type: ignore[attr-defined]


# ----------------------------------------------------------------------------------------------
# Reward structures after an export (costs a user adds)

REWARD_TAILS = [
    'rewards "steps"\n  true : 1;\nendrewards\n',
    '// costs\nrewards "time"\n  s<5 : 2.5;\n  s>=5 & s<20 : s/4;\n  [GoRight] true : 1;\n'
    "  [FollowRoad] mod(s, 3)=0 : 0.5;\nendrewards\n\nrewards\n  [] s=0 : 3;\nendrewards\n",
    'rewards "r"\n  [GoLeft] s>2 : 1/3;\n  true : max(0, 10 - s);\nendrewards\n'
    'rewards "z"\nendrewards\n',
]


def both_ways_with_rewards(text: str, monkeypatch: pytest.MonkeyPatch) -> tuple[object, object]:
    """(the model load_model builds, the general path's), the first through the fast path:
    the general path's build is forbidden while it loads."""
    from ridegen.prism import builder

    source = SourceText(text, "model.nm")
    general = load_model(source, fast_path=False)
    with monkeypatch.context() as patch:
        patch.setattr(builder._Builder, "build", lambda self: pytest.fail("the general path"))
        fast = load_model(source)
    return fast, general


@pytest.mark.parametrize("tail", REWARD_TAILS)
def test_reward_structures_after_an_export_keep_the_fast_path(
    tail: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The commands through the fast path, the reward structures through lark alone: the same
    model and the same reward arrays as lark reading the whole file."""
    for name in ("ride.nm", "grid"):
        export = (
            (MODELS / name).read_text()
            if name != "grid"
            else export_text(build_mdp(synthetic_road_map(grid_road_map(5, 4), seed=54)))
        )
        fast, general = both_ways_with_rewards(export + tail, monkeypatch)
        assert_same_mdp(fast.mdp, general.mdp)  # type: ignore[attr-defined]
        assert list(fast.rewards) == list(general.rewards)  # type: ignore[attr-defined]
        for structure, (state, action) in general.rewards.items():  # type: ignore[attr-defined]
            fast_state, fast_action = fast.rewards[structure]  # type: ignore[attr-defined]
            assert np.array_equal(fast_state, state) and np.array_equal(fast_action, action)
        assert fast.synchs == general.synchs  # type: ignore[attr-defined]


def test_errors_in_reward_structures_after_an_export_are_the_general_paths() -> None:
    """Positions and words as lark reading the whole file gives them: a reward item's
    unknown action, a syntax error, and a negative reward, kept for a property that uses it."""
    export = (MODELS / "ride.nm").read_text()
    for tail in (
        'rewards "r"\n  [Fly] true : 1;\nendrewards\n',
        'rewards "r"\n  true : ;\nendrewards\n',
    ):
        messages = []
        for fast_path in (True, False):
            with pytest.raises(RidegenError) as raised:
                load_model(SourceText(export + tail, "ride.nm"), fast_path=fast_path)
            messages.append(str(raised.value))
        assert messages[0] == messages[1]
        assert f"ride.nm:{export.count(chr(10)) + 2}:" in messages[0]
    tail = 'rewards "r"\n  s=3 : -1;\nendrewards\n'
    fast = load_model(SourceText(export + tail, "ride.nm"))
    general = load_model(SourceText(export + tail, "ride.nm"), fast_path=False)
    assert str(fast.negative_rewards["r"]) == str(general.negative_rewards["r"])


def test_labels_after_reward_structures_go_to_lark() -> None:
    """Only reward structures may follow: anything else after them is read by lark whole."""
    export = (MODELS / "ride.nm").read_text()
    text = export + 'rewards "r"\n  true : 1;\nendrewards\nlabel "far" = s>20;\n'
    model = load_model(SourceText(text, "ride.nm"))
    assert "far" in model.mdp.labels and "r" in model.rewards
