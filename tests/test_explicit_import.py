"""`ridegen check` and `ridegen diff` on PRISM's explicit files (.tra, .lab, .sta)."""

from __future__ import annotations

import itertools
import json
import random
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from conftest import MODELS, REFERENCE, run

LOGS = REFERENCE / "prism-logs"

# fig3.nm as `prism fig3.nm -exportmodel fig3.all` writes it (PRISM's explicit format).
FIG3_TRA = """4 8 12
0 0 1 1 a1
1 0 1 0.1 a2
1 0 2 0.5 a2
1 0 3 0.4 a2
1 1 2 0.56 a3
1 1 3 0.44 a3
1 2 0 0.8 a4
1 2 1 0.2 a4
2 0 2 1 a1
2 1 0 1 a4
3 0 3 1 a1
3 1 3 1 a4
"""
FIG3_LAB = '0="init" 1="deadlock" 2="R2" 3="R3" 4="Init"\n0: 0 4\n2: 2\n3: 3\n'
FIG3_STA = "(q)\n0:(0)\n1:(1)\n2:(2)\n3:(3)\n"


def write_fig3(
    folder: Path, tra: str = FIG3_TRA, lab: str = FIG3_LAB, sta: str | None = FIG3_STA
) -> Path:
    (folder / "fig3.tra").write_text(tra)
    (folder / "fig3.lab").write_text(lab)
    if sta is not None:
        (folder / "fig3.sta").write_text(sta)
    return folder / "fig3.tra"


def test_fig3_explicit_gives_prisms_results(tmp_path: Path) -> None:
    model = write_fig3(tmp_path)
    code, out, err = run("diff", str(model), str(LOGS / "fig3.props"), str(LOGS / "fig3.exact.log"))
    assert code == 0, out + err
    assert "5 agree, 0 differ" in out
    code, out, _ = run("check", str(model), "--prop", "Pmax=? [ F q=2 ]", "--json", "-")
    prop = json.loads(out)["properties"][0]
    assert prop["result_exact"] == "14/25"
    assert [row["action"] for row in prop["policy"]][:2] == ["a1", "a3"]


def test_all_suffix_and_no_states_file(tmp_path: Path) -> None:
    write_fig3(tmp_path, sta=None)
    code, out, err = run("check", str(tmp_path / "fig3.all"), "--prop", 'Pmax=? [ !"R3" U "R2" ]')
    assert code == 0, err
    assert "Result: 0.56 (exact: 14/25)" in out
    code, _, err = run("check", str(tmp_path / "fig3.all"), "--prop", "Pmax=? [ F q=2 ]")
    assert code == 2 and "unknown identifier 'q'" in err


def test_ride_explicit_export_checks_like_the_prism_language_export(tmp_path: Path) -> None:
    code, _, err = run(
        "export", str(MODELS / "ride.yaml"), "--format", "explicit", "-o", str(tmp_path / "ride")
    )
    assert code == 0, err
    results = []
    for model in (MODELS / "ride.nm", tmp_path / "ride.tra"):
        code, out, err = run("check", str(model), str(MODELS / "ride.pctl"), "--json", "-")
        assert code == 0, err
        results.append(
            [
                (p["values_exact"], [r["action"] for r in p["policy"]])
                for p in json.loads(out)["properties"]
            ]
        )
    assert results[0] == results[1]


def test_inexact_decimals_are_checked_in_floating_point(tmp_path: Path) -> None:
    tra = "2 2 3\n0 0 0 0.3333333333333333 go\n0 0 1 0.6666666666666666 go\n1 0 1 1 stay\n"
    model = write_fig3(tmp_path, tra=tra, lab='0="init" 1="goal"\n0: 0\n1: 1\n', sta=None)
    code, out, err = run("check", str(model), "--prop", 'Pmax=? [ F "goal" ]')
    assert code == 0, err
    assert "floating point" in out and "Result: 1.0" in out


@pytest.mark.parametrize(
    ("tra", "lab", "message"),
    [
        ("4 8\n", FIG3_LAB, "fig3.tra:1:1: error: expected the header"),
        (
            FIG3_TRA.replace("1 1 2 0.56 a3", "1 1 9 0.56 a3"),
            FIG3_LAB,
            "fig3.tra:6:5: error: target 9 is outside 0..3",
        ),
        (
            FIG3_TRA.replace("0.56 a3", "0.57 a3"),
            FIG3_LAB,
            "fig3.tra:6:1: error: the probabilities of this choice sum to",
        ),
        (
            FIG3_TRA.replace("1 0 2 0.5 a2", "1 0 2 x a2"),
            FIG3_LAB,
            "fig3.tra:4:1: error: expected a transition",
        ),
        (FIG3_TRA.replace("4 8 12", "4 8 13"), FIG3_LAB, "the header announces 13 transitions"),
        (
            FIG3_TRA.replace("1 0 2 0.5 a2", "1 0 2 -0.5 a2"),
            FIG3_LAB,
            "fig3.tra:4:7: error: the probability -0.5 is outside (0, 1]",
        ),
        (
            FIG3_TRA,
            FIG3_LAB.replace("0: 0 4", "0: 0 4\n1: 0"),
            "fig3.lab:1:1: error: the model has 2 initial states",
        ),
        (
            FIG3_TRA,
            FIG3_LAB.replace("2: 2", "2: 7"),
            "fig3.lab:3:1: error: label number 7 is not declared",
        ),
        (FIG3_TRA, "init goal\n", "fig3.lab:1:1: error: expected the header"),
        (  # merging the lines would make R2 hold at q3: Pmax 1 instead of 0.56
            FIG3_TRA,
            FIG3_LAB.replace("3: 3", "3: 3\n3: 2"),
            "fig3.lab:5:1: error: state 3 has a second line (the first is line 4)",
        ),
        (
            FIG3_TRA,
            FIG3_LAB.replace('2="R2"', '2="R2" 2="x"'),
            "fig3.lab:1:1: error: label number 2 is declared twice in the header",
        ),
        (
            FIG3_TRA,
            FIG3_LAB.replace('3="R3"', '3="R2"'),
            'fig3.lab:1:1: error: the label "R2" is declared twice in the header',
        ),
        (FIG3_TRA.replace("1 2 1 0.2 a4", "1 2 1 0.2 a5"), FIG3_LAB, "different actions"),
    ],
)
def test_bad_explicit_files(tmp_path: Path, tra: str, lab: str, message: str) -> None:
    model = write_fig3(tmp_path, tra=tra, lab=lab)
    code, _, err = run("check", str(model), "--prop", 'Pmax=? [ F "R2" ]')
    assert code == 2, err
    assert message in err and "Traceback" not in err


def test_missing_labels_file(tmp_path: Path) -> None:
    (tmp_path / "m.tra").write_text(FIG3_TRA)
    code, _, err = run("check", str(tmp_path / "m.tra"), "--prop", 'Pmax=? [ F "R2" ]')
    assert code == 2 and "m.lab is missing" in err
    code, _, err = run(
        "check", str(tmp_path / "m.tra"), "--prop", "P>=1 [ F true ]", "--const", "K=2"
    )
    assert code == 2


def test_a_constant_prisms_output_gives_an_explicit_model_is_refused_there(
    tmp_path: Path,
) -> None:
    model = write_fig3(tmp_path)
    text = (LOGS / "fig3.default.log").read_text()
    header = 'Model checking: "reach": Pmax=? [ !"R3" U "R2" ]\n'
    log = tmp_path / "constant.log"
    log.write_text(text.replace(header, header + "Model constants: K=3\n"))
    code, _, err = run("diff", str(model), str(LOGS / "fig3.props"), str(log))
    assert code == 2
    assert err.startswith(
        f"{log}:31:18: error: PRISM's output gives the constant K=3: an explicit model has no "
        "constants\n"
    ), err


def test_a_state_listed_twice_in_the_states_file_is_refused(tmp_path: Path) -> None:
    model = write_fig3(tmp_path, sta=FIG3_STA.replace("3:(3)", "3:(3)\n3:(2)"))
    code, _, err = run("check", str(model), "--prop", 'Pmax=? [ F "R2" ]')
    assert code == 2 and "fig3.sta:6:1: error: state 3 has a second line" in err, err


@pytest.mark.parametrize("seed", range(8))
def test_sums_to_one_as_fractions_say(seed: int) -> None:
    """In int64 over a common denominator where it fits, with Fractions where not (a prime
    denominator of 2^61 - 1), the same answer as summing Fractions choice by choice."""
    from ridegen.prism.explicit import _sum_to_one

    rng = random.Random(seed)
    denominators = [10**6, 7, 3 * 2**40] if seed % 2 else [2**61 - 1, 10**18, 9]
    choices = []
    for _ in range(200):
        d = rng.choice(denominators)
        parts = sorted(rng.sample(range(1, d), rng.randint(0, 3)))
        cuts = [0, *parts, d]
        choice = [Fraction(b - a, d) for a, b in itertools.pairwise(cuts) if b > a]
        if rng.random() < 0.1:
            choice[-1] += Fraction(1, d)  # off by one part
        choices.append(choice)
    distinct = sorted({f for choice in choices for f in choice})
    index = {f: k for k, f in enumerate(distinct)}
    codes = np.array([index[f] for choice in choices for f in choice], dtype=np.int64)
    starts = np.cumsum([0] + [len(choice) for choice in choices])
    expected = all(sum(choice) == 1 for choice in choices)
    assert _sum_to_one(distinct, codes, starts) == expected
    fixed = [
        choice if sum(choice) == 1 else [*choice[:-1], 1 - sum(choice[:-1])] for choice in choices
    ]
    distinct = sorted({f for choice in fixed for f in choice})
    index = {f: k for k, f in enumerate(distinct)}
    codes = np.array([index[f] for choice in fixed for f in choice], dtype=np.int64)
    assert _sum_to_one(distinct, codes, starts)
