"""MDP -> PRISM's explicit files, as PRISM's manual ("Explicit Model Files") describes them.

- ``BASE.tra``: a header ``states choices transitions``, then one line ``s c t p action`` per
  transition entry (c counts the choices of state s from 0);
- ``BASE.sta``: the header ``(s)``, then ``i:(i)`` per state;
- ``BASE.lab``: the header ``0="init" 1="deadlock" 2="is_S" ...``, then ``i: 0 2 ...`` for each
  state with at least one label.

``prism -importmodel BASE.all`` reads all three. Probabilities are decimals (PRISM releases
parse .tra values as doubles): exact when the fraction has a finite decimal expansion, as
count / 500 always does, otherwise the shortest decimal that round-trips the double. No
comments are written, since older PRISM versions do not skip them.

Storm's explicit reader wants a different dialect (a first line ``mdp`` and a
``#DECLARATION ... #END`` labels file); Storm users take DRN (``ridegen.export.drn``) or the
PRISM-language model.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ridegen.errors import RidegenError
from ridegen.files import open_atomic
from ridegen.mdp import MDP
from ridegen.numbers import decimal_text

EXTENSIONS = (".tra", ".sta", ".lab")
BUILT_IN_LABELS = ("init", "deadlock")


def explicit_base(output: str) -> str:
    """The base name for the three files; a given .tra/.sta/.lab/.all suffix is dropped."""
    if output == "-":
        raise RidegenError(
            "--format explicit writes three files (BASE.tra, BASE.sta, BASE.lab), not standard "
            "output",
            hint="give their base name with -o BASE, e.g. -o out/ride",
        )
    path = Path(output)
    if path.is_dir() or output.endswith(("/", os.sep)):
        raise RidegenError(
            f"--format explicit -o {output}: that names a folder, not the files' base name",
            hint=f"give their base name, e.g. -o {path / 'model'}",
        )
    if path.suffix in (*EXTENSIONS, ".all"):
        path = path.with_suffix("")
    return str(path)


def probability_texts(mdp: MDP, fallback: Callable[[int, int], str] | None = None) -> list[str]:
    """Every transition probability as a decimal (see :func:`decimal_text`)."""
    if mdp.exact is None:
        return [repr(p) for p in mdp.transition_probability.tolist()]
    cache: dict[tuple[int, int], str] = {}
    texts = []
    for n, d in zip(mdp.exact.numerator.tolist(), mdp.exact.denominator.tolist(), strict=True):
        key = (n, d)
        text = cache.get(key)
        if text is None:
            text = cache[key] = decimal_text(n, d, fallback)
        texts.append(text)
    return texts


def write_explicit(mdp: MDP, output: str) -> list[str]:
    """Write BASE.tra, BASE.sta and BASE.lab; return their paths.

    All three are written to temporary files first and renamed together at the end, so an
    interrupted export leaves the previous set whole (never a new .tra beside an old .lab).
    """
    base = explicit_base(output)
    paths = [base + extension for extension in EXTENSIONS]
    with contextlib.ExitStack() as files:
        tra, sta, lab = (files.enter_context(open_atomic(path)) for path in paths)
        tra.write(f"{mdp.n_states} {mdp.n_choices} {mdp.n_transitions}\n")
        texts = probability_texts(mdp)
        targets = mdp.transition_target.tolist()
        starts = mdp.transition_start.tolist()
        choice_start = mdp.choice_start.tolist()
        actions = [mdp.actions[a] for a in mdp.choice_action.tolist()]
        lines: list[str] = []
        for state in range(mdp.n_states):
            for local, c in enumerate(range(choice_start[state], choice_start[state + 1])):
                prefix = f"{state} {local} "
                suffix = f" {actions[c]}\n"
                lines.extend(
                    f"{prefix}{targets[k]} {texts[k]}{suffix}"
                    for k in range(starts[c], starts[c + 1])
                )
            if len(lines) > 1 << 14:
                tra.write("".join(lines))
                lines.clear()
        tra.write("".join(lines))
        names = ",".join(v.name for v in mdp.variables) or "x"
        sta.write(f"({names})\n")
        sta.write("".join(f"{s}:{mdp.state_tuple(s)}\n" for s in range(mdp.n_states)))
        lab.write(_labels_text(mdp))
    return paths


def _labels_text(mdp: MDP) -> str:
    names = [*BUILT_IN_LABELS, *mdp.labels]
    header = " ".join(f'{k}="{name}"' for k, name in enumerate(names))
    membership = np.zeros((mdp.n_states, len(names)), dtype=bool)
    membership[mdp.initial_state, 0] = True
    if mdp.deadlocks is not None:
        membership[mdp.deadlocks, 1] = True
    for k, array in enumerate(mdp.labels.values(), start=len(BUILT_IN_LABELS)):
        membership[:, k] = array
    lines = [header]
    for state in np.flatnonzero(membership.any(axis=1)).tolist():
        indices = " ".join(str(k) for k in np.flatnonzero(membership[state]).tolist())
        lines.append(f"{state}: {indices}")
    return "\n".join(lines) + "\n"
