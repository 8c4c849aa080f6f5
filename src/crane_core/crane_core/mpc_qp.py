"""The MPC's QP over the whole move in absolute time, and its solvers (OSQP or DAQP).

The past is pinned by bounds, so the matrices keep the shape ``qp_structure`` gives them while
the horizon shrinks: each period updates bounds and P's speed values and warm-starts OSQP on
the sparse QP or DAQP on its condensed form. Scaling, end game and softening, with the
measurements behind them: docs/mpc-numerics.md.
"""

from dataclasses import dataclass
import signal

import numpy as np
import osqp
from scipy import sparse

from crane_core.config import CraneConfig, PlantParams, replace
from crane_core.daqp_solver import DaqpSolver
from crane_core.qp_condensed import CondensedHorizon
from crane_core.qp_structure import (constraint_rows, Layout, objective_matrix,
                                     TERMINAL_CONDITIONS)

SOLVED = ('solved', 'solved inaccurate')
TERMINAL_BAND = 1e-3        # hard terminal box, in terminal tolerances
END_GAME_MOVES = 8
END_GAME_TOLERANCE = 1e-4   # absolute, in row units, before polishing
END_GAME_RHO = 0.01
SHORT_HARD_ITERATIONS = 300  # with fewer moves than conditions, how long the hard try may run
SQUARE_HARD_ITERATIONS = 1500   # ... with as many (a unique solution, ill-conditioned)
SHORT_MISS_WEIGHT = 2e-2     # there a miss of one tolerance costs 1 % of its l1 penalty
MIN_SWING_WEIGHT = 1e-6     # s keeps a cost at alpha = 1 so that it is unique (polishing)


def solve_passing_interrupts(solver: osqp.OSQP):
    """Solve, and pass on a SIGINT that arrived while OSQP iterated.

    OSQP catches SIGINT during a solve and returns "interrupted"; raised again, the signal
    reaches the process's own handler (a KeyboardInterrupt, or a node's stop flag).
    """
    result = solver.solve(raise_error=False)
    if result.info.status_val == osqp.SolverStatus.OSQP_SIGINT:
        signal.raise_signal(signal.SIGINT)
    return result


@dataclass(frozen=True)
class RecordedQp:
    """One QP as OSQP was given it (scaled): min z'Pz/2 + q'z, low <= A z <= high."""

    p_upper: sparse.csc_matrix
    q: np.ndarray
    a: sparse.csc_matrix
    low: np.ndarray
    high: np.ndarray
    objective: float
    status: str


@dataclass(frozen=True)
class Solution:
    """A solver's result in the problem's own units (time: condensing included for DAQP)."""

    z: np.ndarray | None
    status: str
    iterations: int
    solve_time_s: float
    softened: bool


class ShrinkingHorizonQp:
    """The fixed-structure QP of one move and the OSQP or DAQP workspace that solves it."""

    def __init__(self, config: CraneConfig, alpha: float, speed_range: tuple[float, float],
                 distance: float):
        self.config = config
        self.moves = moves = config.control_moves
        self.layout = lay = Layout(moves)
        self.qp_log: list[RecordedQp] | None = None
        self._speed_range = speed_range
        self._alpha = alpha
        self._distance = distance
        tol = config.metrics
        state_units = np.array([tol.position_tolerance, tol.velocity_tolerance,
                                tol.swing_tolerance,
                                tol.swing_tolerance * config.plant.natural_frequency])
        self.rows, a_rows, row_units = constraint_rows(config, lay, state_units)
        p_upper = objective_matrix(config, lay, alpha, distance)

        self._scale = np.ones(lay.size)                    # z = scale * (what OSQP sees)
        swing_unit = config.limits.a_max / config.plant.g
        self._scale[lay.x[:, 2:].ravel()] = swing_unit
        self._scale[lay.s] = swing_unit
        self._scale[lay.miss] = state_units
        self._scale[lay.sigma_v] = tol.velocity_tolerance
        self._scale[lay.sigma_theta] = tol.swing_tolerance
        self._row_scale = 1.0 / row_units
        self._state_units = state_units
        self._a = self._scaled(a_rows)
        columns = np.repeat(np.arange(lay.size), np.diff(p_upper.indptr))
        self._p_pattern = p_upper
        self._p_columns = columns
        # an entry off the diagonal stands for two of P
        self._p_weight = np.where(p_upper.indices == columns, 0.5, 1.0)
        self._p_scale = self._scale[p_upper.indices] * self._scale[columns]

        def diagonal_index(column):
            start, end = p_upper.indptr[column], p_upper.indptr[column + 1]
            return start + int(np.flatnonzero(p_upper.indices[start:end] == column)[0])
        self._speed_p_index = np.array([diagonal_index(c) for c in lay.x[:, 1]])
        self._miss_p_index = np.array([diagonal_index(c) for c in lay.miss])
        self._p_base = self._base_values(p_upper)

        self._q_base = np.zeros(lay.size)
        self._q_base[lay.s] = max(1.0 - alpha, MIN_SWING_WEIGHT)
        self._q_base[lay.miss] = config.mpc.terminal_penalty
        self._q_base[[lay.sigma_v, lay.sigma_theta]] = config.mpc.constraint_penalty
        self._solver = self._daqp = None
        if config.mpc.solver == 'daqp':
            self._daqp = DaqpSolver(self.condensed_horizon(), config.mpc.tolerance)
            return
        self._solver = osqp.OSQP()
        n_rows = self._a.shape[0]
        scaled_p = p_upper.copy()
        scaled_p.data = scaled_p.data * self._p_scale
        # a copy: OSQP overwrites the data of A on update, and recorded QPs keep theirs
        self._solver.setup(scaled_p, self._q_base * self._scale, self._a.copy(),
                           np.full(n_rows, -np.inf), np.full(n_rows, np.inf),
                           eps_abs=config.mpc.tolerance, eps_rel=config.mpc.tolerance,
                           max_iter=config.mpc.max_iterations, polishing=False,
                           polish_refine_iter=10, warm_starting=True, verbose=False)

    def condensed_horizon(self, before: CondensedHorizon | None = None) -> CondensedHorizon:
        """Condense the scaled QP (P's values without the per-period dissipation) for DAQP.

        Each period's pattern of the hard try is built here (which rows pin or bound does not
        depend on the measured state or the applied moves), a soft one when a period first
        needs it; after a parameter step they are taken from the horizon ``before`` it with
        this plant's values.
        """
        reference = self._p_pattern.copy()
        reference.data = self._p_base * self._p_scale
        horizon = CondensedHorizon(self._a, reference, self.layout.x, self.rows.dynamics)
        if before is not None:
            horizon.take_patterns(before)
            return horizon
        state, applied = np.zeros(4), np.zeros(self.moves)
        for k in range(self.moves):        # the soft ones, seldom needed, when they are
            low, high = self.bounds(k, state, applied, False)
            horizon.prepare(k, low * self._row_scale, high * self._row_scale)
        return horizon

    @property
    def variable_scale(self) -> np.ndarray:
        """Return the unit of each variable: z = variable_scale * (OSQP's variables)."""
        return self._scale

    @property
    def row_scale(self) -> np.ndarray:
        """Return one over each row's unit: OSQP's rows = row_scale * (the rows in SI)."""
        return self._row_scale

    def _scaled(self, a_rows: sparse.csc_matrix) -> sparse.csc_matrix:
        scaled = (sparse.diags(self._row_scale) @ a_rows @ sparse.diags(self._scale)).tocsc()
        scaled.sort_indices()
        return scaled

    def _base_values(self, p_upper: sparse.csc_matrix) -> np.ndarray:
        values = p_upper.data.copy()
        # less the pattern's placeholder; energy_terms adds the dissipation per period to what
        # stays (E_mech of v(K)): overwriting it made P indefinite, which DAQP refuses
        values[self._speed_p_index] -= 1.0
        return values

    def set_plant(self, plant: PlantParams) -> None:
        """Plan with new plant parameters from now on (a measured rope length or mass).

        The dynamics rows (G, H of the rope length) and E_mech (masses, length) change values,
        not shape: OSQP takes them as an update, without a new set-up; DAQP's condensing map
        is made again (its active set carries over) and its periods' patterns take the new
        values (building them anew cost 80 ms, most of a period).
        """
        self.config = replace(self.config, plant=plant)
        a_new = self._scaled(constraint_rows(self.config, self.layout, self._state_units)[1])
        p_new = objective_matrix(self.config, self.layout, self._alpha, self._distance)
        if not (np.array_equal(a_new.indices, self._a.indices)
                and np.array_equal(p_new.indices, self._p_pattern.indices)):
            raise ValueError('new plant parameters changed the structure of the QP')
        self._a, self._p_base = a_new, self._base_values(p_new)
        if self._daqp is not None:
            self._daqp.horizon = self.condensed_horizon(before=self._daqp.horizon)
        else:
            self._solver.update(Ax=a_new.data)

    def bounds(self, k: int, state: np.ndarray, applied: np.ndarray,
               soft: bool) -> tuple[np.ndarray, np.ndarray]:
        """Return l and u (unscaled rows) at instant k for the measured relative state."""
        cfg = self.config
        n_rows = self._a.shape[0]
        low, high = np.full(n_rows, -np.inf), np.full(n_rows, np.inf)
        low[self.rows.dynamics[k:]] = high[self.rows.dynamics[k:]] = 0.0   # future dynamics
        low[self.rows.state[:k]] = high[self.rows.state[:k]] = 0.0         # past: pinned
        low[self.rows.state[k]] = high[self.rows.state[k]] = state          # measurement
        v_low, v_high = self._speed_range
        low[self.rows.speed_low[k + 1:-1]] = v_low       # v(K) = 0 is a terminal condition
        high[self.rows.speed_high[k + 1:-1]] = v_high
        high[self.rows.epigraph[k + 1:, 0]] = 0.0
        low[self.rows.epigraph[k + 1:, 1]] = 0.0
        high[self.rows.swing_limit] = cfg.limits.theta_max
        band = TERMINAL_BAND / self._row_scale[self.rows.terminal]
        if soft:
            high[self.rows.terminal_soft[:, 0]] = band
            low[self.rows.terminal_soft[:, 1]] = -band
        else:
            low[self.rows.terminal], high[self.rows.terminal] = -band, band
        low[self.rows.move[:k]] = high[self.rows.move[:k]] = applied[:k]
        low[self.rows.move[k:]] = -cfg.limits.a_max
        high[self.rows.move[k:]] = cfg.limits.a_max
        low[self.rows.slack] = 0.0
        high[self.rows.slack] = np.inf if soft else 0.0
        return low, high

    def energy_terms(self, k: int, reference_speed: np.ndarray, friction_power):
        """Return P values and q of the friction dissipation around ``reference_speed``.

        Trapezoid rule over v(k)..v(K); v(k) is measured, so only v(k+1)..v(K) carry cost.
        The Coulomb term is linear on the move's side of zero and enters q alone.
        """
        weights = np.full(self.moves + 1, self.config.timing.t_c)
        weights[:k + 1] = 0.0
        weights[self.moves] *= 0.5
        slope, curvature = friction_power(reference_speed)
        p_data = self._p_base.copy()
        p_data[self._speed_p_index] += self._alpha * weights * curvature
        q = self._q_base.copy()
        q[self.layout.x[:, 1]] += self._alpha * weights * (slope - curvature * reference_speed)
        return p_data, q

    def solve(self, k: int, state: np.ndarray, applied: np.ndarray, p_data: np.ndarray,
              q: np.ndarray, warm: np.ndarray | None, soft: bool,
              iteration_bound: int) -> Solution:
        """Solve the period's QP with at most ``iteration_bound`` solver iterations."""
        moves_left = self.moves - k
        if soft and moves_left <= TERMINAL_CONDITIONS:
            # No more moves than terminal conditions: least squares on the misses
            # (docs/mpc-numerics.md, "Softening"); no l1 term.
            p_data, q = p_data.copy(), q.copy()
            p_data[self._miss_p_index] = (SHORT_MISS_WEIGHT * self.config.mpc.terminal_penalty
                                          / self._state_units)
            q[self.layout.miss] = 0.0
        low, high = self.bounds(k, state, applied, soft)
        low, high = low * self._row_scale, high * self._row_scale
        p_scaled, q_scaled = p_data * self._p_scale, q * self._scale
        if self._daqp is not None:
            result = self._daqp.solve(k, p_scaled, q_scaled, low, high,
                                      min(self.config.mpc.max_iterations, iteration_bound))
            z, status, iterations, seconds = (result.z, result.status, result.iterations,
                                              result.seconds)
            objective = None                # computed only when the QP is recorded
        else:
            z, status, iterations, seconds, objective = self._solve_osqp(
                moves_left, p_scaled, q_scaled, low, high, warm, soft, iteration_bound)
        if self.qp_log is not None:
            if objective is None:
                objective = np.inf if z is None else self._objective(p_scaled, q_scaled, z)
            p_upper = self._p_pattern.copy()
            p_upper.data = p_scaled
            self.qp_log.append(RecordedQp(p_upper, q_scaled, self._a, low, high, objective,
                                          status))
        z = None if z is None or not np.all(np.isfinite(z)) else z * self._scale
        opened = z is not None and soft and bool(np.any(
            z[self.layout.slacks] > 1e-3 * self._scale[self.layout.slacks]))
        return Solution(z, status, iterations, seconds, opened)

    def _objective(self, p_data: np.ndarray, q: np.ndarray, z: np.ndarray) -> float:
        """Return z'Pz/2 + q'z for P's values ``p_data`` (its upper triangle's pattern)."""
        products = z[self._p_pattern.indices] * z[self._p_columns]
        return float(np.dot(self._p_weight * p_data, products) + q @ z)

    def _solve_osqp(self, moves_left: int, p_scaled, q_scaled, low, high, warm, soft: bool,
                    iteration_bound: int):
        """Run OSQP on the scaled QP; return its z (scaled), status, iterations, time, J."""
        self._solver.update(Px=p_scaled, q=q_scaled, l=low, u=high)
        tolerance = self.config.mpc.tolerance
        max_iter = self.config.mpc.max_iterations
        if not soft and moves_left < TERMINAL_CONDITIONS:
            max_iter = SHORT_HARD_ITERATIONS
        elif not soft and moves_left == TERMINAL_CONDITIONS:
            max_iter = SQUARE_HARD_ITERATIONS
        max_iter = min(max_iter, iteration_bound)
        if moves_left <= END_GAME_MOVES:
            self._solver.update_settings(eps_abs=END_GAME_TOLERANCE, eps_rel=0.0,
                                         polishing=True, rho=END_GAME_RHO, max_iter=max_iter)
        else:
            self._solver.update_settings(eps_abs=tolerance, eps_rel=tolerance, polishing=False,
                                         max_iter=max_iter)
        if warm is not None:
            self._solver.warm_start(x=warm / self._scale)
        result = solve_passing_interrupts(self._solver)
        info = result.info
        return (result.x, info.status, info.iter, info.solve_time + info.polish_time,
                info.obj_val)
