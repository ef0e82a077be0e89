"""`ridegen export` and `ridegen spec` end to end: outputs, every bad input, the RIDE script."""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys
import threading
from fractions import Fraction
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import MODELS, PROJECT
from references import storm_values_by_valuation

from ridegen.cli import cli

BAD = Path(__file__).resolve().parent / "bad" / "environment"
BAD_FILES = sorted(BAD.glob("*.yaml"))
SCRIPT = PROJECT / "scripts" / "make_ride_counts.py"


def run(*args: str, stdin: str | None = None) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), input=stdin, catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


def expectation(path: Path) -> tuple[str, tuple[int, int, str] | None]:
    """The message substring and the (line, column, token there) a bad file must produce."""
    first, second = path.read_bytes().decode("ascii", "replace").splitlines()[:2]
    assert first.startswith("# expect: ") and second.startswith("# at: "), path.name
    where = second.removeprefix("# at: ")
    if where == "-":
        return first.removeprefix("# expect: "), None
    position, token = where.split(" ", 1)
    line, column = (int(part) for part in position.split(":"))
    return first.removeprefix("# expect: "), (line, column, token)


# outputs --------------------------------------------------------------------------------------


def test_export_prints_the_ride_model() -> None:
    code, out, err = run("export", str(MODELS / "ride.yaml"))
    assert (code, err) == (0, "")
    assert out == (MODELS / "ride.nm").read_text(encoding="utf-8")


def test_export_writes_a_file(tmp_path: Path) -> None:
    target = tmp_path / "fig3.nm"
    target.write_text("old content", encoding="utf-8")
    code, out, err = run("export", str(MODELS / "fig3.yaml"), "-o", str(target))
    assert (code, out, err) == (0, "", "")
    assert target.read_text(encoding="utf-8") == (MODELS / "fig3.nm").read_text(encoding="utf-8")
    assert [p.name for p in tmp_path.iterdir()] == ["fig3.nm"]  # no temporary files left


def test_export_reads_standard_input() -> None:
    text = (MODELS / "fig3.yaml").read_text(encoding="utf-8")
    code, out, _ = run("export", "-", stdin=text)
    assert code == 0
    assert "// The generic MDP standard input, exported by ridegen" in out
    assert "[a3] s=1 -> 14/25:(s'=2) + 11/25:(s'=3);" in out


@pytest.mark.parametrize("suffix", ["", ".tra", ".all"])
def test_export_explicit_writes_three_files(tmp_path: Path, suffix: str) -> None:
    code, out, err = run(
        "export",
        str(MODELS / "ride.yaml"),
        "--format",
        "explicit",
        "-o",
        str(tmp_path / f"ride{suffix}"),
    )
    assert (code, out, err) == (0, "", "")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ride.lab", "ride.sta", "ride.tra"]
    assert (tmp_path / "ride.tra").read_text(encoding="utf-8").startswith("34 59 141\n")
    assert (
        (tmp_path / "ride.lab")
        .read_text(encoding="utf-8")
        .startswith('0="init" 1="deadlock" 2="is_S" 3="is_U" 4="is_R" 5="is_M" 6="is_D"\n0: 0 2\n')
    )


def test_interrupted_explicit_export_leaves_the_previous_files_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Interrupted while writing the labels, the .tra and .sta already written stay unseen."""
    import ridegen.export.explicit as explicit

    for extension in (".tra", ".sta", ".lab"):
        (tmp_path / f"ride{extension}").write_text("previous\n")

    def interrupted(mdp: object) -> str:
        raise KeyboardInterrupt

    monkeypatch.setattr(explicit, "_labels_text", interrupted)
    args = ["export", str(MODELS / "ride.yaml"), "--format", "explicit", "-o"]
    result = CliRunner().invoke(cli, [*args, str(tmp_path / "ride")])
    assert result.exit_code == 130 and "ridegen: interrupted" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ride.lab", "ride.sta", "ride.tra"]
    for path in tmp_path.iterdir():
        assert path.read_text() == "previous\n", path.name


def test_export_explicit_without_output_is_refused(tmp_path: Path) -> None:
    code, out, err = run("export", str(MODELS / "ride.yaml"), "--format", "explicit")
    assert code == 2 and out == ""
    assert "--format explicit writes three files" in err and "-o BASE" in err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["export", "no/such/env.yaml"], "environment file 'no/such/env.yaml' does not exist"),
        (["export", "."], "environment file '.' is a directory, expected a file"),
        (
            ["export", "MODELS/ride.yaml", "-o", "no/such/folder/x.nm"],
            "folder 'no/such/folder' does not exist",
        ),
    ],
)
def test_unusable_paths_get_a_clear_message(args: list[str], message: str) -> None:
    args = [a.replace("MODELS", str(MODELS)) for a in args]
    code, out, err = run(*args)
    assert code == 2 and out == ""
    assert message in err
    assert "Traceback" not in err


# every bad input -------------------------------------------------------------------------------


def test_the_bad_input_corpus_is_there() -> None:
    assert len(BAD_FILES) >= 40


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.stem for p in BAD_FILES])
def test_bad_environment(path: Path) -> None:
    expected, where = expectation(path)
    code, out, err = run("export", str(path))
    assert code == 2, err
    assert out == ""
    assert "Traceback" not in err and "internal error" not in err
    assert expected in err, err
    if where is None:
        assert err.startswith(f"{path}: error: ")
        return
    line, column, token = where
    assert err.startswith(f"{path}:{line}:{column}: error: "), err
    # the position points at the text the message is about
    text = path.read_bytes().decode("utf-8", "surrogateescape").split("\n")[line - 1]
    token = token.replace("<tab>", "\t").replace("<0xe9>", "\udce9")
    assert text[column - 1 :].startswith(token), (text, column, token)
    assert err.count(": error: ") == 1  # one message


def test_bad_input_through_a_real_process() -> None:
    path = BAD / "outcome_not_adjacent.yaml"
    env = {**os.environ, "PYTHONPATH": str(PROJECT)}
    done = subprocess.run(
        [sys.executable, "-m", "ridegen", "export", str(path)],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.startswith(f"{path}:20:25: error: outcome Goal of FollowRoad at T-Main")
    assert "Traceback" not in done.stderr


def test_good_input_through_a_real_process() -> None:
    env = {**os.environ, "PYTHONPATH": str(PROJECT)}
    done = subprocess.run(
        [sys.executable, "-m", "ridegen", "export", str(MODELS / "ride.yaml")],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert (done.returncode, done.stderr) == (0, "")
    assert done.stdout == (MODELS / "ride.nm").read_text(encoding="utf-8")


# ridegen spec ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("Pmax=? [ (S | R) U D ]", 'Pmax=? [ ("is_S" | "is_R") U "is_D" ]'),
        ("Pmax=? [ (S | (R & M)) U D ]", 'Pmax=? [ ("is_S" | ("is_R" & "is_M")) U "is_D" ]'),
        ("Pmax=? [ !U U D ]", 'Pmax=? [ !"is_U" U "is_D" ]'),
        ("Pmin=? [ F<=10 D ]", 'Pmin=? [ F<=10 "is_D" ]'),
        ('P>=0.5 [ "init" U R ]', 'P>=0.5 [ "init" U "is_R" ]'),
        ("Pmax=? [ G !U ]", 'Pmax=? [ G !"is_U" ]'),
        ("Pmax=? [ X (R&M) ]", 'Pmax=? [ X ("is_R"&"is_M") ]'),
        ('"goal": Pmax=? [ S U D ] // note', '"goal": Pmax=? [ "is_S" U "is_D" ] // note'),
        ('filter(max, Pmax=? [ F D ], "init")', 'filter(max, Pmax=? [ F "is_D" ], "init")'),
        (
            "multi(Pmax=? [ F D ], P>=0.5 [ !U U M ])",
            'multi(Pmax=? [ F "is_D" ], P>=0.5 [ !"is_U" U "is_M" ])',
        ),
        ('R{"time"}min=? [ F D ]', 'R{"time"}min=? [ F "is_D" ]'),
        ("Pmax=? [ true U<=5 D ]", 'Pmax=? [ true U<=5 "is_D" ]'),
        ("Pmax=? [ S W R ]", 'Pmax=? [ "is_S" W "is_R" ]'),
        ("Pmax=? [ (S | R) R D ]", 'Pmax=? [ ("is_S" | "is_R") R "is_D" ]'),
        ("Pmax=? [ F P>=0.9 [ G !U ] ]", 'Pmax=? [ F P>=0.9 [ G !"is_U" ] ]'),
        ("Pmin=? [ S U[2,5] D ]", 'Pmin=? [ "is_S" U[2,5] "is_D" ]'),
    ],
)
def test_spec_translates_property_names(spec: str, expected: str) -> None:
    code, out, err = run("spec", str(MODELS / "ride.yaml"), spec)
    assert (code, err) == (0, "")
    assert out == expected + "\n"


OPERATOR_NAMED = """states:
  q0:
    properties: [F, G, X, U, W, D]
    actions:
      a: {q0: 1}
initial: q0
"""


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("Pmax=? [ F U D ]", 'Pmax=? [ "is_F" U "is_D" ]'),
        ("Pmax=? [ G U<=3 D ]", 'Pmax=? [ "is_G" U<=3 "is_D" ]'),
        ("Pmax=? [ F U (D | G) ]", 'Pmax=? [ "is_F" U ("is_D" | "is_G") ]'),
        ("Pmax=? [ X U W ]", 'Pmax=? [ "is_X" U "is_W" ]'),
        ("Pmax=? [ F U U D ]", 'Pmax=? [ F "is_U" U "is_D" ]'),
        ("Pmax=? [ F U ]", 'Pmax=? [ F "is_U" ]'),
        ("Pmax=? [ F F ]", 'Pmax=? [ F "is_F" ]'),
        ("Pmax=? [ G !X ]", 'Pmax=? [ G !"is_X" ]'),
    ],
)
def test_spec_reads_operator_names_by_their_place(spec: str, expected: str, tmp_path: Path) -> None:
    """F, G, X before a formula are operators; U, W between two formulas too: with properties
    named F and U, F U D is only well formed as "is_F" U "is_D"."""
    environment = tmp_path / "operators.yaml"
    environment.write_text(OPERATOR_NAMED)
    code, out, err = run("spec", str(environment), spec)
    assert (code, err) == (0, "")
    assert out == expected + "\n"


def test_spec_translates_several_properties() -> None:
    code, out, _ = run(
        "spec", str(MODELS / "fig3.yaml"), "Pmax=? [ !R3 U R2 ]", "Pmin=? [ F Init ]"
    )
    assert code == 0
    assert out == 'Pmax=? [ !"is_R3" U "is_R2" ]\nPmin=? [ F "is_Init" ]\n'


@pytest.mark.parametrize(
    ("spec", "position", "message"),
    [
        (
            "Pmax=? [ S U Q ]",
            "<property>:1:14",
            "unknown property 'Q'; the environment's properties are S, U, R, M, D",
        ),
        (
            "Pmax=? [ S D ]",
            "<property>:1:12",
            "expected an operator such as &, |, U or ] before 'D'",
        ),
        ("Pmax=? [ S U $ ]", "<property>:1:14", "unexpected character '$'"),
        ("Pmax=? [ s=3 ]", "<property>:1:10", "unknown property 's'"),
        # the translation is read by the property grammar, its errors placed in the text given
        ("Pmax=? [ F D", "<property>:1:13", "syntax error: unexpected end of input"),
        ("Pmax=? [ F (D ]", "<property>:1:15", "syntax error: found ']', expected ')'"),
        ("Pmax=? [ (S | R) U D ) ]", "<property>:1:22", "syntax error: found ')'"),
        ("Pmax=? [ F D ];\nPmin=? [ (S U D ]", "<property>:2:17", "syntax error: found ']'"),
        ("", "<property>:1:1", "expected a property, found none"),
        ("// only a comment", "<property>:1:1", "expected a property, found none"),
    ],
)
def test_spec_errors(spec: str, position: str, message: str) -> None:
    code, out, err = run("spec", str(MODELS / "ride.yaml"), spec)
    assert code == 2 and out == ""
    assert err.startswith(f"{position}: error: {message}"), err
    assert "Traceback" not in err


def test_spec_numbers_several_properties_in_errors() -> None:
    code, _, err = run("spec", str(MODELS / "ride.yaml"), "Pmax=? [ F D ]", "Pmax=? [ F Z ]")
    assert code == 2
    assert err.startswith("<property 2>:1:12: error: unknown property 'Z'")


def test_spec_needs_a_property_and_a_valid_environment() -> None:
    code, _, err = run("spec", str(MODELS / "ride.yaml"))
    assert code == 2 and "Missing argument 'PROPERTIES...'" in err
    code, _, err = run("spec", str(BAD / "negative_count.yaml"), "Pmax=? [ F Dest ]")
    assert code == 2 and "is negative (-5)" in err


# scripts/make_ride_counts.py -----------------------------------------------------------------


def make_counts(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(PROJECT)}
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, env=env, check=False
    )


def test_make_ride_counts_is_deterministic_and_matches_the_shipped_file(tmp_path: Path) -> None:
    first, second, other = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "c.yaml"
    for path, seed in ((first, "2010"), (second, "2010"), (other, "7")):
        done = make_counts("--seed", seed, "-o", str(path))
        assert done.returncode == 0, done.stderr
    assert first.read_bytes() == second.read_bytes()
    assert first.read_bytes() == (MODELS / "ride.yaml").read_bytes(), (
        "models/ride.yaml is stale: run python scripts/make_ride_counts.py"
    )
    assert other.read_bytes() != first.read_bytes()
    assert "--seed 7" in other.read_text(encoding="utf-8")
    code, _, err = run("export", str(other))
    assert code == 0, err


def test_make_ride_counts_trials_option(tmp_path: Path) -> None:
    path = tmp_path / "ride50.yaml"
    assert make_counts("--trials", "50", "-o", str(path)).returncode == 0
    counts = re.findall(r"^    \w+: \{(.*)\}", path.read_text(encoding="utf-8"), re.M)
    assert len(counts) == 59
    for row in counts:
        assert sum(int(part.split(": ")[1]) for part in row.split(", ")) == 50


def test_long_decimals_are_written_exactly(tmp_path: Path) -> None:
    """A decimal of 22 digits does not fit PRISM's integers as a fraction: it is written as the
    decimal, which Storm reads exactly and ridegen without renormalising."""
    environment = tmp_path / "long.yaml"
    long = "{q2: 0.5600000000000000000001, q3: 0.4399999999999999999999}"
    environment.write_text((MODELS / "fig3.yaml").read_text().replace("{q2: 0.56, q3: 0.44}", long))
    model = tmp_path / "long.nm"
    code, _, err = run("export", str(environment), "-o", str(model))
    assert code == 0, err
    text = model.read_text()
    assert "0.5600000000000000000001:(s'=2) + 0.4399999999999999999999:(s'=3)" in text
    code, out, err = run("check", str(model), "--prop", 'Pmax=? [ F "is_R2" ]')
    assert code == 0 and "normalised" not in out + err, out + err
    theirs = storm_values_by_valuation(model, 'Pmax=? [ F "is_R2" ]', exact=True)
    assert theirs[(("s", 1),)] == Fraction("0.5600000000000000000001")


@pytest.mark.parametrize("form", ["prism", "drn", "explicit"])
def test_output_folder_is_refused(form: str, tmp_path: Path) -> None:
    for output in (str(tmp_path), f"{tmp_path}/"):
        code, _, err = run("export", str(MODELS / "fig3.yaml"), "--format", form, "-o", output)
        assert code == 2 and "names a folder" in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_symbolic_link_stays_and_its_file_keeps_its_permissions(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    real = tmp_path / "real" / "ride.nm"
    real.write_text("old\n")
    real.chmod(0o600)
    link = tmp_path / "ride.nm"
    link.symlink_to(real)
    code, _, err = run("export", str(MODELS / "fig3.yaml"), "-o", str(link))
    assert code == 0, err
    assert link.is_symlink() and link.resolve() == real.resolve()
    assert real.read_text() == (MODELS / "fig3.nm").read_text()
    assert stat.S_IMODE(real.stat().st_mode) == 0o600
    assert [p.name for p in (tmp_path / "real").iterdir()] == ["ride.nm"]  # no temporary left


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="named pipes")
def test_a_named_pipe_is_written_in_place_not_replaced(tmp_path: Path) -> None:
    """As for a device (/dev/null) or bash's >(...): replacing it would delete it."""
    pipe = tmp_path / "pipe"
    os.mkfifo(pipe)
    received: list[str] = []
    reader = threading.Thread(target=lambda: received.append(pipe.read_text()), daemon=True)
    reader.start()
    code, _, err = run("export", str(MODELS / "fig3.yaml"), "-o", str(pipe))
    reader.join(timeout=60)
    assert code == 0, err
    assert stat.S_ISFIFO(pipe.stat().st_mode)
    assert received == [(MODELS / "fig3.nm").read_text()]


@pytest.mark.parametrize("form", ["prism", "drn", "explicit"])
def test_an_output_in_a_missing_folder_is_refused_before_reading(form: str, tmp_path: Path) -> None:
    """The output is checked first: the environment (here missing too) is never read."""
    output = tmp_path / "missing" / "ride.nm"
    code, _, err = run("export", str(tmp_path / "absent.yaml"), "--format", form, "-o", str(output))
    assert code == 2 and "does not exist" in err and "absent.yaml" not in err, err


@pytest.mark.parametrize("command", ["export", "spec"])
def test_a_prism_model_given_for_the_environment_gets_a_hint(command: str) -> None:
    args = [command, str(MODELS / "fig3.nm")] + (["Pmax=? [ F R2 ]"] if command == "spec" else [])
    code, _, err = run(*args)
    assert code == 2 and "YAML syntax error" in err
    assert "hint: this looks like a PRISM model: export and spec read an environment file" in err
