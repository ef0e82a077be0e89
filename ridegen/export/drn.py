"""MDP -> Storm's explicit DRN format (``storm --explicit-drn``, ``stormpy.build_model_from_drn``).

PRISM's explicit files are written in PRISM's dialect, which Storm's explicit reader does not
take; DRN is Storm's own: a header, then per state its number, ``init``, its labels, and per
choice ``action NAME`` with ``target : probability`` lines. Exact probabilities are written as
exact decimals where they have a finite expansion (``0.862``: Storm reads fractions such as
``431/500`` one ulp off in floating point) and as fractions otherwise; states keep ridegen's
numbering.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

from ridegen.export.explicit import probability_texts
from ridegen.export.prism import write_chunks
from ridegen.files import comment_text, open_atomic
from ridegen.mdp import MDP

UNLABELLED = "__NOLABEL__"  # Storm's own name for a choice without an action label


def drn_lines(mdp: MDP, header: Iterable[str]) -> Iterator[str]:
    for line in header:
        yield f"// {comment_text(line)}\n"
    yield "@type: MDP\n@parameters\n\n@reward_models\n\n"
    yield f"@nr_states\n{mdp.n_states}\n@nr_choices\n{mdp.n_choices}\n@model\n"
    labels_of: list[list[str]] = [[] for _ in range(mdp.n_states)]
    labels_of[mdp.initial_state].append("init")
    for name, members in mdp.labels.items():
        for state in members.nonzero()[0].tolist():
            labels_of[state].append(name)
    probabilities = probability_texts(mdp, fallback=lambda n, d: f"{n}/{d}")
    targets = mdp.transition_target.tolist()
    starts = mdp.transition_start.tolist()
    choice_start = mdp.choice_start.tolist()
    actions = [mdp.actions[a] or UNLABELLED for a in mdp.choice_action.tolist()]
    for state in range(mdp.n_states):
        yield " ".join([f"state {state}", *labels_of[state]]) + "\n"
        for c in range(choice_start[state], choice_start[state + 1]):
            yield f"\taction {actions[c]}\n"
            for k in range(starts[c], starts[c + 1]):
                yield f"\t\t{targets[k]} : {probabilities[k]}\n"


def write_drn(mdp: MDP, output: str, header: Iterable[str]) -> None:
    """Write the model in DRN to a file ('-' for standard output), atomically."""
    with open_atomic(output) as handle:
        write_chunks(handle, drn_lines(mdp, header))
