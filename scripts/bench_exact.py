#!/usr/bin/env python3
"""Time the exact mode (``--exact``) on road-map grids, this tree against a baseline checkout.

For each size k, a k x (k+1) grid road map (8 k (k+1) states, synthetic trial counts out of
500) is exported and Pmax=? [ "is_S" U "is_D" ] is checked with exact=True, in a process of its
own per tree (PYTHONPATH set to the tree), so each tree runs its own code. The table gives the
seconds of the exact part (``stats["exact_seconds"]``: exact solve, optimality check and
reduction; not parsing, the float solve or output) and the size of the common denominator.

    python scripts/bench_exact.py                               # this tree, sizes 4..20
    python scripts/bench_exact.py --baseline ../main --timeout 600 --sizes 8,12,16,20
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

PROPERTY = 'Pmax=? [ "is_S" U "is_D" ]'
HERE = Path(__file__).resolve().parents[1]

WORKER = """
import json, sys, time
from ridegen.check.checker import Options, check_property
from ridegen.files import read_source
from ridegen.pctl import parse_property_text
from ridegen.prism import load_model
model = load_model(read_source(sys.argv[1]))
prop = parse_property_text(sys.argv[2], model)[0]
start = time.perf_counter()
result = check_property(prop, Options(exact=True))
seconds = time.perf_counter() - start
stats = result.reach.stats
value = result.initial_exact
print(json.dumps({"states": model.mdp.n_states, "maybe": stats["maybe"],
                  "exact": stats["exact_seconds"], "check": seconds,
                  "bits": max(v.denominator for v in result.exact_values).bit_length(),
                  "initial": str(value)}))
"""


def make_model(k: int, folder: Path) -> Path:
    from ridegen.environment import format_road_map, parse_environment
    from ridegen.errors import SourceText
    from ridegen.export import export_mdp
    from ridegen.regions import build_mdp
    from ridegen.synthetic import grid_road_map, synthetic_road_map

    text = format_road_map(synthetic_road_map(grid_road_map(k, k + 1)), f"grid {k} x {k + 1}")
    mdp = build_mdp(parse_environment(SourceText(text, "grid.yaml")))
    path = folder / f"grid{k}.nm"
    export_mdp(mdp, str(path), "prism")
    return path


def run(tree: Path, model: Path, timeout: float) -> dict | None:
    env = dict(os.environ, PYTHONPATH=str(tree))
    try:
        done = subprocess.run(
            [sys.executable, "-c", WORKER, str(model), PROPERTY],
            env=env,
            cwd=tree,  # python -c puts the working directory first on the path
            capture_output=True,
            text=True,
            timeout=timeout,
            check=True,
        )
    except subprocess.TimeoutExpired:
        return None
    return json.loads(done.stdout.splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="4,8,12,16,20", help="grid sizes k, comma-separated")
    parser.add_argument("--baseline", type=Path, help="a checkout of the code to compare with")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per check")
    args = parser.parse_args()
    sys.path.insert(0, str(HERE))
    sizes = [int(k) for k in args.sizes.split(",")]
    header = f"{'k':>3} {'states':>7} {'maybe':>6} {'bits':>7} {'exact s':>9}"
    if args.baseline:
        header += f" {'baseline s':>11} {'speed-up':>9}"
    print(header)
    with tempfile.TemporaryDirectory() as folder:
        for k in sizes:
            model = make_model(k, Path(folder))
            ours = run(HERE, model, args.timeout)
            if ours is None:
                print(f"{k:>3} {'':>7} {'':>6} {'':>7} {'>' + str(args.timeout):>9}")
                continue
            line = (
                f"{k:>3} {ours['states']:>7} {ours['maybe']:>6} {ours['bits']:>7} "
                f"{ours['exact']:>9.3f}"
            )
            if args.baseline:
                theirs = run(args.baseline, model, args.timeout)
                if theirs is None:
                    line += f" {'>' + format(args.timeout, 'g'):>11} {'':>9}"
                else:
                    assert theirs["initial"] == ours["initial"], (k, "values differ")
                    speedup = theirs["exact"] / ours["exact"]
                    line += f" {theirs['exact']:>11.3f} {speedup:>8.0f}x"
            print(line, flush=True)


if __name__ == "__main__":
    main()
