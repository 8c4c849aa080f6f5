"""The MPC's QP in condensed form, solved by DAQP (a dual active-set method on dense data).

``CondensedHorizon`` eliminates the states of ``ShrinkingHorizonQp`` once per plant: the
dynamics rows (14) give every state as a linear map of the state x(k) a period starts from
and of the other variables (moves, epigraph s, slacks), Phi and Gamma of the prediction
(17)-(24) over the whole horizon. A move a(j) acts on x(j..K) the same way at every period
k < j, so the map is computed once, and A and P are multiplied by it once. A period then
only slices: its free variables, those that no single-variable row pins, are a contiguous
block of columns, its rows are the rows of A that still hold a free variable, and the
objective's values that change per period (the dissipation on the speeds, (25)) enter as a
low-rank correction. Whatever rows or objective terms the sparse QP holds are carried over.
Rows on one free variable become DAQP's simple bounds (the move box (28), the slacks), and
identical rows one constraint (in a hard try, the two speed bound rows (29) of a speed).
What of this follows from which variables are pinned and which rows bound, the period's
pattern, is built with the map for every period (hard and soft): a period fills in values.
``daqp_solver`` solves the condensed QPs.
"""

from dataclasses import dataclass, replace

import numpy as np
from scipy import sparse
from scipy.linalg import solve_triangular

DAQP_INF = 1e30
ACTIVE, LOWER, IMMUTABLE = 1, 2, 4        # DAQP's constraint sense bits
# DAQP needs H positive definite; s and the slacks carry a linear cost only. In the QP's
# scaled units (s ~ 1, moves ~ 0.1) this curvature changes J by under 1e-5 relative; at
# 1e-9 instead, H's condition number made DAQP cycle on a few QPs at alpha = 0.01 and take
# 5x longer (``./crane bench``).
REGULARIZATION = 1e-6
ZERO = 1e-13                               # coefficients below this (relative) are absent
FEASIBILITY = 1e-9                         # rows without free variables, in row units


@dataclass(frozen=True)
class CondensedQp:
    """min y'Hy/2 + f'y, bounds on y and lower <= C y <= upper; z = offset + basis y.

    ``keys`` name each DAQP constraint by what it came from (a column of the condensing
    map for a simple bound; the number of columns plus a row of A otherwise, the first of
    the identical rows it stands for), so that an active set carries over to the next
    period's QP.
    """

    h: np.ndarray
    f: np.ndarray
    c: np.ndarray
    upper: np.ndarray          # simple bounds first, then the rows of C (DAQP's layout)
    lower: np.ndarray
    sense: np.ndarray
    keys: np.ndarray
    offset: np.ndarray
    basis: np.ndarray
    feasible: bool             # False when a row without free variables is violated

    def expand(self, y: np.ndarray) -> np.ndarray:
        """Return z of the sparse QP for the condensed variables y."""
        return self.offset + self.basis @ y


@dataclass(frozen=True)
class _Pattern:
    """What a period's QP takes from which variables are pinned and which rows are bounded.

    The values (the pins, the bounds, the objective) are filled in per period. ``rows`` are
    the rows of A that a period reads: first the constraint rows, grouped (rows on one free
    variable by that variable, rows on several by their coefficients: identical rows become
    one DAQP constraint), then the bounded rows without free variables, only checked.
    """

    free: slice                # the free columns of the condensing map
    pins: np.ndarray           # the row whose bound pins each fixed column's variable
    pin_singles: np.ndarray    # ... as an index of the single-variable rows
    fixed: np.ndarray          # the fixed columns of the map
    rows: np.ndarray
    grouped: int               # the constraint rows are rows[:grouped]
    single: np.ndarray         # the single-variable constraint rows, and their columns
    single_columns: np.ndarray
    general: np.ndarray        # the rows on several free variables, by group
    group: np.ndarray          # ... and the group of each
    first: np.ndarray          # the first row of each group, in ``general``
    starts: np.ndarray         # where each group starts in rows[:grouped]
    slots: np.ndarray          # each group's DAQP constraint
    keys: np.ndarray
    # the values, from the plant's A and P:
    pin_coefficients: np.ndarray
    gram_fixed: np.ndarray     # the objective's coupling of free and fixed columns
    coefficients: np.ndarray   # of the free variable (a single-variable row), else 1
    c: np.ndarray


class CondensedHorizon:
    """The map from (x(k), other variables) to z, and A and P through it, for one plant.

    ``a`` and ``p_upper`` are the sparse QP's (P's values: those that do not change per
    period), ``states[i]`` the columns of x(i), ``dynamics_rows[i - 1]`` the rows of (14)
    that give x(i). At period k the rows of stages i > k hold. ``prepare`` builds a period's
    pattern ahead from sample bounds; a period whose pattern was not prepared builds it.
    """

    def __init__(self, a: sparse.csc_matrix, p_upper: sparse.csc_matrix, states: np.ndarray,
                 dynamics_rows: np.ndarray):
        n = a.shape[1]
        moves = states.shape[0] - 1
        is_state = np.zeros(n, dtype=bool)
        is_state[states.ravel()] = True
        self.states = states
        self.others = others = np.flatnonzero(~is_state)
        n_x, n_o = 4 * (moves + 1), len(others)
        dynamics = a[dynamics_rows.ravel()].toarray()
        later = states[1:].ravel()
        coupling = dynamics[:, later]
        if np.any(np.triu(coupling, 1)):
            raise ValueError('the dynamics rows do not give the states stage by stage')
        # right-hand sides: the other variables, and x(k) entering the rows of stage k + 1
        rhs = np.zeros((4 * moves, n_o + 4 * moves))
        rhs[:, :n_o] = -dynamics[:, others]
        for k in range(moves):
            rhs[4 * k:4 * k + 4, n_o + 4 * k:n_o + 4 * k + 4] = -dynamics[4 * k:4 * k + 4,
                                                                          states[k]]
        response = solve_triangular(coupling, rhs, lower=True)
        # columns: x(k) for each k (Phi), the others through the dynamics (Gamma), and the
        # others alone (a past move, whose dynamics rows no longer hold)
        basis = np.zeros((n, n_x + 2 * n_o))
        basis[states.ravel(), np.arange(n_x)] = 1.0
        basis[np.ix_(later, np.arange(4 * moves))] += response[:, n_o:]
        basis[later, n_x:n_x + n_o] = response[:, :n_o]
        basis[others, n_x + np.arange(n_o)] = 1.0
        basis[others, n_x + n_o + np.arange(n_o)] = 1.0
        touching = dynamics[:, others] != 0.0
        stage = np.where(touching.any(axis=0), np.argmax(touching, axis=0) // 4 + 1, 0)
        self._stage = stage                  # the stage each other variable enters, 0: none
        self._through = n_x + np.arange(n_o)
        self._alone = np.where(stage > 0, n_x + n_o + np.arange(n_o), self._through)
        self.basis = basis
        self._basis_by_column = np.asfortranarray(basis)   # a period's free block: one slice
        self._a = a.tocsr()
        ab = np.asarray(self._a @ basis)
        self._nonzero = np.abs(ab) > ZERO * np.max(np.abs(ab))
        ab[~self._nonzero] = 0.0
        self._ab = ab
        tail = np.cumsum(self._nonzero[:, ::-1], axis=1)[:, ::-1]   # nonzeros from column j on
        self._tail = np.hstack([tail, np.zeros((len(tail), 1), dtype=tail.dtype)])
        counts = np.diff(self._a.indptr)
        self._single_rows = np.flatnonzero(counts == 1)
        self._single_var = self._a.indices[self._a.indptr[self._single_rows]]
        self._single_coef = self._a.data[self._a.indptr[self._single_rows]]
        self._p_rows = p_upper.indices
        self._p_columns = np.repeat(np.arange(n), np.diff(p_upper.indptr))
        self._p_reference = p_upper.data.copy()
        full = (p_upper + sparse.triu(p_upper, k=1).T).tocsr()
        touched = np.unique(full.indices)
        self._gram = basis[touched].T @ (full[touched][:, touched] @ basis[touched])
        self._probe = np.random.default_rng(0).uniform(1.0, 2.0, basis.shape[1])
        self._patterns: dict[tuple, _Pattern] = {}

    @property
    def key_count(self) -> int:
        """Return the number of constraint keys: the map's columns and A's rows."""
        return self.basis.shape[1] + self._a.shape[0]

    def _pattern_key(self, k: int, low: np.ndarray, high: np.ndarray):
        pin_low = low[self._single_rows]
        pinned = (pin_low == high[self._single_rows]) & np.isfinite(pin_low)
        bounded = np.isfinite(low) | np.isfinite(high)
        return (k, pinned.tobytes(), bounded.tobytes()), pinned, bounded

    def prepare(self, k: int, low: np.ndarray, high: np.ndarray) -> None:
        """Build ahead the pattern of period k's QPs with bounds like ``low``, ``high``."""
        key, pinned, bounded = self._pattern_key(k, low, high)
        self._patterns[key] = self._pattern(k, pinned, bounded)

    def _pattern(self, k: int, pinned: np.ndarray, bounded: np.ndarray) -> _Pattern:
        pin_rows = self._single_rows[pinned]
        # the row that pins each variable (of several, the last, as an assignment would)
        pin_of = np.full(self.basis.shape[0], -1)
        pin_of[self._single_var[pinned]] = np.arange(len(pin_rows))
        other_fixed = pin_of[self.others] >= 0
        column = np.where(self._stage > k, self._through, self._alone)
        free = column[~other_fixed]
        contiguous = len(free) > 0 and free[-1] - free[0] + 1 == len(free)
        if not contiguous:
            raise ValueError(f'the free variables of period {k} are not one block of columns')
        free = slice(int(free[0]), int(free[-1]) + 1)
        width = free.stop - free.start
        fixed = np.concatenate([4 * k + np.arange(4), column[other_fixed]])
        pin = pin_of[np.concatenate([self.states[k], self.others[other_fixed]])]
        if np.any(pin[:4] < 0):
            raise ValueError(f'x({k}) is not pinned')
        per_row = self._tail[:, free.start] - self._tail[:, free.stop]
        single = np.flatnonzero((per_row == 1) & bounded)
        variable = np.argmax(self._nonzero[single][:, free], axis=1)
        by_variable = np.argsort(variable, kind='stable')
        single, variable = single[by_variable], variable[by_variable]
        single_starts = np.flatnonzero(np.diff(variable, prepend=-1))
        general = np.flatnonzero((per_row > 1) & bounded)
        c = self._ab[general][:, free]
        # identical rows by a fingerprint, checked: rows that differ are never merged
        _, first, group = np.unique(c @ self._probe[free], return_index=True,
                                    return_inverse=True)
        if not np.array_equal(c, c[first[group]]):
            first = group = np.arange(len(general))
        order = np.argsort(first)            # the groups in the order of their first rows
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        group = rank[group]
        by_group = np.argsort(group, kind='stable')
        general_starts = np.flatnonzero(np.diff(group[by_group], prepend=-1))
        rows = np.concatenate([single, general[by_group],
                               np.flatnonzero((per_row == 0) & bounded)])
        pin_singles = np.flatnonzero(pinned)[pin]
        structure = dict(
            free=free, pins=pin_rows[pin], pin_singles=pin_singles, fixed=fixed, rows=rows,
            grouped=len(single) + len(general), single=single,
            single_columns=free.start + variable, general=general[by_group],
            group=group[by_group], first=general_starts,
            starts=np.concatenate([single_starts, len(single) + general_starts]),
            slots=np.concatenate([variable[single_starts], width + np.arange(len(order))]),
            keys=np.concatenate([np.arange(free.start, free.stop),
                                 self.basis.shape[1] + general[first[order]]]))
        return _Pattern(**structure, **self._values(structure))

    def _values(self, structure) -> dict:
        """Return the values of a pattern: what A and P of this plant give its indices."""
        free = structure['free']
        return dict(
            pin_coefficients=self._single_coef[structure['pin_singles']],
            gram_fixed=self._gram[free][:, structure['fixed']],
            coefficients=np.concatenate([
                self._ab[structure['single'], structure['single_columns']],
                np.ones(len(structure['general']))]),
            c=np.ascontiguousarray(self._ab[structure['general'][structure['first']]][:, free]))

    def take_patterns(self, other: 'CondensedHorizon') -> None:
        """Take the patterns of ``other``, the horizon of the plant before a parameter step.

        Which rows pin, bound or hold a free variable does not change with the values, so
        the patterns are kept and only their values taken from this plant (15 ms for a
        move's, where building them took 80 ms). Unless that is so, or rows merged as
        identical still are, they are built again when a period needs them.
        """
        if not np.array_equal(self._nonzero, other._nonzero):
            return
        for key, pattern in other._patterns.items():
            values = self._values(pattern.__dict__)
            free = pattern.free
            merged = self._ab[pattern.general][:, free]
            if np.array_equal(merged, values['c'][pattern.group]):
                self._patterns[key] = replace(pattern, **values)

    def condense(self, k: int, p_data: np.ndarray, q: np.ndarray, low: np.ndarray,
                 high: np.ndarray) -> CondensedQp:
        """Condense period k's QP: P's values ``p_data`` (its pattern), q, and row bounds."""
        key, pinned, bounded = self._pattern_key(k, low, high)
        pattern = self._patterns.get(key) or self._pattern(k, pinned, bounded)
        free = pattern.free
        fixed_values = low[pattern.pins] / pattern.pin_coefficients
        basis = self._basis_by_column[:, free]
        offset = self._basis_by_column[:, pattern.fixed] @ fixed_values
        h = self._gram[free, free].copy()
        f = pattern.gram_fixed @ fixed_values + q @ basis
        # P's values that differ from the ones condensed once (the speeds' dissipation)
        change = p_data - self._p_reference
        entries = np.flatnonzero(change)
        if len(entries):
            rows, columns = self._p_rows[entries], self._p_columns[entries]
            weights = change[entries] * np.where(rows == columns, 0.5, 1.0)
            left, right = self.basis[rows, free], self.basis[columns, free]
            correction = left.T @ (weights[:, None] * right)
            h += correction + correction.T
            f += left.T @ (weights * offset[columns]) + right.T @ (weights * offset[rows])
        h.flat[::h.shape[0] + 1] += REGULARIZATION
        shift = (self._a @ offset)[pattern.rows]
        low, high = low[pattern.rows] - shift, high[pattern.rows] - shift
        grouped = pattern.grouped
        feasible = bool(np.all(low[grouped:] <= FEASIBILITY)
                        and np.all(high[grouped:] >= -FEASIBILITY))
        # a row's bounds on its free variable (on C y for the rows of C, coefficient 1)
        coefficients = pattern.coefficients
        side_a, side_b = high[:grouped] / coefficients, low[:grouped] / coefficients
        positive = coefficients > 0.0
        count = len(pattern.keys)
        upper, lower = np.full(count, DAQP_INF), np.full(count, -DAQP_INF)
        if grouped:
            upper[pattern.slots] = np.minimum(
                np.minimum.reduceat(np.where(positive, side_a, side_b), pattern.starts),
                DAQP_INF)
            lower[pattern.slots] = np.maximum(
                np.maximum.reduceat(np.where(positive, side_b, side_a), pattern.starts),
                -DAQP_INF)
        width = free.stop - free.start
        sense = np.zeros(count, dtype=np.int32)
        sense[width:][lower[width:] == upper[width:]] = ACTIVE | IMMUTABLE
        return CondensedQp(h=h, f=f, c=pattern.c, upper=upper, lower=lower, sense=sense,
                           keys=pattern.keys, offset=offset, basis=basis, feasible=feasible)
