"""Synchronised actions: a module's commands for an action are evaluated only in the states where
every module before it has an enabled command for it, as Storm does; states where one module has
none have no choice for the action, and the later modules' updates are not evaluated there."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
from generators import random_prism_model
from test_prism_builder import assert_same_as_storm, assert_same_model, storm_build

from ridegen.errors import SourceText
from ridegen.files import read_source
from ridegen.prism import explore, load_model

# b's update is out of range where a has no [s] (x>=2): Storm builds the model, so must we.
OUT_OF_RANGE_ELSEWHERE = """mdp
module a
  x : [0..3] init 0;
  [s] x<2 -> (x'=x+1);
  [] x>=2 -> 0.5:(x'=0) + 0.5:(x'=3);
endmodule
module b
  y : [0..2] init 0;
  [s] true -> (y'=(x<2 ? min(y+1,2) : 3));
endmodule
"""

# Three modules on [t]; b has it in some states only, c's probabilities depend on the state and
# its updates would leave z's range where b has none.
THREE_MODULES = """mdp
module a
  x : [0..5] init 0;
  [t] x<5 -> 0.5:(x'=x+1) + 0.5:(x'=x);
  [] x=5 -> (x'=0);
endmodule
module b
  y : [0..3] init 0;
  [t] mod(x, 2)=0 -> 0.25:(y'=mod(y+1,4)) + 0.75:true;
  [t] y=3 & x<3 -> (y'=0);
  [] true -> (y'=mod(y+1,4));
endmodule
module c
  z : [0..4] init 0;
  [t] z<4 -> (1+z)/5:(z'=(mod(x,2)=0 | (y=3 & x<3) ? z+1 : 9)) + (4-z)/5:(z'=0);
  [t] z=4 -> (z'=0);
endmodule
"""


def evaluated_everywhere(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every module's commands over every row, the rows where the modules before have none
    dropped afterwards: the models are the same wherever this raises no error."""

    def everywhere(self, m, action, values, rows):
        found = self._instances(m, action, values)
        keep = np.isin(found.rows, rows)
        return explore._take(found, np.flatnonzero(keep), self.exact)

    monkeypatch.setattr(explore._Explorer, "_instances_where", everywhere)


@pytest.mark.parametrize("text", [OUT_OF_RANGE_ELSEWHERE, THREE_MODULES], ids=["two", "three"])
def test_later_modules_are_not_evaluated_where_an_earlier_has_no_command(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, text: str
) -> None:
    path = tmp_path / "sync.nm"
    path.write_text(text)
    model = load_model(read_source(path), fast_path=False)
    assert_same_as_storm(model, storm_build(path, {}))
    with monkeypatch.context() as patch:
        evaluated_everywhere(patch)
        with pytest.raises(Exception, match="outside"):
            load_model(read_source(path), fast_path=False)


def test_the_rows_a_later_module_is_evaluated_on(monkeypatch: pytest.MonkeyPatch) -> None:
    looked_at: list[tuple[int, list[tuple[int, ...]]]] = []
    original = explore._Explorer._instances

    def recorded(self, m, action, values):
        if action == "t":
            looked_at.append((m, [tuple(row) for row in values.tolist()]))
        return original(self, m, action, values)

    monkeypatch.setattr(explore._Explorer, "_instances", recorded)
    load_model(SourceText(THREE_MODULES, "three.nm"), fast_path=False)
    assert {m for m, _ in looked_at} == {0, 1, 2}
    for m, rows in looked_at:
        for x, y, _ in rows:
            if m >= 1:
                assert x < 5  # a has [t]
            if m == 2:
                assert x % 2 == 0 or (y == 3 and x < 3)  # b has [t]


@pytest.mark.parametrize("seed", range(30))
def test_random_models_are_the_same_as_when_evaluated_everywhere(
    monkeypatch: pytest.MonkeyPatch, seed: int
) -> None:
    source = SourceText(random_prism_model(random.Random(1000 + seed)), f"random{seed}.nm")
    pruned = load_model(source, fast_path=False)
    with monkeypatch.context() as patch:
        evaluated_everywhere(patch)
        everywhere = load_model(source, fast_path=False)
    assert_same_model(pruned, everywhere)
