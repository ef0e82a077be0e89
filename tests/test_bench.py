"""scripts/bench.py, the evidence of the README's performance tables, on small maps: it runs end
to end in its own processes, ridegen's values equal Storm's, and its table and JSON agree."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PROJECT

BENCH = PROJECT / "scripts" / "bench.py"


@pytest.mark.parametrize(
    ("kind", "sizes", "states"), [("grid", "2,4", 8 * 2 * 3), ("city", "20,60", None)]
)
def test_the_benchmark_against_storm(
    tmp_path: Path, kind: str, sizes: str, states: int | None
) -> None:
    table = tmp_path / "bench.json"
    finished = subprocess.run(
        [sys.executable, str(BENCH), "--map", kind, "--sizes", sizes,
         "--workdir", str(tmp_path / "work"), "--json", str(table)],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert finished.returncode == 0, finished.stderr
    rows = json.loads(table.read_text())
    assert [row["k"] for row in rows] == [int(k) for k in sizes.split(",")]
    for row in rows:
        check, storm = row["check_auto"], row["storm"]
        assert "error" not in check and "error" not in storm, (check, storm)
        assert check["path"] == "flat"  # ridegen's own export takes the fast path
        assert check["states"] == storm["states"]
        assert check["storm_difference"] <= 1e-9
        assert abs(check["value"] - storm["value"]) <= 1e-9
        assert 0.0 < check["value"] < 1.0
        assert f"| {check['states']:,} | {check['transitions']:,} |" in finished.stdout
    if states is not None:
        assert rows[0]["check_auto"]["states"] == states
    assert "| states | transitions x | linear pass x |" in finished.stdout


def test_the_benchmark_refuses_an_unknown_map() -> None:
    finished = subprocess.run(
        [sys.executable, str(BENCH), "--map", "village", "--sizes", "3"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert finished.returncode == 2 and "invalid choice: 'village'" in finished.stderr
