"""Random models for the differential tests (shared by several test modules)."""

from __future__ import annotations

import random


def random_prism_model(rng: random.Random, labels: int = 0) -> str:
    """A random MDP in PRISM language: 1-3 modules sharing actions, a global variable, Boolean
    and integer variables, random guards, several updates, a label "goal" and ``labels`` more
    random labels "l0", "l1", ...; constants and formulas as hand-written models have them."""
    modules = rng.randint(1, 3)
    actions = ["a", "b", "c"][: rng.randint(1, 3)]
    lines = ["mdp", "const int N = 3;", "global g : [0..N] init 1;"]
    names = [f"v{m}" for m in range(modules)]
    flags = [f"f{m}" for m in range(modules)]

    def guard(m: int) -> str:
        v, f = names[m], flags[m]
        other = names[rng.randrange(modules)]
        options = [
            f"{v}<{rng.randint(1, 3)}", f"{v}={rng.randint(0, 3)}", f"{f}", f"!{f}", f"{other}>=g",
            f"({v}+{other})>{rng.randint(0, 4)} | {f}", "true", f"mod({v}+g, 2)=0",
            f"(g=0 ? {f} : {v}!=1)",
        ]  # fmt: skip
        return " & ".join(rng.sample(options, rng.randint(1, 2)))

    def update(m: int, allow_global: bool) -> str:
        v, f = names[m], flags[m]
        parts = [
            f"({v}'=min(max({v}+{rng.randint(-2, 2)}, 0), N))",
            rng.choice([f"({f}'=!{f})", f"({f}'={v}>1)", ""]),
        ]
        if allow_global and rng.random() < 0.4:
            parts.append("(g'=mod(g+1, N+1))")
        text = "&".join(p for p in parts if p)
        return text or "true"

    for m in range(modules):
        lines.append(f"module m{m}")
        lines.append(f"  {names[m]} : [0..N] init {rng.randint(0, 3)};")
        lines.append(f"  {flags[m]} : bool init {rng.choice(['true', 'false'])};")
        for _ in range(rng.randint(2, 5)):
            action = rng.choice(["", *actions])
            branches = rng.choice([[1.0], [0.5, 0.5], [0.25, 0.75], [0.2, 0.3, 0.5]])
            if len(branches) == 1:
                body = update(m, action == "")
            else:
                body = " + ".join(f"{p}:{update(m, action == '')}" for p in branches)
            lines.append(f"  [{action}] {guard(m)} -> {body};")
        lines.append("endmodule")
    lines.append(f'label "goal" = {names[0]}=N;')
    for k in range(labels):
        lines.append(f'label "l{k}" = {guard(rng.randrange(modules))};')
    return "\n".join(lines) + "\n"


ODDS = [  # state-dependent probabilities strictly between 0 and 1, over g, v0 and f0
    "(g=0 ? 1/3 : 2/3)",
    "pow(1/2, 1+mod(v0+g, 3))",
    "(v0+1)/(N+2)",
    "(f0 | g>1 ? 1/4 : (g+1)/(N+3))",
    "max(1/10, min(9/10, g/N))",
    "(g>0 => v0/g < 1 ? 1/5 : 4/5)",  # v0/g only where g>0
]


def random_odds_model(rng: random.Random, labels: int = 0) -> str:
    """:func:`random_prism_model` with the odds of its two-way branches depending on the
    state (conditions, mod, pow, min, max and divisions), and one such command more."""
    lines = []
    added = False
    for line in random_prism_model(rng, labels).splitlines():
        odds = rng.choice(ODDS)
        if "0.25:" in line:
            line = line.replace("0.25:", f"{odds}:").replace("0.75:", f"(1-{odds}):")
        elif line.count("0.5:") == 2:
            line = line.replace("0.5:", f"{odds}:", 1).replace("0.5:", f"(1-{odds}):")
        if line == "endmodule" and not added:  # unsynchronised: it may update the global g
            lines.append(f"  [] g<N -> {odds}:(g'=g+1) + (1-{odds}):true;")
            added = True
        lines.append(line)
    return "\n".join(lines) + "\n"


def random_reward_model(rng: random.Random) -> str:
    """A generated model with a reward structure of state and action rewards (zeros too).

    A do-nothing command keeps it free of deadlocks: at a deadlock, Storm drops the state's
    rewards where PRISM (and ridegen) keep them, which would make C<=k and I=k differ.
    """
    text = random_prism_model(rng, labels=1).replace(
        "endmodule", "  [] true -> true;\nendmodule", 1
    )
    items = [
        f"  true : {rng.choice([0, 1, 2])};",
        f"  v0>1 : {rng.choice([0, 3])};",
        f"  [] g=0 : {rng.choice([0, 5, 0.25])};",
    ]
    if "[a]" in text:
        items.append(f"  [a] true : {rng.choice([0, 1])};")
    state_reward = f"  true : {rng.choice([0, 1, 2])};\n"  # I=k needs some state reward
    chosen = state_reward + "\n".join(rng.sample(items, rng.randint(0, len(items))))
    return f'{text}rewards "r"\n{chosen}\nendrewards\n'


def stiffen(text: str) -> str:
    """The generated model with choices that stay put with probability 1 - 1e-6 (or move on
    with it) and branches of 1e-7: gains far below a solver's tolerance that add up."""
    text = text.replace("0.25:", "0.999999:").replace("0.75:", "0.000001:")
    return text.replace("0.2:", "0.0000001:").replace("0.3:", "0.4999999:")


def slip_grid(n: int, extra: str = "") -> str:
    """A robot on an (n+1) x (n+1) grid: each move succeeds with 0.8, slips sideways with 0.1
    and stays put with 0.1; ``extra`` (labels, rewards) follows the module."""
    return f"""mdp
const int N = {n};
module robot
  x : [0..N] init 0;
  y : [0..N] init 0;
  [east]  x<N -> 0.8:(x'=x+1) + 0.1:(y'=min(y+1,N)) + 0.1:true;
  [west]  x>0 -> 0.8:(x'=x-1) + 0.1:(y'=max(y-1,0)) + 0.1:true;
  [north] y<N -> 0.8:(y'=y+1) + 0.1:(x'=min(x+1,N)) + 0.1:true;
  [south] y>0 -> 0.8:(y'=y-1) + 0.1:(x'=max(x-1,0)) + 0.1:true;
endmodule
{extra}"""


def random_line_model(rng: random.Random) -> str:
    """A random deep MDP whose states lie on a line through a product space too large to
    expand whole: x (to 2^40) steps up by 1-3 and y by the same times a rate, with a small
    counter c beside them, or y counts the wraps of c modulo a few; r follows x modulo 20-100,
    wrapping round its range; with an error or a warning on the way or beside it."""
    wrap = rng.choice([2, 3, 10])
    cycle = rng.choice([20, 37, 100])
    end = rng.randint(200, 800)
    rate = rng.choice([-2, -1, 1, 2])
    by_wraps = rng.random() < 0.4

    def update() -> str:
        if by_wraps:
            counts = f"(x'=x+1)&(c'=mod(c+1,{wrap}))&(y'=c={wrap - 1}?y+1:y)"
            return rng.choice([f"{counts}&(r'=mod(r+1,{cycle}))", "true"])
        step = rng.randint(1, 3)
        moves = f"(x'=x+{step})&(y'=y+{rate * step})&(r'=mod(r+{step},{cycle}))"
        return f"{moves}&(c'=mod(c+{rng.randint(0, 1)},{wrap}))"

    lines = [
        "mdp",
        "module m",
        "  x : [0..1099511627776] init 0;",
        "  y : [0..1099511627776] init 1000000;",
        f"  c : [0..{wrap - 1}] init 0;",
        f"  r : [0..{cycle - 1}] init 0;",
        f"  [a] x<{end} -> 0.5:{update()} + 0.5:{update()};",
    ]
    if rng.random() < 0.7:
        lines.append(f"  [b] x<{end} & c!={rng.randrange(wrap)} -> {update()};")
    trouble = rng.choice(["none", "error", "warning"])
    at = rng.randint(0, end)
    if trouble == "error":
        lines.append(f"  [e] x={at} & c={rng.randrange(wrap)} -> (x'=x-1099511627777);")
    elif trouble == "warning":
        lines.append(f"  [w] x={at} -> 0.3333334:(x'=x+1) + 0.3333334:(x'=x+2) + 0.3333334:true;")
    lines.append("endmodule")
    return "\n".join(lines) + "\n"
