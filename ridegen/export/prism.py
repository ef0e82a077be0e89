"""MDP -> PRISM language, through the ``mdp.nm.j2`` template.

One module with one integer variable ``s`` numbering the states, one command per (state,
choice) with the action as its label, probabilities written exactly (``431/500``) so that each
distribution sums to exactly 1, and before each state's commands the machine-readable comment
``// state 0: R1-I2`` (the value of s, a colon, the state's name). Big models are streamed: the
rows are produced lazily and the template is rendered chunk by chunk.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator
from importlib.resources import files
from typing import IO

import jinja2
import numpy as np

from ridegen.files import comment_text, open_atomic
from ridegen.mdp import MDP
from ridegen.numbers import decimal_text

MODULE = "robot"
VARIABLE = "s"
_GROUP = 16  # terms per parenthesised group in long label expressions (keeps nesting shallow)


@functools.cache
def templates() -> jinja2.Environment:
    """The jinja2 templates shipped as the package ``ridegen.templates``."""
    environment = jinja2.Environment(
        loader=jinja2.FunctionLoader(_load_template),
        undefined=jinja2.StrictUndefined,
        autoescape=False,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    environment.filters["comment"] = comment_text
    return environment


def _load_template(name: str) -> str:
    return files("ridegen.templates").joinpath(name).read_text(encoding="utf-8")


INT32_MAX = 2**31 - 1
"""PRISM reads integer literals as Java ints (Storm as 64-bit ones, ridegen likewise)."""


def fraction_texts(mdp: MDP) -> list[str]:
    """Every transition probability as text: ``431/500`` (or ``1``) where the MDP is exact,
    else the shortest decimal that reads back as the same double. An exact probability whose
    numerator or denominator is beyond a 32-bit integer (a decimal of ten or more digits) is
    written as that decimal, which ridegen and Storm read exactly (PRISM as its double)."""
    if mdp.exact is not None:
        numerators = mdp.exact.numerator.tolist()
        denominators = mdp.exact.denominator.tolist()
        return [_exact_text(n, d) for n, d in zip(numerators, denominators, strict=True)]
    return [repr(p) for p in mdp.transition_probability.tolist()]


def _exact_text(numerator: int, denominator: int) -> str:
    if denominator == 1:
        return str(numerator)
    if numerator <= INT32_MAX and denominator <= INT32_MAX:
        return f"{numerator}/{denominator}"
    return decimal_text(numerator, denominator, lambda n, d: f"{n}/{d}")


def probability_terms(mdp: MDP) -> list[str]:
    """``431/500:(s'=7)`` for every transition entry: exact where the MDP is exact."""
    targets = mdp.transition_target.tolist()
    return [f"{p}:({VARIABLE}'={t})" for p, t in zip(fraction_texts(mdp), targets, strict=True)]


ROWS_PER_BLOCK = 4096
"""Lines handed to the template at once (one template step per line is 4 million at 10^6 states)."""


def command_rows(mdp: MDP) -> Iterator[str]:
    """Per state a blank line, its ``// state`` comment, then one command per choice.

    The lines come in blocks joined by line breaks; the template ends each block with one.
    """
    terms = probability_terms(mdp)
    starts = mdp.transition_start.tolist()
    choice_start = mdp.choice_start.tolist()
    actions = [mdp.actions[a] for a in mdp.choice_action.tolist()]
    lines: list[str] = []
    for state in range(mdp.n_states):
        lines.append("")
        lines.append(f"  // state {state}: {mdp.state_name(state)}")
        for c in range(choice_start[state], choice_start[state + 1]):
            distribution = " + ".join(terms[starts[c] : starts[c + 1]])
            lines.append(f"  [{actions[c]}] {VARIABLE}={state} -> {distribution};")
        if len(lines) >= ROWS_PER_BLOCK:
            yield "\n".join(lines)
            lines.clear()
    if lines:
        yield "\n".join(lines)


def state_set_expression(members: np.ndarray) -> str:
    """A PRISM expression true exactly in the given states, runs written as ranges.

    Long disjunctions are grouped in parentheses so that their nesting depth stays
    logarithmic (PRISM's and Storm's expression visitors recurse).
    """
    states = np.flatnonzero(members)
    if len(states) == 0:
        return "false"
    breaks = np.flatnonzero(np.diff(states) != 1) + 1
    terms = []
    for run in np.split(states, breaks):
        low, high = int(run[0]), int(run[-1])
        if high - low >= 2:
            terms.append(f"({VARIABLE}>={low} & {VARIABLE}<={high})")
        else:
            terms.extend(f"{VARIABLE}={s}" for s in range(low, high + 1))
    while len(terms) > _GROUP:
        terms = [
            "(" + " | ".join(terms[k : k + _GROUP]) + ")" for k in range(0, len(terms), _GROUP)
        ]
    return " | ".join(terms)


def render_prism(mdp: MDP, header: Iterable[str]) -> Iterator[str]:
    """The PRISM model text, in chunks."""
    template = templates().get_template("mdp.nm.j2")
    labels = [(name, state_set_expression(members)) for name, members in mdp.labels.items()]
    return template.generate(
        header=list(header),
        module=MODULE,
        variable=VARIABLE,
        n_states=mdp.n_states,
        initial=mdp.initial_state,
        rows=command_rows(mdp),
        labels=labels,
    )


def write_prism(mdp: MDP, output: str, header: Iterable[str]) -> None:
    """Write the model to a file ('-' for standard output), atomically."""
    with open_atomic(output) as handle:
        write_chunks(handle, render_prism(mdp, header))


def write_chunks(handle: IO[str], chunks: Iterable[str]) -> None:
    buffer: list[str] = []
    size = 0
    for chunk in chunks:
        buffer.append(chunk)
        size += len(chunk)
        if size > 1 << 16:
            handle.write("".join(buffer))
            buffer.clear()
            size = 0
    handle.write("".join(buffer))
