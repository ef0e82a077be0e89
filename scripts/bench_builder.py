#!/usr/bin/env python3
"""Time ridegen's builder for general PRISM models beside Storm's, in one run, and print a table.

Each workload is built by ``ridegen.prism.load_model`` (parse, compile, explore, assemble) and,
when stormpy is installed, by ``stormpy.build_model``, each in a process of its own, so that
each peak memory (maximum resident set) is its own. The machine may be shared and noisy: read
the ratios to Storm within one run, not the seconds across runs.

    python scripts/bench_builder.py                  # every workload
    python scripts/bench_builder.py --only grid,pacman --repeat 3
    python scripts/bench_builder.py --no-storm --json bench.json

Workloads: grid worlds written with arithmetic guards and updates (300^2 and 1000^2 states;
odds1000 with probabilities that depend on the state, exact ones, oddsxy1000 on both
coordinates: a million valuations, oddscond1000 chosen by conditions, with mod and pow), the
QVBS models in ../shared/reference/qvbs (pacman at MAXSTEPS=20, whole and as far as Pmin=?
[F "Crash"] is undecided, as ridegen check --terminal-states and Storm given the property
build it, consensus at K=8192, the others at their listed constants), counters moving
together, at different rates and wrapping (10^5 states on a line through a product space of
10^10), and a deep counter whose product space is too large to expand whole, built until the
state limit refuses it, alone, beside two wide variables, and after a small variable that
changes beside it (Storm is not run on those).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
QVBS = PROJECT.parent / "shared" / "reference" / "qvbs"

GRID = """mdp
const int N = {n};
module robot
  x : [0..N] init 0;
  y : [0..N] init 0;
  [east]  x<N -> 0.8:(x'=x+1) + 0.1:(y'=min(y+1,N)) + 0.1:true;
  [west]  x>0 -> 0.8:(x'=x-1) + 0.1:(y'=max(y-1,0)) + 0.1:true;
  [north] y<N -> 0.8:(y'=y+1) + 0.1:(x'=min(x+1,N)) + 0.1:true;
  [south] y>0 -> 0.8:(y'=y-1) + 0.1:(x'=max(x-1,0)) + 0.1:true;
endmodule
label "goal" = x=N & y=N;
label "bad" = mod(x*7+y*3, 11)=0 & x>0;
rewards "steps" true : 1; endrewards
"""

# The same moves with odds that depend on the state: exact probabilities evaluated per valuation.
ODDS = """mdp
const int N = {n};
module robot
  x : [0..N] init 0;
  y : [0..N] init 0;
  [east]  x<N -> (1+x/N)/2:(x'=x+1) + (1-x/N)/2:(y'=min(y+1,N));
  [north] y<N -> (1+y/N)/2:(y'=y+1) + (1-y/N)/2:(x'=min(x+1,N));
  [west]  x>0 -> 0.8:(x'=x-1) + 0.2:true;
endmodule
label "goal" = x=N & y=N;
"""

# Odds that read both variables: a million valuations, each probability exact.
ODDS_XY = """mdp
const int N = {n};
module robot
  x : [0..N] init 0;
  y : [0..N] init 0;
  [east]  x<N -> (1+(x+y)/(2*N))/2:(x'=x+1) + (1-(x+y)/(2*N))/2:(y'=min(y+1,N));
  [north] y<N -> (1+y/N)/2:(y'=y+1) + (1-y/N)/2:(x'=min(x+1,N));
endmodule
label "goal" = x=N & y=N;
"""

# Odds chosen by conditions, with mod and pow: exact by array arithmetic too.
ODDS_COND = """mdp
const int N = {n};
module robot
  x : [0..N] init 0;
  y : [0..N] init 0;
  [east]  x<N -> (mod(x+y,3)=0 ? 3/4 : 1/4+(x+y)/(4*N)):(x'=x+1)
               + (mod(x+y,3)=0 ? 1/4 : 3/4-(x+y)/(4*N)):(y'=min(y+1,N));
  [north] y<N -> (y<N/2 & x>y ? 9/10 : pow(1/2, 1+mod(x,3))):(y'=y+1)
               + (y<N/2 & x>y ? 1/10 : 1-pow(1/2, 1+mod(x,3))):(x'=min(x+1,N));
endmodule
label "goal" = x=N & y=N;
"""

DEEP = """mdp
module m
  x : [0..1000000000000] init 0;
  [] x<1000000000000 -> 0.5:(x'=x+1) + 0.5:(x'=x+2);
endmodule
"""

# The same counter beside two variables of 2^40 values: states of three words.
DEEP_WIDE = """mdp
module m
  w0 : [0..1099511627776] init 0;
  w1 : [0..1099511627776] init 5;
  x : [0..1000000000000] init 0;
  [] x<1000000000000 -> 0.5:(x'=x+1) + 0.5:(x'=x+2);
endmodule
"""

# A small variable first that changes beside the counter: a frontier's keys lie 2^40 apart.
DEEP_BESIDE = """mdp
module m
  x : [0..3] init 0;
  y : [0..1099511627776] init 0;
  [c] y<1099511627776 -> (y'=y+1);
  [a] x<3 -> 0.5:(x'=x+1) + 0.5:(x'=x);
  [b] x=3 -> (x'=0);
endmodule
"""


def counters(variables: str, update: str) -> str:
    """A line through a product space too large to expand whole: ``update`` taken for sure or
    with probability 1/2 (else the state stays), until x reaches 10^5."""
    return f"""mdp
module m
  x : [0..100000] init 0;
{variables}
  [a] x<100000 -> 0.5:{update} + 0.5:true;
  [b] x<100000 -> {update};
endmodule
"""


# Counters moving together, at different rates (y every tenth step of x, c modulo 10) and
# wrapping (c modulo 100).
TOGETHER = counters("  y : [0..100000] init 100000;", "(x'=x+1)&(y'=y-1)")
RATES = counters(
    "  y : [0..100000] init 0;\n  c : [0..9] init 0;",
    "(x'=x+1)&(c'=mod(c+1,10))&(y'=c=9?min(y+1,100000):y)",
)
WRAPPING = counters("  c : [0..99] init 0;", "(x'=x+1)&(c'=mod(c+1,100))")


@dataclass
class Workload:
    name: str
    path: str  # a file, or a name under the temporary directory for the written ones
    constants: dict[str, str] = field(default_factory=dict)
    text: str | None = None  # written to path first
    max_states: int | None = None  # built until the limit refuses it
    storm: bool = True
    prop: str | None = None  # built as far as its outcome is undecided (--terminal-states)


def workloads() -> list[Workload]:
    return [
        Workload("grid300", "grid300.nm", text=GRID.format(n=299)),
        Workload("grid1000", "grid1000.nm", text=GRID.format(n=999)),
        Workload("odds1000", "odds1000.nm", text=ODDS.format(n=999)),
        Workload("oddsxy1000", "oddsxy1000.nm", text=ODDS_XY.format(n=999)),
        Workload("oddscond1000", "oddscond1000.nm", text=ODDS_COND.format(n=999)),
        Workload("pacman20", str(QVBS / "pacman/pacman.nm"), {"MAXSTEPS": "20"}),
        Workload(
            "pacman20-terminal",
            str(QVBS / "pacman/pacman.nm"),
            {"MAXSTEPS": "20"},
            prop='Pmin=? [ F "Crash" ]',
        ),
        Workload("consensus8192", str(QVBS / "consensus/consensus.2.prism"), {"K": "8192"}),
        Workload("consensus16", str(QVBS / "consensus/consensus.2.prism"), {"K": "16"}),
        Workload("csma2-2", str(QVBS / "csma/csma.2-2.prism")),
        Workload("wlan0", str(QVBS / "wlan/wlan.0.prism"), {"COL": "0"}),
        Workload("firewire36", str(QVBS / "firewire_abst/firewire_abst.prism"), {"delay": "36"}),
        Workload("philosophers3", str(QVBS / "philosophers-mdp/philosophers-mdp.3.prism")),
        Workload("together1e5", "together.nm", text=TOGETHER),
        Workload("rates1e5", "rates.nm", text=RATES),
        Workload("wrapping1e5", "wrapping.nm", text=WRAPPING),
        Workload("deep1e5", "deep.nm", text=DEEP, max_states=100_000, storm=False),
        Workload("deepwide1e5", "deepwide.nm", text=DEEP_WIDE, max_states=100_000, storm=False),
        Workload("deepbeside1e6", "deepbeside.nm", text=DEEP_BESIDE, max_states=10**6, storm=False),
    ]


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KB on Linux


def _one(
    tool: str, path: str, constants: dict[str, str], max_states: int | None, prop: str | None
) -> dict:
    """Build once in this process; the numbers as JSON on standard output."""
    if tool == "storm":
        import stormpy

        start = time.perf_counter()
        program = stormpy.parse_prism_program(path)
        if constants:
            program, _ = stormpy.instantiate_constants(
                program, {k: int(v) for k, v in constants.items()}
            )
        if prop is None:
            model = stormpy.build_model(program)
        else:  # its terminal states
            model = stormpy.build_model(program, stormpy.parse_properties(prop, program))
        seconds = time.perf_counter() - start
        return {"states": model.nr_states, "seconds": seconds, "mb": _peak_mb()}
    from ridegen.errors import RidegenError, SourceText
    from ridegen.files import read_source
    from ridegen.pctl.properties import settled_states
    from ridegen.prism import load_model
    from ridegen.prism.parser import parse_properties_file

    options: dict = {} if max_states is None else {"max_states": max_states}
    start = time.perf_counter()
    if prop is not None:
        decls = parse_properties_file(SourceText(prop, "prop")).properties
        options["terminal"] = settled_states(decls)
    try:
        states: int | str = load_model(read_source(Path(path)), constants, **options).mdp.n_states
    except RidegenError as e:
        states = f">{max_states:,}" if "reachable states" in str(e) else f"error: {e}"
    seconds = time.perf_counter() - start
    return {"states": states, "seconds": seconds, "mb": _peak_mb()}


def _run(tool: str, w: Workload, path: str) -> dict:
    command = [sys.executable, __file__, "--one", tool, path, json.dumps(w.constants)]
    if w.max_states is not None:
        command += ["--max-states", str(w.max_states)]
    if w.prop is not None:
        command += ["--prop", w.prop]
    done = subprocess.run(command, capture_output=True, text=True, cwd=PROJECT)
    if done.returncode != 0:
        return {"states": "failed", "seconds": float("nan"), "mb": float("nan"), "err": done.stderr}
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="comma-separated workload names (or prefixes)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per workload; best kept")
    parser.add_argument("--no-storm", action="store_true")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    parser.add_argument(
        "--one", nargs=3, metavar=("TOOL", "PATH", "CONSTANTS"), help=argparse.SUPPRESS
    )
    parser.add_argument("--max-states", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--prop", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        tool, path, constants = args.one
        print(json.dumps(_one(tool, path, json.loads(constants), args.max_states, args.prop)))
        return
    chosen = workloads()
    if args.only:
        wanted = args.only.split(",")
        chosen = [w for w in chosen if any(w.name.startswith(x) for x in wanted)]
    try:
        import stormpy  # noqa: F401

        storm = not args.no_storm
    except ImportError:
        storm = False
    rows = []
    header = f"{'workload':<15} {'states':>11} {'ridegen s':>9} {'MB':>7}"
    if storm:
        header += f" {'storm s':>8} {'MB':>7} {'time x':>7} {'mem x':>6}"
    print(header)
    with tempfile.TemporaryDirectory() as tmp:
        for w in chosen:
            path = w.path
            if w.text is not None:
                path = str(Path(tmp) / w.path)
                Path(path).write_text(w.text)
            ours = min((_run("ridegen", w, path) for _ in range(args.repeat)), key=_seconds)
            theirs = None
            if storm and w.storm:
                theirs = min((_run("storm", w, path) for _ in range(args.repeat)), key=_seconds)
            states = ours["states"]
            line = f"{w.name:<15} {_count(states):>11} {ours['seconds']:>9.2f} {ours['mb']:>7.0f}"
            if theirs is not None:
                line += (
                    f" {theirs['seconds']:>8.2f} {theirs['mb']:>7.0f}"
                    f" {ours['seconds'] / theirs['seconds']:>7.1f}"
                    f" {ours['mb'] / theirs['mb']:>6.1f}"
                )
                if theirs["states"] != states:
                    line += f"  (Storm: {theirs['states']} states)"
            print(line, flush=True)
            if "err" in ours:
                print(ours["err"], file=sys.stderr)
            rows.append({"workload": w.name, "ridegen": ours, "storm": theirs})
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


def _seconds(row: dict) -> float:
    return row["seconds"]


def _count(states: int | str) -> str:
    return f"{states:,}" if isinstance(states, int) else str(states)


if __name__ == "__main__":
    main()
