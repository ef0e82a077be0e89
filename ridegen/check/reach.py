"""The entry point for reachability: P{max,min}=? [ phi U psi ] (step bounds: :mod:`bounded`).

:func:`until` follows the paper's Sec. III-C as PRISM and Storm do: the precomputation splits
the states into Qyes, Qno and Q? (Pmax: Qno = Prob0A, Qyes = Prob1E; Pmin: Qno = Prob0E,
Qyes = Prob1A), one numerical method solves Q?, the policy is completed on the decided states,
and -- for small models with exact probabilities -- the values are made exact and certified.

Methods (``method=``):

- ``lp``: the paper's linear program (HiGHS), polished by policy iteration (see ``lp``);
- ``pi``: policy iteration with sparse linear solves;
- ``ii``: interval iteration, sound bounds (maximal end components collapsed for Pmax);
- ``vi``: value iteration with an estimated (not guaranteed) error;
- ``auto``: ``lp`` up to :data:`AUTO_LP_STATES` maybe states, ``pi`` beyond. Measured on
  road grids and random models: HiGHS needs about 0.1 s for 1,300 maybe states, 1.6 s for
  4,700 and 14 minutes for 75,000 (it grows much faster than linearly), while policy
  iteration takes 0.01 s, 0.04 s and 1.1 s on the same models; so the LP, the paper's
  method, is kept where it costs nothing. Policy iteration beats value and interval iteration
  on the slowly mixing models (long roads, walks close to 1/2), where the sweeps needed grow
  with the square of their length, and is close to them elsewhere.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ridegen.check import exact as exact_solver
from ridegen.check.graph import check_sets, prob0a, prob0e, prob1a, prob1e
from ridegen.check.iterate import (
    Precision,
    Solution,
    initial_policy,
    interval_iteration,
    policy_iteration,
    quotient_policy_iteration,
    value_iteration,
)
from ridegen.check.lp import linear_program
from ridegen.check.policy import (
    MaybeSystem,
    SingularChain,
    maybe_system,
    qualitative_policy,
    verify_policy,
)
from ridegen.errors import RidegenError
from ridegen.mdp import MDP

__all__ = [
    "METHODS",
    "ReachabilityResult",
    "until",
    "verify_policy",
]

METHODS = ("auto", "lp", "pi", "ii", "vi")

AUTO_LP_STATES = 1_000
"""``auto`` uses the LP up to this many maybe states and policy iteration beyond."""

LP_FALLBACK_STATES = 10_000
"""The LP replaces a singular chain's floating solve up to this many maybe states: HiGHS took
0.6 s for 3,200 maybe states, 8 s for 9,600 and 36 s for 19,400 on the road grids."""

FALLBACK_ITERATIONS = 1_000_000
"""Sweeps of interval iteration where a chain cannot be solved in doubles (its bounds are
sound however far apart they stay: the report says so)."""


@dataclass
class ReachabilityResult:
    """The answer to P{max,min}=? [ phi U psi ] in every state, and how it was obtained.

    ``values`` are floats over all states (Qyes 1, Qno 0); ``exact_values`` Fractions when they
    were computed and verified optimal exactly. ``policy`` is a global choice index per state,
    -1 only where the path formula is decided (psi states, states outside phi); Pmax-Qno and
    Pmin-Qyes states, where every choice gives the same 0 / 1, take their first choice. The
    policy is stationary, deterministic and attains ``values`` from every state. ``method`` is
    what ran: ``lp``, ``pi``, ``ii``, ``vi``, or ``graph`` when the precomputation left no maybe
    state.
    """

    values: np.ndarray
    exact_values: list[Fraction] | None
    policy: np.ndarray
    yes: np.ndarray
    no: np.ndarray
    maybe: np.ndarray
    maximize: bool
    method: str
    precision: Precision
    stats: dict = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.precision.kind != "none"


def until(
    mdp: MDP,
    phi: np.ndarray,
    psi: np.ndarray,
    maximize: bool,
    method: str = "auto",
    epsilon: float = 1e-10,
    exact: bool | None = None,
) -> ReachabilityResult:
    """P{max,min}=? [ phi U psi ] in every state, with an optimal policy.

    ``epsilon`` is the absolute target of the iterative methods (``ii``: the final interval
    width; ``vi``: its estimated error). ``exact``: None computes exact Fractions when the model
    has exact probabilities, Q? has at most ``exact.AUTO_EXACT_STATES`` states and the numbers
    stay within ``exact.AUTO_EXACT_BUDGET`` bits of work (else ``stats["exact_skipped"]`` says
    why not); True insists, however long it takes (an error if the model has no exact
    probabilities); False keeps to floats.
    """
    phi, psi = check_sets(mdp, phi, psi)
    if method not in METHODS:
        raise RidegenError(f"unknown method {method!r}", hint="use one of " + ", ".join(METHODS))
    if not (isinstance(epsilon, float | int) and 0.0 < float(epsilon) < 1.0):
        raise RidegenError(f"epsilon must be a number between 0 and 1, got {epsilon!r}")
    if exact:
        exact_solver.require_exact_probabilities(mdp)
    stats: dict = {
        "states": mdp.n_states,
        "choices": mdp.n_choices,
        "transitions": mdp.n_transitions,
    }
    clock = time.perf_counter()
    if maximize:
        no = prob0a(mdp, phi, psi)
        stats["prob0_seconds"] = time.perf_counter() - clock
        clock = time.perf_counter()
        yes = prob1e(mdp, phi, psi, stats)
    else:
        no = prob0e(mdp, phi, psi, stats)
        stats["prob0_seconds"] = time.perf_counter() - clock
        clock = time.perf_counter()
        yes = prob1a(mdp, phi, psi, no)
    stats["prob1_seconds"] = time.perf_counter() - clock
    maybe = ~yes & ~no
    stats.update(yes=int(yes.sum()), no=int(no.sum()), maybe=int(maybe.sum()))

    clock = time.perf_counter()
    system = maybe_system(mdp, yes, maybe)
    stats["maybe_choices"] = system.n_rows
    values = yes.astype(np.float64)
    policy = qualitative_policy(mdp, phi, psi, yes, no, maximize)
    stats["system_seconds"] = time.perf_counter() - clock

    singular: SingularChain | None = None
    if system.n_states == 0:
        chosen = "graph"
        precision = Precision("exact", 0.0, "exact: decided by the graph precomputation alone")
        rows = np.zeros(0, dtype=np.int64)
    else:
        chosen = _choose(method, system, stats)
        clock = time.perf_counter()
        try:
            solution = _solve(chosen, system, maximize, epsilon)
        except SingularChain as e:
            # exact policy iteration from a proper starting policy (within the default's
            # budget unless --exact) where the model is exact, else the fallbacks of
            # _after_singular
            singular = e
            stats["singular_in_doubles"] = chosen
            stats["singular_reason"] = e.reason
            if exact_solver.may_take_over(mdp, exact):
                chosen = "exact"
                rows = initial_policy(system, maximize)
                unsolved = Precision("none", None, "no floating values: the chain is singular")
                solution = Solution(np.zeros(system.n_states), rows, "exact", False, unsolved)
            else:
                chosen, solution = _after_singular(
                    e.for_model(mdp), system, maximize, epsilon, stats
                )
        stats["solve_seconds"] = time.perf_counter() - clock
        stats.update(solution.stats)
        precision = solution.precision
        values[system.states] = solution.values
        rows = solution.rows

    exact_values: list[Fraction] | None = None
    certified = _certify(mdp, yes, system, rows, maximize, exact, chosen, stats)
    if chosen == "exact" and certified is None:  # beyond the default's budget
        assert singular is not None
        chosen, solution = _after_singular(singular, system, maximize, epsilon, stats)
        stats.update(solution.stats)
        precision = solution.precision
        values[system.states] = solution.values
        rows = solution.rows
        if chosen == "lp":
            certified = _certify(mdp, yes, system, rows, maximize, exact, chosen, stats)
    elif chosen == "exact":
        stats["singular_solved_by"] = "exact"
    if certified is not None:
        stats["exact_improvements"] = certified.improvements
        rows = certified.rows
        outside = [Fraction(int(v)) for v in yes.tolist()]
        exact_values = exact_solver.all_values(certified, system, outside)
        values = np.array([float(v) for v in exact_values])
        precision = exact_solver.precision(certified)
    if system.n_states:
        policy[system.states] = system.choices[rows]
    return ReachabilityResult(
        values=values,
        exact_values=exact_values,
        policy=policy,
        yes=yes,
        no=no,
        maybe=maybe,
        maximize=maximize,
        method=chosen,
        precision=precision,
        stats=stats,
    )


def _certify(
    mdp: MDP,
    yes: np.ndarray,
    system: MaybeSystem,
    rows: np.ndarray,
    maximize: bool,
    exact: bool | None,
    chosen: str,
    stats: dict,
) -> exact_solver.ExactSolution | None:
    """Exact values from ``rows`` on, where asked for or worth trying (see :func:`until`)."""
    trying = exact is None and exact_solver.worth_trying(mdp, system)
    if not (exact or chosen == "exact" or trying):
        if exact is None and mdp.exact is not None:
            stats["exact_skipped"] = exact_solver.skipped_by_size(system)
        return None
    stats.pop("exact_skipped", None)
    clock = time.perf_counter()
    budget = None if exact else exact_solver.AUTO_EXACT_BUDGET
    try:
        return exact_solver.solve_exact(mdp, yes, system, rows, maximize, budget)
    except exact_solver.ExactTooCostly as e:
        stats["exact_skipped"] = f"{e} (--exact computes them anyway)"
        return None
    finally:
        stats["exact_seconds"] = stats.get("exact_seconds", 0.0) + time.perf_counter() - clock


def _after_singular(
    singular: SingularChain, system: MaybeSystem, maximize: bool, epsilon: float, stats: dict
) -> tuple[str, Solution]:
    """The floating way on after a chain singular in doubles, without exact values.

    The LP proposes its own policy, whose chain is often well-conditioned where policy
    iteration's was not (for Pmin, a round's policy that waits 10^18 steps for a rare run of
    events), and costs seconds up to :data:`LP_FALLBACK_STATES`. Else interval iteration,
    whose bounds need no solve, where no probability rounded away; where one did, no floating
    method can bound the model's values.
    """
    if stats["singular_in_doubles"] != "lp" and system.n_states <= LP_FALLBACK_STATES:
        try:
            solution = linear_program(system, maximize)
        except SingularChain:
            pass
        else:
            stats["singular_solved_by"] = "lp"
            return "lp", solution
    if singular.rounded_away:
        raise singular.after_exact(stats)
    stats["singular_solved_by"] = "ii"
    return "ii", interval_iteration(system, maximize, epsilon, FALLBACK_ITERATIONS)


def _choose(method: str, system: MaybeSystem, stats: dict) -> str:
    if method != "auto":
        return method
    if system.n_states <= AUTO_LP_STATES:
        stats["auto_reason"] = f"lp: {system.n_states} maybe states <= {AUTO_LP_STATES}"
        return "lp"
    stats["auto_reason"] = f"pi: {system.n_states} maybe states > {AUTO_LP_STATES}"
    return "pi"


def _solve(method: str, system: MaybeSystem, maximize: bool, epsilon: float) -> Solution:
    if method == "lp":
        return linear_program(system, maximize)
    if method == "pi":
        return quotient_policy_iteration(system) if maximize else policy_iteration(system, False)
    if method == "ii":
        return interval_iteration(system, maximize, epsilon)
    return value_iteration(system, maximize, epsilon)
