"""Pairing ridegen's results with PRISM's and the verdicts of `ridegen diff`.

Where real PRISM outputs are diffed, the "ridegen" side is played by an independent reference:
Storm (via stormpy), with its exact engine (fractions) or its policy iteration (floats).
"""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction
from pathlib import Path

import pytest
import stormpy
from hypothesis import given
from hypothesis import strategies as st

from ridegen.diff.compare import (
    FLOATING_POINT_ERROR,
    DiffReport,
    OurResult,
    compare_value,
    diff_report,
    normalise_property,
    pair_results,
    unpaired_occurrences,
)
from ridegen.diff.prism_outputs import PrismOutput, PrismResult, read_prism_output
from ridegen.errors import RidegenError, SourceText
from ridegen.files import read_source

# --------------------------------------------------------------------------------------------
# normalise_property


@pytest.mark.parametrize(
    ("a", "b"),
    [
        ('"a"&"b"', '"a" & "b"'),
        ('!"R3"', '! "R3"'),
        ('Pmax=? [ !"R3" U "R2" ]', 'Pmax=?[!"R3" U "R2"]'),
        ('Pmax=? [ !"R3" U "R2" ]', 'Pmax=? [ (!"R3") U ("R2") ]'),
        ('Pmax=? [ !"R3" U "R2" ]', 'P max =? [ !"R3" U "R2" ]'),
        ('Pmax=? [ !"R3" U "R2" ]', '"reach": Pmax=? [ !"R3" U "R2" ];'),
        (
            'Pmin=? [ F "finished"&"all_coins_equal_1" ]',
            'Pmin=? [ F ("finished" & "all_coins_equal_1") ]',
        ),
        ('Pmax=? [ F "finished"&!"agree" ]', 'Pmax=? [ F ("finished" & (!"agree")) ]'),
        ('R{"steps"}max=? [ F "finished" ]', 'R{"steps"} max=?[F "finished"]'),
        ('Rmax=? [ F "a" ]', 'R max=? [ F "a" ]'),
        ('P>=0.5 [ !"R3" U "R2" ]', 'P>=0.50 [ !"R3" U "R2" ]'),
        ('P>=0.5 [ !"R3" U<=2 "R2" ]', 'P>=.5 [ !"R3" U<=(2) "R2" ]'),
        (
            "Pmin=? [ F min_backoff_after_success<K ]",
            "Pmin=? [ F (min_backoff_after_success < K) ]",
        ),
        ('P=? [ F "a" & "b" & "c" ]', 'P=? [ F "a" & ("b" & "c") ]'),
        ('P=? [ F "a" | "b" & "c" ]', 'P=? [ F "a" | ("b" & "c") ]'),
        ('P=? [ F<=k "a" ]', 'P=? [ F<=k ("a") ]'),
        # A bound is a whole expression, as PRISM prints it: F<=K+2 is F<=(K+2).
        ('Pmax=? [ F<=K+2 "goal" ]', 'Pmax=? [ F<=(K+2) "goal" ]'),
        ('P=? [ "a" U<=2*K "b" ]', 'P=? [ "a" U<=(2 * K) "b" ]'),
        ('R{"r"}max=? [ C<=K+1 ]', 'R{"r"}max=? [ C<=(K + 1) ]'),
        ("Rmin=? [ I=K-1 ]", "Rmin=? [ I=(K-1) ]"),
        # PRISM reads an identifier before '(' in a time bound as the whole bound.
        ("P=? [ F<=k (x=1) ]", "P=? [ F<=k(x) = 1 ]"),
        ('filter(max, P=? [ F "a" ], "init")', 'filter(max,P=?[F "a"],"init")'),
        ("Pmax=? [ F x=2 ]", "Pmax=? [ F (x = 2) ]"),
        ('P=? [ "a" U[1,2] "b" ]', 'P=? [ "a" U [1, 2] "b" ]'),
        ('P=? [ F "a" {"init"}{max} ]', 'P=?[F "a"{"init"}{max}]'),
        # Outside the grammar: still whitespace-insensitive.
        ('Pmax=? [ F "a" ] @@ 2', 'Pmax=?[F "a"]@@2'),
    ],
)
def test_same_property_spelled_differently(a: str, b: str) -> None:
    assert normalise_property(a) == normalise_property(b)


@pytest.mark.parametrize(
    ("a", "b"),
    [
        ('Pmax=? [ !"R3" U "R2" ]', 'Pmin=? [ !"R3" U "R2" ]'),
        ('Pmax=? [ !"R3" U "R2" ]', 'Pmax=? [ !"R3" U<=2 "R2" ]'),
        ('Pmax=? [ !"R3" U "R2" ]', 'Pmax=? [ !("R3" U "R2") ]'),
        ('P=? [ F ("a" | "b") & "c" ]', 'P=? [ F "a" | "b" & "c" ]'),
        ('P=? [ F "a" & "b" ]', 'P=? [ F "b" & "a" ]'),
        ("x - (y - z)", "x - y - z"),
        ('"R3"', "R3"),
        ('P>=0.5 [ F "a" ]', 'P>0.5 [ F "a" ]'),
        ('R{"steps"}max=? [ F "a" ]', 'R{"time"}max=? [ F "a" ]'),
        ('P=? [ F<=2 "a" ]', 'P=? [ F<2 "a" ]'),
        ('Pmax=? [ F<=K+2 "goal" ]', 'Pmax=? [ F<=K+1 "goal" ]'),
        ('Pmax=? [ F "a" ] @@ 2', 'Pmax=? [ F "a" ] @@ 3'),
    ],
)
def test_different_properties_stay_different(a: str, b: str) -> None:
    assert normalise_property(a) != normalise_property(b)


@pytest.mark.parametrize(
    "text",
    [
        "P=? [ F<=K (-x > -3) ]",
        'P=? [ "a" U<=K (-x > -3) ]',
        "P=? [ F<=K (-x) > -3 ]",
        "P=? [ F (-x > -3) ]",
        "P=? [ F<=k (x=1) ]",
        'Pmax=? [ F<=K+2 "goal" ]',
        "Rmin=? [ I=K-1 ]",
        'P=? [ "a" U[1,2] "b" ]',
        'P=? [ F "a" | "b" & "c" ]',
        "x - (y - z)",
        'P>=.55 [ F "a" ]',
        "x * 1e-3",
    ],
)
def test_the_normal_form_is_its_own_normal_form(text: str) -> None:
    """Printed back, a property reads as the same property (after a bound, "-x" would not)."""
    key = normalise_property(text)
    assert not key.startswith("~"), key
    assert normalise_property(key) == key


@given(st.text(alphabet='PRUFGX=?[]()!&|<>"abK 0.5{}:,-*/+', max_size=30))
def test_normalising_twice_changes_nothing(text: str) -> None:
    key = normalise_property(text)
    if not key.startswith("~"):  # "~ " marks text outside the grammar, compared as written
        assert normalise_property(key) == key


def test_properties_nested_beyond_the_recursion_limit_fall_back_to_their_tokens() -> None:
    """Lark parses them (LALR needs no recursion), but printing the tree back recurses once
    per level: a RecursionError was an internal error of `ridegen diff`."""
    deep = "Pmax=? [ " + "!" * 5000 + '"R3" U "R2" ]'
    key = normalise_property(deep)
    assert key.startswith("~ ")
    assert key == normalise_property(deep.replace(" U ", "  U  "))
    assert key != normalise_property("Pmax=? [ " + "!" * 4999 + '"R3" U "R2" ]')
    sums = "P=? [ F " + "x+" * 20000 + "x > 2 ]"
    assert normalise_property(sums) == normalise_property(sums.replace("+", " + "))


def test_a_number_beyond_doubles_is_kept_as_written() -> None:
    """Not expanded to an exact fraction of 10^99999999 (which would take minutes)."""
    assert normalise_property('P>=1E-99999999 [ F "a" ]') == 'P>=1e-99999999 [ F "a" ]'


@given(st.text(alphabet='PRUFGX=?[]()!&|<>"ab 0.5{}:,-*/+', max_size=40))
def test_normalise_never_fails_and_ignores_surrounding_space(text: str) -> None:
    key = normalise_property(text)
    assert isinstance(key, str)
    assert normalise_property(f"  {text}\t ") == key


# --------------------------------------------------------------------------------------------
# compare_value


def prism(value: object, accuracy: str = "unstated", **kw: object) -> PrismResult:
    fields: dict[str, object] = {
        "name": None,
        "text": 'Pmax=? [ F "a" ]',
        "constants": {},
        "value": value,
        "exact": accuracy == "exact",
        "accuracy": accuracy,
        "error_estimate": None,
        "relative_error": None,
        "error": None,
        "line": 1,
    }
    fields.update(kw)
    return PrismResult(**fields)  # type: ignore[arg-type]


def test_exact_fractions_are_compared_as_fractions() -> None:
    assert compare_value(Fraction(14, 25), prism(Fraction(14, 25), "exact")).agree
    verdict = compare_value(Fraction(1, 3), prism(Fraction(333333333333, 1000000000000), "exact"))
    assert verdict.status == "differ"
    assert verdict.difference == Fraction(1, 3) - Fraction(333333333333, 1000000000000)
    assert verdict.tolerance == 0


def test_exact_prism_fraction_against_ridegen_float_uses_ridegen_precision() -> None:
    near = compare_value(0.56 + 1e-10, prism(Fraction(14, 25), "exact"), precision=1e-9)
    assert near.agree and "ridegen's precision" in near.reason
    far = compare_value(0.56 + 1e-8, prism(Fraction(14, 25), "exact"), precision=1e-9)
    assert far.status == "differ"
    # --tol does not loosen PRISM's exact results.
    assert not compare_value(
        0.56 + 1e-8, prism(Fraction(14, 25), "exact"), 1e-3, precision=1e-9
    ).agree
    # A float with no stated precision is granted the project's 1e-9.
    assert compare_value(0.56 + 0.9e-9, prism(Fraction(14, 25), "exact")).agree
    assert not compare_value(0.56 + 1.1e-9, prism(Fraction(14, 25), "exact")).agree


def test_exact_fraction_against_equal_float() -> None:
    # PRISM's double 0.56 is not 14/25 exactly, but only floating-point rounding apart.
    verdict = compare_value(Fraction(14, 25), prism(0.56, "exact floating point"))
    assert verdict.agree
    assert verdict.difference == float(Fraction(14, 25) - Fraction(0.56))
    assert verdict.tolerance is not None and verdict.tolerance < 2 * FLOATING_POINT_ERROR
    assert not compare_value(Fraction(14, 25), prism(0.56 + 1e-11, "exact floating point")).agree


def test_estimated_results_within_and_outside_prisms_error() -> None:
    c2 = prism(0.38281081900641334, "estimated", error_estimate=3.6543012209825778e-6)
    inside = compare_value(Fraction(49, 128), c2)
    assert inside.agree and inside.tolerance == pytest.approx(3.6543012209825778e-6)
    assert "estimated" in inside.reason
    outside = compare_value(0.38281081900641334 + 4e-6, c2, precision=0.0)
    assert outside.status == "differ"
    assert "not a bound" in outside.reason and "--tol" in outside.reason
    # --tol replaces PRISM's claim: absolute below 1, relative above.
    assert compare_value(0.38281081900641334 + 4e-6, c2, 1e-5, precision=0.0).agree
    steps = prism(74.99578638013419, "estimated", error_estimate=7.458919166005588e-4)
    assert not compare_value(Fraction(75), steps).agree
    assert not compare_value(Fraction(75), steps, 5e-5).agree
    assert compare_value(Fraction(75), steps, 6e-5).agree


def test_relative_error_is_used_when_no_absolute_error_is_given() -> None:
    result = prism(100.0, "bounded", relative_error=1e-4)
    assert compare_value(100.009, result, precision=0.0).agree
    assert not compare_value(100.011, result, precision=0.0).agree


@pytest.mark.parametrize("stated", [math.nan, math.inf, -5.0])
def test_an_error_that_is_not_a_bound_falls_back_to_the_relative_error_or_the_default(
    stated: float,
) -> None:
    """PRISM prints `rel err NaN` or `Infinity` beside a value of 0; an E of NaN, Infinity or
    below 0 bounds nothing (an infinite one would make any value agree): the relative error
    PRISM states is used where it is one, else the default 1e-5 relative."""
    relative = prism(0.5, "estimated", error_estimate=stated, relative_error=1e-3)
    assert compare_value(0.5004, relative, precision=0.0).agree
    assert not compare_value(0.5006, relative, precision=0.0).agree
    neither = prism(0.5, "estimated", error_estimate=stated, relative_error=math.nan)
    assert compare_value(0.5 + 4e-6, neither, precision=0.0).agree
    far = compare_value(0.5 + 6e-6, neither, precision=0.0)
    assert far.status == "differ" and "is not a bound" in far.reason and "default" in far.reason


def test_prism3_results_without_claim_use_the_default_relative_tolerance() -> None:
    assert compare_value(0.56 * (1 + 0.9e-5), prism(0.56), precision=0.0).agree
    assert not compare_value(0.56 * (1 + 1.1e-5), prism(0.56), precision=0.0).agree
    assert compare_value(1e-13, prism(0.0), precision=0.0).agree
    assert not compare_value(1e-11, prism(0.0), precision=0.0).agree


def test_booleans() -> None:
    assert compare_value(False, prism(False)).agree
    differ = compare_value(True, prism(False))
    assert differ.status == "differ" and differ.difference is None
    mixed = compare_value(0.56, prism(True))
    assert mixed.status == "differ" and "truth value" in mixed.reason


def test_special_values() -> None:
    assert compare_value(math.inf, prism(math.inf)).agree
    assert compare_value(math.nan, prism(math.nan)).agree
    assert compare_value(3.0, prism(math.inf)).status == "differ"
    assert compare_value(math.inf, prism(-math.inf)).status == "differ"
    assert compare_value(0.5, prism(math.nan)).status == "differ"


def test_prism_errors_and_missing_values_are_not_compared() -> None:
    error = compare_value(0.56, prism(None, error="Bounded until operator not supported."))
    assert error.status == "not compared" and "Bounded until" in error.reason
    missing = compare_value(0.56, prism(None, incomplete=True))
    assert missing.status == "not compared" and "did not finish" in missing.reason
    ranged = compare_value(0.56, prism(None, raw="[0.1,0.5] (range of values over initial states)"))
    assert ranged.status == "not compared" and "[0.1,0.5]" in ranged.reason


# --------------------------------------------------------------------------------------------
# pair_results


def ours(text: str, value: object = 0.5, name: str | None = None, **constants: object) -> OurResult:
    return OurResult(name=name, text=text, constants=constants, value=value)  # type: ignore[arg-type]


def theirs(text: str | None, name: str | None = None, **constants: object) -> PrismResult:
    return prism(0.5, text=text, name=name, constants=constants)


def test_an_unnamed_prism_result_goes_to_the_unnamed_property_of_its_text() -> None:
    """The same property named once and unnamed once: PRISM's unnamed result, even listed
    first, is not taken by the named property (which would leave PRISM's named one unpaired)."""
    text = 'Pmax=? [ F "R2" ]'
    mine = [ours(text, name="reach"), ours(text)]
    prisms = [theirs(text), theirs(text, name="reach")]
    pairs = pair_results(mine, prisms)
    assert [(p.ours, p.theirs) for p in pairs] == [(mine[0], prisms[1]), (mine[1], prisms[0])]
    assert all(p.occurrence is None for p in pairs)


def test_repeated_properties_pair_in_order_and_unpaired_ones_are_named() -> None:
    text = 'Pmax=? [ F "R2" ]'
    mine = [ours(text, 0.25, K=1), ours(text, 0.5, K=2), ours(text, 0.75, K=1)]
    prisms = [
        prism(0.5, text=text, constants={"K": 2}, line=10),
        prism(0.25, text=text, constants={"K": 1}, line=20),
        prism(0.75, text=text, constants={"K": 1}, line=30),
    ]
    pairs = pair_results(mine, prisms)
    assert [(p.ours, p.theirs, p.occurrence) for p in pairs] == [
        (mine[0], prisms[1], 1),
        (mine[1], prisms[0], None),
        (mine[2], prisms[2], 2),
    ]
    lines = ["" for _ in range(30)]
    lines[29] = "  Result: 0.75"
    output = PrismOutput(kind="log", form="log", results=prisms, name="prism.log", lines=lines)
    assert unpaired_occurrences(pairs, output) is None
    pairs = pair_results(mine, prisms[:2])
    error = unpaired_occurrences(pairs, output)
    assert error is not None and "is checked 2 times for K=1" in error.message
    assert "PRISM's output has 1 result for it (line 20)" in error.message
    pairs = pair_results(mine[:2], prisms)
    error = unpaired_occurrences(pairs, output)
    assert error is not None and (error.file, error.line, error.column) == ("prism.log", 30, 3)
    assert error.source_line == "  Result: 0.75"
    assert error.message.startswith(
        'PRISM\'s output has 2 results for Pmax=? [ F "R2" ] for K=1 (lines 20 and 30), but the '
        "properties check it once"
    )


def test_pairing_by_name_then_by_text() -> None:
    mine = [ours('Pmax=? [ !"R3" U "R2" ]', name="reach"), ours('Pmax=?[F "R2"]')]
    prisms = [theirs('Pmax=? [ F "R2" ]'), theirs('Pmax=? [ !"R3" U "R2" ]', name="reach")]
    pairs = pair_results(mine, prisms)
    assert [(p.ours, p.theirs, p.matched_by) for p in pairs] == [
        (mine[0], prisms[1], "name"),
        (mine[1], prisms[0], "text"),
    ]


def test_same_name_with_a_different_text_is_paired_and_flagged() -> None:
    [pair] = pair_results(
        [ours('Pmax=? [ F "R2" ]', name="reach")], [theirs('Pmin=? [ F "R2" ]', name="reach")]
    )
    assert pair.matched_by == "name" and pair.text_differs
    assert 'Pmin=? [ F "R2" ]' in (pair.note or "")
    [same] = pair_results(
        [ours('Pmax=?[F "R2"]', name="reach")], [theirs('Pmax=? [ F "R2" ]', name="reach")]
    )
    assert not same.text_differs and same.note is None


def test_unmatched_properties_on_either_side_are_reported() -> None:
    mine = [ours('Pmax=? [ F "R2" ]'), ours('Pmin=? [ F "R2" ]')]
    prisms = [theirs('Pmax=? [ F "R2" ]'), theirs('Pmax=? [ F "R3" ]', name="other")]
    pairs = pair_results(mine, prisms)
    assert len(pairs) == 3
    assert pairs[0].ours is mine[0] and pairs[0].theirs is prisms[0]
    assert pairs[1].ours is mine[1] and pairs[1].theirs is None and pairs[1].note
    assert pairs[2].ours is None and pairs[2].theirs is prisms[1] and pairs[2].note


def test_experiments_pair_by_constant_values() -> None:
    mine = [ours('Pmax=? [ F "a" ]', K=k) for k in (2, 4, 6)]
    prisms = [theirs('Pmax=? [ F "a" ]', K=k) for k in (6, 2, 8)]
    pairs = pair_results(mine, prisms)
    got = [
        (p.ours.constants if p.ours else None, p.theirs.constants if p.theirs else None)
        for p in pairs
    ]
    assert got == [({"K": 2}, {"K": 2}), ({"K": 4}, None), ({"K": 6}, {"K": 6}), (None, {"K": 8})]
    assert "K=8" in (pairs[3].note or "")


def test_constants_missing_on_one_side_still_pair_when_unambiguous() -> None:
    # An -exportresults table lists only the constants that vary; the log lists all.
    [pair] = pair_results([ours('Pmax=? [ F "a" ]', K=2)], [theirs('Pmax=? [ F "a" ]')])
    assert pair.theirs is not None
    pairs = pair_results(
        [ours('Pmax=? [ F "a" ]', K=2), ours('Pmax=? [ F "a" ]', K=4)], [theirs('Pmax=? [ F "a" ]')]
    )
    assert pairs[-1].ours is None and "several" in (pairs[-1].note or "")


def test_unnamed_table_goes_to_the_only_property() -> None:
    mine = [ours('Pmax=? [ F "a" ]', K=2), ours('Pmax=? [ F "a" ]', K=4)]
    pairs = pair_results(mine, [theirs(None, K=4), theirs(None, K=2)])
    assert [p.matched_by for p in pairs] == ["only property", "only property"]
    assert [p.theirs.constants for p in pairs if p.theirs] == [{"K": 2}, {"K": 4}]
    two = [ours('Pmax=? [ F "a" ]'), ours('Pmin=? [ F "a" ]')]
    assert pair_results(two, [theirs(None)])[-1].ours is None


def test_a_result_reported_twice_pairs_once() -> None:
    pairs = pair_results(
        [ours('P=? [ F "a" ]')], [theirs('P=? [ F "a" ]'), theirs('P=? [ F "a" ]')]
    )
    assert (
        pairs[0].theirs is not None and pairs[1].ours is None and "twice" in (pairs[1].note or "")
    )


def test_boolean_constants_are_not_numbers() -> None:
    [pair, extra] = pair_results(
        [ours('P=? [ F "a" ]', fast=True)], [theirs('P=? [ F "a" ]', fast=1)]
    )
    assert pair.theirs is None and extra.ours is None


# --------------------------------------------------------------------------------------------
# Diffing real PRISM outputs, with Storm as the independent "ridegen" side


def props_file(path: Path) -> list[tuple[str | None, str]]:
    """(name, text) of each property as the user wrote it in a PRISM properties file."""
    entries = []
    for line in path.read_text().splitlines():
        line = line.split("//")[0].strip()
        if line:
            match = re.match(r'^"([^"]*)"\s*:\s*(.*?)\s*;?$', line)
            entries.append((match.group(1), match.group(2)) if match else (None, line.rstrip(";")))
    return entries


def storm_results(
    model: Path, props: Path, constants: dict[str, int], exact: bool = True
) -> list[OurResult]:
    program = stormpy.parse_prism_program(str(model))
    properties = stormpy.parse_properties(props.read_text(), program)
    if constants:
        program, properties = stormpy.instantiate_constants(program, constants, properties)
    environment = stormpy.Environment()
    if exact:
        built = stormpy.build_model[stormpy.Rational](program, properties)
    else:
        built = stormpy.build_model(program, properties)
        min_max = environment.solver().min_max()
        min_max.method = type(min_max.method).POLICY_ITERATION
    results = []
    for prop, (name, text) in zip(properties, props_file(props), strict=True):
        if name is not None:
            assert prop.get_name() == name
        checked = stormpy.model_checking(
            built, prop, only_initial_states=True, environment=environment
        )
        value = checked[built.initial_states[0]]
        if not isinstance(value, bool):
            value = Fraction(str(value.value)) if exact else float(value.value)
        results.append(
            OurResult(
                name=name,
                text=text,
                constants=dict(constants),
                value=value,
                exact=exact,
                precision=None if exact else 1e-9,
            )
        )
    return results


@pytest.fixture(scope="session")
def fig3_storm(reference: Path) -> list[OurResult]:
    return storm_results(
        reference / "prism-logs" / "fig3.nm", reference / "prism-logs" / "fig3.props", {}
    )


def consensus_storm(reference: Path, k: int) -> list[OurResult]:
    folder = reference / "qvbs" / "consensus"
    return storm_results(folder / "consensus.2.prism", folder / "consensus.props", {"K": k})


def prism_output(reference: Path, name: str) -> PrismOutput:
    return read_prism_output(read_source(reference / "prism-logs" / name))


def verdicts(report: DiffReport) -> dict[str, str]:
    return {row.label: row.verdict.status for row in report.rows}


@pytest.mark.parametrize(
    "log",
    ["fig3.default.log", "fig3.explicit.log", "fig3.results.txt", "fig3.results.csv"],
)
def test_fig3_agrees_with_every_prism_output(
    reference: Path, fig3_storm: list[OurResult], log: str
) -> None:
    report = diff_report(fig3_storm, prism_output(reference, log))
    assert fig3_storm[0].value == Fraction(14, 25)
    assert set(verdicts(report).values()) == {"agree"} and len(report.rows) == 6
    assert report.exit_code == 0


def test_fig3_against_the_exact_log_skips_prisms_error(
    reference: Path, fig3_storm: list[OurResult]
) -> None:
    report = diff_report(fig3_storm, prism_output(reference, "fig3.exact.log"))
    got = verdicts(report)
    assert got.pop('Pmax=? [ !"R3" U<=2 "R2" ]') == "not compared"
    assert set(got.values()) == {"agree"}
    assert report.exit_code == 0
    assert "Bounded until operator not supported by exact engine." in report.table()


def test_fig3_with_floats_from_storm_policy_iteration(reference: Path) -> None:
    folder = reference / "prism-logs"
    floats = storm_results(folder / "fig3.nm", folder / "fig3.props", {}, exact=False)
    assert all(not isinstance(r.value, Fraction) for r in floats)
    for log in ("fig3.default.log", "fig3.exact.log"):
        report = diff_report(floats, prism_output(reference, log))
        assert report.count("differ") == 0 and report.exit_code == 0


def test_csma_agrees(reference: Path) -> None:
    folder = reference / "qvbs" / "csma"
    mine = storm_results(folder / "csma.2-2.prism", folder / "csma.props", {})
    report = diff_report(mine, prism_output(reference, "csma.2-2.log"))
    assert set(verdicts(report).values()) == {"agree"} and report.exit_code == 0


def test_consensus_k2_probabilities_agree_within_prisms_estimate(reference: Path) -> None:
    mine = consensus_storm(reference, 2)
    report = diff_report(mine, prism_output(reference, "consensus.2.K2.log"))
    got = verdicts(report)
    # PRISM's probabilities are off in the 6th digit, within its stated error.
    assert got["c1 [K=2]"] == got["c2 [K=2]"] == got["disagree [K=2]"] == "agree"
    # Its expected rewards are not: 74.9958 +/- 7.5e-4 for the exact 75, 47.9983 +/- 4.8e-4
    # for 48. PRISM's "estimated" error is no bound, and the diff says so.
    assert got["steps_max [K=2]"] == got["steps_min [K=2]"] == "differ"
    assert report.exit_code == 1
    assert "not a bound" in report.table()
    assert diff_report(mine, prism_output(reference, "consensus.2.K2.log"), tol=1e-4).exit_code == 0


def test_consensus_k_sweep_pairs_each_constant_value(reference: Path) -> None:
    mine = [r for k in (2, 4, 6) for r in consensus_storm(reference, k) if r.name == "disagree"]
    assert [r.value for r in mine] == [
        Fraction(13, 120),
        Fraction(251, 4080),
        Fraction(1363, 32760),
    ]
    report = diff_report(mine, prism_output(reference, "consensus.2.Ksweep.log"))
    # K=2 is within PRISM's estimate; at K=4 and K=6 PRISM misses the exact value by 2.6 and
    # 6 times its own estimate (1.6e-6 vs 6.0e-7, 2.5e-6 vs 4.1e-7).
    assert verdicts(report) == {
        "disagree [K=2]": "agree",
        "disagree [K=4]": "differ",
        "disagree [K=6]": "differ",
    }
    relaxed = diff_report(mine, prism_output(reference, "consensus.2.Ksweep.log"), tol=1e-5)
    assert set(verdicts(relaxed).values()) == {"agree"} and relaxed.exit_code == 0


def test_an_altered_log_differs_and_names_the_property(
    reference: Path, fig3_storm: list[OurResult]
) -> None:
    text = (reference / "prism-logs" / "fig3.default.log").read_text()
    altered = text.replace(
        "Result: 0.56 (exact floating point)", "Result: 0.57 (exact floating point)", 1
    )
    assert altered != text
    report = diff_report(fig3_storm, read_prism_output(SourceText(altered, "altered.log")))
    assert report.exit_code == 1
    assert verdicts(report)["reach"] == "differ"
    assert sum(status == "differ" for status in verdicts(report).values()) == 1
    table = report.table()
    [row] = [line for line in table.splitlines() if line.startswith("reach ")]
    assert row.split() == ["reach", "0.57", "14/25", "-1.00e-02", "DIFFERS"]
    assert "1 differ" in table


def test_a_renamed_property_is_not_compared_even_if_values_match(
    reference: Path, fig3_storm: list[OurResult]
) -> None:
    text = (reference / "prism-logs" / "fig3.default.log").read_text()
    edited = text.replace(
        'Model checking: "reach": Pmax=? [ !"R3" U "R2" ]',
        'Model checking: "reach": Pmax=? [ F "R2" ]',
    )
    assert edited != text
    report = diff_report(fig3_storm, read_prism_output(SourceText(edited, "edited.log")))
    assert verdicts(report)["reach"] == "not compared"
    assert "same name, but PRISM checked" in report.table()


def test_strict_mode_fails_on_anything_not_compared(
    reference: Path, fig3_storm: list[OurResult]
) -> None:
    exact = prism_output(reference, "fig3.exact.log")
    assert diff_report(fig3_storm, exact).exit_code == 0
    assert diff_report(fig3_storm, exact, strict=True).exit_code == 1
    default = prism_output(reference, "fig3.default.log")
    assert diff_report(fig3_storm, default, strict=True).exit_code == 0
    one = prism_output(reference, "fig3.exportstrat.log")
    assert diff_report(fig3_storm, one).exit_code == 0
    assert diff_report(fig3_storm, one, strict=True).exit_code == 1


def test_a_prism_model_error_means_nothing_agrees(reference: Path) -> None:
    mine = [OurResult(text="Pmax=? [ F x=2 ]", value=Fraction(4, 9))]
    report = diff_report(mine, prism_output(reference, "bad_sum.log"))
    assert verdicts(report) == {"Pmax=? [ F x=2 ]": "not compared"}
    assert report.exit_code == 1
    # The row carries PRISM's message once; no separate note repeats it.
    assert report.table().count("sum to less than one") == 1
    assert "PRISM reports an error: Probabilities in command 1" in report.table()
    stopped = diff_report(mine, prism_output(reference, "syntax_error.log"))
    assert stopped.rows[0].verdict.reason == (
        'PRISM stopped before it: Syntax error ("(", line 4, column 30).'
    )
    assert stopped.table().count("Syntax error") == 1
    assert stopped.to_dict()["model_error_position"] == [4, 30]
    assert stopped.exit_code == 1


def test_a_strategy_file_is_refused(reference: Path, fig3_storm: list[OurResult]) -> None:
    with pytest.raises(RidegenError, match="strategy"):
        diff_report(fig3_storm, prism_output(reference, "fig3.strat.txt"))


def test_bad_tolerance_is_refused(reference: Path, fig3_storm: list[OurResult]) -> None:
    for tol in (-1e-6, math.nan, math.inf):
        with pytest.raises(RidegenError, match="--tol"):
            diff_report(fig3_storm, prism_output(reference, "fig3.default.log"), tol=tol)


def test_table_and_json_forms(reference: Path, fig3_storm: list[OurResult]) -> None:
    report = diff_report(fig3_storm, prism_output(reference, "fig3.exact.log"))
    lines = report.table().splitlines()
    assert lines[0].split() == ["property", "PRISM", "ridegen", "difference", "verdict"]
    assert set(lines[1]) == {"-", " "}
    assert lines[2].split() == ["reach", "14/25", "(exact)", "14/25", "0", "agree"]
    data = report.to_dict()
    text = json.dumps(data, allow_nan=False)
    assert json.loads(text) == data
    assert data["counts"] == {"agree": 5, "differ": 0, "not compared": 1}
    assert data["exit_code"] == 0 and data["agree"] is True
    first = data["rows"][0]
    assert first["prism"]["value"] == "14/25" and first["ridegen"]["value"] == "14/25"
    assert first["verdict"] == "agree" and first["matched_by"] == "name"
    assert first["prism"]["line"] == 48


def test_the_longest_exact_fractions_read_are_compared_and_shown() -> None:
    """5000 digits each side, beyond Python's 4300 for printing integers (the reader takes
    100,000): compared exactly; the table and the JSON show them in full."""
    value = Fraction(int("7" * 5000), int("9" * 5000))
    output = read_prism_output(
        SourceText(
            f'PRISM\n=====\n\nModel checking: P=? [ F "g" ]\n\nResult: {value} (exact)\n',
            "long.log",
        )
    )
    report = diff_report([OurResult(text='P=? [ F "g" ]', value=value, exact=True)], output)
    assert report.exit_code == 0 and "equal as fractions" in report.rows[0].verdict.reason
    assert str(value) in report.table()
    assert json.loads(json.dumps(report.to_dict()))["rows"][0]["prism"]["value"] == str(value)
    nearby = value + Fraction(1, 10**4999)
    off = diff_report([OurResult(text='P=? [ F "g" ]', value=nearby)], output)
    assert off.rows[0].verdict.status == "differ"


def test_json_has_no_nan_or_infinity() -> None:
    output = read_prism_output(
        SourceText('PRISM\n=====\n\nModel checking: R=? [ F "g" ]\n\nResult: Infinity\n', "inf.log")
    )
    report = diff_report([OurResult(text='R=? [ F "g" ]', value=math.inf)], output)
    data = report.to_dict()
    json.dumps(data, allow_nan=False)
    assert data["rows"][0]["prism"]["value"] == "Infinity"
    assert report.exit_code == 0


def test_json_has_no_nan_or_infinity_in_prisms_claims() -> None:
    output = read_prism_output(
        SourceText(
            'PRISM\n=====\n\nModel checking: P=? [ F "g" ]\n\n'
            "Result: 0.0 (+/- Infinity estimated; rel err NaN)\n",
            "claims.log",
        )
    )
    data = diff_report([OurResult(text='P=? [ F "g" ]', value=Fraction(0))], output).to_dict()
    json.dumps(data, allow_nan=False)
    claims = data["rows"][0]["prism"]
    assert (claims["error_estimate"], claims["relative_error"]) == ("Infinity", "NaN")
    assert data["rows"][0]["verdict"] == "agree"
