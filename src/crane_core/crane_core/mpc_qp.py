"""The QP of the MPC in sparse form over the whole move, and its solvers (OSQP or DAQP).

Variables z: all states x(0..K) = [p - p_d, v, theta, omega] and moves a(1..K) of the move,
the epigraph s >= |theta(i)| of (26), terminal-miss slacks t (one per terminal condition)
and slacks sigma_v, sigma_theta of the speed and swing bounds. The dynamics (14) link them
as equality rows. At instant k the past is pinned by bounds (past moves to what was
applied, x(k) to the measurement, past dynamics rows released), so the matrices keep their
shape while the horizon shrinks: each period updates q, l, u and the values of P on the
speeds, and warm-starts OSQP. With ``mpc.solver: daqp`` the same QP, in the same units, is
condensed (``qp_condensed``) and solved by DAQP, warm-started from the last active set;
DAQP solves exactly (no tolerance band), so the OSQP-specific end-game settings below do not
apply to it, and a hard try it finds infeasible goes soft.

Numerics, each measured (``./crane bench`` prints the outcome):

* Units. Variables: trolley quantities in m, m/s, m/s^2; swing angle, rate and s in units of
  a_max / g (the swing that full acceleration gives); slacks in units of the terminal
  tolerances. Rows: in units of the terminal tolerances (1 mm, 1 mm/s, 1 mrad, ...), because
  OSQP's tolerance is an absolute residual per row: in metres a 1e-5 tolerance lets a
  dynamics row leak 10 um, which the terminal penalty would otherwise charge. Unscaled, the
  swing rows sit two decades below the others: cold, the first QP of the nominal move takes
  OSQP 9425 iterations at 1e-7 and 1450 at 1e-5; scaled, 825 and 300 (``./crane bench``).
* End game. The map from the last N moves to the terminal state is ill-conditioned (its
  condition number is 3.3e4 at N = 4, 2.3e3 at N = 8, ``./crane bench``): stopping a swing
  in 0.4 s takes large, nearly collinear moves. In the last END_GAME_MOVES periods OSQP runs
  to a looser absolute tolerance with rho reset and then polishes (solves the active set
  exactly).
* Terminal conditions are a box |x(K)| <= TERMINAL_BAND tolerances, a thousandth of the
  terminal tolerances, instead of equalities: the plan then stays feasible under the
  sub-micrometre mismatch of plant and model, where equalities became infeasible by 2e-8 m.
* Softening uses one slack per terminal condition in epigraph form (|x(K)| <= band + t,
  cost penalty * t): split slacks (over - under) let ADMM cancel the pair within its
  tolerance and lose the penalty. That l1 penalty is exact: the soft solution is the hard
  one whenever the hard one exists. With no more moves left than terminal conditions, a
  hard try runs SHORT_HARD_ITERATIONS at most (SQUARE_HARD_ITERATIONS with exactly as many);
  if it fails there is in general no hard solution to recover (with fewer moves, none; with
  as many, a unique one that the limits cut off), and l1 on an ill-conditioned map is a
  degenerate, kinked problem that ADMM crawls on (thousands of iterations), so those last
  periods use a quadratic penalty on the misses instead (least squares in tolerance units,
  a tolerance of miss costing 1 % of its l1 penalty), which it solves in a few hundred.
  With the sensors' noise (``./crane bench --set sensing.ideal=false``), taking the square
  case in too cut the worst end-game period from 6375 iterations (a hard try to 4000 and an
  l1 try that failed) to 2400, and left no period unsolved.
"""

from dataclasses import dataclass
import signal

import numpy as np
import osqp
from scipy import sparse

from crane_core.config import CraneConfig, PlantParams, replace
from crane_core.linear_model import discretize
from crane_core.qp_condensed import CondensedHorizon, DaqpSolver

SOLVED = ('solved', 'solved inaccurate')
TERMINAL_CONDITIONS = 4
TERMINAL_BAND = 1e-3        # hard terminal box, in terminal tolerances
END_GAME_MOVES = 8
END_GAME_TOLERANCE = 1e-4   # absolute, in row units, before polishing
END_GAME_RHO = 0.01
SHORT_HARD_ITERATIONS = 300  # with fewer moves than conditions, how long the hard try may run
SQUARE_HARD_ITERATIONS = 1500   # ... with as many (a unique solution, ill-conditioned)
SHORT_MISS_WEIGHT = 2e-2     # there a miss of one tolerance costs 1 % of its l1 penalty
# A quadratic slack cost beside the l1 one keeps ADMM off the kink; with this weight (per
# tolerance, relative to the penalty) the two are equal at a miss of 20 tolerances.
SLACK_CURVATURE = 1e-1
MIN_SWING_WEIGHT = 1e-6     # s keeps a cost at alpha = 1 so that it is unique (polishing)


def solve_passing_interrupts(solver: osqp.OSQP):
    """Solve, and pass on a SIGINT that arrived while OSQP iterated.

    OSQP catches SIGINT during a solve (its Ctrl-C listener) and returns "interrupted"; the
    process's own handler never sees the signal. Raising it again lets that handler run: a
    KeyboardInterrupt by default, a node's stop flag in a node.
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


class _Layout:
    """Indices of the variables."""

    def __init__(self, moves: int):
        self.x = np.arange(4 * (moves + 1)).reshape(moves + 1, 4)       # x(0..K)
        self.a = 4 * (moves + 1) + np.arange(moves)                     # a(i) at a[i - 1]
        self.s = 5 * moves + 4
        self.miss = self.s + 1 + np.arange(TERMINAL_CONDITIONS)
        self.sigma_v = self.s + 5
        self.sigma_theta = self.s + 6
        self.slacks = np.array([*self.miss, self.sigma_v, self.sigma_theta])
        self.size = self.s + 7


class _Rows:
    """Collects the entries of A row block by row block."""

    def __init__(self):
        self.rows, self.cols, self.vals, self.count = [], [], [], 0

    def block(self, entries_per_row: list[list[tuple[int, float]]]) -> np.ndarray:
        first = self.count
        for entries in entries_per_row:
            for column, value in entries:
                self.rows.append(self.count)
                self.cols.append(column)
                self.vals.append(value)
            self.count += 1
        return np.arange(first, self.count)


def mechanical_energy_form(config: CraneConfig) -> np.ndarray:
    """Q with E_mech = x^T Q x / 2 (+ const), the crane's energy linearized at theta = 0."""
    p = config.plant
    q = np.zeros((4, 4))
    q[1, 1] = p.M + p.m                    # trolley and payload moving together
    q[1, 3] = q[3, 1] = p.m * p.l          # m l cos(theta) v omega
    q[3, 3] = p.m * p.l**2                 # payload swinging
    q[2, 2] = p.m * p.g * p.l              # -m g l cos(theta) ~ m g l theta^2 / 2
    return q


def objective_scale(config: CraneConfig, alpha: float, distance: float) -> float:
    """Return the scale of J (27) for a rest-to-rest move over ``distance`` in T.

    alpha E_0 + (1 - alpha) theta_0 from the move that accelerates at a_0 = 4 |d| / T^2 over
    half of T and brakes over the other half: theta_0 = a_0 / g is the swing it holds, E_0 =
    |d| F_r(v_0) + (M + m) v_0^2 / 2 the work against friction (4) at the mean speed
    v_0 = |d| / T (Coulomb term at its sign limit) and the kinetic energy at it.
    """
    p, f, duration = config.plant, config.friction, config.task.T
    speed, accel = abs(distance) / duration, 4.0 * abs(distance) / duration**2
    energy = (abs(distance) * (f.f_r0 + f.k_p * speed + f.k_r * speed**2)
              + 0.5 * (p.M + p.m) * speed**2)
    return alpha * energy + (1.0 - alpha) * accel / p.g


def smoothing_weight(config: CraneConfig, alpha: float, distance: float) -> float:
    """Return the weight of sum (a(i) - a(i-1))^2 in the QP [per (m/s^2)^2].

    ``mpc.smoothing_weight`` of J's scale (``objective_scale``), the changes counted in units
    of a_0 = 4 |d| / T^2: it scales with J, at every alpha and for any crane or task.
    """
    accel = 4.0 * abs(distance) / config.task.T**2
    if accel == 0.0:
        return 0.0
    return config.mpc.smoothing_weight * objective_scale(config, alpha, distance) / accel**2


class ShrinkingHorizonQp:
    """The fixed-structure QP of one move and the OSQP or DAQP workspace that solves it."""

    def __init__(self, config: CraneConfig, alpha: float, speed_range: tuple[float, float],
                 distance: float):
        self.config = config
        self.moves = moves = config.control_moves
        self.layout = lay = _Layout(moves)
        self.qp_log: list[RecordedQp] | None = None
        self._speed_range = speed_range
        self._alpha = alpha
        self._distance = distance
        tol = config.metrics
        state_units = np.array([tol.position_tolerance, tol.velocity_tolerance,
                                tol.swing_tolerance,
                                tol.swing_tolerance * config.plant.natural_frequency])
        a_rows, row_units = self._constraints(state_units)
        p_upper = self._objective_matrix()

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
        # OSQP keeps the matrices it is given and overwrites their data on update: give it a
        # copy, so that the A of recorded QPs stays the one they were solved with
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
        horizon = CondensedHorizon(self._a, reference, self.layout.x, self.dynamics_rows)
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
        a_new = self._scaled(self._constraints(self._state_units)[0])
        p_new = self._objective_matrix()
        if not (np.array_equal(a_new.indices, self._a.indices)
                and np.array_equal(p_new.indices, self._p_pattern.indices)):
            raise ValueError('new plant parameters changed the structure of the QP')
        self._a, self._p_base = a_new, self._base_values(p_new)
        if self._daqp is not None:
            self._daqp.horizon = self.condensed_horizon(before=self._daqp.horizon)
        else:
            self._solver.update(Ax=a_new.data)

    def _constraints(self, state_units: np.ndarray) -> tuple[sparse.csc_matrix, np.ndarray]:
        """Build A (unscaled) and return it with the unit of each row."""
        cfg, lay, moves = self.config, self.layout, self.moves
        g, h = discretize(cfg.plant.l, cfg.plant.g, cfg.timing.t_c)
        pattern = (np.abs(g) > 0.0) | np.eye(4, dtype=bool)    # fixed for every rope length
        pattern[2:, 2:] = True
        rows = _Rows()
        # (14): x(i) - G x(i-1) - H a(i) = 0, i = 1..K
        self.dynamics_rows = rows.block([
            [(lay.x[i, r], 1.0), *((lay.x[i - 1, c], -g[r, c]) for c in range(4)
                                   if pattern[r, c]), (lay.a[i - 1], -h[r])]
            for i in range(1, moves + 1) for r in range(4)]).reshape(moves, 4)
        # every state: pins the past and the measurement
        self.state_rows = rows.block([[(column, 1.0)] for column in lay.x.ravel()]).reshape(
            moves + 1, 4)
        # (29) speed bounds with slack: v + sigma_v >= v_low, v - sigma_v <= v_high
        self.speed_low_rows = rows.block([[(c, 1.0), (lay.sigma_v, 1.0)] for c in lay.x[:, 1]])
        self.speed_high_rows = rows.block([[(c, 1.0), (lay.sigma_v, -1.0)] for c in lay.x[:, 1]])
        # (26) epigraph: theta(i) - s <= 0 and theta(i) + s >= 0
        self.epigraph_rows = rows.block([
            [(c, 1.0), (lay.s, sign)] for c in lay.x[:, 2] for sign in (-1.0, 1.0)]).reshape(
            moves + 1, 2)
        # (29) |theta| <= theta_max, through s <= theta_max + sigma_theta
        self.swing_limit_row = rows.block([[(lay.s, 1.0), (lay.sigma_theta, -1.0)]])
        # (29) terminal: p(K) - p_d, v(K), theta(K) and, from (6), omega(K). (29) writes
        # theta(K - 1) = 0 for the last one, which stops the swing only if the last move is
        # zero; Principle 1 (6) asks for theta'(T) = 0, which is what is imposed here.
        self.terminal_rows = rows.block([[(c, 1.0)] for c in lay.x[moves]])
        self.terminal_soft_rows = rows.block([
            [(c, 1.0), (t, sign)] for c, t in zip(lay.x[moves], lay.miss)
            for sign in (-1.0, 1.0)]).reshape(TERMINAL_CONDITIONS, 2)
        # (28) the moves, and the slacks
        self.move_rows = rows.block([[(c, 1.0)] for c in lay.a])
        self.slack_rows = rows.block([[(c, 1.0)] for c in lay.slacks])
        a_rows = sparse.csc_matrix((rows.vals, (rows.rows, rows.cols)),
                                   shape=(rows.count, lay.size))
        units = np.ones(rows.count)
        units[self.dynamics_rows] = units[self.state_rows] = state_units
        units[self.speed_low_rows] = units[self.speed_high_rows] = state_units[1]
        units[self.epigraph_rows] = units[self.swing_limit_row] = state_units[2]
        units[self.terminal_rows] = state_units
        units[self.terminal_soft_rows] = state_units[:, None]
        units[self.slack_rows[:TERMINAL_CONDITIONS]] = state_units
        units[self.slack_rows[TERMINAL_CONDITIONS:]] = state_units[1:3]
        return a_rows, units

    def _objective_matrix(self) -> sparse.csc_matrix:
        """Build P (upper): speeds (values set per period), E_mech of x(K), move changes."""
        cfg, lay, moves = self.config, self.layout, self.moves
        p_full = np.zeros((lay.size, lay.size))
        p_full[lay.x[:, 1], lay.x[:, 1]] = 1.0        # keeps the pattern; values per period
        terminal = lay.x[moves]
        p_full[np.ix_(terminal, terminal)] += self._alpha * mechanical_energy_form(cfg)
        weight = smoothing_weight(cfg, self._alpha, self._distance)
        for i in range(moves):   # sum (a(i) - a(i-1))^2 with a(0) = 0, the crane at rest
            p_full[lay.a[i], lay.a[i]] += 2.0 * weight * (2.0 if i < moves - 1 else 1.0)
            if i > 0:
                p_full[lay.a[i], lay.a[i - 1]] = p_full[lay.a[i - 1], lay.a[i]] = -2.0 * weight
        tol = cfg.metrics
        p_full[lay.miss, lay.miss] = SLACK_CURVATURE * cfg.mpc.terminal_penalty / np.array(
            [tol.position_tolerance, tol.velocity_tolerance, tol.swing_tolerance,
             tol.swing_tolerance * cfg.plant.natural_frequency])
        upper = sparse.triu(sparse.csc_matrix(p_full), format='csc')
        upper.sort_indices()
        return upper

    def bounds(self, k: int, state: np.ndarray, applied: np.ndarray,
               soft: bool) -> tuple[np.ndarray, np.ndarray]:
        """Return l and u (unscaled rows) at instant k for the measured relative state."""
        cfg = self.config
        n_rows = self._a.shape[0]
        low, high = np.full(n_rows, -np.inf), np.full(n_rows, np.inf)
        low[self.dynamics_rows[k:]] = high[self.dynamics_rows[k:]] = 0.0   # future dynamics
        low[self.state_rows[:k]] = high[self.state_rows[:k]] = 0.0         # past: pinned
        low[self.state_rows[k]] = high[self.state_rows[k]] = state          # measurement
        v_low, v_high = self._speed_range
        low[self.speed_low_rows[k + 1:-1]] = v_low       # v(K) = 0 is a terminal condition
        high[self.speed_high_rows[k + 1:-1]] = v_high
        high[self.epigraph_rows[k + 1:, 0]] = 0.0
        low[self.epigraph_rows[k + 1:, 1]] = 0.0
        high[self.swing_limit_row] = cfg.limits.theta_max
        band = TERMINAL_BAND / self._row_scale[self.terminal_rows]
        if soft:
            high[self.terminal_soft_rows[:, 0]] = band
            low[self.terminal_soft_rows[:, 1]] = -band
        else:
            low[self.terminal_rows], high[self.terminal_rows] = -band, band
        low[self.move_rows[:k]] = high[self.move_rows[:k]] = applied[:k]
        low[self.move_rows[k:]] = -cfg.limits.a_max
        high[self.move_rows[k:]] = cfg.limits.a_max
        low[self.slack_rows] = 0.0
        high[self.slack_rows] = np.inf if soft else 0.0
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
            # No more moves than terminal conditions: least squares on the misses (see the
            # module docstring); no l1 term.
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
