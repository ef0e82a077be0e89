"""`ridegen diff` end to end against the real PRISM outputs in ../shared/reference/prism-logs."""

from __future__ import annotations

import json
import os
import stat
import sys
from pathlib import Path

import pytest
from conftest import REFERENCE, ZERO_LOOP, run

LOGS = REFERENCE / "prism-logs"
QVBS = REFERENCE / "qvbs"
FIG3 = (str(LOGS / "fig3.nm"), str(LOGS / "fig3.props"))
CONSENSUS = (
    str(QVBS / "consensus" / "consensus.2.prism"),
    str(QVBS / "consensus" / "consensus.props"),
)
CSMA = (str(QVBS / "csma" / "csma.2-2.prism"), str(QVBS / "csma" / "csma.props"))


def rows(*args: str) -> dict[str, dict]:
    code, out, err = run("diff", *args, "--json", "-")
    assert code in (0, 1), err
    data = json.loads(out)
    return {row["property"]: row for row in data["rows"]} | {"__exit__": {"code": code}}


@pytest.mark.parametrize(
    "log", ["fig3.default.log", "fig3.explicit.log", "fig3.exact.log", "fig3.results.txt",
            "fig3.results.csv"],
)  # fmt: skip
def test_fig3_agrees_with_every_prism_output(log: str) -> None:
    code, out, err = run("diff", *FIG3, str(LOGS / log))
    assert code == 0, out + err
    assert "DIFFERS" not in out
    assert " 0 differ" in out


def test_fig3_exact_log_compares_fractions_exactly() -> None:
    code, out, _ = run("diff", *FIG3, str(LOGS / "fig3.exact.log"))
    assert code == 0
    line = next(line for line in out.splitlines() if line.startswith("reach "))
    assert "14/25 (exact)" in line and line.split()[-1] == "agree"
    assert "not compared" in out  # PRISM's exact engine refused the bounded until


def test_consensus_k2_probabilities_agree_rewards_beyond_prisms_estimate() -> None:
    """PRISM's expected steps (74.9958 +/- 0.00075, 47.9983 +/- 0.00048) miss the exact 75 and
    48 of the QVBS reference by more than its own estimate: ridegen flags them, and agrees once
    a relative tolerance of 1e-4 is given."""
    code, out, _ = run("diff", *CONSENSUS, str(LOGS / "consensus.2.K2.log"))
    assert code == 1, out
    verdicts = {line.split(" [")[0]: line.split()[-1] for line in out.splitlines()
                if " [K=2] " in line and not line.startswith(" ")}  # fmt: skip
    assert verdicts == {"c1": "agree", "c2": "agree", "disagree": "agree",
                        "steps_max": "DIFFERS", "steps_min": "DIFFERS"}  # fmt: skip
    assert "steps_max [K=2]: differs by 0.0042, outside PRISM's estimated error" in out
    code, out, _ = run("diff", *CONSENSUS, str(LOGS / "consensus.2.K2.log"), "--tol", "1e-4")
    assert code == 0, out
    assert "5 agree, 0 differ" in out


def test_consensus_sweep_beyond_prisms_estimate() -> None:
    """PRISM's K=4 and K=6 values miss the exact ones by more than PRISM's own +/- estimate
    (its estimate is 10 x the last change of value iteration, not a bound): ridegen says so,
    and agrees once a tolerance is given."""
    code, out, _ = run("diff", *CONSENSUS, str(LOGS / "consensus.2.Ksweep.log"))
    assert code == 1
    assert "disagree [K=2]" in out
    differing = [line for line in out.splitlines() if line.rstrip().endswith("DIFFERS")]
    assert [line.split()[0] + " " + line.split()[1] for line in differing] == [
        "disagree [K=4]",
        "disagree [K=6]",
    ]
    assert "not a bound" in out
    code, out, _ = run("diff", *CONSENSUS, str(LOGS / "consensus.2.Ksweep.log"), "--tol", "1e-5")
    assert code == 0, out
    assert "3 agree, 0 differ" in out


def test_csma_agrees() -> None:
    code, out, _ = run("diff", *CSMA, str(LOGS / "csma.2-2.log"))
    assert code == 0, out
    assert "5 agree, 0 differ" in out  # two probabilities, two expected times, one bound


def test_an_altered_log_differs(tmp_path: Path) -> None:
    text = (LOGS / "fig3.default.log").read_text()
    altered = tmp_path / "altered.log"
    assert "Result: 0.56 (exact floating point)" in text
    altered.write_text(text.replace("Result: 0.56 (exact floating point)",
                                    "Result: 0.57 (exact floating point)", 1))  # fmt: skip
    code, out, _ = run("diff", *FIG3, str(altered))
    assert code == 1
    line = next(line for line in out.splitlines() if line.startswith("reach "))
    assert "0.57" in line and line.rstrip().endswith("DIFFERS")


def test_a_property_nested_thousands_deep_is_not_compared_and_nothing_crashes(
    tmp_path: Path,
) -> None:
    deep = "Pmax=? [ " + "!" * 4000 + '"R3" U "R2" ]'
    text = (LOGS / "fig3.default.log").read_text()
    altered = tmp_path / "deep.log"
    altered.write_text(text.replace('"reach": Pmax=? [ !"R3" U "R2" ]', f'"reach": {deep}'))
    code, out, err = run("diff", *FIG3, str(altered))
    assert code == 0 and "internal error" not in err, out + err
    line = next(line for line in out.splitlines() if line.startswith("reach "))
    assert line.endswith("not compared") and "same name, but PRISM checked" in out


def test_json_output() -> None:
    found = rows(*FIG3, str(LOGS / "fig3.default.log"))
    assert found["__exit__"]["code"] == 0
    assert found["reach"]["verdict"] == "agree"


def test_strategy_compared_by_value() -> None:
    code, out, err = run("diff", *FIG3, str(LOGS / "fig3.default.log"), "--property", "reach",
                         "--strategy", str(LOGS / "fig3.strat.txt"))  # fmt: skip
    assert code == 0, out + err
    assert "0 choose another action than ridegen" in out
    assert "agree in every state" in out


def test_strategy_with_another_optimal_tie_and_a_bad_one(tmp_path: Path) -> None:
    worse = tmp_path / "worse.strat.txt"
    worse.write_text("(0)=a1\n(1)=a2\n")  # a2 gives 0.5/0.9 < 0.56
    code, out, _ = run("diff", *FIG3, str(LOGS / "fig3.default.log"), "--property", "reach",
                       "--strategy", str(worse))  # fmt: skip
    assert code == 1
    assert "(q=1): PRISM a2, ridegen a3; value under PRISM's 0.5555555555555556" in out
    assert "DIFFER" in out


def test_strategy_errors_name_their_line_and_column(tmp_path: Path) -> None:
    strategy = tmp_path / "bad.strat"
    for text, where, message in [
        ("(0)=a1\n  (9)=a3\n", "2:3", "names the state (9), which the model does not have"),
        ("(0)=a1\n(1)=  zz\n", "2:7", "chooses 'zz' in state (1), which offers 'a2', 'a3', 'a4'"),
        (
            "(0)=a1\n(1)=\n",
            "2:5",
            "chooses the unlabelled action [] in state (1), which offers 'a2', 'a3', 'a4'",
        ),
        ("(0)=a1\n(1)=a2\n(1)=a3\n", "3:1", "lists the state (1) twice (first on line 2)"),
        ("0:a1\n7:a3\n", "2:1", "names the state 7, which the model does not have"),
    ]:
        strategy.write_text(text)
        code, _, err = run("diff", *FIG3, str(LOGS / "fig3.default.log"), "--property", "reach",
                           "--strategy", str(strategy))  # fmt: skip
        assert code == 2, err
        assert err.startswith(f"{strategy}:{where}: error: PRISM's strategy {message}\n"), err


def test_a_strategy_listing_a_state_twice_is_refused_whatever_the_order(tmp_path: Path) -> None:
    """Before, the last entry won: (1)=a2 then (1)=a3 agreed, (1)=a3 then (1)=a2 differed,
    and a3 was counted as 'another action than ridegen' because a2 came first."""
    for text in ("(0)=a1\n(1)=a2\n(1)=a3\n", "(0)=a1\n(1)=a3\n(1)=a2\n"):
        strategy = tmp_path / "twice.strat"
        strategy.write_text(text)
        code, _, err = run("diff", *FIG3, str(LOGS / "fig3.default.log"), "--property", "reach",
                           "--strategy", str(strategy))  # fmt: skip
        assert code == 2 and "lists the state (1) twice (first on line 2)" in err, err


def test_older_strategy_form_names_states_by_index(tmp_path: Path) -> None:
    """`3:a` lists a state by its index in PRISM's state list, which ridegen numbers the same
    way (sorted by value); it was read but then refused as an unknown state."""
    same = tmp_path / "old.strat"
    same.write_text("0:a1\n1:a3\n")
    code, out, err = run("diff", *FIG3, str(LOGS / "fig3.default.log"), "--property", "reach",
                         "--strategy", str(same))  # fmt: skip
    assert code == 0, out + err
    assert "0 choose another action than ridegen" in out and "agree in every state" in out
    worse = tmp_path / "worse.strat"
    worse.write_text("0=a1\n1=a2\n")
    code, out, _ = run("diff", *FIG3, str(LOGS / "fig3.default.log"), "--property", "reach",
                       "--strategy", str(worse))  # fmt: skip
    assert code == 1 and "(q=1): PRISM a2, ridegen a3" in out, out


def fake_prism(tmp_path: Path, log: Path) -> Path:
    """A stand-in for PRISM's launcher: prints a stored log, records its arguments."""
    script = tmp_path / "prism"
    script.write_text(
        f"#!{sys.executable}\n"
        "import sys\n"
        f"open({str(tmp_path / 'args.txt')!r}, 'w').write(' '.join(sys.argv[1:]))\n"
        f"sys.stdout.write(open({str(log)!r}).read())\n"
    )
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script


def test_runs_an_installed_prism(tmp_path: Path) -> None:
    launcher = fake_prism(tmp_path, LOGS / "consensus.2.K2.log")
    code, out, err = run("diff", *CONSENSUS, "--prism", str(launcher), "--const", "K=2",
                         "--tol", "1e-4")  # fmt: skip
    assert code == 0, out + err
    assert (tmp_path / "args.txt").read_text().endswith("-const K=2")
    assert "disagree [K=2]" in out


def test_finds_prism_on_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fake_prism(tmp_path, LOGS / "fig3.default.log")
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    code, out, err = run("diff", *FIG3, "--prism")
    assert code == 0, out + err


def test_no_prism_installed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    code, _, err = run("diff", *FIG3, "--prism")
    assert code == 2
    assert "no PRISM found on PATH" in err and "Traceback" not in err
    code, _, err = run("diff", *FIG3, "--prism", str(tmp_path / "nowhere" / "prism"))
    assert code == 2 and "no PRISM found at" in err


def test_bad_inputs() -> None:
    code, _, err = run("diff", *FIG3)
    assert code == 2 and "either a PRISM output file or --prism" in err
    code, _, err = run("diff", *FIG3, str(LOGS / "fig3.nm"))
    assert code == 2 and "fig3.nm:1:1: error:" in err
    code, _, err = run("diff", *FIG3, str(LOGS / "fig3.strat.txt"))
    assert code == 2 and "strategy" in err
    code, _, err = run("diff", *FIG3, str(LOGS / "fig3.default.log"), "--tol", "-1")
    assert code == 2 and "--tol" in err


def test_a_constant_prism_gives_that_does_not_fit_is_refused_where_prism_gives_it(
    tmp_path: Path,
) -> None:
    """The builder says --const K=...; the user gave no --const, PRISM's output did."""
    text = (LOGS / "fig3.default.log").read_text()
    header = 'Model checking: "reach": Pmax=? [ !"R3" U "R2" ]\n'
    unknown = tmp_path / "unknown.log"
    unknown.write_text(text.replace(header, header + "Model constants: K=3\n"))
    code, _, err = run("diff", *FIG3, str(unknown))
    assert code == 2, err
    assert err.startswith(
        f"{unknown}:31:18: error: PRISM's output gives the constant K=3: the model declares "
        "no constant K\n"
    ), err
    table = tmp_path / "unknown.txt"
    table.write_text('"reach": Pmax=? [ !"R3" U "R2" ]:\nK\tResult\n2\t0.56\n')
    code, _, err = run("diff", *FIG3, str(table))
    assert code == 2 and err.startswith(
        f"{table}:3:1: error: PRISM's output gives the constant K=2"
    )
    consensus = (LOGS / "consensus.2.K2.log").read_text()
    for given, message in [
        ("K=2.5", "K=2.5: type error: constant K is declared int, found a double"),
        ("K=0x2", "K=0x2: syntax error: found the name 'x2'"),
        ("N=2", f"N=2: constant N already has a value in the model (at {CONSENSUS[0]}:7)"),
    ]:
        altered = tmp_path / "altered.log"
        altered.write_text(consensus.replace("Model constants: K=2", f"Model constants: {given}"))
        code, _, err = run("diff", *CONSENSUS, str(altered))
        assert code == 2, err
        assert err.startswith(
            f"{altered}:31:18: error: PRISM's output gives the constant {message}"
        )
        assert "--const" not in err.splitlines()[0] and "same model and properties" in err
    # a --const the user gave is still named as such
    code, _, err = run("diff", *FIG3, str(LOGS / "fig3.default.log"), "--const", "K=2")
    assert code == 2 and "--const K=2: the model declares no constant K" in err


REWARD_MODEL = ZERO_LOOP.replace("  [] x=2 -> (x'=3);\n", "  [a] x=2 -> (x'=0);\n"
                                 "  [a] x=2 -> (x'=1);\n  [b] x=2 -> (x'=3);\n")  # fmt: skip


def reward_files(tmp_path: Path) -> tuple[str, str, str]:
    model = tmp_path / "loop.nm"
    model.write_text(REWARD_MODEL)
    props = tmp_path / "loop.props"
    props.write_text('"cost": R{"cost"}min=? [ F "done" ]\n')
    results = tmp_path / "loop.results.txt"
    results.write_text('"cost": R{"cost"}min=? [ F "done" ]:\nResult\n2\n')
    return str(model), str(props), str(results)


SHARED_MODEL = """mdp
module m
  x : [0..2] init 0;
  [] x=0 -> 0.5:(x'=1) + 0.5:(x'=2);
  [] x=0 -> 0.9:(x'=1) + 0.1:(x'=2);
  [a] x=0 -> (x'=2);
  [] x>0 -> true;
endmodule
label "goal" = x=1;
"""


def test_strategy_naming_shared_unlabelled_choices_says_so(tmp_path: Path) -> None:
    """PRISM writes an unlabelled choice as an empty action: with two such choices, its list
    cannot say which it took; the report says that ridegen's (the best) is taken."""
    model, props, log, strategy = (tmp_path / n for n in ("m.nm", "m.props", "m.log", "m.strat"))
    model.write_text(SHARED_MODEL)
    props.write_text('"p": Pmax=? [ F "goal" ];\n')
    log.write_text("Result: 0.9 (exact floating point)\n")
    strategy.write_text("(0)=\n")
    args = [str(model), str(props), str(log), "--strategy", str(strategy)]
    code, out, err = run("diff", *args)
    assert code == 0, out + err
    assert "0 choose another action than ridegen" in out
    assert "1 listed states name the action of ridegen's choice, which several choices" in out
    code, out, _ = run("diff", *args, "--json", "-")
    assert code == 0 and json.loads(out)["strategy"]["same_action_shared"] == 1


def test_reward_strategy_compared_by_value(tmp_path: Path) -> None:
    """Optimum: try at x=0, back at x=1 (free retry), b at x=2: 2 from x=0."""
    files = reward_files(tmp_path)
    ours = tmp_path / "ours.strat"
    code, _, err = run("check", files[0], files[1], "--export-strategy", str(ours))
    assert code == 0, err
    code, out, err = run("diff", *files, "--strategy", str(ours))
    assert code == 0, out + err
    assert "0 choose another action than ridegen" in out and "agree in every state" in out
    # "a" at x=2 names two choices (to x=0 or to x=1, both worth 2 one step ahead): one is
    # taken, and with back at x=1 the chain then never reaches "done"
    shared = tmp_path / "shared.strat"
    shared.write_text("(0)=try\n(1)=back\n(2)=a\n")
    code, out, _ = run("diff", *files, "--strategy", str(shared))
    assert code == 1, out
    assert "1 of them name an action that several choices share" in out
    assert "(x=2): PRISM a, ridegen b; value under PRISM's inf, optimum 0.0" in out
    # paying at x=1 costs 4 there and 3 from x=0, not the optimum 2
    worse = tmp_path / "worse.strat"
    worse.write_text("(0)=try\n(1)=pay\n")
    code, out, _ = run("diff", *files, "--strategy", str(worse))
    assert code == 1, out
    assert "(x=1): PRISM pay, ridegen back; value under PRISM's 4.0, optimum 2.0" in out
    # staying at x=0 forever never reaches "done": infinite, not the optimum
    never = tmp_path / "never.strat"
    never.write_text("(0)=stay\n")
    code, out, _ = run("diff", *files, "--strategy", str(never))
    assert code == 1 and "value under PRISM's inf, optimum 2.0" in out, out


# Rmax [ F s=2 ] is infinite at s=0 and s=1 (back/ret cycle forever); go reaches s=2 with
# probability 1/2 each time, so go/ret is finite (2) although go has a successor of infinite
# Rmax: a strategy must miss the target to attain infinity.
CYCLE = """mdp
module m
  s : [0..2] init 0;
  [go]   s=0 -> 1/2:(s'=1) + 1/2:(s'=2);
  [back] s=0 -> (s'=1);
  [ret]  s=1 -> (s'=0);
  [done] s=2 -> true;
endmodule
rewards "r"
  s=0 : 1;
endrewards
"""


def test_reward_strategy_judged_where_the_optimum_is_infinite(tmp_path: Path) -> None:
    model = tmp_path / "cycle.nm"
    model.write_text(CYCLE)
    props = tmp_path / "cycle.props"
    props.write_text('"rmax": R{"r"}max=? [ F s=2 ]\n')
    results = tmp_path / "cycle.results.txt"
    results.write_text('"rmax": R{"r"}max=? [ F s=2 ]:\nResult\nInfinity\n')
    files = (str(model), str(props), str(results))
    ours = tmp_path / "ours.strat"
    code, _, err = run("check", *files[:2], "--export-strategy", str(ours))
    assert code == 0, err
    assert ours.read_text() == "(0)=back\n(1)=ret\n"
    code, out, err = run("diff", *files, "--strategy", str(ours))
    assert code == 0, out + err
    assert "2 states where the optimum is infinite: the strategy's value must be infinite" in out
    assert "agree in every state" in out
    finite = tmp_path / "finite.strat"
    finite.write_text("(0)=go\n(1)=ret\n")
    code, out, _ = run("diff", *files, "--strategy", str(finite))
    assert code == 1, out
    assert "(s=0): PRISM go, ridegen back; value under PRISM's 2.0, optimum inf" in out
    assert "DIFFER (largest difference inf at (s=0)" in out
    code, out, err = run("diff", *files, "--strategy", str(finite), "--json", "-")
    assert code == 1, err
    strategy = json.loads(out)["strategy"]  # infinity as PRISM prints it: strict JSON
    assert strategy["largest_difference"] == "Infinity" and strategy["agree"] is False
    assert strategy["differing_actions"][0]["value_prism_strategy"] == 2.0


def test_a_const_that_contradicts_prisms_output_is_refused(reference) -> None:
    """PRISM's output says which constants it ran with; another --const would compare ridegen's
    results for one model with PRISM's for another."""
    model = reference / "qvbs" / "consensus" / "consensus.2.prism"
    props = reference / "qvbs" / "consensus" / "consensus.props"
    log = reference / "prism-logs" / "consensus.2.K2.log"
    code, _, err = run("diff", str(model), str(props), str(log), "--const", "K=4")
    assert code == 2
    assert "--const K=4, but PRISM's output was made with K=2" in err
    code, out, err = run("diff", str(model), str(props), str(log), "--const", "K=2.0")
    assert "3 agree, 2 differ" in out, err


def test_errors_about_given_constants_are_said_where_the_value_was_given(tmp_path: Path) -> None:
    """The builder and the properties raise them at the value's origin: PRISM's output (its line
    and column, in PRISM's words) or --const, whatever the error says."""
    consensus = (LOGS / "consensus.2.K2.log").read_text()
    huge = "9223372036854775808"  # beyond the integers ridegen evaluates
    for value, reason in [
        (huge, f"the integer {huge} is too large"),
        ("K_max", "its value must be a literal value"),
    ]:
        log = tmp_path / "given.log"
        log.write_text(consensus.replace("Model constants: K=2", f"Model constants: K={value}"))
        code, _, err = run("diff", *CONSENSUS, str(log))
        assert code == 2, err
        first = err.splitlines()[0]
        assert first == f"{log}:31:18: error: PRISM's output gives the constant K={value}: {reason}"
        assert "hint: PRISM's output must come from the same model and properties files" in err
    model, props = CONSENSUS
    code, _, err = run("check", model, props, "--const", f"K={huge}")
    assert code == 2 and err.startswith(f"--const K:1:1: error: the integer {huge} is too large")
    code, _, err = run("check", model, props, "--const", "K=K_max")
    assert code == 2
    assert err.startswith("--const K:1:1: error: the value of --const K must be a literal value")
    # a constant of the properties, from an -exportresults table
    props = tmp_path / "bounded.props"
    props.write_text('const int T;\n"b": Pmax=? [ !"R3" U<=T "R2" ];\n')
    table = tmp_path / "bounded.txt"
    table.write_text('"b": Pmax=? [ !"R3" U<=T "R2" ]:\nT\tResult\n2.5\t0.56\n')
    code, _, err = run("diff", FIG3[0], str(props), str(table))
    assert code == 2 and err.startswith(
        f"{table}:3:1: error: PRISM's output gives the constant T=2.5: type error: constant T "
        "is declared int, found a double\n"
    ), err
    code, _, err = run("check", FIG3[0], str(props), "--const", "T=2.5")
    assert code == 2 and err.startswith(
        "error: --const T=2.5: type error: constant T is declared int, found a double"
    ), err


def fig3_log_with_a_repeated_block(second_result: str) -> str:
    """fig3.default.log as PRISM writes it for a properties file that repeats Pmax=? [ F "R2" ]
    at its end: the block is repeated after the last one, with the result given."""
    text = (LOGS / "fig3.default.log").read_text()
    start = text.index('Model checking: Pmax=? [ F "R2" ]')
    end = text.index("-----", start)
    block = text[start:end].replace(
        "Result: 0.56 (exact floating point)", f"Result: {second_result}"
    )
    return text.rstrip("\n") + "\n\n" + "-" * 69 + "\n\n" + block


def test_a_repeated_property_is_compared_occurrence_by_occurrence(tmp_path: Path) -> None:
    props = tmp_path / "repeated.props"
    props.write_text((LOGS / "fig3.props").read_text() + 'Pmax=? [ F "R2" ];\n')
    log = tmp_path / "repeated.log"
    log.write_text(fig3_log_with_a_repeated_block("0.56 (exact floating point)"))
    found = rows(FIG3[0], str(props), str(log))
    assert found["__exit__"]["code"] == 0
    first, second = found['Pmax=? [ F "R2" ] #1'], found['Pmax=? [ F "R2" ] #2']
    assert first["verdict"] == second["verdict"] == "agree"
    assert (first["occurrence"], second["occurrence"]) == (1, 2)
    assert first["prism"]["line"] < second["prism"]["line"]
    # in order: the second occurrence is compared with PRISM's second result
    log.write_text(fig3_log_with_a_repeated_block("0.57 (exact floating point)"))
    found = rows(FIG3[0], str(props), str(log))
    assert found["__exit__"]["code"] == 1
    assert found['Pmax=? [ F "R2" ] #1']["verdict"] == "agree"
    assert found['Pmax=? [ F "R2" ] #2']["verdict"] == "differ"


def test_one_occurrence_of_a_repeated_property_chosen_by_index(tmp_path: Path) -> None:
    """--property picks one occurrence (3rd or 7th); PRISM's log has both results, and the one
    of the same occurrence is compared, the other left out."""
    props = tmp_path / "repeated.props"
    props.write_text((LOGS / "fig3.props").read_text() + 'Pmax=? [ F "R2" ];\n')
    log = tmp_path / "repeated.log"
    log.write_text(fig3_log_with_a_repeated_block("0.57 (exact floating point)"))
    for index, verdict, code in (("3", "agree", 0), ("7", "differ", 1)):
        found = rows(FIG3[0], str(props), str(log), "--property", index)
        assert found["__exit__"]["code"] == code, index
        compared = [k for k in found if k != "__exit__"]
        assert len(compared) == 1, found
        assert found[compared[0]]["verdict"] == verdict, index
        prism_line = found[compared[0]]["prism"]["line"]
        second = log.read_text().splitlines().index('Model checking: Pmax=? [ F "R2" ]', 120)
        assert (prism_line > second) is (index == "7")


def test_a_repeated_property_that_cannot_be_paired_is_refused(tmp_path: Path) -> None:
    """Checked twice here and once in PRISM's log (or the other way round): which occurrence
    PRISM's result belongs to is unknown, so the diff refuses the files rather than compare
    one occurrence and leave the other 'not compared' with exit code 0."""
    props = tmp_path / "repeated.props"
    props.write_text((LOGS / "fig3.props").read_text() + 'Pmax=? [ F "R2" ];\n')
    code, out, err = run("diff", FIG3[0], str(props), str(LOGS / "fig3.default.log"))
    assert code == 2 and out == ""
    assert err.startswith(
        f'{props}:8:1: error: the property Pmax=? [ F "R2" ] is checked 2 times (lines 4 and '
        "8), but PRISM's output has 1 result for it (line 114): occurrences are paired in "
        "order, and this one has no PRISM result\n"
    ), err
    log = tmp_path / "repeated.log"
    log.write_text(fig3_log_with_a_repeated_block("0.56 (exact floating point)"))
    code, out, err = run("diff", *FIG3, str(log))
    assert code == 2 and out == ""
    line = log.read_text().splitlines().index('Model checking: Pmax=? [ F "R2" ]', 120) + 1
    result = next(
        n for n, text in enumerate(log.read_text().splitlines(), 1) if n > line and "Result" in text
    )
    assert err.startswith(
        f'{log}:{result}:1: error: PRISM\'s output has 2 results for Pmax=? [ F "R2" ] (lines '
        f"114 and {result}), but the properties check it once (line 4): occurrences are paired "
        "in order, and this one has no ridegen property\n"
        f"{result:>5} | Result: 0.56 (exact floating point)\n"
        "      | ^\n"
    ), err
    # an -exportresults table repeating it is refused the same way
    table = tmp_path / "repeated.txt"
    table.write_text(
        (LOGS / "fig3.results.txt").read_text() + '\nPmax=? [ F "R2" ]:\nResult\n0.56\n'
    )
    code, _, err = run("diff", *FIG3, str(table))
    last = len(table.read_text().splitlines())
    assert code == 2 and err.startswith(f"{table}:{last}:1: error: PRISM's output has 2 results")
    assert f"\n{last:>5} | 0.56\n      | ^\n" in err, err


def test_a_model_error_caused_by_a_constant_from_prisms_output_names_it(tmp_path: Path) -> None:
    """N=-1 from PRISM's log makes x's range empty: the error is at the model's line (where the
    range is), and the hint says which constants PRISM's output gave, and where."""
    model = tmp_path / "range.nm"
    model.write_text(
        "mdp\nconst int N;\nmodule m\n  x : [0..N] init 0;\n"
        "  [a] x<N -> 0.5:(x'=x+1) + 0.5:(x'=0);\nendmodule\n"
    )
    props = tmp_path / "range.props"
    props.write_text("Pmax=? [ F x=N ]\n")
    log = tmp_path / "range.log"
    log.write_text(
        "PRISM\n=====\n\nVersion: 4.10.2-dev\n\n" + "-" * 69 + "\n\n"
        "Model checking: Pmax=? [ F x=N ]\nModel constants: N=-1\n\n"
        "Result: 1.0 (exact floating point)\n"
    )
    code, out, err = run("diff", str(model), str(props), str(log))
    assert code == 2 and out == ""
    assert err.startswith(f"{model}:4:3: error: the range [0..-1] of x is empty\n"), err
    assert err.endswith(f"hint: the constants come from PRISM's output {log}: N=-1 (line 9)\n")
