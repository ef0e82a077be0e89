"""The fast path of the written form (ridegen/scan.py: regions and trials) reads exactly what
the YAML path reads, or declines."""

from __future__ import annotations

import random

import pytest
from conftest import MODELS
from hypothesis import given, settings
from hypothesis import strategies as st

from ridegen import environment
from ridegen.environment import (
    _locate,
    _parse_with,
    format_road_map,
    parse_environment,
    written_regions,
)
from ridegen.errors import RidegenError, SourceText
from ridegen.scan import _TRIALS_KEY, _trials_key, locate_written, scan_trials
from ridegen.synthetic import grid_road_map, synthetic_road_map

RIDE = (MODELS / "ride.yaml").read_text()


def through_yaml(text: str) -> object:
    """The YAML path's answer: the environment, or the error message."""
    try:
        return _parse_with(SourceText(text, "env.yaml"), None)
    except RidegenError as e:
        return e.format()


def through_default(text: str) -> object:
    try:
        return parse_environment(SourceText(text, "env.yaml"))
    except RidegenError as e:
        return e.format()


def takes_the_fast_path(text: str) -> bool:
    """Whether both the trials and the regions of ``text`` are read without YAML."""
    scanned = scan_trials(text)
    if scanned is None or scanned.regions is None:
        return False
    return written_regions(scanned.regions.regions) is not None


def test_ride_takes_the_fast_path_and_reads_the_same() -> None:
    assert takes_the_fast_path(RIDE)
    fast = parse_environment(SourceText(RIDE, "ride.yaml"))
    assert fast == _parse_with(SourceText(RIDE, "ride.yaml"), None)
    assert len(fast.trials) == 34


@pytest.mark.parametrize(("rows", "cols"), [(1, 1), (2, 3), (5, 6)])
def test_generated_grids_take_the_fast_path(rows: int, cols: int) -> None:
    text = format_road_map(synthetic_road_map(grid_road_map(rows, cols)), "grid")
    scanned = scan_trials(text)
    assert scanned is not None and len(scanned.trials) == 8 * rows * cols
    assert takes_the_fast_path(text)
    assert through_default(text) == through_yaml(text)


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("    GoRight: {R3: 425", "    GoRight: {R3: 425, R3: 1"),  # duplicate outcome
        ("  R1-I4:\n", "  R1-I2:\n"),  # duplicate state
        ("  R1-I4:\n", "  R1-I9:\n"),  # unknown region
        ("  R1-I4:\n", "  R1-R2:\n"),  # not adjacent
        ("{R3: 425, R6: 39, R4: 36}", "{R3: -425, R6: 39, R4: 36}"),  # negative count
        ("{R3: 425, R6: 39, R4: 36}", "{R3: 4.5, R6: 39, R4: 36}"),  # not an integer
        ("{R3: 425, R6: 39, R4: 36}", "{R3: '425', R6: 39, R4: 36}"),  # quoted
        ("{R3: 425, R6: 39, R4: 36}", "{}"),  # no trials
        ("    GoRight: {R3: 425", "    GoRight: {R3: 425}#x\n    GoUp: {R3: 425"),
        ("trials:\n", "trials:\n  R1-I2: {}\n"),
        ("trials:\n", "trials:\n\t\n"),
        ("{R3: 425, R6: 39", "{R3: " + "9" * 1001 + ", R6: 39"),  # beyond MAX_DIGITS
        ("{R3: 425, R6: 39", "{R3: " + "0" * 995 + "425, R6: 39"),  # long, within them
        ("{R3: 425, R6: 39", "{R3: " + "0" * 1000 + "425, R6: 39"),  # 1003 digits
    ],
)  # fmt: skip
def test_edits_get_the_yaml_paths_answer(old: str, new: str) -> None:
    assert old in RIDE
    text = RIDE.replace(old, new, 1)
    assert through_default(text) == through_yaml(text)


def test_a_generic_mdp_with_a_trials_section_is_refused_as_without() -> None:
    fig3 = (MODELS / "fig3.yaml").read_text()
    text = fig3 + "trials:\n  R1-I2:\n    GoRight: {R3: 425}\n"
    assert scan_trials(text) is not None
    refused = through_default(text)
    assert isinstance(refused, str) and "unknown key 'trials'" in refused
    assert refused == through_yaml(text)


def test_trials_not_last_or_without_final_newline_decline() -> None:
    head, trials = RIDE.split("trials:\n")
    assert scan_trials(head.replace("start:", "trials:\n" + trials + "start:")) is None
    assert scan_trials(RIDE.rstrip("\n")) is None
    assert scan_trials(RIDE + "trials:\n") is None


@pytest.mark.parametrize(
    "text",
    [
        RIDE,
        RIDE.replace("trials:\n", "trials:   # counted in 2014\n"),
        RIDE.replace("trials:\n", "trials: {}\n"),  # a value: no trials line
        RIDE.replace("trials:\n", "trials:\n\ntrials:\n"),
        RIDE.replace("start:", "  trials:\nstart:"),  # not at the margin
        RIDE.replace("start:", "trials_2:\nstart:"),
        "trials:\n" + RIDE.split("trials:\n")[1],  # at the text's start
        "trials:\n",
        "\ntrials:\n",
        "trials:",
        "",
    ],
)
def test_the_trials_line_is_the_one_its_expression_finds(text: str) -> None:
    keys = list(_TRIALS_KEY.finditer(text))
    expected = keys[0].span() if len(keys) == 1 and text.endswith("\n") else None
    key = _trials_key(text)
    assert (key.span() if key is not None else None) == expected
    assert through_default(text) == through_yaml(text)


REGION_EDITS = [
    ("  R2: {kind: road", "  R1: {kind: road"),  # duplicate region
    ("R2: {kind: road,", "R2: {kind: road, kind: road,"),  # duplicate key
    ("R2: {kind: road,", "R2: {kind: road, colour: red,"),  # unknown key
    ("R2: {kind: road, properties: [U]}", "R2: {properties: [U]}"),  # no kind
    ("R2: {kind: road, properties: [U]}", "R2: {}"),  # empty
    ("R2: {kind: road,", "R2: {kind: roundabout,"),  # unknown kind
    ("R2: {kind: road,", "R2: {kind: [road],"),  # kind a list
    ("R2: {kind: road,", "R2: {kind: road, roads: [R1],"),  # a road with roads
    ("I1: {kind: 3-way, roads: [R3, R5, R2], ", "I1: {kind: 3-way, "),  # no roads
    ("roads: [R3, R5, R2]", "roads: [R3, R5, R3]"),  # a road twice
    ("roads: [R3, R5, R2]", "roads: [ R3 ,R5,  R2 ]"),  # spaces: the same
    ("roads: [R3, R5, R2]", "roads: R3"),  # roads not a list
    ("roads: [R3, R5, R2]", "roads: []"),  # no roads listed
    ("3-way, roads: [R3, R5, R2]", "4-way, roads: [R3, R5, R2]"),  # arity
    ("3-way, roads: [R3, R5, R2]", "intersection, roads: [R3, R5, R2]"),  # plain kind
    ("R2: {kind: road, properties: [U]}", "R2: {kind: road, properties: U}"),  # scalar
    ("properties: [R, M]", "properties: [R, R]"),  # property twice
    ("properties: [R, M]", "properties: []"),  # none
    ("R2: {kind: road,", "R2: {kind: road, controllers: [FollowRoad, P],"),  # keyword
    ("R2: {kind: road,", "R2: {kind: road, controllers: [FollowRoad, FollowRoad],"),
    ("R2: {kind: road,", "R2: {kind: road, controllers: [],"),  # empty controllers
    ("R2: {kind: road,", "R2: {kind: road, controllers: [FollowRoad, Wait],"),
    ("  R2: {kind: road", "    R2: {kind: road"),  # other indentation
    ("  R2: {kind: road", "  'R2': {kind: road"),  # quoted name
    ("  R2: {kind: road, properties: [U]}", "  R2:\n    kind: road\n    properties: [U]"),
    ("  R2: {kind: road", "  # a comment\n\n  R2: {kind: road"),  # comment, blank line
    ("  R2: {kind: road", "# at the margin\n  R2: {kind: road"),
    ("  R2: {kind: road, properties: [U]}", "  R2: {kind: road, properties: [U]}  # U!"),
    ("  R2: {kind: road, properties: [U]}", "  R2: {kind: road, properties: [U]}#x"),
    ("  R2: {kind: road", "  R2: &a {kind: road"),  # anchor
    ("start:", "controllers:\n  road: [FollowRoad]\n\nstart:"),
    ("start:", "regions:\n  R10: {kind: road}\nstart:"),  # regions twice
    ("start:", "regions2: {}\nstart:"),  # unknown top-level key
]


@pytest.mark.parametrize(("old", "new"), REGION_EDITS)
def test_edited_regions_get_the_yaml_paths_answer(old: str, new: str) -> None:
    assert old in RIDE
    text = RIDE.replace(old, new, 1)
    assert through_default(text) == through_yaml(text)


def test_regions_read_without_yaml_are_the_regions_read_through_it() -> None:
    """The edits the fast path takes: it must have taken them (else the test above says
    nothing about it)."""
    taken = [new for old, new in REGION_EDITS if takes_the_fast_path(RIDE.replace(old, new, 1))]
    assert len(taken) >= 8
    assert "roads: [ R3 ,R5,  R2 ]" in taken and "properties: []" in taken


CHARACTERS = [" ", "  ", "#", ":", ",", "{", "}", "\t", "x", "1", "\n", "-", "'", "&a", "*a"]


@settings(max_examples=300, deadline=None)
@given(st.randoms(use_true_random=False), st.integers(1, 3))
def test_mutated_trials_get_the_yaml_paths_answer(rng: random.Random, edits: int) -> None:
    """Random edits inside the trials section: the default reading (fast path where it
    applies) gives the YAML path's environment or its very error message."""
    text = mutated(rng, edits, "trials:")
    assert through_default(text) == through_yaml(text)


@settings(max_examples=300, deadline=None)
@given(st.randoms(use_true_random=False), st.integers(1, 3))
def test_mutated_regions_get_the_yaml_paths_answer(rng: random.Random, edits: int) -> None:
    text = mutated(rng, edits, "regions:", "trials:")
    assert through_default(text) == through_yaml(text)


@settings(max_examples=150, deadline=None)
@given(
    st.randoms(use_true_random=False), st.integers(0, 2), st.sampled_from(["trials:", "regions:"])
)
def test_files_with_cr_lf_line_breaks_read_as_yaml_reads_them(
    rng: random.Random, edits: int, first: str
) -> None:
    """A file saved on Windows: the same environment, or the YAML path's very error message
    (line, column and excerpt), as YAML reading the CR LF text itself."""
    text = mutated(rng, edits, first).replace("\n", "\r\n")
    assert through_default(text) == through_yaml(text)


def test_a_file_with_cr_lf_line_breaks_takes_the_fast_path(monkeypatch: pytest.MonkeyPatch) -> None:
    scanned: list[bool] = []

    def recording(text: str) -> object:
        result = scan_trials(text)
        scanned.append(result is not None and result.regions is not None)
        return result

    monkeypatch.setattr(environment, "scan_trials", recording)
    crlf = through_default(RIDE.replace("\n", "\r\n"))
    assert scanned == [True]
    assert crlf == through_default(RIDE) and crlf == through_yaml(RIDE)


def mutated(rng: random.Random, edits: int, first: str, last: str | None = None) -> str:
    """RIDE with ``edits`` random edits between the lines ``first`` and ``last``."""
    start = RIDE.index(first)
    text = RIDE
    for _ in range(edits):
        end = text.find(last) if last is not None else -1
        end = end if end > start else len(text)
        at = rng.randrange(start, end)
        kind = rng.choice(["delete", "insert", "duplicate-line"])
        if kind == "delete":
            text = text[:at] + text[at + rng.randint(1, 3) :]
        elif kind == "insert":
            text = text[:at] + rng.choice(CHARACTERS) + text[at:]
        else:
            line_start = text.rfind("\n", 0, at) + 1
            line_end = text.find("\n", at) + 1 or len(text)
            text = text[:line_end] + text[line_start:line_end] + text[line_end:]
    return text


def test_errors_in_the_written_form_are_located_without_yaml() -> None:
    """Every state, choice, outcome and count of RIDE: the text search finds the place the
    node tree gives (a 10^6-state file: a second instead of a minute)."""
    source = SourceText(RIDE, "ride.yaml")
    road_map = parse_environment(source)
    keys = []
    for pair, controllers in road_map.trials.items():
        keys.append(("state", *pair))
        for controller, counts in controllers.items():
            keys.append(("choice", *pair, controller))
            for outcome in counts:
                keys += [
                    ("outcome", *pair, controller, outcome),
                    ("count", *pair, controller, outcome),
                ]
    assert len(keys) > 300
    for key in keys:
        node = _locate(source, key)
        assert node is not None
        assert locate_written(RIDE, key) == (node.line, node.column), key


@pytest.mark.parametrize(
    "text",
    [
        RIDE.replace("# from scripts", "# from\r scripts"),  # another line break for YAML
        RIDE.replace("trials:\n", "trials:\n  R1-I2: {}\n", 1),  # a state twice
        RIDE + "trials: {}\n",  # trials twice
    ],
)
def test_texts_out_of_the_written_form_are_not_located_by_search(text: str) -> None:
    assert locate_written(text, ("state", "R1", "I2")) is None


def test_a_count_out_of_range_in_a_big_file_is_located_by_search() -> None:
    text = RIDE.replace("{R3: 425, R6: 39, R4: 36}", "{R3: 425, R6: 10000000000000000, R4: 36}")
    message = through_default(text)
    assert isinstance(message, str)
    assert message == through_yaml(text)
    line, column = next(
        (k, row.index("10000000000000000") + 1)
        for k, row in enumerate(text.splitlines(), 1)
        if "10000000000000000" in row
    )
    assert message.startswith(f"env.yaml:{line}:{column}: error: the count of R6 for GoRight")


@pytest.mark.parametrize(
    "key", [("choice", "R1", "I2"), ("count", "R1", "I2", "GoRight"), ("region", "R1"), ("start",)]
)
def test_keys_the_search_does_not_know_are_left_to_the_node_tree(key: tuple[str, ...]) -> None:
    assert locate_written(RIDE, key) is None
