"""Exact rational values, certified optimal.

The floating-point solvers propose a policy. Here its chain over Q? is solved exactly, and
optimality is checked exactly: for Pmax no choice may exceed the value (sum_j p_j x_j + p_yes
<= x_i for every choice), for Pmin none may fall below it. A proper policy whose values pass
this check is optimal (its values are a fixpoint of the Bellman operator, hence at least the
least fixpoint, and as a policy's values at most the optimum -- for Pmin the fixpoint is
unique). If the check fails, exact policy iteration improves the policy until it passes, so the
result never depends on the floats being right. The same improvement, with choice rewards as
the constants, makes expected rewards exact.

Everything runs on integers: each row is scaled by the lcm of its denominators
(:class:`IntegerRows`), and a chain's values are numerators over one common denominator
(:class:`ChainValues`), so no step normalises a fraction.

The chain ``A x = b`` (A = the scaled ``I - P``) is solved by numeric lifting (Wan, J. Symb.
Comp. 2006; Pan and Saunders' "Dixon with numerical lifting"): ``A`` is factored once in
doubles by SuperLU, and each step solves ``A z = r`` in floats, takes ``d = round(2^s z)`` and
updates the integer residual ``r <- 2^s r - A d`` exactly. Then ``A (sum_k d_k 2^-L_k) = b -
2^-L r`` holds exactly whatever the floats did, so while ``r`` stays small, every step adds s
correct bits; a step whose residual does not shrink is undone and s lowered. The dyadic
approximation gives the rationals by continued fractions, the common denominator
reconstructed once (from a random combination of the entries, then extended entry by entry),
and the candidate is verified exactly (``A m = q b``); a wrong candidate means lifting on. The
float LU is why this beats Dixon's p-adic lifting here: SuperLU in doubles is one fast call,
while an LU modulo a prime would be a Python loop over the elimination, and the residual update
is an int64 sparse product (bounded so it provably cannot overflow; Python integers otherwise).
Fraction elimination (:func:`solve_chain_exact`) remains the fallback for chains whose floats
give no accuracy at all.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, reverse_cuthill_mckee
from scipy.sparse.linalg import splu

from ridegen.arrays import group_starts
from ridegen.check.iterate import Precision
from ridegen.check.policy import LU_OPTIONS, MaybeSystem
from ridegen.errors import RidegenError
from ridegen.mdp import BEYOND_INT64, MDP, UNBOUNDED_EXACT

AUTO_EXACT_STATES = 20_000
"""exact=None tries exact values only up to this many maybe states (beyond, the integer rows
and a second LU would add a fifth to the float solve where the numbers are large) ..."""

AUTO_EXACT_BUDGET = 400_000_000
"""... and gives up once its counted work exceeds this many bits (:class:`Budget`: bits lifted
per state, products and gcds weighted by their size), about 0.4 s here (writing the fractions
into --json costs about as much again). The size of the numbers, not the number of states,
decides the cost: consensus at K=256 (32,784 states, denominators like 4080) costs 0.2 s, while
on road grids with trial counts out of 500 the values of 1,593 maybe states (denominators of
7,900 bits) cost 3e8 bits (0.37 s), of 2,061 states (10,000 bits) 6e8 (0.66 s), of 3,187
states (16,000 bits) 2e9 (2 s). The budget is counted, not timed, so the same model always
gets the same answer; a solve predicted to need many times the budget does not start
(:meth:`Budget.predict`)."""


HOPELESS = 4
"""The exact solve stops early once it is predicted to spend this many times its budget."""

CONFIDENCE_BITS = 32
"""A continued-fraction convergent is taken as the answer (then verified) when the next partial
quotient is at least 2^this: the approximation has that many bits beyond the fraction's size."""

PROBE_SEED = 20060101
"""Seeds the weights of the combination of entries whose denominator is reconstructed first."""

PROGRESS_AFTER = 2.0
"""A forced exact solve reports on stderr once it has run this many seconds, then as often."""


class ExactTooCostly(Exception):
    """The exact solve ran over its budget (exact=None only); the floats stand."""


class LiftingStalled(Exception):
    """The floating LU gives no accurate bits on this chain: Fraction elimination takes over."""


class Budget:
    """Bits of the numbers produced so far, against an optional limit."""

    def __init__(self, limit: int | None) -> None:
        self.limit = limit
        self.spent = 0
        self.activity = ""
        self._checkpoint = 0

    def extrapolate(self, done: int, total: int) -> None:
        """Give up early on an elimination that is on course for many times the limit.

        At ``done`` = 32, 64, 128, ... pivots the work so far is compared with that at half as
        many: their ratio gives the growth exponent (at least 1), and the work of all ``total``
        pivots is predicted from it. Later pivots cost more, not less, as the fractions grow
        (on a road grid the exponent is about 2.5), so a prediction of :data:`HOPELESS` times
        the limit is a safe reason to stop.
        """
        if self.limit is None or done < 32 or done & (done - 1):
            return
        earlier = self._checkpoint
        self._checkpoint = self.spent
        if not earlier or not self.spent:
            return
        exponent = max(1.0, math.log2(self.spent / earlier))
        predicted = self.spent * (total / done) ** exponent
        if predicted > HOPELESS * self.limit:
            raise ExactTooCostly(
                f"exact values would need more than {self.limit} bits of work (about "
                f"{predicted:.0e} predicted after {done} of {total} pivots)"
            )

    def predict(self, n: int, determinant_bits: float) -> None:
        """Give up at once on a chain whose values are predicted to cost many times the limit.

        The common denominator divides det A (A the chain's integer matrix), whose size the
        float LU gives; lifting needs twice its bits, reconstruction and reduction work on n
        numbers of its size. On road maps the denominator has 0.6 of det A's bits, on grid
        walks all, so the prediction errs high by up to 2.5 (within :data:`HOPELESS`).
        """
        if self.limit is None:
            return
        bits = max(1, math.ceil(determinant_bits))
        predicted = n * (2 * bits + 64) + 2 * n * bits * (1 + (bits >> 10))
        if predicted > HOPELESS * self.limit:
            raise ExactTooCostly(
                f"exact values would need more than {self.limit} bits of work (about "
                f"{predicted:.0e} predicted for a chain of {n} states whose determinant has "
                f"{bits} bits)"
            )

    def charge(self, value: Fraction) -> None:
        if self.limit is not None:
            self.charge_bits(value.numerator.bit_length() + value.denominator.bit_length())

    def charge_bits(self, bits: int) -> None:
        if self.limit is not None:
            self.spent += bits
            if self.spent > self.limit:
                where = f" ({self.activity})" if self.activity else ""
                raise ExactTooCostly(
                    f"exact values would need more than {self.limit} bits of work{where}"
                )

    def charge_entries(self, count: int, bits: int) -> None:
        """Work on ``count`` integers of ``bits`` bits each: products and gcds, which CPython
        does in time growing with the square of the size beyond a few thousand bits."""
        self.charge_bits(count * bits * (1 + (bits >> 10)))


class Progress:
    """Tells a user waiting for a forced exact solve (or a long backward induction) what it is
    doing, on stderr.

    Silent for the first :data:`PROGRESS_AFTER` seconds and between reports; the clock decides
    only when to speak, never what is computed.
    """

    def __init__(self, enabled: bool, what: str = "exact values") -> None:
        self.enabled = enabled
        self.what = what
        self._next = time.monotonic() + PROGRESS_AFTER

    def report(self, message: str) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now >= self._next:
            self._next = now + PROGRESS_AFTER
            print(f"ridegen: {self.what}: {message}", file=sys.stderr, flush=True)


Row = tuple[dict[int, Fraction], Fraction]


@dataclass(frozen=True)
class ExactSolution:
    """Exact values over the maybe states, the (possibly improved) rows, and the rounds used."""

    values: list[Fraction]
    rows: np.ndarray
    improvements: int


def precision(solution: ExactSolution) -> Precision:
    rounds = solution.improvements
    return Precision(
        "exact",
        0.0,
        "exact: rational arithmetic, optimality verified exactly"
        + (f" (after {rounds} exact improvement rounds)" if rounds else ""),
    )


def all_values(solution: ExactSolution, system: MaybeSystem, outside: list) -> list:
    """Every state's exact value: ``outside`` (one per state) with Q? filled in."""
    values = list(outside)
    for i, s in enumerate(system.states.tolist()):
        values[s] = solution.values[i]
    return values


def require_exact_probabilities(mdp: MDP) -> None:
    """exact=True on a model with floating-point probabilities is the user's error."""
    if mdp.exact is None:
        if mdp.floating is not None:
            raise RidegenError(
                f"exact values need exact transition probabilities, and this model's are "
                f"floating-point: {mdp.floating}",
                hint="drop --exact to compute in floating point"
                + (f", or try {UNBOUNDED_EXACT}" if mdp.floating == BEYOND_INT64 else ""),
            )
        raise RidegenError(
            "exact values need exact transition probabilities, and this model has none",
            hint="probabilities given as decimals, fractions or trial counts are exact; "
            "drop --exact to compute in floating point",
        )


def worth_trying(mdp: MDP, system: MaybeSystem) -> bool:
    """Whether exact=None should attempt exact values (within :data:`AUTO_EXACT_BUDGET`)."""
    return mdp.exact is not None and system.n_states <= AUTO_EXACT_STATES


def may_take_over(mdp: MDP, exact: bool | None) -> bool:
    """Whether exact values may replace a floating solve that failed (a chain singular in
    doubles): the model's probabilities are exact and the user did not ask for floats."""
    return exact is not False and mdp.exact is not None


def skipped_by_size(system: MaybeSystem) -> str:
    """Why exact=None did not try a model with exact probabilities (``stats["exact_skipped"]``)."""
    return (
        f"{system.n_states} maybe states, more than the {AUTO_EXACT_STATES} the default tries "
        "exactly (--exact computes them anyway)"
    )


# ----------------------------------------------------------------------------------------------
# The system on integers

INT64_SAFE = 1 << 62

SMALL = 1 << 60
"""Row scales below this keep the lifting's residual update in int64 (|A| row sums < 2^61)."""

DOUBLE_ROOM = 1 << 500
"""Lifting needs the chain's numbers, their squares and its residuals as doubles: below this."""


def _packed(values: list[int]) -> np.ndarray:
    """int64 where every value is below 2^62 in size (room for one addition), else objects."""
    if all(-INT64_SAFE < v < INT64_SAFE for v in values):
        return np.array(values, dtype=np.int64)
    return np.array(values, dtype=object)


@dataclass(frozen=True)
class IntegerRows:
    """Every row of the system on integers: row r reads ``scale[r] x_i = constant[r] + sum_j
    coefficient x_j``, its coefficients (over the maybe states) in CSR form.

    ``scale`` is the lcm of the row's denominators; ``allowed`` False marks rows never chosen
    (rewards: choices that risk infinite reward). Arrays are int64 where every number fits,
    Python integers (dtype object) otherwise.
    """

    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    scale: np.ndarray
    constant: np.ndarray
    allowed: np.ndarray

    @property
    def n_rows(self) -> int:
        return len(self.scale)

    def products(self, m: np.ndarray) -> np.ndarray:
        """``sum_j coefficient_rj m_j`` per row, exactly (Python integers)."""
        return integer_row_sums(self.indptr, self.indices, self.data, m)

    def fractions(self) -> list[Row | None]:
        """The rows as Fractions (for :func:`solve_chain_exact`); None where not allowed."""
        rows: list[Row | None] = []
        data, indices, indptr = self.data.tolist(), self.indices.tolist(), self.indptr.tolist()
        for r, (scale, constant) in enumerate(
            zip(self.scale.tolist(), self.constant.tolist(), strict=True)
        ):
            if not self.allowed[r]:
                rows.append(None)
                continue
            coefficients = {
                indices[k]: Fraction(data[k], scale) for k in range(indptr[r], indptr[r + 1])
            }
            rows.append((coefficients, Fraction(constant, scale)))
        return rows


def integer_row_sums(
    indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, m: np.ndarray
) -> np.ndarray:
    """``sum_k data_k m[indices_k]`` per CSR row, in Python integers (empty rows give 0)."""
    terms = np.empty(len(data) + 1, dtype=object)
    terms[:-1] = data.astype(object) * m[indices]
    terms[-1] = 0
    if len(indptr) == 1:
        return terms[:0]
    sums = np.add.reduceat(terms, indptr[:-1])
    sums[indptr[:-1] == indptr[1:]] = 0
    return sums


def integer_rows(
    mdp: MDP,
    yes: np.ndarray,
    system: MaybeSystem,
    constants: Sequence[Fraction] | None = None,
    allowed: np.ndarray | None = None,
) -> IntegerRows:
    """The rows of the system scaled to integers.

    The constants are the probabilities into Qyes, or ``constants`` (one per row: choice
    rewards) when given; then Qyes, like Qno, is just left.
    """
    exact = mdp.exact
    if exact is None:
        raise ValueError("the model has no exact probabilities")
    local = np.full(mdp.n_states, -1, dtype=np.int64)
    local[system.states] = np.arange(system.n_states)
    starts, ends = mdp.transition_start[system.choices], mdp.transition_start[system.choices + 1]
    counts = ends - starts
    entry = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    entry += np.arange(int(counts.sum()))
    entry_row = np.repeat(np.arange(system.n_rows), counts)
    targets = mdp.transition_target[entry]
    column = local[targets]
    into_maybe = column >= 0
    into_yes = yes[targets] & (constants is None)
    kept = into_maybe | into_yes
    entry, entry_row, column, into_maybe = (
        entry[kept],
        entry_row[kept],
        column[kept],
        into_maybe[kept],
    )
    n_rows = system.n_rows
    extra = (
        None if constants is None else np.array([v.denominator for v in constants], dtype=object)
    )
    denominator = exact.denominator[entry]
    logs = np.log2(denominator.astype(np.float64))
    bits = np.bincount(entry_row, logs, minlength=n_rows).astype(np.float64)
    if extra is not None:
        bits += np.log2(extra.astype(np.float64))
    if denominator.dtype == np.int64 and float(bits.max(initial=0.0)) < 60:
        # the lcm is at most the product of the row's denominators: below 2^60, int64 is exact
        pointer = group_starts(np.bincount(entry_row, minlength=n_rows))
        padded = np.concatenate([denominator, [1]])
        scale = np.lcm.reduceat(padded, pointer[:-1]) if n_rows else pointer[:0]
        scale[pointer[:-1] == pointer[1:]] = 1
        if extra is not None:
            scale = np.lcm(scale, extra.astype(np.int64))
        scaled = exact.numerator[entry] * (scale[entry_row] // denominator)
        if constants is None:
            totals = np.zeros(n_rows, dtype=np.int64)
            np.add.at(totals, entry_row[~into_maybe], scaled[~into_maybe])
        else:
            totals = _packed(
                [v.numerator * (int(scale[r]) // v.denominator) for r, v in enumerate(constants)]
            )
        data = scaled[into_maybe]
    else:
        scale, data, totals = _python_scaled(
            exact.numerator[entry].tolist(),
            denominator.tolist(),
            entry_row,
            into_maybe,
            n_rows,
            constants,
        )
    indptr = group_starts(np.bincount(entry_row[into_maybe], minlength=system.n_rows))
    return IntegerRows(
        indptr=indptr,
        indices=column[into_maybe],
        data=data,
        scale=scale,
        constant=totals,
        allowed=np.ones(system.n_rows, dtype=bool) if allowed is None else allowed,
    )


def _python_scaled(
    numerator: list[int],
    denominator: list[int],
    entry_row: np.ndarray,
    into_maybe: np.ndarray,
    n_rows: int,
    constants: Sequence[Fraction] | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row scales, coefficients and constants in Python integers, for large denominators."""
    row_of = entry_row.tolist()
    scales = [1] * n_rows
    for r, d in zip(row_of, denominator, strict=True):
        if scales[r] % d:
            scales[r] = math.lcm(scales[r], d)
    if constants is not None:
        for r, value in enumerate(constants):
            if scales[r] % value.denominator:
                scales[r] = math.lcm(scales[r], value.denominator)
    scaled = [n * (scales[r] // d) for n, d, r in zip(numerator, denominator, row_of, strict=True)]
    maybe = into_maybe.tolist()
    if constants is None:
        totals = [0] * n_rows
        for r, value, inside in zip(row_of, scaled, maybe, strict=True):
            if not inside:
                totals[r] += value
    else:
        totals = [v.numerator * (scales[r] // v.denominator) for r, v in enumerate(constants)]
    data = [v for v, inside in zip(scaled, maybe, strict=True) if inside]
    return _packed(scales), _packed(data), _packed(totals)


def exact_rows(mdp: MDP, yes: np.ndarray, system: MaybeSystem) -> list[Row]:
    """Each row of the system in Fractions: coefficients over the maybe states, mass into Qyes."""
    rows = integer_rows(mdp, yes, system).fractions()
    return [row for row in rows if row is not None]


# ----------------------------------------------------------------------------------------------
# The chain of one policy


@dataclass(frozen=True)
class ChainValues:
    """A chain's exact values: ``numerators[i] / denominator``, one denominator for all."""

    numerators: list[int]
    denominator: int

    def fractions(self) -> list[Fraction]:
        return [Fraction(m, self.denominator) for m in self.numerators]


class IntegerChain:
    """``A x = b`` of one policy: A = diag(scale) - coefficients, b = the constants."""

    def __init__(self, rows: IntegerRows, chosen: np.ndarray, n: int) -> None:
        self.n = n
        lo, hi = rows.indptr[chosen], rows.indptr[chosen + 1]
        counts = hi - lo
        take = np.repeat(lo - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
        take += np.arange(int(counts.sum()))
        self.indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=self.indptr[1:])
        self.indices = rows.indices[take]
        self.data = rows.data[take]
        self.scale = rows.scale[chosen]
        self.constant = rows.constant[chosen]
        self.small = (
            self.scale.dtype == np.int64
            and self.data.dtype == np.int64
            and self.scale.max(initial=0) < SMALL
        )
        entry_row = np.repeat(np.arange(n), counts)
        coefficients = sp.csr_array(
            (self.data.astype(np.float64), self.indices, self.indptr), shape=(n, n)
        )
        self.float_matrix = sp.csc_array(
            sp.diags_array(self.scale.astype(np.float64)) - coefficients
        )
        self.abs_float = sp.csr_array(abs(self.float_matrix))
        self.int_matrix: sp.csr_array | None = None
        if self.small:
            diagonal = sp.csr_array(
                (self.scale, np.arange(n), np.arange(n + 1)), shape=(n, n), dtype=np.int64
            )
            self.int_matrix = sp.csr_array(
                diagonal - sp.csr_array((self.data, self.indices, self.indptr), shape=(n, n))
            )
        self._entry_row = entry_row

    def times(self, m: np.ndarray) -> np.ndarray:
        """``A m`` exactly, in Python integers."""
        sums = integer_row_sums(self.indptr, self.indices, self.data, m)
        return self.scale.astype(object) * m - sums

    def verify(self, values: ChainValues) -> bool:
        """Whether ``A m = q b`` holds exactly."""
        m = np.array(values.numerators, dtype=object)
        return bool(np.all(self.times(m) == self.constant.astype(object) * values.denominator))

    def require_proper(self) -> None:
        """Every state must reach a row that leaves Q? (else A is singular): checked on the
        graph, as elimination would meet it as a zero pivot."""
        sums = np.zeros(self.n, dtype=object)
        np.add.at(sums, self._entry_row, self.data.astype(object))
        leaking = np.flatnonzero(self.scale.astype(object) > sums)
        n = self.n
        sources = np.concatenate([self.indices, np.full(len(leaking), n)])
        targets = np.concatenate([self._entry_row, leaking])
        graph = sp.csr_array((np.ones(len(sources)), (sources, targets)), shape=(n + 1, n + 1))
        reached = breadth_first_order(graph, n, directed=True, return_predecessors=False)
        if len(reached) < n + 1:
            raise ValueError("the policy's chain does not leave Q? with probability 1")

    def hadamard_bits(self) -> int:
        """An upper bound on log2 |det A| (Hadamard, by rows and by columns; rounded up)."""
        squares = self.float_matrix.multiply(self.float_matrix)
        rows = float(np.log2(squares.sum(axis=1)).sum()) / 2
        columns = float(np.log2(squares.sum(axis=0)).sum()) / 2
        bound = min(rows, columns)
        return math.ceil(bound + 1e-9 * abs(bound)) + 1


def solve_chain(
    rows: IntegerRows,
    chosen: np.ndarray,
    budget: Budget | None = None,
    progress: Progress | None = None,
) -> ChainValues:
    """The exact values of the chain of the rows ``chosen`` (one per maybe state)."""
    budget = budget if budget is not None else Budget(None)
    progress = progress if progress is not None else Progress(False)
    n = len(chosen)
    if n == 0:
        return ChainValues([], 1)
    if not rows.allowed[chosen].all():
        raise ValueError("the policy takes an excluded choice")
    chain = IntegerChain(rows, chosen, n)
    chain.require_proper()
    try:
        return lift(chain, budget, progress)
    except LiftingStalled:
        progress.report(f"the floats give no accuracy; Fraction elimination of {n} states")
        fractions = rows.fractions()
        values = solve_chain_exact(fractions, chosen.tolist(), n, budget)
        denominator = math.lcm(*(v.denominator for v in values))
        numerators = [v.numerator * (denominator // v.denominator) for v in values]
        return ChainValues(numerators, denominator)


def lift(chain: IntegerChain, budget: Budget, progress: Progress) -> ChainValues:
    """Numeric lifting (see the module docstring); every answer is verified exactly."""
    n = chain.n
    largest = max(abs(v) for v in (*chain.scale.tolist(), *chain.constant.tolist(), 1))
    if largest >= DOUBLE_ROOM:
        raise LiftingStalled(f"numbers of {largest.bit_length()} bits are beyond doubles")
    try:
        factors = splu(chain.float_matrix, **LU_OPTIONS)
    except RuntimeError as e:  # exactly singular in doubles
        raise LiftingStalled(str(e)) from e
    budget.charge_bits(8 * (factors.L.nnz + factors.U.nnz))
    budget.predict(n, float(np.log2(np.abs(factors.U.diagonal())).sum()))
    weights = np.random.default_rng(PROBE_SEED).integers(1, 256, size=n, dtype=np.int64)
    hadamard = chain.hadamard_bits()
    residual: np.ndarray = chain.constant.copy()
    digits: list[np.ndarray] = []
    widths: list[int] = []
    probe = 0
    lifted = 0
    step = 32
    hold = 0
    next_check = 64
    while True:
        size = float(np.abs(residual).max())
        if size == 0:
            values = ChainValues(_assemble(digits, widths, n), 1 << lifted)
            if not chain.verify(values):
                raise AssertionError("an exact dyadic solution failed its verification")
            return values
        z = factors.solve(residual.astype(np.float64))
        if not np.all(np.isfinite(z)):
            raise LiftingStalled("the floating solve overflowed")
        spread = float((chain.abs_float @ np.abs(z)).max())
        room = math.floor(61 - math.log2(size + spread))
        width = min(step, room - room % 8)
        fast = chain.small and residual.dtype == np.int64 and width >= 8
        if not fast:
            width = min(step, 8 * math.floor((61 - math.log2(float(np.abs(z).max()) + 1)) / 8))
            if width < 8:
                raise LiftingStalled("the floating solution is too large to round")
        d = np.rint(np.ldexp(z, width)).astype(np.int64)
        if fast:
            assert chain.int_matrix is not None
            updated = (residual << width) - chain.int_matrix @ d
        else:
            updated = _pack_residual(
                (residual.astype(object) << width) - chain.times(d.astype(object))
            )
        budget.activity = f"stopped lifting a chain of {n} states at {lifted} bits"
        budget.charge_bits(n * width)
        after = float(np.abs(updated).max())
        growth = math.log2((after + 1) / (size + 1))
        if width - growth < 4:  # fewer than 4 bits gained: undo, take smaller steps
            step = width - 8
            hold = 16
            if step < 8:
                raise LiftingStalled(f"no step of 8 bits keeps the residual small ({growth:.0f})")
            continue
        digits.append(d)
        widths.append(width)
        lifted += width
        residual = updated
        hi, lo = d >> 31, d & ((1 << 31) - 1)
        probe = (probe << width) + (int(weights @ hi) << 31) + int(weights @ lo)
        if growth > 2:
            step, hold = max(8, width - 8), 16
        elif hold:
            hold -= 1
        elif growth < 1 and step < 56:
            step += 8
        guaranteed = math.ceil(math.log2(n)) + 3 * hadamard + math.ceil(math.log2(after + 1)) + 2
        progress.report(
            f"a chain of {n} states: {lifted} bits lifted in {len(widths)} steps "
            f"(at most {guaranteed} needed)"
        )
        if lifted >= next_check or lifted >= guaranteed:
            next_check = lifted + max(64, lifted // 4)
            values = _candidate(
                digits, widths, lifted, probe, hadamard, lifted >= guaranteed, budget, progress
            )
            if values is not None:
                if chain.verify(values):
                    return values
                if lifted >= guaranteed:
                    raise AssertionError("the reconstruction within the Hadamard bound failed")


def _pack_residual(values: np.ndarray) -> np.ndarray:
    return _packed(values.tolist())


def _candidate(
    digits: list[np.ndarray],
    widths: list[int],
    lifted: int,
    probe: int,
    hadamard: int,
    bounded: bool,
    budget: Budget,
    progress: Progress,
) -> ChainValues | None:
    """Rationals from the dyadic approximation, or None if it does not determine them yet.

    ``bounded``: the approximation is within 1/(2 H^2) of the values, H = 2^hadamard bounding
    the denominator, so the best approximations with denominator below H are the values.
    Otherwise convergents followed by a huge partial quotient are taken (and verified).
    """
    bound = 1 << hadamard if bounded else None
    if bounded:
        denominator = 1
    else:
        found = convergent(probe, lifted, None)
        if found is None:
            return None
        denominator = found[1]
    progress.report(f"reconstructing {len(digits[0])} values from {lifted} bits")
    budget.activity = f"stopped reconstructing {len(digits[0])} values at {lifted} bits"
    budget.charge_entries(len(digits[0]), denominator.bit_length() if not bounded else lifted)
    approximations = _assemble(digits, widths, len(digits[0]))
    numerators: list[int] = []
    denominators: list[int] = []
    for x in approximations:
        if bound is None:  # the top bits decide whether q x is (nearly) an integer
            precision = min(lifted, denominator.bit_length() + 2 * CONFIDENCE_BITS)
            t = denominator * (x >> (lifted - precision))
            m = (t + (1 << (precision - 1))) >> precision
            if abs(t - (m << precision)) << CONFIDENCE_BITS <= 1 << precision:
                numerators.append(m)
                denominators.append(denominator)
                continue
        t = denominator * x
        m = (t + (1 << (lifted - 1))) >> lifted
        found = convergent(
            t - (m << lifted), lifted, None if bound is None else bound // denominator
        )
        if found is None:
            return None
        a, b = found
        denominator *= b
        numerators.append(m * b + a)
        denominators.append(denominator)
    numerators = [
        m if q == denominator else m * (denominator // q)
        for m, q in zip(numerators, denominators, strict=True)
    ]
    return ChainValues(numerators, denominator)


def convergent(numerator: int, shift: int, bound: int | None) -> tuple[int, int] | None:
    """A convergent p/q of numerator / 2^shift by continued fractions.

    With ``bound``: the last convergent with q <= bound (the best approximation of that size).
    Without: the first convergent followed by a partial quotient of at least 2^CONFIDENCE_BITS,
    or None.
    """
    a, b = numerator, 1 << shift
    h0, k0, h1, k1 = 0, 1, 1, 0
    while True:
        quotient, rest = divmod(a, b)
        h0, k0, h1, k1 = h1, k1, quotient * h1 + h0, quotient * k1 + k0
        if bound is not None and k1 > bound:
            return h0, k0
        if rest == 0:
            if bound is not None or 2 * k1.bit_length() + CONFIDENCE_BITS <= shift:
                return h1, k1
            return None
        a, b = b, rest
        if bound is None and a >> CONFIDENCE_BITS >= b:
            return h1, k1


def _assemble(digits: list[np.ndarray], widths: list[int], n: int, block: int = 1024) -> list[int]:
    """``sum_k d_k 2^(L - L_k)`` per entry, L_k the widths up to step k: carries propagated in
    int64, then each entry's bytes read as one integer."""
    total = sum(widths)
    out: list[int] = []
    for start in range(0, n, block):
        part = slice(start, min(n, start + block))
        size = part.stop - part.start
        buffer = np.zeros((size, total // 8), dtype=np.uint8)
        carry = np.zeros(size, dtype=np.int64)
        offset = total // 8
        for d, width in zip(reversed(digits), reversed(widths), strict=True):
            t = d[part] + carry
            carry = t >> width
            low = (t & ((1 << width) - 1)).astype(">u8")
            nbytes = width // 8
            offset -= nbytes
            buffer[:, offset : offset + nbytes] = low.view(np.uint8).reshape(size, 8)[
                :, 8 - nbytes :
            ]
        out.extend(
            int.from_bytes(buffer[i].tobytes(), "big") + (int(carry[i]) << total)
            for i in range(size)
        )
    return out


def solve_chain_exact(
    rows: Sequence[Row | None], chosen: list[int], k: int, budget: Budget | None = None
) -> list[Fraction]:
    """Solve ``x = P x + b`` over the k maybe states exactly, P and b from the chosen rows.

    Gaussian elimination on the sparse rows of ``I - P`` in reverse Cuthill-McKee order (which
    keeps the fill near the band). A zero pivot means the chain has a closed class inside Q?:
    the policy is not proper, an internal error.
    """
    budget = budget if budget is not None else Budget(None)
    if k == 0:
        return []
    equations: list[dict[int, Fraction]] = []
    rhs: list[Fraction] = []
    for i in range(k):
        row = rows[chosen[i]]
        if row is None:
            raise ValueError("the policy takes an excluded choice")
        coefficients, to_yes = row
        equation = {j: -p for j, p in coefficients.items()}
        equation[i] = equation.get(i, Fraction(0)) + 1
        equations.append(equation)
        rhs.append(to_yes)
    order = _order(equations, k)
    position = [0] * k
    for place, i in enumerate(order):
        position[i] = place
    holders: list[set[int]] = [set() for _ in range(k)]
    for i, equation in enumerate(equations):
        for j in equation:
            if j != i:
                holders[j].add(i)
    for done, i in enumerate(order):
        budget.extrapolate(done, k)
        pivot_row = equations[i]
        pivot = pivot_row.get(i, Fraction(0))
        if pivot == 0:
            raise ValueError("the policy's chain does not leave Q? with probability 1")
        later = [r for r in holders[i] if position[r] > position[i]]
        for r in later:
            row = equations[r]
            factor = row.pop(i) / pivot
            for j, value in pivot_row.items():
                if j == i:
                    continue
                updated = row.get(j, Fraction(0)) - factor * value
                budget.charge(updated)
                if updated:
                    row[j] = updated
                    if j != r:
                        holders[j].add(r)
                else:
                    row.pop(j, None)
                    holders[j].discard(r)
            rhs[r] -= factor * rhs[i]
            budget.charge(rhs[r])
            holders[i].discard(r)
    x = [Fraction(0)] * k
    for i in reversed(order):
        row = equations[i]
        total = rhs[i]
        for j, value in row.items():
            if j != i:
                total -= value * x[j]
        x[i] = total / row[i]
        budget.charge(x[i])
    return x


def _order(equations: list[dict[int, Fraction]], k: int) -> list[int]:
    rows = [i for i, equation in enumerate(equations) for _ in equation]
    cols = [j for equation in equations for j in equation]
    pattern = sp.csr_array((np.ones(len(rows)), (rows, cols)), shape=(k, k))
    symmetric = sp.csr_array(pattern + pattern.T)
    return reverse_cuthill_mckee(symmetric, symmetric_mode=True).tolist()


# ----------------------------------------------------------------------------------------------
# Optimality, exactly


def solve_exact(
    mdp: MDP,
    yes: np.ndarray,
    system: MaybeSystem,
    rows: np.ndarray,
    maximize: bool,
    budget: int | None = None,
) -> ExactSolution:
    """Exact values of the policy ``rows``, improved exactly until no choice is better.

    With a ``budget`` (bits, see :data:`AUTO_EXACT_BUDGET`) it raises :class:`ExactTooCostly`
    instead of running long; without, it reports progress on stderr when it does.
    """
    return improve_exact(integer_rows(mdp, yes, system), system, rows, maximize, budget)


def improve_exact(
    exact: IntegerRows,
    system: MaybeSystem,
    rows: np.ndarray,
    maximize: bool,
    budget: int | None = None,
) -> ExactSolution:
    """Policy iteration on integers from the proper policy ``rows``, switching a state only
    to a strictly better choice; rows not ``allowed`` are never chosen.

    With the values m / q, row r of state i is worth ``(q constant_r + sum_j c_rj m_j) /
    (q scale_r)``: compared with ``m_i / q`` after multiplying both by ``q scale_r``.
    """
    spent = Budget(budget)
    progress = Progress(budget is None)
    chosen = np.asarray(rows, dtype=np.int64).copy()
    improvements = 0
    scale = exact.scale.astype(object)
    while True:
        values = solve_chain(exact, chosen, spent, progress)
        m = np.array(values.numerators, dtype=object)
        spent.charge_bits(len(exact.data) * values.denominator.bit_length())
        worth = exact.constant.astype(object) * values.denominator + exact.products(m)
        current = scale * m[system.row_state]
        better = ((worth > current) if maximize else (worth < current)) & exact.allowed
        if not better.any():
            break
        for i in np.unique(system.row_state[better]).tolist():
            best = int(chosen[i])
            for r in range(int(system.row_start[i]), int(system.row_start[i + 1])):
                if not better[r]:
                    continue
                if best == chosen[i]:
                    best = r
                    continue
                left, right = worth[r] * scale[best], worth[best] * scale[r]
                if (left > right) if maximize else (left < right):
                    best = r
            chosen[i] = best
        improvements += 1
        progress.report(f"improvement round {improvements} switched {better.sum()} choices")
    spent.activity = f"stopped before reducing {len(chosen)} fractions"
    spent.charge_entries(len(chosen), values.denominator.bit_length())
    progress.report(f"reducing {len(chosen)} fractions of {values.denominator.bit_length()} bits")
    return ExactSolution(values.fractions(), chosen, improvements)
