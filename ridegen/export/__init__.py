"""The export stage: environment file -> MDP -> PRISM model (``ridegen export``, ``ridegen spec``).

``export_environment`` loads and checks the environment (``ridegen.environment``), builds the
paper's MDP (``ridegen.regions``) and writes it in PRISM's language (``prism.py``) or as PRISM's
explicit files (``explicit.py``). ``export_spec`` rewrites properties written with the
environment's property names into the exported label names (``labels.py``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import PurePath

import click

from ridegen.environment import Environment, RoadMap, load_environment
from ridegen.export.drn import write_drn
from ridegen.export.explicit import EXTENSIONS, explicit_base, write_explicit
from ridegen.export.labels import label_table, translate_property
from ridegen.export.prism import write_prism
from ridegen.files import check_writable
from ridegen.mdp import MDP
from ridegen.regions import build_mdp

__all__ = [
    "export_environment",
    "export_mdp",
    "export_spec",
    "model_header",
    "translate_property",
]


def export_environment(environment_path: str, output: str, fmt: str) -> None:
    """``ridegen export``: write ENVIRONMENT's MDP as PRISM language, PRISM's explicit files or
    Storm's DRN."""
    # refuse an output that cannot be written before doing any work
    if fmt == "explicit":
        base = explicit_base(output)
        for extension in EXTENSIONS:
            check_writable(base + extension)
    else:
        check_writable(output)
    environment = load_environment(environment_path)
    mdp = build_mdp(environment)
    export_mdp(mdp, output, fmt, model_header(environment, mdp, environment_path, fmt))


def export_mdp(mdp: MDP, output: str, fmt: str, header: Iterable[str] = ()) -> None:
    """Write an MDP built elsewhere (e.g. a synthetic grid) in the given format."""
    if fmt == "prism":
        write_prism(mdp, output, header)
    elif fmt == "explicit":
        write_explicit(mdp, output)
    elif fmt == "drn":
        write_drn(mdp, output, header)
    else:
        raise ValueError(f"unknown export format {fmt!r}")


def model_header(
    environment: Environment, mdp: MDP, environment_path: str, fmt: str = "prism"
) -> list[str]:
    """The header comment of an exported model: what it is and how to read it (a DRN file has
    no variable and no per-state comments, only numbered states)."""
    name = "standard input" if environment_path == "-" else PurePath(environment_path).name
    if isinstance(environment, RoadMap):
        lines = [
            f"The MDP of the road map {name}, exported by ridegen.",
            "As in Lahijanian et al., ICRA 2010, Sec. IV-B: a state is an ordered pair of",
            "adjacent regions PREV-CURR (the robot is in CURR, having come from PREV); its",
            "actions are CURR's controllers, its labels CURR's properties, and probabilities",
            "are trial counts / trials, written exactly.",
        ]
    else:
        lines = [f"The generic MDP {name}, exported by ridegen; states in file order."]
    properties = environment.properties()
    if fmt == "prism":
        lines += [
            f"{mdp.summary()}; the variable s numbers the states, initial s={mdp.initial_state}.",
            "Each state's commands follow a comment \"// state <s>: <name>\"; ridegen's PRISM",
            "reader uses these comments to name states in policies.",
        ]
    else:
        lines.append(f"{mdp.summary()}; states numbered from 0, initial state {mdp.initial_state}.")
    lines += [
        'Labels: property P is the label "is_P" (PRISM reserves S, R, U, F, G, X, ... as',
        "keywords). Write a specification in property names and translate it with",
        f"  ridegen spec {name} 'Pmax=? [ ... ]'",
    ]
    if properties:
        table = ", ".join(f'{prop} -> "{label}"' for prop, label in label_table(properties))
        lines += _wrap(f"Properties: {table}.", 88)
    return lines


def _wrap(text: str, width: int) -> list[str]:
    lines: list[str] = []
    current = ""
    for word in text.split(" "):
        if current and len(current) + 1 + len(word) > width:
            lines.append(current)
            current = "  " + word
        else:
            current = f"{current} {word}" if current else word
    lines.append(current)
    return lines


def export_spec(environment_path: str, properties: Sequence[str]) -> None:
    """``ridegen spec``: print each property with the exported label names."""
    environment = load_environment(environment_path)
    names = environment.properties()
    texts = [
        translate_property(text, names, "<property>" if len(properties) == 1 else f"<property {k}>")
        for k, text in enumerate(properties, start=1)
    ]
    for text in texts:
        click.echo(text)
