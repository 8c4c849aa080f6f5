"""The MPC's QP in condensed form, solved by DAQP (a dual active-set method on dense data).

``condense`` eliminates the states from any QP posed as ``ShrinkingHorizonQp`` poses it
(min z'Pz/2 + q'z, low <= A z <= high): variables fixed by single-variable equality rows
(the past, the measurement, closed slacks) are substituted, and the states left are solved
for through the equality rows that hold them (the dynamics (14)). What remains are the free
moves a(k+1..K), the epigraph s and the open slacks, with the objective and every other row
of the sparse QP carried over, whatever they hold.
"""

from dataclasses import dataclass
import time as clock

import daqp
import numpy as np
from scipy import sparse
from scipy.sparse.linalg import splu

DAQP_INF = 1e30
ACTIVE, LOWER, IMMUTABLE = 1, 2, 4        # DAQP's constraint sense bits
# DAQP needs H positive definite; s and the speed and swing slacks carry a linear cost only.
# In the QP's scaled units (moves ~ 0.1, s ~ 1) this curvature changes the objective by
# well under 1e-8.
REGULARIZATION = 1e-9
ZERO = 1e-13                               # coefficients below this (relative) are absent
STATUS = {1: 'solved', 2: 'solved', -1: 'primal infeasible',
          -4: 'maximum iterations reached'}


@dataclass(frozen=True)
class CondensedQp:
    """min y'Hy/2 + f'y + constant, bounds on y and low <= C y <= high; z = offset + basis y.

    ``bound_keys``/``row_keys`` name each DAQP constraint by what it came from (a variable
    of z for a simple bound, -1 - its index; a row of A otherwise), so that an active set
    carries over to the next period's QP.
    """

    h: np.ndarray
    f: np.ndarray
    constant: float
    c: np.ndarray
    upper: np.ndarray          # simple bounds first, then the rows of C (DAQP's layout)
    lower: np.ndarray
    sense: np.ndarray
    keys: np.ndarray
    offset: np.ndarray
    basis: np.ndarray
    feasible: bool             # False when a row of fixed variables only is violated

    def expand(self, y: np.ndarray) -> np.ndarray:
        """Return z of the sparse QP for the condensed variables y."""
        return self.offset + self.basis @ y


def _row_counts(a: sparse.csr_matrix) -> tuple[np.ndarray, np.ndarray]:
    nonzero = a.copy()
    nonzero.data = (np.abs(nonzero.data) > 0.0).astype(float)
    return np.asarray(nonzero.sum(axis=1)).ravel(), nonzero


def condense(p_upper: sparse.csc_matrix, q: np.ndarray, a: sparse.csc_matrix,
             low: np.ndarray, high: np.ndarray, eliminable: np.ndarray,
             tolerance: float = 1e-9) -> CondensedQp:
    """Condense the QP; ``eliminable`` marks the variables that may be solved for (states)."""
    n = a.shape[1]
    a_csr = a.tocsr()
    counts, nonzero = _row_counts(a_csr)
    equal = (low == high) & np.isfinite(low)
    pins = np.flatnonzero(equal & (counts == 1))
    fixed = np.zeros(n, dtype=bool)
    offset = np.zeros(n)
    pin_rows = a_csr[pins]
    pinned = pin_rows.indices[np.abs(pin_rows.data) > 0.0]
    fixed[pinned] = True
    offset[pinned] = low[pins] / pin_rows.data[np.abs(pin_rows.data) > 0.0]
    dependent = eliminable & ~fixed
    free = np.flatnonzero(~fixed & ~dependent)
    linking = equal & (counts > 1)
    touches = np.asarray(nonzero[:, np.flatnonzero(dependent)].sum(axis=1)).ravel() > 0
    solved_by = np.flatnonzero(linking & touches)
    if len(solved_by) != dependent.sum():
        raise ValueError(f'{len(solved_by)} equality rows cannot eliminate '
                         f'{int(dependent.sum())} states')
    basis = np.zeros((n, len(free)))
    basis[free, np.arange(len(free))] = 1.0
    if len(solved_by):
        rows = a_csr[solved_by]
        columns = np.flatnonzero(dependent)
        lu = splu(rows[:, columns].tocsc())
        rhs = low[solved_by] - rows[:, np.flatnonzero(fixed)] @ offset[fixed]
        solution = lu.solve(np.column_stack([rhs, -(rows[:, free].toarray())]))
        offset[columns] = solution[:, 0]
        basis[columns] = solution[:, 1:]
    # objective: z'Pz/2 + q'z with z = offset + basis y
    p_full = (p_upper + sparse.triu(p_upper, k=1).T).tocsr()
    p_basis = p_full @ basis
    h = basis.T @ p_basis
    h[np.diag_indices_from(h)] += REGULARIZATION
    p_offset = p_full @ offset
    f = basis.T @ (p_offset + q)
    constant = float(0.5 * offset @ p_offset + q @ offset)
    # the other rows: constant ones are checked, single-variable ones are simple bounds
    other = np.flatnonzero(~np.isin(np.arange(len(low)), np.concatenate([pins, solved_by]))
                           & (np.isfinite(low) | np.isfinite(high)))
    c_all = np.asarray(a_csr[other] @ basis)
    shift = a_csr[other] @ offset
    c_low, c_high = low[other] - shift, high[other] - shift
    scale = np.max(np.abs(c_all), initial=0.0)
    present = np.abs(c_all) > ZERO * scale
    c_all[~present] = 0.0
    per_row = present.sum(axis=1)
    empty = per_row == 0
    feasible = bool(np.all(c_low[empty] <= tolerance) and np.all(c_high[empty] >= -tolerance))
    bound_upper = np.full(len(free), DAQP_INF)
    bound_lower = np.full(len(free), -DAQP_INF)
    single = np.flatnonzero(per_row == 1)
    variable = np.argmax(present[single], axis=1)
    coefficient = c_all[single, variable]
    side_a, side_b = c_high[single] / coefficient, c_low[single] / coefficient
    upper = np.where(coefficient > 0.0, side_a, side_b)
    lower = np.where(coefficient > 0.0, side_b, side_a)
    np.minimum.at(bound_upper, variable, np.minimum(upper, DAQP_INF))
    np.maximum.at(bound_lower, variable, np.maximum(lower, -DAQP_INF))
    general = np.flatnonzero(per_row > 1)
    sense = np.zeros(len(free) + len(general), dtype=np.int32)
    sense[len(free):][c_low[general] == c_high[general]] = ACTIVE | IMMUTABLE
    return CondensedQp(
        h=h, f=f, constant=constant, c=np.ascontiguousarray(c_all[general]),
        upper=np.concatenate([bound_upper, np.minimum(c_high[general], DAQP_INF)]),
        lower=np.concatenate([bound_lower, np.maximum(c_low[general], -DAQP_INF)]),
        sense=sense, keys=np.concatenate([-1 - free, other[general]]),
        offset=offset, basis=basis, feasible=feasible)


@dataclass(frozen=True)
class DaqpResult:
    """A DAQP solve of a condensed QP, in the sparse QP's variables."""

    z: np.ndarray | None
    status: str
    iterations: int
    seconds: float             # condensing and DAQP
    solver_seconds: float      # DAQP's own set-up and solve
    objective: float


class DaqpSolver:
    """Solves condensed QPs one after the other, each warm-started from the last active set."""

    def __init__(self, eliminable: np.ndarray, primal_tolerance: float):
        self.eliminable = eliminable
        self.primal_tolerance = primal_tolerance
        self._active_keys = np.zeros(0, dtype=int)
        self._active_lower = np.zeros(0, dtype=bool)

    def solve(self, p_upper, q, a, low, high, max_iter: int) -> DaqpResult:
        """Condense and solve; the time counts condensing and DAQP's own set-up and solve."""
        started = clock.perf_counter()
        qp = condense(p_upper, q, a, low, high, self.eliminable)
        if not qp.feasible:
            return DaqpResult(None, 'primal infeasible', 0, clock.perf_counter() - started,
                              0.0, np.inf)
        sense = qp.sense.copy()
        order = np.argsort(self._active_keys)
        found = np.searchsorted(self._active_keys, qp.keys, sorter=order)
        found = np.minimum(found, max(len(order) - 1, 0))
        if len(order):
            match = self._active_keys[order[found]] == qp.keys
            at_lower = self._active_lower[order[found]]
            bounded = np.where(at_lower, qp.lower > -DAQP_INF, qp.upper < DAQP_INF)
            carried = match & bounded & (sense & IMMUTABLE == 0)
            sense[carried] = ACTIVE | np.where(at_lower[carried], LOWER, 0)
        x, fval, exitflag, info = daqp.solve(qp.h, qp.f, qp.c, qp.upper, qp.lower, sense,
                                             primal_tol=self.primal_tolerance,
                                             iter_limit=max_iter)
        iterations = int(info['iterations'])
        solver_seconds = info['setup_time'] + info['solve_time']
        if exitflag == -6:       # the carried-over active set was dependent: start cold
            x, fval, exitflag, info = daqp.solve(qp.h, qp.f, qp.c, qp.upper, qp.lower,
                                                 qp.sense, primal_tol=self.primal_tolerance,
                                                 iter_limit=max(max_iter - iterations, 1))
            iterations += int(info['iterations'])
            solver_seconds += info['setup_time'] + info['solve_time']
        seconds = clock.perf_counter() - started
        status = STATUS.get(exitflag, f'daqp exit flag {exitflag}')
        if exitflag not in (1, 2):
            return DaqpResult(None, status, iterations, seconds, solver_seconds, np.inf)
        multipliers = np.asarray(info['lam'])
        active = multipliers != 0.0
        self._active_keys = qp.keys[active]
        self._active_lower = multipliers[active] < 0.0
        return DaqpResult(qp.expand(np.asarray(x)), status, iterations, seconds,
                          solver_seconds, float(fval) + qp.constant)
