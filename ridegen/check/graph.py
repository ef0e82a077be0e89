"""Qualitative precomputation for ``phi U psi``: which states have probability 0 or 1.

The four algorithms of Baier & Katoen (Principles of Model Checking, Sec. 10.6.1), in the shape
of Storm's ``utility/graph.h``: plain functions of (mdp, phi, psi) to a boolean array over the
states. The letter says over which schedulers the probability is taken:

- ``prob0a``: probability 0 under *all* schedulers (Pmax = 0) -- no path to psi through phi;
- ``prob0e``: probability 0 under *some* scheduler (Pmin = 0);
- ``prob1a``: probability 1 under all schedulers (Pmin = 1);
- ``prob1e``: probability 1 under some scheduler (Pmax = 1).

Everything runs on the sparse arrays of the MDP: reachability is a breadth-first search of
``scipy.sparse.csgraph`` over the reversed transition graph from a virtual source joined to the
target states, so each search is linear in the transitions.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from ridegen.arrays import concatenated_ranges, group_starts, unique, unique_counts
from ridegen.mdp import MDP


def check_sets(mdp: MDP, phi: np.ndarray, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The state sets as boolean arrays of the right length (an internal error otherwise)."""
    phi = np.asarray(phi)
    psi = np.asarray(psi)
    for name, array in (("phi", phi), ("psi", psi)):
        if array.dtype != bool or array.shape != (mdp.n_states,):
            raise ValueError(
                f"{name} must be a boolean array over the {mdp.n_states} states, "
                f"got {array.dtype} of shape {array.shape}"
            )
    return phi, psi


@dataclass(frozen=True)
class Incoming:
    """The transitions grouped by target state (the reversed graph), in CSR form.

    The transitions into state t are entries ``start[t]:start[t+1]``; for each, the choice it
    belongs to and that choice's state.
    """

    start: np.ndarray
    choice: np.ndarray
    source: np.ndarray


_incoming_cache: weakref.WeakKeyDictionary[MDP, Incoming] = weakref.WeakKeyDictionary()


def incoming(mdp: MDP) -> Incoming:
    """The reversed graph of ``mdp`` (computed once per model, in linear time)."""
    cached = _incoming_cache.get(mdp)
    if cached is None:
        by_target = sp.csr_array(
            (
                np.ones(mdp.n_transitions, dtype=np.int8),
                mdp.transition_target,
                mdp.transition_start,
            ),
            shape=(mdp.n_choices, mdp.n_states),
        ).tocsc()
        choice = by_target.indices.astype(np.int64)
        cached = Incoming(by_target.indptr.astype(np.int64), choice, mdp.choice_state[choice])
        _incoming_cache[mdp] = cached
    return cached


def backward_reachable(
    mdp: MDP,
    through: np.ndarray,
    targets: np.ndarray,
    choices: np.ndarray | None = None,
) -> np.ndarray:
    """States with a path to ``targets`` whose states before the target all lie in ``through``.

    Only the transitions of ``choices`` (a boolean mask over the choices; all if None) count.
    The targets themselves are reachable by the empty path. The search runs from a virtual
    source (node n) joined to every target, over the reversed graph built without sorting.
    """
    n = mdp.n_states
    graph = incoming(mdp)
    keep = through[graph.source] & ~targets[graph.source]
    if choices is not None:
        keep &= choices[graph.choice]
    goal = np.flatnonzero(targets)
    kept = kept_indptr(graph.start, keep)
    indptr = np.append(kept, kept[-1] + len(goal))
    indices = np.concatenate([graph.source[keep], goal])
    reversed_graph = sp.csr_array(
        (np.ones(len(indices), dtype=np.float64), indices, indptr), shape=(n + 1, n + 1)
    )
    order = breadth_first_order(reversed_graph, n, directed=True, return_predecessors=False)
    reached = np.zeros(n + 1, dtype=bool)
    reached[order] = True
    return reached[:n]


def kept_indptr(indptr: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """The row pointers of a CSR structure after dropping the entries where ``kept`` is False."""
    before = group_starts(kept)
    return before[indptr]


def prob0a(mdp: MDP, phi: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """States where phi U psi has probability 0 under every scheduler (Pmax = 0)."""
    phi, psi = check_sets(mdp, phi, psi)
    return ~backward_reachable(mdp, phi, psi)


def prob0e(mdp: MDP, phi: np.ndarray, psi: np.ndarray, stats: dict | None = None) -> np.ndarray:
    """States where some scheduler gives phi U psi probability 0 (Pmin = 0).

    The complement is the attractor of psi: a phi-state joins it once *every* one of its choices
    has a successor inside. Each choice counts as hit the first time one of its successors
    joins; each state counts its choices not yet hit. The frontier is processed layer by layer
    with numpy, so the work is linear in the transitions plus a small cost per layer.
    """
    phi, psi = check_sets(mdp, phi, psi)
    graph = incoming(mdp)
    choice_state = mdp.choice_state
    open_choices = np.diff(mdp.choice_start).astype(np.int64)
    free = phi & ~psi
    candidate = free.copy()
    touched = np.zeros(mdp.n_choices, dtype=np.int64)
    stamp = np.zeros(mdp.n_choices, dtype=np.int64)
    frontier = np.flatnonzero(psi)
    narrow = _Narrow(mdp, touched, open_choices, free, psi)
    layers = 0
    while len(frontier):
        layers += 1
        if narrow.active or len(frontier) <= SMALL_FRONTIER:
            frontier = narrow.layer(frontier)
            continue
        entries = concatenated_ranges(graph.start[frontier], graph.start[frontier + 1])
        choices = graph.choice[entries]
        choices = distinct(choices[touched[choices] == 0], stamp)
        touched[choices] = 1
        states = choice_state[choices]
        np.subtract.at(open_choices, states, 1)
        joining = states[(open_choices[states] == 0) & free[states]]
        free[joining] = False
        frontier = unique(joining)
    narrow.finish()
    if stats is not None:
        stats["prob0e_layers"] = layers
    return ~(psi | (candidate & ~free))


def prob1a(
    mdp: MDP, phi: np.ndarray, psi: np.ndarray, zero: np.ndarray | None = None
) -> np.ndarray:
    """States where every scheduler gives phi U psi probability 1 (Pmin = 1).

    Pmin(s) < 1 exactly when some scheduler can reach, through phi-but-not-psi states, a state
    of Prob0E: a memoryless scheduler with probability below 1 either leaves phi before psi or
    stays in a bottom component of phi-not-psi states forever, and both places have Pmin = 0;
    conversely it can follow such a path and then play the Pmin = 0 scheduler. So Prob1A is one
    backward search after Prob0E (pass ``zero`` if it is already known).
    """
    phi, psi = check_sets(mdp, phi, psi)
    if zero is None:
        zero = prob0e(mdp, phi, psi)
    return ~backward_reachable(mdp, phi & ~psi, zero)


def prob1e(
    mdp: MDP,
    phi: np.ndarray,
    psi: np.ndarray,
    stats: dict | None = None,
    allowed: np.ndarray | None = None,
) -> np.ndarray:
    """States where some scheduler gives phi U psi probability 1 (Pmax = 1); with ``allowed``
    (a mask over the choices), some scheduler taking only those choices.

    The nested fixpoint of de Alfaro / Storm's ``performProb1E``: keep the states ``U`` that can
    reach psi through phi using only choices whose successors all stay in ``U``; shrink ``U``
    until it no longer changes. Each inner fixpoint is one breadth-first search.

    Done literally, a chain peels one state per round (a state whose only way forward is next
    to one just dropped is dropped in the next round), which is quadratic. So between the
    searches the consequences of each drop are propagated at once: a choice with a successor
    outside U is unsafe, a non-psi state without a safe choice leaves U, and its incoming
    choices become unsafe in turn -- counters processed frontier by frontier, each transition
    once over the whole run. The searches then only have to undo reachability, which is rare.
    """
    phi, psi = check_sets(mdp, phi, psi)
    graph = incoming(mdp)
    choice_state = mdp.choice_state
    current = np.ones(mdp.n_states, dtype=bool)
    if allowed is None:
        outside = np.zeros(mdp.n_choices, dtype=np.int64)
        safe_choices = np.diff(mdp.choice_start).astype(np.int64)
    else:  # a choice not allowed counts as one already unsafe
        outside = (~allowed).astype(np.int64)
        safe_choices = np.bincount(mdp.choice_state[allowed], minlength=mdp.n_states)
    rounds = 0
    layers = 0
    while True:
        rounds += 1
        reached = backward_reachable(mdp, phi & current, psi, outside == 0)
        frontier = np.flatnonzero(current & ~reached)
        if len(frontier) == 0:
            break
        current[frontier] = False
        narrow = _Narrow(mdp, outside, safe_choices, current, psi)
        while len(frontier):
            layers += 1
            if narrow.active or len(frontier) <= SMALL_FRONTIER:
                frontier = narrow.layer(frontier)
                continue
            entries = concatenated_ranges(graph.start[frontier], graph.start[frontier + 1])
            choices, counts = unique_counts(graph.choice[entries])
            unsafe = choices[outside[choices] == 0]
            outside[choices] += counts
            states, lost = unique_counts(choice_state[unsafe])
            safe_choices[states] -= lost
            frontier = states[(safe_choices[states] == 0) & current[states] & ~psi[states]]
            current[frontier] = False
        narrow.finish()
    if stats is not None:
        stats["prob1e_iterations"] = rounds
        stats["prob1e_layers"] = layers
    return current


SMALL_FRONTIER = 16
"""Frontiers up to this many states are processed entry by entry in Python.

A numpy layer costs some 30 us whatever its size, which dominates on long roads and chains (one
state per layer: 10^5 layers took 3 s); a plain loop over a few entries costs a few us."""

WIDE_FRONTIER = 1024
"""Entry by entry, once begun, goes on until a frontier is this wide (no switching back and forth
on frontiers of middling size: each switch copies the counters)."""


class _Narrow:
    """The layers of :func:`prob0e` and :func:`prob1e` for narrow frontiers, entry by entry.

    The same sets as their numpy layers: a choice counts once, the first time one of its
    successors is in a frontier (``touched`` goes from 0 to 1); its state's counter drops, and
    a ``free`` state whose counter reaches 0 joins the next frontier and is no longer free,
    unless it is ``protected``. While active, the graph and the counters are Python lists:
    reading a numpy array element by element costs ten times more (consensus with K=8192:
    98,000 layers of ten states, 4.3 s in numpy scalars). :meth:`finish` writes them back.
    """

    def __init__(
        self,
        mdp: MDP,
        touched: np.ndarray,
        counters: np.ndarray,
        free: np.ndarray,
        protected: np.ndarray,
    ) -> None:
        self.mdp = mdp
        self.arrays = (touched, counters, free)
        self.protected = protected
        self.active = False

    def layer(self, frontier: np.ndarray | list[int]) -> np.ndarray | list[int]:
        if not self.active:
            graph = _graph_lists(self.mdp)
            self.start, self.choice_of, self.choice_state = graph
            self.touched, self.counters, self.free = (a.tolist() for a in self.arrays)
            self.protected_list = self.protected.tolist()
            self.active = True
        start, choice_of, choice_state = self.start, self.choice_of, self.choice_state
        touched, counters, free, protected = (
            self.touched, self.counters, self.free, self.protected_list
        )  # fmt: skip
        joined: list[int] = []
        for state in frontier if isinstance(frontier, list) else frontier.tolist():
            for entry in range(start[state], start[state + 1]):
                choice = choice_of[entry]
                touched[choice] += 1
                if touched[choice] != 1:
                    continue
                owner = choice_state[choice]
                counters[owner] -= 1
                if counters[owner] == 0 and free[owner] and not protected[owner]:
                    free[owner] = False
                    joined.append(owner)
        if len(joined) > WIDE_FRONTIER:
            self.finish()
            return np.array(joined, dtype=np.int64)
        return joined

    def finish(self) -> None:
        """Back to numpy: the counters into their arrays."""
        if self.active:
            for array, values in zip(
                self.arrays, (self.touched, self.counters, self.free), strict=True
            ):
                array[:] = values
            self.active = False


_lists_cache: weakref.WeakKeyDictionary[MDP, tuple[list[int], list[int], list[int]]] = (
    weakref.WeakKeyDictionary()
)


def _graph_lists(mdp: MDP) -> tuple[list[int], list[int], list[int]]:
    """The reversed graph's arrays and each choice's state as Python lists, made once."""
    cached = _lists_cache.get(mdp)
    if cached is None:
        graph = incoming(mdp)
        cached = (graph.start.tolist(), graph.choice.tolist(), mdp.choice_state.tolist())
        _lists_cache[mdp] = cached
    return cached


def distinct(values: np.ndarray, scratch: np.ndarray) -> np.ndarray:
    """The distinct entries of ``values`` without sorting, using a scratch array over their range.

    Each position writes its index at its value; the one whose write survived represents it.
    """
    positions = np.arange(len(values))
    scratch[values] = positions
    return values[scratch[values] == positions]
