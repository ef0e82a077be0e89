#!/usr/bin/env python3
"""Time Pmax through end components beside Storm, in one run, and print a table.

The model is the grid world of ``bench_builder.py`` (a robot that slips sideways with 0.1 and
stays put with 0.1, obstacles where 7x + 3y is a multiple of 11): between the obstacles it may
wander anywhere, so the maybe states form large end components, which ridegen's policy
iteration solves on their quotient. Each tool runs in a process of its own (wall-clock seconds
from the model file to the value, peak MB). Storm runs its default value iteration, which stops
on a small change: the last column says how far its value is from ridegen's, whose bound is
stated beside it.

    python scripts/bench_obstacles.py                  # 301^2 and 701^2 states
    python scripts/bench_obstacles.py --sizes 100,300,500 --no-storm --json obstacles.json
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_builder import GRID

PROPERTY = 'Pmax=? [ !"bad" U "goal" ]'


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _ridegen(path: str) -> dict:
    from ridegen.check.checker import Options, check_property
    from ridegen.files import read_source
    from ridegen.pctl import parse_property_text
    from ridegen.prism import load_model

    start = time.perf_counter()
    model = load_model(read_source(Path(path)))
    result = check_property(parse_property_text(PROPERTY, model)[0], Options(exact=False))
    solved = result.solved
    assert solved is not None and result.initial_value is not None
    return {
        "states": model.mdp.n_states,
        "seconds": time.perf_counter() - start,
        "mb": _peak_mb(),
        "value": result.initial_value,
        "bound": solved.precision.bound,
        "rounds": solved.stats.get("iterations"),
        "end_components": solved.stats.get("end_components", 0),
    }


def _storm(path: str) -> dict:
    import stormpy

    start = time.perf_counter()
    program = stormpy.parse_prism_program(path)
    properties = stormpy.parse_properties(PROPERTY, program)
    model = stormpy.build_model(program, properties)
    value = stormpy.model_checking(model, properties[0]).get_value(model.initial_states[0])
    return {
        "states": model.nr_states,
        "seconds": time.perf_counter() - start,
        "mb": _peak_mb(),
        "value": float(value),
    }


def _run(tool: str, path: str) -> dict:
    done = subprocess.run(
        [sys.executable, __file__, "--one", tool, path], capture_output=True, text=True
    )
    if done.returncode != 0:
        raise SystemExit(f"{tool} failed on {path}:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="300,700", help="grid sides N (N+1)^2 states")
    parser.add_argument("--no-storm", action="store_true")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    parser.add_argument("--one", nargs=2, metavar=("TOOL", "PATH"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        tool, path = args.one
        print(json.dumps(_ridegen(path) if tool == "ridegen" else _storm(path)))
        return
    try:
        import stormpy  # noqa: F401

        storm = not args.no_storm
    except ImportError:
        storm = False
    header = f"{'states':>9} {'ridegen s':>9} {'rounds':>6} {'bound':>8} {'MB':>6}"
    if storm:
        header += f" {'storm s':>8} {'MB':>6} {'time x':>6} {'storm off by':>12}"
    print(header)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for side in (int(s) for s in args.sizes.split(",")):
            path = Path(tmp) / f"obstacles{side}.nm"
            path.write_text(GRID.format(n=side))
            ours = _run("ridegen", str(path))
            line = (
                f"{ours['states']:>9,} {ours['seconds']:>9.2f} {ours['rounds']:>6}"
                f" {ours['bound']:>8.1e} {ours['mb']:>6.0f}"
            )
            theirs = _run("storm", str(path)) if storm else None
            if theirs is not None:
                line += (
                    f" {theirs['seconds']:>8.2f} {theirs['mb']:>6.0f}"
                    f" {ours['seconds'] / theirs['seconds']:>6.1f}"
                    f" {abs(theirs['value'] - ours['value']):>12.1e}"
                )
            print(line, flush=True)
            rows.append({"side": side, "ridegen": ours, "storm": theirs})
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
