"""The commands' pipelines: read the inputs, run the stages, write the reports.

``check``: PRISM text -> parser -> builder -> MDP; properties -> checker -> results -> report.
Constants given as ranges (``--const K=2:2:6``, PRISM's experiments) run the pipeline once per
combination of values.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Protocol, TypeVar

import click
import numpy as np

from ridegen.check.checker import Options, PropertyResult, check_properties
from ridegen.errors import RidegenError, SourceText
from ridegen.files import check_writable, read_source, write_text_atomic
from ridegen.mdp import MDP
from ridegen.pctl import (
    LongRun,
    Multi,
    Property,
    Total,
    parse_properties,
    property_constant_names,
)
from ridegen.pctl.properties import settled_states
from ridegen.prism import COMMAND_LINE, DEFAULT_MAX_STATES, ConstantOrigin, Model, ast, load_model
from ridegen.prism.ast import Expr
from ridegen.prism.explicit import is_explicit, load_explicit
from ridegen.prism.parser import parse_properties_file

if TYPE_CHECKING:
    from ridegen.diff import PrismOutput, PrismResult
    from ridegen.diff.prism_outputs import ConstantValue
from ridegen.report import (
    json_number,
    json_report,
    json_text,
    policy_dot,
    strategy_text,
    text_report,
)

_CONSTANT = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*?)\s*$")
_RANGE = re.compile(r"^(-?\d+):(-?\d+)(?::(-?\d+))?$")
MAX_EXPERIMENT_RUNS = 1000


@dataclass
class Run:
    """One model built with one combination of constant values, and its results."""

    constants: dict[str, str]
    model: Model
    results: list[PropertyResult]


def parse_constants(given: Sequence[str]) -> dict[str, list[str]]:
    """``--const`` options as PRISM takes them: ``K=2``, ``K=2,N=3``, ranges ``K=2:2:6``."""
    values: dict[str, list[str]] = {}
    for option in given:
        for part in _split_top_level(option):
            match = _CONSTANT.match(part)
            if not match or not match.group(2):
                raise RidegenError(
                    f"--const {option!r}: expected NAME=VALUE, found {part.strip()!r}",
                    hint="for example --const K=2 or --const K=2,N=3 or --const K=2:2:6",
                )
            name, text = match.group(1), match.group(2)
            if name in values:
                raise RidegenError(f"--const {name} is given twice")
            values[name] = _expand(name, text)
    return values


def _split_top_level(option: str) -> list[str]:
    return [part for part in option.split(",") if part.strip()] or [option]


def _expand(name: str, text: str) -> list[str]:
    match = _RANGE.match(text.replace(" ", ""))
    if not match:
        if ":" in text:
            raise RidegenError(
                f"--const {name}={text}: a range is written low:high or low:step:high with integers"
            )
        return [text]
    low, second, third = match.groups()
    if third is None:
        start, step, stop = int(low), 1, int(second)
    else:
        start, step, stop = int(low), int(second), int(third)
    if step == 0:
        raise RidegenError(
            f"--const {name}={text}: the step of a range low:step:high must not be 0",
            hint=f"for example --const {name}={start}:1:{stop}",
        )
    if (stop - start) * step < 0:
        raise RidegenError(f"--const {name}={text}: the range {text} is empty")
    values = [str(v) for v in range(start, stop + (1 if step > 0 else -1), step)]
    if len(values) > MAX_EXPERIMENT_RUNS:
        raise RidegenError(f"--const {name}={text}: more than {MAX_EXPERIMENT_RUNS} values")
    return values


def combinations(values: dict[str, list[str]]) -> Iterator[dict[str, str]]:
    names = list(values)
    for chosen in itertools.product(*(values[n] for n in names)):
        yield dict(zip(names, chosen, strict=True))


def property_sources(properties_file: str | None, prop_texts: Sequence[str]) -> list[SourceText]:
    sources = []
    if properties_file is not None:
        sources.append(read_source(properties_file, "properties file"))
    for k, text in enumerate(prop_texts, start=1):
        sources.append(SourceText(text, "--prop" if len(prop_texts) == 1 else f"--prop {k}"))
    hint = "give a properties file after the model, or --prop 'Pmax=? [ F \"goal\" ]'"
    if not sources:
        raise RidegenError("no properties to check", hint=hint)
    if not any(parse_properties_file(source).properties for source in sources):
        given = " or ".join(source.name for source in sources)
        raise RidegenError(f"no properties to check: {given} has none", hint=hint)
    return sources


Origins = Mapping[str, ConstantOrigin]
ModelLoader = Callable[[dict[str, str], Origins, Expr | None], Model]
"""Builds the model for constant values, where each was given, and terminal states (see
:func:`ridegen.pctl.properties.settled_states`; ignored by explicit models)."""


def model_loader(model_file: str, max_states: int) -> ModelLoader:
    """How to build the model for given constant values (and where each was given, if not on
    the command line): a PRISM-language file, or PRISM's explicit files (BASE.tra with BASE.lab
    and BASE.sta, as prism -exportmodel writes them)."""
    if is_explicit(model_file):
        loaded: list[Model] = []

        def explicit(constants: dict[str, str], origins: Origins, terminal: Expr | None) -> Model:
            for name, text in constants.items():
                origin = origins.get(name, COMMAND_LINE)
                if origin.output is not None:
                    raise origin.error(name, text, "an explicit model has no constants")
            if constants:
                names = ", ".join(constants)
                raise RidegenError(
                    f"an explicit model has no constants, but --const gives {names}",
                    file=model_file,
                )
            if not loaded:
                loaded.append(load_explicit(model_file, max_states))
            return loaded[0]

        return explicit
    source = read_source(model_file, "model file")
    return lambda constants, origins, terminal: load_model(
        source, constants, max_states, origins=origins, terminal=terminal
    )


def build_run(
    load: ModelLoader,
    sources: list[SourceText],
    constants: dict[str, str],
    origins: Origins | None = None,
    terminal_for: Sequence[str] | None = None,
) -> tuple[Model, list[Property]]:
    """Build the model and resolve the properties, giving each constant to who declares it;
    origins say where values were given, if not on the command line. With ``terminal_for``
    (the --property selection, empty for all), the states where those properties' outcome is
    settled are absorbing (``--terminal-states``)."""
    where = dict(origins or {})
    for_properties = {name for source in sources for name in property_constant_names(source)}
    terminal = None
    if terminal_for is not None:
        decls = [d for source in sources for d in parse_properties_file(source).properties]
        terminal = settled_states(_chosen_decls(decls, terminal_for))
    model = load({k: v for k, v in constants.items() if k not in for_properties}, where, terminal)
    properties: list[Property] = []
    for source in sources:
        properties.extend(parse_properties(source, model, constants, where))
    return model, properties


def _chosen_decls(decls: list[ast.PropertyDecl], wanted: Sequence[str]) -> list[ast.PropertyDecl]:
    """The declarations :func:`select` will choose (none where it will refuse the choice)."""
    try:
        return select(decls, wanted)
    except RidegenError:
        return []


class _Named(Protocol):
    @property
    def name(self) -> str | None: ...


Named = TypeVar("Named", bound=_Named)


def select(properties: list[Named], wanted: Sequence[str]) -> list[Named]:
    """PRISM's ``-prop``: properties (or their declarations) by name or 1-based index."""
    if not wanted:
        return properties
    chosen: list[Named] = []
    for given in wanted:
        quoted = len(given) >= 2 and given[0] == given[-1] == '"'
        key = given[1:-1] if quoted else given  # as the properties file writes it: "name"
        if key.isdigit() and not quoted:
            index = int(key)
            if not 1 <= index <= len(properties):
                raise RidegenError(
                    f"--property {key}: there are {len(properties)} properties (1 to "
                    f"{len(properties)})"
                )
            found = [properties[index - 1]]
        else:
            found = [p for p in properties if p.name == key]
            if not found:
                names = ", ".join(f'"{p.name}"' for p in properties if p.name) or "none"
                raise RidegenError(f"--property {key}: no property has that name (names: {names})")
        chosen.extend(p for p in found if p not in chosen)
    return chosen


def check_files(
    model_file: str,
    properties_file: str | None,
    prop_texts: Sequence[str],
    constants: Sequence[str],
    wanted: Sequence[str],
    options: Options,
    json_file: str | None,
    strategy_file: str | None,
    policy_mode: str,
    max_states: int = DEFAULT_MAX_STATES,
    dot_file: str | None = None,
    terminal_states: bool = False,
) -> int:
    """``ridegen check``: the exit code is 2 if some property could not be checked."""
    outputs = {"--json": json_file, "--export-strategy": strategy_file, "--dot": dot_file}
    to_stdout = [option for option, file in outputs.items() if file == "-"]
    if len(to_stdout) > 1:
        raise RidegenError(
            f"{' and '.join(to_stdout)} both write to standard output ('-'): give one a file"
        )
    for file in outputs.values():
        if file is not None:
            check_writable(file)
    if model_file == "-" and properties_file == "-":
        raise RidegenError(
            "the model and the properties cannot both be read from standard input ('-')",
            hint="give one of them as a file, or the properties with --prop",
        )
    load = model_loader(model_file, max_states)
    sources = property_sources(properties_file, prop_texts)
    runs: list[Run] = []
    experiment = parse_constants(constants)
    several = any(len(v) > 1 for v in experiment.values())
    policy_options = [o for o in ("--export-strategy", "--dot") if outputs[o] is not None]
    terminal_for = list(wanted) if terminal_states else None
    for values in combinations(experiment):
        try:
            model, properties = build_run(load, sources, values, terminal_for=terminal_for)
        except RidegenError as error:
            if several:  # say which run of the experiment
                shown = ", ".join(f"{k}={v}" for k, v in values.items())
                error.message = f"{error.message} (in the run with {shown})"
            raise
        chosen = select(properties, wanted)
        if terminal_states and model.terminal_states is None and not runs:
            click.echo(
                "--terminal-states: the whole model is built (only P [ a U b ], P [ F b ] and "
                "R [ F b ] of plain state formulas over the model's own labels, without a "
                "division, pow or log, settle states, and only in models of the PRISM "
                "language read by the general builder, not in the flat form of ridegen "
                "export)",
                err=True,
            )
        for option in policy_options:
            _refuse_early(option, several, chosen)
        if several and not to_stdout:
            shown = ", ".join(f"{k}={v}" for k, v in values.items())
            click.echo(f"Constants: {shown}")
        results = check_properties(chosen, options)
        runs.append(Run(values, model, results))
        for result in results:
            if result.error is not None:
                click.echo(result.error.format(), err=True)
        if not to_stdout:
            click.echo(text_report(model, model_file, results, policy_mode), nl=False)
    if json_file is not None:
        write_text_atomic(json_file, json_text(_json_runs(runs, model_file)))
    if strategy_file is not None:
        write_text_atomic(strategy_file, strategy_text(_one_policy(runs, "--export-strategy")))
    if dot_file is not None:
        picture = policy_dot(_one_policy(runs, "--dot"), model_file)
        write_text_atomic(dot_file, picture.text)
        if picture.note is not None:
            click.echo(f"--dot: {picture.note}", err=True)
    failed = any(r.error is not None for run in runs for r in run.results)
    return 2 if failed else 0


def _json_runs(runs: list[Run], model_file: str) -> dict:
    if len(runs) == 1:
        return {
            "constants": runs[0].constants,
            **json_report(runs[0].model, model_file, runs[0].results),
        }
    return {
        "experiment": [
            {"constants": run.constants, **json_report(run.model, model_file, run.results)}
            for run in runs
        ]
    }


def _refuse_early(option: str, several: bool, chosen: list[Property]) -> None:
    """Refuse a policy output that cannot be written before checking anything."""
    if several:
        raise _one_run_error(option)
    found = sum(prop.has_policy for prop in chosen)
    if found == 0 and any(isinstance(prop.path, Multi) for prop in chosen):
        raise RidegenError(
            f"{option} takes a deterministic policy; the policy of multi(...) is randomised",
            hint="--json has it: each product state's choices with their probabilities",
        )
    if found != 1:
        raise _one_property_error(option, found)


def _one_policy(runs: list[Run], option: str) -> PropertyResult:
    """The one result whose policy ``option`` writes (one run, one property with a policy)."""
    if len(runs) != 1:
        raise _one_run_error(option)
    with_policy = [r for r in runs[0].results if r.policy is not None]
    if len(with_policy) != 1:  # its property could not be checked
        raise _one_property_error(option, len(with_policy))
    return with_policy[0]


def _one_run_error(option: str) -> RidegenError:
    return RidegenError(f"{option} needs one run: give each constant one value")


def _one_property_error(option: str, found: int) -> RidegenError:
    return RidegenError(
        f"{option} needs exactly one property with a policy, found {found}",
        hint="choose it with --property NAME or --property N (step-bounded properties and "
        "state formulas have no stationary policy)",
    )


# ---------------------------------------------------------------------------------------------
# diff


PRISM_TIMEOUT_SECONDS = 3600


def diff_files(
    model_file: str,
    properties_file: str,
    prism_output: str | None,
    prism_launcher: str | None,
    constants: Sequence[str],
    tol: float | None,
    strict: bool,
    json_file: str | None,
    strategy_file: str | None,
    wanted: Sequence[str],
    options: Options,
    max_states: int = DEFAULT_MAX_STATES,
) -> int:
    """``ridegen diff``: 0 when ridegen agrees with PRISM, 1 when some result differs."""
    from ridegen.diff import OurResult, diff_report, read_prism_output

    if (prism_output is None) == (prism_launcher is None):
        raise RidegenError(
            "give either a PRISM output file or --prism (to run PRISM), not both and not neither"
        )
    if json_file is not None:
        check_writable(json_file)
    load = model_loader(model_file, max_states)
    sources = property_sources(properties_file, ())
    if prism_launcher is not None:
        log = run_prism(prism_launcher, model_file, properties_file, constants)
    else:
        assert prism_output is not None
        log = read_source(prism_output, "PRISM output")
    output = read_prism_output(log)
    given = parse_constants(constants)
    if any(len(v) > 1 for v in given.values()) and prism_launcher is None:
        raise RidegenError(
            "ranges in --const are for --prism; with a PRISM output file ridegen follows the "
            "constants PRISM's output names"
        )
    ours: list[OurResult] = []
    runs: list[Run] = []
    for prism_constants in output.constant_values() or [{}]:
        values = {name: vs[0] for name, vs in given.items() if len(vs) == 1}
        for name, value in prism_constants.items():
            if name in values and not _same_constant(values[name], _constant_text(value)):
                raise RidegenError(
                    f"--const {name}={values[name]}, but PRISM's output was made with "
                    f"{name}={_constant_text(value)}",
                    hint="leave that --const out: ridegen follows the constants PRISM's output "
                    "names",
                )
        values.update({k: _constant_text(v) for k, v in prism_constants.items()})
        origins = {
            name: _prism_origin(output, log, name, value) for name, value in prism_constants.items()
        }
        try:
            model, properties = build_run(load, sources, values, origins)
        except RidegenError as error:
            raise _with_prism_constants(error, log, origins) from None
        chosen = select(properties, wanted) if wanted else _checked_by_prism(properties, output)
        results = check_properties(chosen, options)
        runs.append(Run(values, model, results))
        for result in results:
            if result.error is not None or result.result is None:
                continue
            ours.append(
                OurResult(
                    name=result.prop.name,
                    text=result.prop.text,
                    constants=dict(prism_constants),
                    value=result.result,
                    exact=result.result_is_exact,
                    precision=result.result_bound,
                    file=result.prop.source.name if result.prop.source else None,
                    line=result.prop.line,
                    column=result.prop.column,
                    source_line=result.prop.source.line_text(result.prop.line)
                    if result.prop.source
                    else None,
                )
            )
    if wanted:
        output = _only_results_for(output, [r.prop for r in runs[-1].results], list(properties))
    report = diff_report(ours, output, tol, strict)
    code = report.exit_code
    if strategy_file is not None:
        strategy_code, strategy_lines, strategy_json = diff_strategy(runs, strategy_file, wanted)
        code = max(code, strategy_code)
    else:
        strategy_lines, strategy_json = [], None
    if json_file is not None:
        data = report.to_dict()
        if strategy_json is not None:
            data["strategy"] = strategy_json
        write_text_atomic(json_file, json_text(data, allow_nan=False))
    if json_file != "-":
        click.echo(report.table())
        for line in strategy_lines:
            click.echo(line)
    return code


def _with_prism_constants(
    error: RidegenError, log: SourceText, origins: dict[str, ConstantOrigin]
) -> RidegenError:
    """An error in the model or properties, built with constants from PRISM's output: the hint
    names them and where PRISM gives them (N=-1 makes a range empty at the model's line)."""
    if error.file == log.name or not origins:
        return error
    given = ", ".join(
        f"{name}={origin.text}" + (f" (line {origin.line})" if origin.line else "")
        for name, origin in sorted(origins.items())
    )
    note = f"the constants come from PRISM's output {log.name}: {given}"
    error.hint = f"{error.hint}; {note}" if error.hint else note
    return error


def _prism_origin(
    output: PrismOutput, log: SourceText, name: str, value: ConstantValue
) -> ConstantOrigin:
    """Where PRISM's output gives a constant its value (where it first does)."""
    position = output.constant_position(name, value)
    if position is None:
        return ConstantOrigin(log, text=_constant_text(value))
    line, column, text = position
    return ConstantOrigin(log, line, column, text)


def _checked_by_prism(properties: list[Property], output: PrismOutput) -> list[Property]:
    """The properties PRISM has results for (by name or text); all if it names none of them."""
    from ridegen.diff import normalise_property

    names = {r.name for r in output.results if r.name}
    texts = {normalise_property(r.text) for r in output.results if r.text}
    checked = [p for p in properties if p.name in names or normalise_property(p.text) in texts]
    return checked or properties


def _only_results_for(
    output: PrismOutput, chosen: list[Property], properties: list[Property]
) -> PrismOutput:
    """PRISM's results for the properties chosen with --property, and no others.

    A property the file repeats is kept occurrence by occurrence: PRISM's k-th result for it
    (at the same constants) belongs to the file's k-th occurrence, where the two counts agree;
    where they do not, all its results stay, and the diff refuses them (which result is whose
    is unknown).
    """
    from dataclasses import replace

    from ridegen.diff import normalise_property

    def key(name: str | None, text: str | None) -> tuple[str, str] | None:
        if name:
            return ("name", name)
        return ("text", normalise_property(text)) if text else None

    named_texts = {normalise_property(p.text): p.name for p in properties if p.name}
    occurrences: dict[tuple[str, str] | None, list[int]] = {}
    for i, p in enumerate(properties):
        occurrences.setdefault(key(p.name, p.text), []).append(i)
    wanted = {id(p) for p in chosen}
    chosen_at = {
        k: {n for n, i in enumerate(indices) if id(properties[i]) in wanted}
        for k, indices in occurrences.items()
    }

    def result_key(result: PrismResult) -> tuple[str, str] | None:
        if result.name and ("name", result.name) in occurrences:
            return ("name", result.name)
        if not result.text:
            return None
        text = normalise_property(result.text)
        if ("text", text) in occurrences:
            return ("text", text)
        return ("name", named_texts[text]) if text in named_texts else None

    counts: dict[tuple, int] = {}
    keyed = []
    for result in output.results:
        k = result_key(result)
        constants = tuple(sorted((n, str(v)) for n, v in result.constants.items()))
        seen = counts.get((k, constants), 0)
        counts[(k, constants)] = seen + 1
        keyed.append((result, k, constants, seen))
    kept = []
    for result, k, constants, index in keyed:
        if k is None or not chosen_at.get(k):
            continue
        if counts[(k, constants)] == len(occurrences[k]) and index not in chosen_at[k]:
            continue
        kept.append(result)
    return replace(output, results=kept)


def _same_constant(given: str, prism: str) -> bool:
    """Whether --const's text and PRISM's value are the same number or truth value."""
    try:
        return Fraction(given) == Fraction(prism)
    except (ValueError, ZeroDivisionError):
        return given.strip().lower() == prism.strip().lower()


def _constant_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def run_prism(
    launcher: str, model_file: str, properties_file: str, constants: Sequence[str]
) -> SourceText:
    """Run an installed PRISM on the same files and constants; its log is what we diff."""
    import shutil
    import subprocess

    executable = shutil.which(launcher)
    if executable is None:
        where = "on PATH" if launcher == "prism" else f"at {launcher!r}"
        raise RidegenError(
            f"no PRISM found {where}",
            hint="install PRISM (https://www.prismmodelchecker.org) or give its launcher with "
            "--prism PATH; or diff against a stored log: ridegen diff MODEL PROPS LOG",
        )
    command = [executable, model_file, properties_file]
    for option in constants:
        command += ["-const", option]
    try:
        finished = subprocess.run(
            command, capture_output=True, text=True, timeout=PRISM_TIMEOUT_SECONDS, check=False
        )
    except subprocess.TimeoutExpired:
        raise RidegenError(f"PRISM did not finish within {PRISM_TIMEOUT_SECONDS} s") from None
    except OSError as e:
        raise RidegenError(f"cannot run PRISM ({executable}): {e.strerror}") from None
    if not finished.stdout.strip():
        detail = finished.stderr.strip().splitlines()[-1:] or [f"exit code {finished.returncode}"]
        raise RidegenError(f"PRISM printed no log: {detail[0]}")
    return SourceText(finished.stdout, f"PRISM log ({' '.join(command)})")


def _best_choice(
    mdp: MDP, choices: list[int], values: np.ndarray, rewards: np.ndarray | None, maximize: bool
) -> int:
    """Among choices of one state, the one that is best one step ahead of ``values``."""
    if len(choices) == 1:
        return choices[0]
    ahead = mdp.matrix[choices] @ values
    if rewards is not None:
        ahead = ahead + rewards[choices]
    return choices[int(np.argmax(ahead) if maximize else np.argmin(ahead))]


def _strategy_state(text: str, by_tuple: dict[str, int], n_states: int) -> int | None:
    """The state a strategy entry names: its values `(1,0)`, or in the older form its index
    in PRISM's state list, which ridegen numbers the same way (sorted by value)."""
    if re.fullmatch(r"[0-9]{1,18}", text):
        index = int(text)
        return index if index < n_states else None
    return by_tuple.get(text.replace(" ", ""))


def _action_text(action: str) -> str:
    return f"'{action}'" if action else "the unlabelled action []"


def diff_strategy(
    runs: list[Run], strategy_file: str, wanted: Sequence[str]
) -> tuple[int, list[str], dict]:
    """Compare PRISM's exported strategy with ridegen's policy by value, not by action names.

    PRISM's strategy is applied where it names a choice, ridegen's policy elsewhere; the
    induced Markov chain is solved and its values compared with ridegen's optimum, state by
    state. Different actions are fine where they attain the same value (ties).
    """
    from ridegen.check.average import policy_long_run_values
    from ridegen.check.policy import policy_values
    from ridegen.check.rewards import choice_rewards, policy_reward_values
    from ridegen.check.total import policy_total_values
    from ridegen.diff import read_prism_output

    source = read_source(strategy_file, "PRISM strategy")
    output = read_prism_output(source)
    if output.kind != "strategy":
        raise RidegenError(
            f"expected a strategy written by PRISM's -exportstrat, found a {output.kind} file",
            file=source.name,
        )
    if len(runs) != 1:
        raise RidegenError("--strategy needs one run: give each constant one value")
    candidates = [r for r in runs[0].results if r.solved is not None]
    if len(candidates) != 1:
        raise RidegenError(
            f"--strategy needs exactly one property with a policy, found {len(candidates)}",
            hint="choose the property PRISM exported the strategy for with --property",
        )
    result = candidates[0]
    solved = result.solved
    assert solved is not None and result.prop.model is not None
    prop = result.prop
    if prop.product_of is not None:
        raise RidegenError(
            f"--strategy cannot judge a strategy for the LTL formula of {prop.text}",
            hint="PRISM's strategy for it chooses in the states of PRISM's own product with "
            "its automaton, which are not ridegen's; compare the values without --strategy",
        )
    mdp = prop.model.mdp
    by_tuple = {mdp.state_tuple(s): s for s in range(mdp.n_states)}
    policy = solved.policy.copy()
    differing: list[int] = []
    ambiguous = shared_same = 0
    rewards = None
    if result.reward is not None:
        assert prop.reward is not None
        state_rewards, action_rewards = prop.model.rewards[prop.reward]
        rewards = choice_rewards(mdp, state_rewards, action_rewards)
    listed: dict[int, int] = {}
    for (state_text, action), (line, state_column, action_column) in zip(
        output.strategy, output.strategy_positions, strict=True
    ):
        state = _strategy_state(state_text, by_tuple, mdp.n_states)
        if state is None:
            raise source.error(
                f"PRISM's strategy names the state {state_text}, which the model does not have",
                line=line,
                column=state_column,
                hint="the strategy must come from the same model and constants",
            )
        if state in listed:
            raise source.error(
                f"PRISM's strategy lists the state {state_text} twice (first on line "
                f"{listed[state]})",
                line=line,
                column=state_column,
                hint="PRISM writes one action per state: the file was edited or joined",
            )
        listed[state] = line
        matching = [c for c in mdp.choices_of(state) if mdp.action_of(c) == action]
        if not matching:
            offered = ", ".join(
                _action_text(a) for a in sorted({mdp.action_of(c) for c in mdp.choices_of(state)})
            )
            raise source.error(
                f"PRISM's strategy chooses {_action_text(action)} in state {state_text}, which "
                f"offers {offered}",
                line=line,
                column=action_column,
            )
        if policy[state] >= 0 and mdp.action_of(int(policy[state])) == action:
            # the same action; with several such choices, ridegen's (the best) is taken
            shared_same += len(matching) > 1
            continue
        differing.append(state)
        if len(matching) > 1:
            ambiguous += 1
        policy[state] = _best_choice(mdp, matching, solved.values, rewards, solved.maximize)
    infinite = np.zeros(mdp.n_states, dtype=bool)
    if result.reward is not None:
        # Where the optimum is infinite the strategy must attain infinity too: Rmin's does by
        # any choice, Rmax's only by missing the target with positive probability (or, for
        # total rewards, by reaching a rewarding end of the chain).
        if isinstance(prop.path, Total):
            theirs = policy_total_values(mdp, state_rewards, action_rewards, policy)
        elif isinstance(prop.path, LongRun):
            theirs = policy_long_run_values(mdp, state_rewards, action_rewards, policy)
        else:
            assert prop.right_states is not None
            theirs = policy_reward_values(
                mdp, state_rewards, action_rewards, prop.right_states, policy
            )
        infinite = np.isinf(solved.values)
        with np.errstate(invalid="ignore"):
            deviation = np.where(
                infinite, np.where(np.isinf(theirs), 0.0, np.inf), np.abs(theirs - solved.values)
            )
        tolerance = max(solved.precision.bound or 0.0, 1e-9 * max(1.0, float(
            np.abs(solved.values[~infinite]).max(initial=0.0))))  # fmt: skip
    else:
        assert prop.left_states is not None and prop.right_states is not None
        theirs = policy_values(mdp, prop.left_states, prop.right_states, policy)
        deviation = np.abs(theirs - solved.values)
        tolerance = max(solved.precision.bound or 0.0, 1e-9)
    worst = float(deviation.max(initial=0.0))
    agree = worst <= tolerance
    optimum = result.values
    assert optimum is not None
    if prop.negated:  # G, W, R: the until's values were compared, the property's are shown
        theirs = 1.0 - theirs
    lines = [
        "",
        f"Strategy {strategy_file} for {prop.full_text}: {len(output.strategy)} states listed, "
        f"{len(differing)} choose another action than ridegen",
    ]
    if ambiguous:
        lines.append(
            f"  {ambiguous} of them name an action that several choices share (PRISM's list "
            "cannot tell them apart): the best of those choices is taken"
        )
    if shared_same:
        lines.append(
            f"  {shared_same} listed states name the action of ridegen's choice, which several "
            "choices share there (PRISM's list cannot tell them apart): ridegen's choice, the "
            "best, is taken"
        )
    if infinite.any():
        lines.append(
            f"  {int(infinite.sum())} states where the optimum is infinite: the strategy's "
            "value must be infinite there too"
        )
    for state in differing[:50]:
        ours = int(solved.policy[state])
        lines.append(
            f"  {mdp.state_name(state)}: PRISM {mdp.action_of(int(policy[state]))}, ridegen "
            f"{mdp.action_of(ours) if ours >= 0 else '-'}; value under PRISM's "
            f"{float(theirs[state])!r}, optimum {float(optimum[state])!r}"
        )
    verdict = "agree" if agree else "DIFFER"
    lines.append(
        f"Values of PRISM's strategy and ridegen's optimum {verdict} in every state "
        f"(largest difference {worst:.2e}, tolerance {tolerance:.1e})"
        if agree
        else f"Values of PRISM's strategy and ridegen's optimum DIFFER (largest difference "
        f"{worst:.2e} at {mdp.state_name(int(np.argmax(deviation)))}, tolerance {tolerance:.1e})"
    )
    data = {
        "file": strategy_file,
        "property": prop.full_text,
        "states_listed": len(output.strategy),
        "differing_actions": [
            {
                "state": mdp.state_name(s),
                "prism": mdp.action_of(int(policy[s])),
                "ridegen": mdp.action_of(int(solved.policy[s])) if solved.policy[s] >= 0 else None,
                "value_prism_strategy": json_number(theirs[s]),
                "optimum": json_number(optimum[s]),
            }
            for s in differing
        ],
        "same_action_shared": shared_same,
        "largest_difference": json_number(worst),
        "tolerance": tolerance,
        "agree": agree,
    }
    return (0 if agree else 1), lines, data
