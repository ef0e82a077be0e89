"""Shared test fixtures: the reference material lives in ../shared/reference beside the clone."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from generators import slip_grid

from ridegen.cli import cli

PROJECT = Path(__file__).resolve().parents[1]
REFERENCE = PROJECT.parent / "shared" / "reference"
MODELS = PROJECT / "models"

# Expected costs with a zero-reward loop (stay at x=0) that never reaches "done": Rmin must not
# take it. Optimum: try (1), then back at x=1 (free retry) or x=2 done: 2 from x=0.
ZERO_LOOP = """mdp
module m
  x : [0..3] init 0;
  [stay] x=0 -> (x'=0);
  [try] x=0 -> 0.5:(x'=1) + 0.5:(x'=2);
  [back] x=1 -> (x'=0);
  [pay] x=1 -> (x'=3);
  [] x=2 -> (x'=3);
  [] x=3 -> (x'=3);
endmodule
rewards "cost"
  [pay] true : 4;
  [try] true : 1;
endrewards
label "done" = x=3;
"""


# Expected costs through a free region: reward 1 only where x > y. States far above the diagonal
# are worth 1e-30 and less (the chance of ever slipping across it); the top row, free and
# leading to the goal, is worth exactly 0.
FREE_REGION = slip_grid(100, 'label "goal" = x=N & y=N;\nrewards "r2" x>y : 1; endrewards\n')


@pytest.fixture(scope="session")
def reference() -> Path:
    if not REFERENCE.is_dir():
        pytest.fail(f"reference material not found at {REFERENCE} (../shared beside the clone)")
    return REFERENCE


def run(*args: str) -> tuple[int, str, str]:
    """``ridegen ARGS`` in-process (click's CliRunner): exit code, stdout, stderr."""
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def check_json(*args: str) -> dict:
    """``ridegen check ARGS --json -``, which must succeed, read back."""
    code, out, err = run("check", *args, "--json", "-")
    assert code == 0, err
    return json.loads(out)
