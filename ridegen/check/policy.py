"""Policies: the equations over Q?, choosing one choice per state, and checking the choice.

After the precomputation only the states of Q? ("maybe") need numbers. :class:`MaybeSystem`
holds their equations: one row per choice of a maybe state, ``x_s >= sum_j p_j x_j + p_yes``
(the paper's LP constraints), with the probabilities into Qyes folded into ``to_yes``.

A stationary deterministic policy is one row per maybe state. Choosing it well matters for
Pmax: in an end component every choice that stays inside satisfies its equation with equality,
so "any tight choice" can loop forever (Fig. 3: a4 at q1). :func:`max_policy` therefore picks,
among the optimal choices, one that moves strictly closer to Qyes along a breadth-first search.

:func:`verify_policy` is the independent check: it builds the Markov chain the policy induces,
does its own graph precomputation on that chain, solves it, and compares.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from scipy.sparse.csgraph import (
    breadth_first_order,
    connected_components,
    dijkstra,
    reverse_cuthill_mckee,
)

from ridegen.arrays import (
    GroupReduction,
    concatenated_ranges,
    first_in_groups,
    group_starts,
    unique,
    unique_counts,
)
from ridegen.check.graph import check_sets, kept_indptr, prob0a, prob1a
from ridegen.errors import RidegenError
from ridegen.mdp import BEYOND_INT64, MDP, UNBOUNDED_EXACT

DIRECT_SOLVE_STATES = 2000
"""Chains up to this size are solved by sparse LU outright (well under 0.1 s at any structure)."""

KRYLOV_ITERATIONS = 300
"""BiCGSTAB iterations tried on larger chains before falling back to sparse LU."""

SOLVE_TOLERANCE = 1e-14
"""Target for the max-norm residual of a chain solve, relative to the right-hand side."""

THIN_ENVELOPE = 0.5
"""A chain of k states is thin when its RCM envelope is at most this * sqrt(k) * its entries."""

KRYLOV_ACCEPT = 10.0
"""A Krylov solution is kept when its residual is within this factor of the target."""

LU_OPTIONS = {"relax": 1, "panel_size": 4}
"""SuperLU's supernodes: relaxed ones of one column and panels of four. The default's larger
relaxed supernodes store explicit zeros, which on the chains here (2 to 3 entries a row)
outweigh its dense kernels: on the road maps 17-23% less fill, factorisations 20% and solves
35-45% faster (10^6 states: 1.7 s against 2.0 s, 0.10 s against 0.15 s), and no slower on
random chains whose fill is dense."""

REUSE_FILL = 1.5
"""A factorisation in an earlier chain's order is kept while its fill stays within this factor."""

REUSE_ADDED = 0.01
"""An earlier chain's order is tried only where the new chain adds at most this fraction of new
entries to the old one's pattern. Within the old pattern the fill cannot grow (no pivoting);
beyond it, it can explode (consensus: 30 % new entries, 4 s and 1.5 GB to find 50x the fill,
where a fresh order takes 0.05 s)."""

STEPS_TOLERANCE = 1e-6
"""Target residual for the expected-steps solve behind an error bound (any value < 1 is valid)."""

ROUNDING = 2.0**-53
"""The unit roundoff of doubles."""

EXTENDED = np.longdouble
"""The type in which final residuals are computed: x87's extended precision on x86-64 Linux,
just a double elsewhere (arm64, Windows), where the bounds stay sound, only looser."""

EXTENDED_ROUNDING = float(np.finfo(EXTENDED).epsneg)
"""The unit roundoff of :data:`EXTENDED`: 2^-64, or 2^-53 where it is a double."""

EXTENDED_STEPS = 3
"""Refinement steps with residuals in extended precision behind a final error bound."""


class SingularChain(RidegenError):
    """A chain that leaves Q? in the model's numbers but not in doubles (see
    :meth:`ChainSolver._factor`), or whose error cannot be bounded in them."""

    HINT = (
        "where every probability is rational (and every reward a decimal of at most six "
        "places), the exact mode solves it by exact policy iteration (--exact; the default "
        "tries it within a budget); otherwise Storm's exact engine (storm --exact) may"
    )

    def __init__(self, message: str, reason: str, rounded_away: bool) -> None:
        super().__init__(message, hint=self.HINT)
        self.reason = reason  # in a few words, for the report's note
        # the doubles lost a probability, so no floating method can bound the model's values
        self.rounded_away = rounded_away

    def for_model(self, mdp: MDP) -> SingularChain:
        """The error for ``mdp``: where its exact probabilities are beyond the builder's
        integers, the exact mode cannot take it, whatever the generic hint says."""
        if mdp.floating != BEYOND_INT64:
            return self
        error = SingularChain(self.message, self.reason, self.rounded_away)
        error.hint = (
            f"the exact mode cannot take this model: its probabilities are floating-point "
            f"({BEYOND_INT64}); try {UNBOUNDED_EXACT}"
        )
        return error

    def after_exact(self, stats: dict) -> RidegenError:
        """The error once the default's exact attempt gave up too (its reason in ``stats``)."""
        why = stats.get("exact_skipped")
        hint = f"the default's exact attempt stopped: {why}" if why else self.hint
        return RidegenError(self.message, hint=hint)


def ill_conditioned() -> SingularChain:
    """A chain that leaves Q? in doubles too, but after more expected steps than they resolve."""
    return SingularChain(
        "the values cannot be computed in floating point: the chain of the chosen policy is too "
        "ill-conditioned for doubles (its expected steps, beyond about 10^16, cannot be "
        "bounded, so neither can the values' error)",
        "its expected steps are beyond what doubles can bound",
        rounded_away=False,
    )


def leaves_in_doubles(chain: sp.csr_array) -> bool:
    """Whether every state of a chain that doubles made singular reaches a row that leaves Q?
    by more than its sum's rounding. Then no probability was lost: leaving takes more steps
    than doubles resolve (the rounding of the rows on the way outweighs the chance of getting
    out). Else some state's way out, which the model has, rounded away."""
    width = np.diff(chain.indptr) + 2
    leaking = chain.sum(axis=1) < 1.0 - width * ROUNDING
    return bool(chain_backward(chain, np.ones(chain.shape[0], dtype=bool), leaking).all())


@dataclass(frozen=True)
class DataError:
    """How far a chain's numbers may lie from the model's exact ones, relative to each number:
    ``matrix`` for the probabilities, ``constant`` for the right-hand side (probabilities into
    Qyes summed per row, or rewards). Zero where the doubles are provably the exact numbers."""

    matrix: float
    constant: float


EXACT_DATA = DataError(0.0, 0.0)


def assumed_data_error(matrix: sp.csr_array) -> DataError:
    """Numbers of unknown origin: doubles near the model's numbers, the constants summed from
    at most as many terms as the widest row of ``matrix``."""
    width = int(np.diff(matrix.indptr).max(initial=0)) + 3
    return DataError(width * ROUNDING, width * ROUNDING)


def model_data_error(mdp: MDP, choices: np.ndarray) -> DataError:
    """The :class:`DataError` of the rows ``choices`` of ``mdp`` and their sums into Qyes.

    Exact probabilities that are dyadic fractions (denominators powers of two, at most 2^53,
    consensus' 1/2, 1/4) are doubles exactly, and so is every partial sum of them within one
    distribution: a multiple of 2^-53 no larger than 1. Any other double is within u of its
    exact number (probabilities) and a sum of w of them within (w + 1) u; the slack of 3 u
    allows for probabilities that the model computes in doubles.
    """
    if mdp.dyadic_probabilities:
        return EXACT_DATA
    widths = np.diff(mdp.transition_start)[choices]
    width = int(widths.max(initial=0))
    return DataError(3 * ROUNDING, (width + 3) * ROUNDING)


# ----------------------------------------------------------------------------------------------
# The equations over Q?


@dataclass(frozen=True)
class MaybeSystem:
    """The equations of the maybe states: row r is choice ``choices[r]`` of ``row_state[r]``.

    Local state i is the global state ``states[i]``; its rows are ``row_start[i]:row_start[i+1]``.
    ``matrix`` (rows x maybe states) holds the probabilities into Q?, ``to_yes`` those into Qyes
    summed per row; the rest of a row's mass goes to Qno. ``closed`` marks the rows all of whose
    successors lie in Q? (decided structurally, not by summing floats). ``data_error`` says how
    far these numbers may be from the model's exact ones (None: unknown, and assumed as
    :func:`assumed_data_error` says).
    """

    states: np.ndarray
    row_start: np.ndarray
    choices: np.ndarray
    row_state: np.ndarray
    matrix: sp.csr_array
    to_yes: np.ndarray
    closed: np.ndarray
    data_error: DataError | None = None

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_rows(self) -> int:
        return len(self.choices)

    def q(self, x: np.ndarray) -> np.ndarray:
        """One Bellman step per row: ``sum_j p_j x_j + p_yes``."""
        return self.matrix @ x + self.to_yes

    @cached_property
    def rows_of_states(self) -> GroupReduction:
        """Reductions over each state's rows."""
        return GroupReduction(self.row_start)

    def best(self, q: np.ndarray, maximize: bool) -> np.ndarray:
        """The best row value of each state (per column, for a row x column ``q``)."""
        return self.rows_of_states.reduce(np.maximum if maximize else np.minimum, q)

    def chain(self, rows: np.ndarray) -> tuple[sp.csr_array, np.ndarray]:
        """The policy's chain over Q?: its matrix (maybe x maybe) and probabilities into Qyes."""
        return self.matrix[rows], self.to_yes[rows]

    def first_row(self, mask: np.ndarray) -> np.ndarray:
        """Per state, the first row with ``mask`` set, or -1."""
        return first_in_groups(mask, self.row_start)


def maybe_system(mdp: MDP, yes: np.ndarray, maybe: np.ndarray) -> MaybeSystem:
    """The equations of the states in ``maybe``, with ``yes`` folded into the constants."""
    states = np.flatnonzero(maybe)
    counts = np.diff(mdp.choice_start)[states]
    row_start = group_starts(counts)
    choices = np.flatnonzero(maybe[mdp.choice_state])
    row_state = np.repeat(np.arange(len(states), dtype=np.int64), counts)
    local = np.full(mdp.n_states, -1, dtype=np.int64)
    local[states] = np.arange(len(states))
    rows = mdp.matrix[choices] if len(choices) else sp.csr_array((0, mdp.n_states))
    target = rows.indices
    entry_row = np.repeat(np.arange(len(choices)), np.diff(rows.indptr))
    to_yes = np.bincount(entry_row, weights=rows.data * yes[target], minlength=len(choices)).astype(
        np.float64
    )
    keep = maybe[target]
    indptr = kept_indptr(rows.indptr, keep)
    matrix = sp.csr_array(
        (rows.data[keep], local[target[keep]], indptr), shape=(len(choices), len(states))
    )
    closed = np.diff(indptr) == np.diff(rows.indptr)
    data_error = model_data_error(mdp, choices)
    return MaybeSystem(states, row_start, choices, row_state, matrix, to_yes, closed, data_error)


# ----------------------------------------------------------------------------------------------
# Choosing rows


def attractor(
    system: MaybeSystem, allowed: np.ndarray, seeded: np.ndarray | None = None
) -> np.ndarray:
    """Per state, an allowed row with a successor strictly closer to Qyes, or -1 if none.

    Distance is the breadth-first distance to Qyes over allowed rows, counted backwards from a
    virtual goal node (index n) joined to the rows that reach Qyes directly and to the
    ``seeded`` states (already decided; they act as targets and get -1 here). Following the
    chosen rows, every state keeps a positive probability of getting one step closer, so the
    policy reaches Qyes (or a seeded state) with probability 1 from wherever it is defined.
    """
    n = system.n_states
    seeded = np.zeros(n, dtype=bool) if seeded is None else seeded
    allowed = allowed & ~seeded[system.row_state]
    matrix = system.matrix
    entry_row = np.repeat(np.arange(system.n_rows), np.diff(matrix.indptr))
    entry_allowed = allowed[entry_row]
    direct = allowed & (system.to_yes > 0)
    sources = np.concatenate(
        [matrix.indices[entry_allowed], np.full(int(direct.sum()) + int(seeded.sum()), n)]
    )
    targets = np.concatenate(
        [
            system.row_state[entry_row[entry_allowed]],
            system.row_state[direct],
            np.flatnonzero(seeded),
        ]
    )
    graph = sp.csr_array((np.ones(len(sources)), (sources, targets)), shape=(n + 1, n + 1))
    _, predecessor = breadth_first_order(graph, n, directed=True, return_predecessors=True)
    predecessor = predecessor[:n]
    reached = (predecessor >= 0) & ~seeded
    row_predecessor = predecessor[system.row_state]
    progress = direct & (row_predecessor == n)
    closer = entry_allowed & (matrix.indices == row_predecessor[entry_row])
    progress |= np.bincount(entry_row[closer], minlength=system.n_rows) > 0
    rows = system.first_row(progress & reached[system.row_state])
    rows[~reached] = -1
    return rows


def most_probable_policy(system: MaybeSystem, allowed: np.ndarray | None = None) -> np.ndarray:
    """Per state, the first choice of a most probable path to Qyes (a proper Pmax policy).

    Dijkstra from a virtual goal over the reversed graph with weights -log p, where each state
    takes the choice carrying the best probability to its predecessor in the shortest-path
    tree. The tree has no cycles, so following the choices reaches Qyes with probability 1;
    and unlike the breadth-first attractor it avoids paths that only succeed by luck, which
    makes it a far better start for policy iteration on road networks. With ``allowed`` (a
    mask over the rows) only those rows count, and states they cannot lead to Qyes get -1.
    """
    k = system.n_states
    matrix = system.matrix
    entry_row = np.repeat(np.arange(system.n_rows), np.diff(matrix.indptr))
    entries = np.ones(len(entry_row), dtype=bool) if allowed is None else allowed[entry_row]
    direct = system.to_yes > 0
    if allowed is not None:
        direct &= allowed
    direct_rows = np.flatnonzero(direct)
    # Grouped by successor without summing repeated edges (-log p must not add up).
    kept = sp.csr_array(
        (matrix.data[entries], matrix.indices[entries], kept_indptr(matrix.indptr, entries)),
        shape=matrix.shape,
    )
    columns = kept.tocsc()
    graph = sp.csr_array(
        (
            np.maximum(-np.log(np.concatenate([columns.data, system.to_yes[direct_rows]])), 0.0),
            np.concatenate([system.row_state[columns.indices], system.row_state[direct_rows]]),
            np.append(columns.indptr, columns.indptr[-1] + len(direct_rows)),
        ),
        shape=(k + 1, k + 1),
    )
    _, predecessor = dijkstra(graph, indices=k, return_predecessors=True)
    predecessor = predecessor[:k].astype(np.int64)
    if allowed is None and np.any(predecessor < 0):
        raise AssertionError("a maybe state cannot reach Qyes: the precomputation is wrong")
    score = np.where(direct & (predecessor[system.row_state] == k), system.to_yes, 0.0)
    towards = entries & (matrix.indices == predecessor[system.row_state[entry_row]])
    np.maximum.at(score, entry_row[towards], matrix.data[towards])
    best = system.best(score, True)
    rows = system.first_row((score > 0) & (score == best[system.row_state]))
    rows[predecessor < 0] = -1
    return rows


def max_policy(system: MaybeSystem, x: np.ndarray, tolerance: float) -> tuple[np.ndarray, bool]:
    """A policy for Pmax from values ``x``: optimal rows that make progress towards Qyes.

    Rows within ``tolerance`` of their state's best are "optimal". With exact optimal values
    the optimal rows alone reach every maybe state (a state whose value is positive can reach
    Qyes by optimal choices); with approximate values some states may be missed, and those get
    any row that makes progress. Among tied optimal rows, those of a most probable path are
    taken (a move that succeeds with 0.8 rather than a slip of 0.1 that also progresses): the
    chain is then far better conditioned and its solve's error bound tighter. Returns the rows
    and whether that fallback was needed (then the policy is proper but possibly not optimal,
    and policy iteration must improve it).
    """
    q = system.q(x)
    optimal = q >= system.best(q, True)[system.row_state] - tolerance
    rows = most_probable_policy(system, optimal)
    missed = rows < 0
    if missed.any():
        fallback = attractor(system, np.ones(system.n_rows, dtype=bool), ~missed)
        rows[missed] = fallback[missed]
    if np.any(rows < 0):
        raise AssertionError("a maybe state cannot reach Qyes: the precomputation is wrong")
    return rows, bool(missed.any())


def min_policy(
    system: MaybeSystem, x: np.ndarray, tolerance: float, towards_exit: bool = False
) -> np.ndarray:
    """A policy for Pmin from ``x``: per state a row within ``tolerance`` of the best.

    For Pmin no end component lies inside Q? (a scheduler could stay in it forever, so its
    states would have Pmin = 0 and belong to Prob0E), hence every policy leaves Q? with
    probability 1, its equations have a unique solution, and rows attaining the minimum of the
    optimal values attain the optimal values: no progress condition is needed for optimality,
    and the first tied row is taken. But at values near the optimum (the LP's) a tied row may
    leave only after a rare run of events (ten steps of 0.1 in a row, each failure back to the
    start: 10^10 expected steps), and a chain of such rows is one that doubles cannot solve.
    With ``towards_exit``, among tied rows those of a most probable way out of Q? (to Qyes or
    to Qno) are taken, as :func:`max_policy` does towards Qyes.
    """
    q = system.q(x)
    optimal = q <= system.best(q, False)[system.row_state] + tolerance
    first = system.first_row(optimal)
    if not towards_exit:
        return first
    leaving = np.maximum(1.0 - system.matrix.sum(axis=1), ROUNDING)
    rows = most_probable_policy(
        replace(system, to_yes=np.where(system.closed, 0.0, leaving)), optimal
    )
    missed = rows < 0
    rows[missed] = first[missed]
    return rows


def qualitative_policy(
    mdp: MDP, phi: np.ndarray, psi: np.ndarray, yes: np.ndarray, no: np.ndarray, maximize: bool
) -> np.ndarray:
    """Choices for the states the precomputation decided (global choice index, else -1).

    Pmax: a Qyes state that is not yet psi needs a choice that stays in Qyes and moves closer
    to psi (the same progress rule as in Q?); Qno states take their first choice (every choice
    gives 0). Pmin: a Qno state in phi needs a choice whose successors all stay in Qno (one
    exists by the definition of Prob0E); Qyes states take their first choice (every choice
    gives 1). Only psi states and states outside phi, where the path formula is already
    decided, are left at -1. The first choice is what PRISM applies where its strategy leaves
    the choice open, so an exported strategy means the same in both tools.
    """
    policy = np.full(mdp.n_states, -1, dtype=np.int64)
    starts = mdp.transition_start[:-1]
    indifferent = (no if maximize else yes) & phi & ~psi
    policy[indifferent] = mdp.choice_start[:-1][indifferent]
    if maximize:
        open_yes = yes & ~psi
        if open_yes.any():
            staying = np.logical_and.reduceat(yes[mdp.transition_target], starts)
            system = maybe_system(mdp, psi, open_yes)
            rows = attractor(system, staying[system.choices])
            if np.any(rows < 0):
                raise AssertionError("a Prob1E state cannot reach psi inside Prob1E")
            policy[system.states] = system.choices[rows]
    else:
        open_no = no & phi & ~psi
        if open_no.any():
            staying = np.logical_and.reduceat(no[mdp.transition_target], starts)
            first = first_in_groups(staying, mdp.choice_start)
            if np.any(first[open_no] < 0):
                raise AssertionError("a Prob0E state has no choice staying in Prob0E")
            policy[open_no] = first[open_no]
    return policy


def missing_policy(mdp: MDP, psi: np.ndarray, zero: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """Choices under which F psi is missed with positive probability from every ``missing``
    state (global choice index there, else -1): where Rmax [ F psi ] is infinite.

    ``missing`` is the complement of Prob1A for F psi and ``zero`` its Prob0E (Pmin = 0). In
    ``zero`` the Pmin choices of :func:`qualitative_policy` stay in ``zero``, so psi is never
    reached; the other missing states can reach ``zero`` avoiding psi (that is why they are not
    in Prob1A), and the attractor towards ``zero`` gets there with positive probability.
    """
    everywhere = np.ones(mdp.n_states, dtype=bool)
    policy = qualitative_policy(mdp, everywhere, psi, ~missing, zero, maximize=False)
    policy[~missing] = -1
    towards = missing & ~zero
    if towards.any():
        system = maybe_system(mdp, zero, towards)
        rows = attractor(system, np.ones(system.n_rows, dtype=bool))
        if np.any(rows < 0):
            raise AssertionError("a state outside Prob1A cannot reach Prob0E avoiding psi")
        policy[system.states] = system.choices[rows]
    return policy


# ----------------------------------------------------------------------------------------------
# Solving a chain


@dataclass(frozen=True)
class ChainSolution:
    """The values of a transient chain ``x = P x + b`` and how well they are known.

    ``residual`` is ``max |b - (I - P) x|`` in doubles; ``error_bound`` (when computed) bounds
    ``max |x - true|`` by ``(residual + rounding) * max t``, with the residual of a refinement
    in extended precision, where t, the expected number of steps before leaving, solves
    ``(I - P) t = 1`` (itself corrected for its own residual), and ``rounding`` is what the
    arithmetic and the doubles' distance from the model's numbers may hide (see
    :meth:`ChainSolver.rounding`).
    """

    values: np.ndarray
    residual: float
    solver: str
    error_bound: float | None = None


def thin(matrix: sp.csc_array) -> bool:
    """Whether sparse LU is sure to stay cheap: an envelope no wider than a planar mesh's.

    The envelope (profile) of the symmetrised pattern in reverse Cuthill-McKee order bounds the
    fill of an LU factorisation in that order, and costs one linear pass to compute; SuperLU's
    own ordering does better still. Measured as a multiple of the entries, it stays near 1 on
    walks, grows like sqrt(k)/5 on road grids (54 at 79,000 states) and like k/25 on random
    graphs (195 at 5,000 states), where LU fills in catastrophically. The cut is at sqrt(k)/2.
    """
    pattern = sp.csr_array(abs(matrix) + abs(matrix).T)
    k = pattern.shape[0]
    order = reverse_cuthill_mckee(pattern, symmetric_mode=True)
    position = np.empty_like(order)
    position[order] = np.arange(k)
    coo = pattern.tocoo()
    first = np.arange(k)
    np.minimum.at(first, position[coo.row], position[coo.col])
    envelope = int((np.arange(k) - first).sum())
    return envelope <= THIN_ENVELOPE * pattern.nnz * np.sqrt(k)


@dataclass(frozen=True)
class Factoring:
    """What a :class:`ChainSolver` passes on to the solver of policy iteration's next chain."""

    uses_lu: bool
    ordering: np.ndarray | None
    fill: int
    chain: sp.csr_array | None = None


def added_entries(new: sp.csr_array, old: sp.csr_array, rows: np.ndarray) -> int:
    """How many entries of ``new`` in ``rows`` are not in ``old``'s pattern (same shape)."""
    a, b = new[rows], old[rows]
    width = new.shape[1]
    keys_a = np.repeat(np.arange(a.shape[0]), np.diff(a.indptr)) * width + a.indices
    keys_b = np.sort(np.repeat(np.arange(b.shape[0]), np.diff(b.indptr)) * width + b.indices)
    if not len(keys_b):
        return len(keys_a)
    at = np.minimum(np.searchsorted(keys_b, keys_a), len(keys_b) - 1)
    return int(np.count_nonzero(keys_b[at] != keys_a))


class ChainSolver:
    """Solves ``(I - P) y = r`` for one transient chain P, for several right-hand sides.

    Sparse LU for small chains and for thin ones (see :func:`thin`: roads, grids, walks, where LU
    stays sparse). Others try BiCGSTAB (Jacobi-preconditioned) first and fall back to LU:
    chains that mix fast (random, expander-like graphs, where LU fills in catastrophically)
    converge in a few dozen iterations, and chains that mix slowly are in practice long and
    thin. ``prefer_lu`` skips the Krylov attempt. ``previous`` is the :attr:`factoring` of
    policy iteration's previous chain: LU if that one needed LU, and in its fill-reducing order
    (only the order is kept, so the previous LU can be freed before this one is made).
    """

    def __init__(
        self,
        matrix: sp.csr_array,
        prefer_lu: bool = False,
        previous: Factoring | None = None,
        changed: np.ndarray | None = None,
        data_error: DataError | None = None,
    ) -> None:
        k = matrix.shape[0]
        self.k = k
        self.chain = matrix
        self.data_error = data_error if data_error is not None else assumed_data_error(matrix)
        self.system = (sp.eye_array(k, format="csr") - matrix).tocsc()
        self.lu: sla.SuperLU | None = None
        self.ordering: np.ndarray | None = None
        self.fill = 0
        self.reused_order = False
        self.refined: np.ndarray | None = None
        """The values of :meth:`certify` in :data:`EXTENDED`, before their rounding to doubles."""
        self.name = "lu"
        prefer_lu = prefer_lu or (previous is not None and previous.uses_lu)
        if self._may_reuse(previous, changed):
            assert previous is not None and previous.ordering is not None
            self._factor_in(previous.ordering, previous.fill)
        elif k <= DIRECT_SOLVE_STATES or prefer_lu or thin(self.system):
            self._factor()
        else:
            diagonal = self.system.diagonal()
            self.preconditioner = sla.LinearOperator(
                (k, k), matvec=lambda v: v / diagonal, dtype=np.float64
            )
            self.name = "bicgstab"

    def _may_reuse(self, previous: Factoring | None, changed: np.ndarray | None) -> bool:
        """Whether the previous chain's order is worth trying (see :data:`REUSE_ADDED`)."""
        if previous is None or previous.ordering is None or len(previous.ordering) != self.k:
            return False
        if previous.chain is None or previous.chain.shape != self.chain.shape:
            return False
        rows = np.arange(self.k) if changed is None else np.flatnonzero(changed)
        added = added_entries(self.chain, previous.chain, rows)
        return added <= REUSE_ADDED * max(self.chain.nnz, 1)

    def _factor(self) -> None:
        """Sparse LU in SuperLU's own (COLAMD) order, with partial pivoting.

        The chains solved here leave Q? with probability 1 in the model's exact numbers (the
        graph precomputation sees to it), but not always in doubles: 1 - 1e-17 is 1 as a
        double, and a state left with probability 1e-17 becomes absorbing. Such a chain is
        singular, and no floating method can say anything about its values. A chain that
        still leaves in doubles can be singular to the LU too, when leaving takes more steps
        than doubles resolve (a rare run of events awaited for 10^18 steps): that one is
        ill-conditioned, and interval iteration's bounds hold for it.
        """
        try:
            self.lu = sla.splu(self.system, **LU_OPTIONS)
        except RuntimeError as e:
            if leaves_in_doubles(self.chain):
                raise ill_conditioned() from None
            raise SingularChain(
                "the values cannot be computed in floating point: under the chosen policy some "
                "states leave with a probability that doubles round away (1 - 1e-17 is 1 as a "
                f"double), which makes the chain singular ({e})",
                "a probability rounds away next to 1",
                rounded_away=True,
            ) from None
        self.ordering = None
        self.fill = self.lu.nnz
        self.reused_order = False

    def _factor_in(self, ordering: np.ndarray, fill: int) -> None:
        """Sparse LU in an earlier chain's order, without pivoting, else :meth:`_factor`.

        Policy iteration's chains differ only in the rows that switched, and the choices of a
        state mostly share successors, so the previous fill-reducing order serves again and
        saves SuperLU's ordering (about a third of a factorisation). I - P of a chain that
        leaves with probability 1 is a nonsingular M-matrix, for which elimination on the
        diagonal is stable. A zero pivot, or fill beyond :data:`REUSE_FILL` times the earlier
        one, goes back to a fresh order.
        """
        try:
            lu = sla.splu(
                self.system[ordering][:, ordering].tocsc(),
                permc_spec="NATURAL",
                diag_pivot_thresh=0.0,
                **LU_OPTIONS,
            )
        except RuntimeError:
            self._factor()
            return
        if lu.nnz > REUSE_FILL * fill:
            self._factor()
            return
        self.lu, self.ordering, self.fill = lu, ordering, fill
        self.reused_order = True

    def _lu_solve(self, rhs: np.ndarray) -> np.ndarray:
        assert self.lu is not None
        if not self.reused_order:
            return self.lu.solve(rhs)
        assert self.ordering is not None
        x = np.empty_like(rhs)
        x[self.ordering] = self.lu.solve(rhs[self.ordering])
        return x

    def _solve_once(self, rhs: np.ndarray, target: float) -> np.ndarray:
        if self.lu is None:
            if target == 0.0:
                return np.zeros(self.k)
            # BiCGSTAB measures the 2-norm, which rounding alone keeps near 1e-16 * sqrt(k):
            # its own verdict is ignored, the max-norm residual decides.
            x, _ = sla.bicgstab(
                self.system,
                rhs,
                rtol=0.0,
                atol=target,
                maxiter=KRYLOV_ITERATIONS,
                M=self.preconditioner,
            )
            if self.residual(x, rhs) <= KRYLOV_ACCEPT * target:
                return x
            self._factor()
            self.name = "bicgstab, then lu"
        return self._lu_solve(rhs)

    def residual(self, x: np.ndarray, rhs: np.ndarray) -> float:
        return float(np.abs(rhs - self.system @ x).max(initial=0.0))

    def solve(
        self, rhs: np.ndarray, tolerance: float = SOLVE_TOLERANCE
    ) -> tuple[np.ndarray, float]:
        """A solution and its residual; an LU solution gets up to two refinement steps."""
        target = tolerance * float(np.abs(rhs).max(initial=0.0))
        x = self._solve_once(rhs, target)
        residual = self.residual(x, rhs)
        if self.lu is None:
            return x, residual
        for _ in range(2):
            if residual <= target:
                break
            better = x + self._lu_solve(rhs - self.system @ x)
            better_residual = self.residual(better, rhs)
            if better_residual >= residual:
                break
            x, residual = better, better_residual
        return x, residual

    def rounding(self, x: np.ndarray, rhs: np.ndarray, unit: float = ROUNDING) -> float:
        """A bound on the residual ``rhs - (I - P) x`` of the model's exact numbers, beyond the
        one computed from the doubles in arithmetic of unit roundoff ``unit``.

        A computed row may read 0 where the true residual is not, by as much as
        :func:`sum_rounding` says. Multiplied by the expected steps that may reach the digits
        claimed (a state that stays put with probability 1 - 1e-9 turns u into 1e-7).
        """
        if self.k == 0:
            return 0.0
        moved = self._magnitudes @ np.abs(x)
        entries = np.diff(self.chain.indptr)
        rounding = sum_rounding(entries, moved, rhs, self.data_error, unit, own=x)
        return float(rounding.max(initial=0.0))

    @cached_property
    def _magnitudes(self) -> sp.csr_array:
        """|P|, for the rounding terms of every bound this solver states."""
        return abs(self.chain)

    @cached_property
    def _extended_chain(self) -> sp.csr_array:
        """P in :data:`EXTENDED`, made once for the values' and the steps' refinement."""
        return self.chain.astype(EXTENDED)

    def _refine_extended(
        self, x: np.ndarray, rhs: np.ndarray, enough: float
    ) -> tuple[np.ndarray, float]:
        """``x`` refined with residuals in extended precision, and its residual computed so;
        refinement stops once the residual is below ``enough`` (what rounding hides anyway).

        Double residuals of ``x`` cannot show errors below u |x|, which the expected steps
        multiply (consensus: 8e8 steps). With residuals in longdouble each LU correction gains
        digits until x is the chain's solution to about u_ext, so the bound can say so.
        """
        chain = self._extended_chain
        b = rhs.astype(EXTENDED)
        y = x.astype(EXTENDED)
        r = b + chain @ y - y
        residual = float(np.abs(r).max(initial=0.0))
        for _ in range(EXTENDED_STEPS if self.lu is not None else 0):
            if residual <= enough:
                break
            z = y + self._lu_solve(r.astype(np.float64))
            r_z = b + chain @ z - z
            residual_z = float(np.abs(r_z).max(initial=0.0))
            if residual_z >= residual:
                break
            y, r, residual = z, r_z, residual_z
        return y, residual

    def certify(self, x: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, float]:
        """``x`` refined in extended precision, and a bound on ``max |x - true|`` for the
        solution of the model's exact chain: ``(residual + rounding) * max t + u max |x|``,
        for the expected steps t (see :class:`ChainSolution`) and the final rounding to doubles.

        Any approximation of t with residual below 1 gives a valid bound, so t is solved
        loosely (relative residual 1e-6).
        """
        if self.k == 0:
            self.refined = x.astype(EXTENDED)
            return x, 0.0
        floor = self.rounding(x, rhs, EXTENDED_ROUNDING)
        refined, residual = self._refine_extended(x, rhs, floor)
        self.refined = refined
        values = refined.astype(np.float64)
        if not np.array_equal(values, x):
            floor = self.rounding(values, rhs, EXTENDED_ROUNDING)
        final = ROUNDING * float(np.abs(values).max(initial=0.0))
        if residual + floor == 0.0:
            return values, final
        ones = np.ones(self.k)
        steps, _ = self.solve(ones, STEPS_TOLERANCE)
        refined_steps, steps_residual = self._refine_extended(steps, ones, STEPS_TOLERANCE)
        steps_residual += self.rounding(refined_steps.astype(np.float64), ones, EXTENDED_ROUNDING)
        if steps_residual >= 1.0:
            return values, float("inf")
        most_steps = float(refined_steps.max()) * (1.0 + 2.0 * ROUNDING)
        bound = (residual + floor) * most_steps / (1.0 - steps_residual)
        return values, bound + final

    @property
    def uses_lu(self) -> bool:
        return self.lu is not None

    @property
    def factoring(self) -> Factoring:
        """The order to pass on: the reused one, or the inverse of SuperLU's column order."""
        ordering = self.ordering
        if ordering is None and self.lu is not None:
            ordering = np.argsort(self.lu.perm_c)
        return Factoring(self.uses_lu, ordering, self.fill, self.chain)


def sum_rounding(
    entries: np.ndarray,
    moved: np.ndarray,
    constant: np.ndarray | float,
    data: DataError,
    unit: float = ROUNDING,
    own: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Per row, how far ``P x + b - own`` computed in arithmetic of unit roundoff ``unit`` from
    doubles may lie from its value in the model's exact numbers: every bound the checker states
    on a floating row sum is this one.

    ``entries`` is the row's number of entries w and ``moved`` its ``|P| |x|``. The w products
    and the sum of them with b and own are off by at most (w + 3) u times the sum of the terms'
    magnitudes, ``|P| |x| + |b| + |own|``; the doubles' distance from the model's numbers adds
    ``data.matrix |P| |x| + data.constant |b|``.
    """
    size = np.abs(constant)
    arithmetic = (entries + 3) * unit * (moved + size + np.abs(own))
    return arithmetic + data.matrix * moved + data.constant * size


def relative_rounding(entries: np.ndarray, data: DataError, unit: float = ROUNDING) -> np.ndarray:
    """:func:`sum_rounding` of ``P x + b`` for non-negative x and b, per unit of the computed
    row value: then ``|P| |x| + |b|`` is that value, up to its own rounding (the last factor)."""
    relative = (entries + 3) * unit + max(data.matrix, data.constant)
    return relative * (1.0 + 2.0 * (entries + 3) * unit)


def solve_chain(
    matrix: sp.csr_array, rhs: np.ndarray, error_bound: bool = False, prefer_lu: bool = False
) -> ChainSolution:
    """Solve ``x = matrix @ x + rhs`` for a chain that leaves its states with probability 1."""
    if matrix.shape[0] == 0:
        return ChainSolution(np.zeros(0), 0.0, "none", 0.0 if error_bound else None)
    solver = ChainSolver(matrix, prefer_lu)
    x, residual = solver.solve(rhs)
    bound = None
    if error_bound:
        x, bound = solver.certify(x, rhs)
        residual = solver.residual(x, rhs)
    return ChainSolution(np.clip(x, 0.0, 1.0), residual, solver.name, bound)


# ----------------------------------------------------------------------------------------------
# End components


def end_components(system: MaybeSystem) -> np.ndarray:
    """The maximal end components of Q?: a component number per maybe state, -1 if in none.

    The classic refinement: keep the rows that stay in Q?; repeatedly split the states into
    strongly connected components of the graph of the kept rows, drop the rows that leave
    their component (or enter a state without kept rows), until nothing changes. What is left
    are the end components: each strongly connected by rows that never leave it.
    """
    k = system.n_states
    matrix = system.matrix
    entry_row = np.repeat(np.arange(system.n_rows), np.diff(matrix.indptr))
    alive = system.closed.copy()
    label = np.full(k, -1, dtype=np.int64)
    # per state, the rows of the entries that enter it
    entering_row = entry_row[np.argsort(matrix.indices, kind="stable")]
    entering_start = group_starts(np.bincount(matrix.indices, minlength=k))
    while True:
        alive = _without_dead_ends(system, alive, entering_start, entering_row)
        alive_state = np.bincount(system.row_state[alive], minlength=k) > 0
        entries = alive[entry_row]
        graph = sp.csr_array(
            (
                np.ones(int(entries.sum())),
                (system.row_state[entry_row[entries]], matrix.indices[entries]),
            ),
            shape=(k, k),
        )
        _, component = connected_components(graph, directed=True, connection="strong")
        label = np.where(alive_state, component, -1)
        leaving = entries & (
            (label[matrix.indices] < 0)
            | (label[matrix.indices] != label[system.row_state[entry_row]])
        )
        still = alive & ~(np.bincount(entry_row[leaving], minlength=system.n_rows) > 0)
        if np.array_equal(still, alive):
            break
        alive = still
    # renumber the components 0..m-1, in the order of their labels (below k: no sort needed)
    present = label >= 0
    used = np.zeros(k, dtype=bool)
    used[label[present]] = True
    label[present] = (np.cumsum(used) - 1)[label[present]]
    return label


def _without_dead_ends(
    system: MaybeSystem, alive: np.ndarray, start: np.ndarray, entering_row: np.ndarray
) -> np.ndarray:
    """``alive`` without the rows that enter a state left without alive rows, and so on.

    Such a row cannot be in an end component; dropped frontier by frontier here, a layer
    costs a few array operations where the refinement would spend a strongly connected
    decomposition on it: Rmin on a map whose zero-reward rows die one diagonal at a time
    took 200 decompositions at 40,000 states (1.5 s), quadratic in the map's side.
    """
    alive = alive.copy()
    count = np.bincount(system.row_state[alive], minlength=system.n_states)
    frontier = np.flatnonzero(count == 0)
    while len(frontier):
        rows = entering_row[concatenated_ranges(start[frontier], start[frontier + 1])]
        rows = unique(rows[alive[rows]])
        alive[rows] = False
        states, lost = unique_counts(system.row_state[rows])
        count[states] -= lost
        frontier = states[count[states] == 0]
    return alive


@dataclass(frozen=True)
class Quotient:
    """Q? with each maximal end component collapsed into one state.

    ``state_of[i]`` is the quotient state of maybe state i; ``system`` holds the quotient's
    rows: every row of the original except those staying inside their end component, with
    targets mapped to quotient states (the probability of staying becomes a self-loop);
    ``kept[r]`` is the original row of quotient row r.
    """

    system: MaybeSystem
    state_of: np.ndarray
    n_components: int
    kept: np.ndarray


def collapse_end_components(system: MaybeSystem) -> Quotient:
    """The quotient of :func:`end_components` (the identity when there is none)."""
    label = end_components(system)
    n_components = int(label.max(initial=-1)) + 1
    if n_components == 0:
        return Quotient(system, np.arange(system.n_states), 0, np.arange(system.n_rows))
    k = system.n_states
    singles = label < 0
    state_of = np.empty(k, dtype=np.int64)
    state_of[~singles] = label[~singles]
    state_of[singles] = n_components + np.arange(int(singles.sum()))
    size = n_components + int(singles.sum())
    matrix = system.matrix
    entry_row = np.repeat(np.arange(system.n_rows), np.diff(matrix.indptr))
    own = state_of[system.row_state]
    inside_entry = state_of[matrix.indices] == own[entry_row]
    outside = np.bincount(entry_row[~inside_entry], minlength=system.n_rows) > 0
    internal = system.closed & ~outside & ~singles[system.row_state]
    keep = np.flatnonzero(~internal)
    keep = keep[np.argsort(own[keep], kind="stable")]
    counts = np.bincount(own[keep], minlength=size)
    if np.any(counts == 0):
        raise AssertionError("an end component of Q? has no way out: the precomputation is wrong")
    row_start = group_starts(counts)
    rows = matrix[keep]
    quotient_matrix = sp.csr_array(
        (rows.data, state_of[rows.indices], rows.indptr), shape=(len(keep), size)
    )
    quotient_matrix.sum_duplicates()
    quotient = MaybeSystem(
        states=np.arange(size),
        row_start=row_start,
        choices=system.choices[keep],
        row_state=own[keep],
        matrix=quotient_matrix,
        to_yes=system.to_yes[keep],
        closed=system.closed[keep],
        data_error=system.data_error,
    )
    return Quotient(quotient, state_of, n_components, keep)


# ----------------------------------------------------------------------------------------------
# Verification


def verify_policy(
    mdp: MDP,
    phi: np.ndarray,
    psi: np.ndarray,
    policy: np.ndarray,
    values: np.ndarray,
    tol: float | None = None,
) -> float:
    """The largest deviation, over all states, of the policy's own values from ``values``.

    The policy gives a global choice index per state, or -1 where it claims the choice does
    not matter: psi states, states outside phi, and states where every choice gives the
    claimed value -- 0 when no scheduler reaches psi (checked with Prob0A), 1 when every
    scheduler does (checked with Prob1A). A -1 anywhere else is an error (ValueError).
    The policy's values come from :func:`policy_values`. If ``tol`` is given and the
    deviation exceeds it, an AssertionError names the worst state.
    """
    values = np.asarray(values, dtype=np.float64)
    result = policy_values(mdp, phi, psi, policy, claimed=values)
    deviation = np.abs(result - values)
    worst = float(deviation.max(initial=0.0))
    if tol is not None and worst > tol:
        s = int(np.argmax(deviation))
        raise AssertionError(
            f"the policy attains {result[s]!r} at state {mdp.state_name(s)}, "
            f"not the claimed {values[s]!r} (tolerance {tol})"
        )
    return worst


def policy_values(
    mdp: MDP,
    phi: np.ndarray,
    psi: np.ndarray,
    policy: np.ndarray,
    claimed: np.ndarray | None = None,
) -> np.ndarray:
    """The probability of phi U psi in every state of the policy's induced Markov chain.

    The chain is solved on its own: its states with probability 0 and 1 come from two
    breadth-first searches over the chain, the rest from a linear solve. A -1 in the policy
    is accepted where every scheduler gives the same value (0 by Prob0A, 1 by Prob1A) -- and,
    with ``claimed`` values, only where that value is the claimed one.
    """
    phi, psi = check_sets(mdp, phi, psi)
    n = mdp.n_states
    policy = np.asarray(policy)
    if policy.shape != (n,) or (claimed is not None and claimed.shape != (n,)):
        raise ValueError("policy and values must have one entry per state")
    chosen = policy >= 0
    if np.any(policy[chosen] >= mdp.n_choices) or np.any(
        mdp.choice_state[policy[chosen]] != np.flatnonzero(chosen)
    ):
        bad = np.flatnonzero(chosen)[
            (policy[chosen] >= mdp.n_choices)
            | (
                mdp.choice_state[np.minimum(policy[chosen], mdp.n_choices - 1)]
                != np.flatnonzero(chosen)
            )
        ][0]
        raise ValueError(
            f"the policy's choice {policy[bad]} is not a choice of state {mdp.state_name(int(bad))}"
        )
    one = psi.copy()
    zero = ~phi & ~psi
    open_states = phi & ~psi
    unchosen = open_states & ~chosen
    if unchosen.any():
        never = prob0a(mdp, phi, psi)
        always = prob1a(mdp, phi, psi)
        claim_zero = unchosen & never
        claim_one = unchosen & always
        if claimed is not None:
            claim_zero &= claimed == 0.0
            claim_one &= claimed == 1.0
        wrong = unchosen & ~claim_zero & ~claim_one
        if wrong.any():
            s = int(np.argmax(wrong))
            shown = f" (claimed value {claimed[s]!r})" if claimed is not None else ""
            raise ValueError(
                f"the policy has no choice for state {mdp.state_name(s)}, where the choice "
                f"matters{shown}"
            )
        zero |= claim_zero
        one |= claim_one
    undecided = open_states & chosen
    chain = induced_chain(mdp, policy, undecided)
    reach_one = chain_backward(chain, undecided, one)
    zero |= undecided & ~reach_one
    reach_zero = chain_backward(chain, undecided, zero)
    one |= undecided & ~reach_zero
    unknown = undecided & ~zero & ~one
    result = one.astype(np.float64)
    if unknown.any():
        index = np.flatnonzero(unknown)
        part = chain[index]
        solution = solve_chain(part[:, index], part @ one.astype(np.float64))
        result[index] = solution.values
    return result


def induced_chain(mdp: MDP, policy: np.ndarray, states: np.ndarray) -> sp.csr_array:
    """The policy's Markov chain (n x n): the chosen choice's row for ``states``, empty rows
    elsewhere."""
    n = mdp.n_states
    index = np.flatnonzero(states)
    selected = mdp.matrix[policy[index]]
    indptr = np.zeros(n + 1, dtype=np.int64)
    indptr[index + 1] = np.diff(selected.indptr)
    np.cumsum(indptr, out=indptr)
    return sp.csr_array((selected.data, selected.indices, indptr), shape=(n, n))


def chain_backward(chain: sp.csr_array, through: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """States of the chain with a path to ``targets`` through ``through`` states."""
    coo = chain.tocoo()
    keep = through[coo.row] & (coo.data > 0)
    return _backward(chain.shape[0], coo.row[keep], coo.col[keep], np.flatnonzero(targets))


def reaching_yes(system: MaybeSystem, rows: np.ndarray) -> np.ndarray:
    """The maybe states from which the chain of ``rows`` (one per state) reaches Qyes."""
    matrix, to_yes = system.chain(rows)
    coo = matrix.tocoo()
    return _backward(system.n_states, coo.row, coo.col, np.flatnonzero(to_yes > 0))


def _backward(n: int, sources: np.ndarray, targets: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The states among n with a path along the edges ``sources -> targets`` into ``goal``."""
    rows = np.concatenate([targets, np.full(len(goal), n)])
    cols = np.concatenate([sources, goal])
    graph = sp.csr_array((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1))
    order = breadth_first_order(graph, n, directed=True, return_predecessors=False)
    reached = np.zeros(n + 1, dtype=bool)
    reached[order] = True
    return reached[:n]
