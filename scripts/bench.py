#!/usr/bin/env python3
"""Benchmark ridegen against Storm on grid or city environments, in one run, and print a table.

For each size, a k x (k+1) grid of 4-way intersections (8 k (k+1) MDP states; dead-end stubs on
the border, a seeded tenth of the roads Unsafe, one Destination), or with --map city a random
planar road network of at most k 3- and 4-way intersections (ridegen.synthetic.city_road_map:
about 7.7 k states; dead ends, a tenth of the roads Unsafe, one Destination) is written in
ridegen's environment format with synthetic trial counts, exported with ridegen (timed),
checked with ridegen on Pmax=? [ "is_S" U "is_D" ] or --property (timed: parse, build, solve),
and, when stormpy is installed and the size is within --storm-max-states, checked with Storm on
the same .nm file. --steps-reward appends a reward structure "steps" (1 a step) to each export, for
expected times such as R{"steps"}min=? [ F "is_D" ].
Every step runs in its own process, so that each peak memory is its own. Times are wall-clock
seconds on a shared machine: compare them as ratios within one run.

    python scripts/bench.py                      # sizes 11, 29, 99 (1,056 to 79,200 states)
    python scripts/bench.py --sizes 11,35,99,353 --json bench.json     # up to 10^6 states
    python scripts/bench.py --map city --sizes 140,1300,10300,130000 --json city.json
    python scripts/bench.py --sizes 5,11,35 --methods auto,lp,pi,ii,vi --no-storm
    python scripts/bench.py --sizes 99,353 --no-storm --property 'Pmin=? [ "is_S" U "is_D" ]'
    python scripts/bench.py --sizes 99,353 --no-storm --steps-reward \
        --property 'R{"steps"}min=? [ F "is_D" ]'

With several --methods, the first gives the main row (auto: ridegen's defaults, exact values
where cheap) and each other method, in floating point alone, a row with its largest difference
from the first row's values beside the precision both claim.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ridegen.mdp import MDP

PROPERTY = 'Pmax=? [ "is_S" U "is_D" ]'
STEPS_REWARD = 'rewards "steps"\n  true : 1;\nendrewards\n'
DEFAULT_SIZES = "11,29,99"
DEFAULT_CITY = "140,1300,10300"


def peak_megabytes() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ---------------------------------------------------------------------------------------------
# workers: one step each, in a process of its own; they print one JSON line


def work_generate(kind: str, k: int, yaml_path: str) -> dict:
    from ridegen.environment import format_road_map
    from ridegen.synthetic import city_road_map, grid_road_map, synthetic_road_map

    start = time.perf_counter()
    topology = grid_road_map(k, k + 1) if kind == "grid" else city_road_map(k)
    road_map = synthetic_road_map(topology)
    Path(yaml_path).write_text(format_road_map(road_map, f"benchmark {map_name(kind, k)}"))
    return {"seconds": time.perf_counter() - start}


def map_name(kind: str, k: int) -> str:
    return f"grid {k} x {k + 1}" if kind == "grid" else f"city of {k:,} intersections"


def work_export(yaml_path: str, model_path: str) -> dict:
    from ridegen.environment import load_environment
    from ridegen.export import export_mdp, model_header
    from ridegen.regions import build_mdp

    start = time.perf_counter()
    environment = load_environment(yaml_path)
    loaded = time.perf_counter()
    mdp = build_mdp(environment)
    built = time.perf_counter()
    export_mdp(mdp, model_path, "prism", model_header(environment, mdp, yaml_path))
    done = time.perf_counter()
    return {
        "load": loaded - start,
        "mdp": built - loaded,
        "write": done - built,
        "total": done - start,
        "peak_mb": peak_megabytes(),
        "bytes": os.path.getsize(model_path),
    }


def work_check(model_path: str, method: str, values_path: str, text: str) -> dict:
    import numpy as np

    from ridegen.check.checker import Options, check_property
    from ridegen.files import read_source
    from ridegen.pctl import parse_property_text
    from ridegen.prism import load_model
    from ridegen.prism.builder import build_fast
    from ridegen.prism.flat import parse_flat

    start = time.perf_counter()
    source = read_source(model_path)
    flat = parse_flat(source)
    parsed = time.perf_counter()
    model = build_fast(source, flat, 10**8) if flat is not None else None
    path = "flat"
    if model is None:
        path = "lark"
        model = load_model(source, max_states=10**8)
    built = time.perf_counter()
    yardstick = _yardstick(model.mdp)
    prop = parse_property_text(text, model)[0]
    # auto: ridegen's defaults (exact values where cheap); a named method: its floats alone
    result = check_property(prop, Options(method=method, exact=None if method == "auto" else False))
    done = time.perf_counter()
    assert result.error is None, result.error
    mdp = model.mdp
    row = {
        "path": path,
        "states": mdp.n_states,
        "choices": mdp.n_choices,
        "transitions": mdp.n_transitions,
        "parse": parsed - start,
        "build": built - parsed,
        "solve": done - built,
        "total": done - start,
        "peak_mb": peak_megabytes(),
        "yardstick": yardstick,
    }
    if result.multi is not None:  # multi(...): the initial state's value alone
        answer = result.multi
        np.save(values_path, np.array([float(answer.result)]))
        return row | {
            "method": f"multi-objective {answer.stats['solver']}",
            "precision": str(answer.precision),
            "precision_bound": answer.precision.bound,
            "value": float(answer.result),
            "maybe": answer.stats["transient"],
            "rounds": answer.stats.get("weighted_solves"),
            "product_states": answer.stats["product_states"],
        }
    solved = result.solved
    assert solved is not None, "the benchmark takes properties without step bounds"
    np.save(values_path, result.values)
    return row | {
        "method": solved.method,
        "precision": str(solved.precision),
        "precision_bound": solved.precision.bound,
        "value": result.initial_value,
        "maybe": int(solved.maybe.sum()),
        "rounds": solved.stats.get("iterations"),
    }


def _yardstick(mdp: MDP) -> float:
    """Seconds of one pass over the transitions (a sparse matrix-vector product), the best of 20.

    Linear work whose cost per transition still grows with size on a real machine (the arrays
    outgrow the caches), so the table's growth section divides each step's growth by its growth.
    """
    import numpy as np

    matrix = mdp.matrix
    x = np.random.default_rng(0).random(matrix.shape[1])
    best = float("inf")
    for _ in range(20):
        start = time.perf_counter()
        matrix @ x
        best = min(best, time.perf_counter() - start)
    return best


def work_storm(model_path: str, values_path: str, text: str) -> dict:
    import numpy as np
    import stormpy

    start = time.perf_counter()
    program = stormpy.parse_prism_program(model_path)
    properties = stormpy.parse_properties(text, program)
    parsed = time.perf_counter()
    # build_full: all reachable states, as ridegen builds them (with the properties, Storm
    # would stop exploring at states that already decide them).
    options = stormpy.BuilderOptions(build_full=True)
    options.set_build_state_valuations()
    model = stormpy.build_model(program, options=options)
    built = time.perf_counter()
    environment = stormpy.Environment()
    min_max = environment.solver().min_max()
    min_max.method = type(min_max.method).POLICY_ITERATION
    min_max.precision = stormpy.Rational(1e-12)
    result = stormpy.model_checking(model, properties[0], environment=environment)
    done = time.perf_counter()
    values = np.array(result.get_value_vector())
    variable = program.get_module("robot").get_integer_variable("s").expression_variable
    order = np.array(
        [model.state_valuations.get_int64_value(s, variable) for s in range(model.nr_states)]
    )
    np.save(values_path, values[np.argsort(order)])
    return {
        "states": model.nr_states,
        "parse": parsed - start,
        "build": built - parsed,
        "check": done - built,
        "total": done - start,
        "peak_mb": peak_megabytes(),
        "value": float(values[model.initial_states[0]]),
    }


WORKERS = {
    "generate": lambda a: work_generate(a[0], int(a[1]), a[2]),
    "export": lambda a: work_export(a[0], a[1]),
    "check": lambda a: work_check(a[0], a[1], a[2], a[3]),
    "storm": lambda a: work_storm(a[0], a[1], a[2]),
}


def run_worker(step: str, *args: str, timeout: float | None = None) -> dict:
    command = [sys.executable, __file__, "--worker", step, *args]
    try:
        finished = subprocess.run(
            command, capture_output=True, text=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        return {"error": f"timeout after {timeout:.0f} s"}
    if finished.returncode != 0:
        tail = (finished.stderr.strip().splitlines() or ["(no output)"])[-1]
        return {"error": tail}
    return json.loads(finished.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------------------------
# the table


def benchmark(args: argparse.Namespace) -> list[dict]:
    import numpy as np

    try:
        import stormpy  # noqa: F401

        have_storm = not args.no_storm
    except ImportError:
        have_storm = False
    rows = []
    folder = Path(args.workdir or tempfile.mkdtemp(prefix="ridegen-bench-"))
    folder.mkdir(parents=True, exist_ok=True)
    print(HEADER)
    print("|" + " --- |" * (HEADER.count("|") - 1), flush=True)
    for k in [int(x) for x in args.sizes.split(",")]:
        stem = f"{args.map}{k}"
        yaml_path, model_path = folder / f"{stem}.yaml", folder / f"{stem}.nm"
        row: dict = {"k": k, "map": map_name(args.map, k)}
        row["generate"] = run_worker("generate", args.map, str(k), str(yaml_path))
        row["export"] = run_worker("export", str(yaml_path), str(model_path))
        if args.steps_reward and model_path.exists():
            with model_path.open("a") as model_file:
                model_file.write(STEPS_REWARD)
        for method in args.methods.split(","):
            values = folder / f"{stem}.{method}.npy"
            row[f"check_{method}"] = run_worker(
                "check", str(model_path), method, str(values), args.property
            )
        main = row[f"check_{args.methods.split(',')[0]}"]
        if "error" not in main:
            first = np.load(folder / f"{stem}.{args.methods.split(',')[0]}.npy")
            for method in args.methods.split(",")[1:]:
                if "error" not in row[f"check_{method}"]:
                    ours = np.load(folder / f"{stem}.{method}.npy")
                    row[f"check_{method}"]["main_difference"] = float(np.abs(ours - first).max())
        states = main.get("states", 8 * k * (k + 1) if args.map == "grid" else 8 * k)
        if have_storm and states <= args.storm_max_states:
            storm_values = folder / f"{stem}.storm.npy"
            row["storm"] = run_worker(
                "storm", str(model_path), str(storm_values), args.property,
                timeout=args.storm_timeout,
            )  # fmt: skip
            if "error" not in row["storm"]:
                theirs = np.load(storm_values)
                for method in args.methods.split(","):
                    ours = np.load(folder / f"{stem}.{method}.npy")
                    row[f"check_{method}"]["storm_difference"] = float(np.abs(ours - theirs).max())
        rows.append(row)
        print_row(row, args.methods.split(","), flush=True)
    print_growth(rows, args.methods.split(",")[0])
    return rows


GROWTH_STEPS = ("export", "parse", "build", "solve", "check")


def print_growth(rows: list[dict], method: str) -> None:
    """Growth of each step between consecutive sizes, beside that of the transitions.

    Each step's factor is shown alone and divided by the yardstick's (a linear pass over the
    transitions, timed in the same process): about 1 or below is linear on this machine.
    """
    done = [r for r in rows if "error" not in r[f"check_{method}"] and "total" in r["export"]]
    if len(done) < 2:
        return
    print()
    print(
        "| states | transitions x | linear pass x | "
        + " | ".join(f"{step} x (/ linear)" for step in GROWTH_STEPS)
        + " |"
    )
    print("|" + " --- |" * (3 + len(GROWTH_STEPS)))
    for before, after in itertools.pairwise(done):
        old, new = before[f"check_{method}"], after[f"check_{method}"]
        pass_factor = new["yardstick"] / old["yardstick"]
        cells = []
        for step in GROWTH_STEPS:
            if step == "export":
                factor = after["export"]["total"] / before["export"]["total"]
            else:
                key = "total" if step == "check" else step
                factor = new[key] / old[key]
            cells.append(f"{factor:.1f} ({factor / pass_factor:.2f})")
        print(
            f"| {old['states']:,} -> {new['states']:,} "
            f"| {new['transitions'] / old['transitions']:.1f} | {pass_factor:.1f} | "
            + " | ".join(cells)
            + " |",
            flush=True,
        )


HEADER = (
    "| states | transitions | export s | parse s | build s | solve s | check s | peak MB "
    "| Storm parse / build / check s | Storm total s | Storm peak MB | Storm / ridegen "
    "| max diff vs Storm |"
)


def _cell(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _bound(bound: float | None) -> str:
    return "none" if bound is None else f"±{bound:.0e}" if bound else "exact"


def print_row(row: dict, methods: list[str], flush: bool = False) -> None:
    check = row[f"check_{methods[0]}"]
    export = row["export"]
    storm = row.get("storm", {})
    if "error" in check:
        print(f"| {row['map']} | check failed: {check['error']} |")
        return
    ratio = storm["total"] / check["total"] if "total" in storm else None
    storm_times = (
        f"{storm['parse']:.2f} / {storm['build']:.2f} / {storm['check']:.2f}"
        if "total" in storm
        else storm.get("error", "not run")
    )
    difference = check.get("storm_difference")
    print(
        f"| {check['states']:,} | {check['transitions']:,} | {_cell(export.get('total'))} "
        f"| {_cell(check['parse'])} | {_cell(check['build'])} | {_cell(check['solve'])} "
        f"| {_cell(check['total'])} | {max(check['peak_mb'], export.get('peak_mb', 0)):.0f} "
        f"| {storm_times} | {_cell(storm.get('total'))} | {_cell(storm.get('peak_mb'), 0)} "
        f"| {_cell(ratio, 1)} | {'-' if difference is None else f'{difference:.1e}'} |",
        flush=flush,
    )
    for method in methods[1:]:
        other = row[f"check_{method}"]
        if "error" in other:
            print(f"|   method {method}: failed: {other['error']} |")
            continue
        diff = other.get("storm_difference")
        agreement = other.get("main_difference")
        stated = other.get("precision_bound")
        versus = (
            f"{agreement:.1e} from the first row (stated: {_bound(stated)}; first row: "
            f"{check['method']}, {_bound(check.get('precision_bound'))})"
            if agreement is not None
            else ""
        )
        print(
            f"|   method {other['method']} | | | {_cell(other['parse'])} | {_cell(other['build'])} "
            f"| {_cell(other['solve'])} | {_cell(other['total'])} | {other['peak_mb']:.0f} "
            f"| {versus} | | | | {'-' if diff is None else f'{diff:.1e}'} |",
            flush=flush,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--map",
        choices=("grid", "city"),
        default="grid",
        help="grid: k x (k+1) 4-way intersections; city: a random planar network of k",
    )
    parser.add_argument(
        "--sizes",
        default=None,
        help=f"sizes k, comma-separated (default: grid {DEFAULT_SIZES}, city {DEFAULT_CITY})",
    )
    parser.add_argument(
        "--methods", default="auto", help="ridegen methods, comma-separated (first: main table)"
    )
    parser.add_argument("--property", default=PROPERTY, help="the property checked")
    parser.add_argument(
        "--steps-reward",
        action="store_true",
        help='append a reward structure "steps" (1 a step) to each export',
    )
    parser.add_argument("--no-storm", action="store_true", help="do not run Storm")
    parser.add_argument("--storm-max-states", type=int, default=100_000)
    parser.add_argument("--storm-timeout", type=float, default=3600.0)
    parser.add_argument("--workdir", help="keep the generated files here")
    parser.add_argument("--json", help="also write the measurements as JSON to this file")
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(WORKERS[args.worker[0]](args.worker[1:])))
        return
    if args.sizes is None:
        args.sizes = DEFAULT_SIZES if args.map == "grid" else DEFAULT_CITY
    rows = benchmark(args)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
