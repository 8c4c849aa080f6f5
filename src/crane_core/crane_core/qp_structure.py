"""The structure of the MPC's sparse QP: its variables, its row blocks and its objective.

Variables z: all states x(0..K) = [p - p_d, v, theta, omega] and moves a(1..K) of the move,
the epigraph s >= |theta(i)| of (26), one terminal-miss slack per terminal condition and the
slacks sigma_v, sigma_theta of the speed and swing bounds; the dynamics (14) link them as
equality rows. The shape depends on the number of moves only, so ``ShrinkingHorizonQp``
changes bounds and values per period, never the structure.
"""

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from crane_core.config import CraneConfig
from crane_core.linear_model import discretize

TERMINAL_CONDITIONS = 4
# A quadratic slack cost beside the l1 one keeps ADMM off the kink; with this weight (per
# tolerance, relative to the penalty) the two are equal at a miss of 20 tolerances.
SLACK_CURVATURE = 1e-1


class Layout:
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


class RowBlocks:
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


@dataclass(frozen=True)
class QpRows:
    """The row indices of each block of A (see ``constraint_rows``)."""

    dynamics: np.ndarray        # (14), by stage i - 1 and state component
    state: np.ndarray           # every state, by stage: pins the past and the measurement
    speed_low: np.ndarray       # (29) v + sigma_v >= v_low, by stage
    speed_high: np.ndarray      # (29) v - sigma_v <= v_high
    epigraph: np.ndarray        # (26) theta(i) -/+ s, by stage
    swing_limit: np.ndarray     # (29) s - sigma_theta <= theta_max
    terminal: np.ndarray        # (29) x(K), hard
    terminal_soft: np.ndarray   # ... with the miss slacks, by condition
    move: np.ndarray            # (28) the moves
    slack: np.ndarray           # the slacks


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


def constraint_rows(cfg: CraneConfig, lay: Layout, state_units: np.ndarray
                    ) -> tuple[QpRows, sparse.csc_matrix, np.ndarray]:
    """Build A (unscaled); return its row blocks, A and the unit of each row."""
    moves = len(lay.a)
    g, h = discretize(cfg.plant.l, cfg.plant.g, cfg.timing.t_c)
    pattern = (np.abs(g) > 0.0) | np.eye(4, dtype=bool)    # fixed for every rope length
    pattern[2:, 2:] = True
    rows = RowBlocks()
    # (14): x(i) - G x(i-1) - H a(i) = 0, i = 1..K
    dynamics_rows = rows.block([
        [(lay.x[i, r], 1.0), *((lay.x[i - 1, c], -g[r, c]) for c in range(4)
                               if pattern[r, c]), (lay.a[i - 1], -h[r])]
        for i in range(1, moves + 1) for r in range(4)]).reshape(moves, 4)
    # every state: pins the past and the measurement
    state_rows = rows.block([[(column, 1.0)] for column in lay.x.ravel()]).reshape(
        moves + 1, 4)
    # (29) speed bounds with slack: v + sigma_v >= v_low, v - sigma_v <= v_high
    speed_low_rows = rows.block([[(c, 1.0), (lay.sigma_v, 1.0)] for c in lay.x[:, 1]])
    speed_high_rows = rows.block([[(c, 1.0), (lay.sigma_v, -1.0)] for c in lay.x[:, 1]])
    # (26) epigraph: theta(i) - s <= 0 and theta(i) + s >= 0
    epigraph_rows = rows.block([
        [(c, 1.0), (lay.s, sign)] for c in lay.x[:, 2] for sign in (-1.0, 1.0)]).reshape(
        moves + 1, 2)
    # (29) |theta| <= theta_max, through s <= theta_max + sigma_theta
    swing_limit_rows = rows.block([[(lay.s, 1.0), (lay.sigma_theta, -1.0)]])
    # (29) terminal: p(K) - p_d, v(K), theta(K) and, from (6), omega(K). (29) writes
    # theta(K - 1) = 0 for the last one, which stops the swing only if the last move is
    # zero; Principle 1 (6) asks for theta'(T) = 0, which is what is imposed here.
    terminal_rows = rows.block([[(c, 1.0)] for c in lay.x[moves]])
    terminal_soft_rows = rows.block([
        [(c, 1.0), (t, sign)] for c, t in zip(lay.x[moves], lay.miss)
        for sign in (-1.0, 1.0)]).reshape(TERMINAL_CONDITIONS, 2)
    # (28) the moves, and the slacks
    move_rows = rows.block([[(c, 1.0)] for c in lay.a])
    slack_rows = rows.block([[(c, 1.0)] for c in lay.slacks])
    a_rows = sparse.csc_matrix((rows.vals, (rows.rows, rows.cols)),
                               shape=(rows.count, lay.size))
    units = np.ones(rows.count)
    units[dynamics_rows] = units[state_rows] = state_units
    units[speed_low_rows] = units[speed_high_rows] = state_units[1]
    units[epigraph_rows] = units[swing_limit_rows] = state_units[2]
    units[terminal_rows] = state_units
    units[terminal_soft_rows] = state_units[:, None]
    units[slack_rows[:TERMINAL_CONDITIONS]] = state_units
    units[slack_rows[TERMINAL_CONDITIONS:]] = state_units[1:3]
    return QpRows(dynamics_rows, state_rows, speed_low_rows, speed_high_rows, epigraph_rows,
                  swing_limit_rows, terminal_rows, terminal_soft_rows, move_rows,
                  slack_rows), a_rows, units


def objective_matrix(cfg: CraneConfig, lay: Layout, alpha: float,
                     distance: float) -> sparse.csc_matrix:
    """Build P (upper): speeds (values set per period), E_mech of x(K), move changes."""
    moves = len(lay.a)
    p_full = np.zeros((lay.size, lay.size))
    p_full[lay.x[:, 1], lay.x[:, 1]] = 1.0        # keeps the pattern; values per period
    terminal = lay.x[moves]
    p_full[np.ix_(terminal, terminal)] += alpha * mechanical_energy_form(cfg)
    weight = smoothing_weight(cfg, alpha, distance)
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
