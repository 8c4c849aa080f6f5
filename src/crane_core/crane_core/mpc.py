"""The energy- and swing-optimal MPC of Sec. 4 (Algorithm 1), and the open-loop baseline.

At each control instant k the problem (27) under (29) over the remaining moves [k, K) is
solved from the measured state and the first move is applied: a shrinking horizon. The QP
and its numerics are in ``mpc_qp``; this module poses the problem and runs the move.

How the paper's problem is posed where it leaves it open (energy by the work-energy theorem,
the max swing through an epigraph, a smoothing penalty, softened terminal constraints, the
LQR hold after T), and what was measured for each choice: docs/mpc-numerics.md.
"""

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from crane_core.config import CraneConfig, PlantParams, replace
from crane_core.controller import check_reachable, Controller, InfeasibleTaskError
from crane_core.linear_model import discretize
from crane_core.lqr import lqr_gain
from crane_core.mpc_qp import ShrinkingHorizonQp, SOLVED
from crane_core.numerics import numeric_errors
from crane_core.qp_structure import mechanical_energy_form


@dataclass(frozen=True)
class StepReport:
    """What one control period's solve did."""

    time: float
    status: str
    iterations: int
    solve_time_s: float
    softened: bool
    convexification_rounds: int
    command: float
    bound_reached: bool = False     # the period's iterations ran out: the last plan stands


def friction_power(velocity: np.ndarray, config: CraneConfig):
    """Return the convex dissipation the MPC plans with and its two derivatives, elementwise.

    phi(v) = F_r(v) v of (4) with tanh(v / xi) taken at its limit sign(v):
    f_r0 |v| + k_p v^2 + k_r |v|^3 [W]. It differs from (4) only while |v| is within a few
    xi = 0.01 m/s of rest, where the real Coulomb force is smaller: the controller then
    over-predicts the energy a little.
    """
    f = config.friction
    speed = np.abs(velocity)
    value = f.f_r0 * speed + f.k_p * velocity**2 + f.k_r * speed**3
    slope = f.f_r0 * np.sign(velocity) + 2.0 * f.k_p * velocity + 3.0 * f.k_r * speed * velocity
    curvature = 2.0 * f.k_p + 6.0 * f.k_r * speed
    return value, slope, curvature


# The hold's LQR weights by Bryson's rule: 1 / (the deviation that costs as much as a command
# of 1 m/s^2)^2, that is 0.1 m, 0.32 m/s, 0.1 rad and 1 rad/s (docs/mpc-numerics.md)
HOLD_STATE_WEIGHTS = np.diag([100.0, 10.0, 100.0, 1.0])    # x = [p - p_d, v, theta, omega]
HOLD_INPUT_WEIGHT = np.eye(1)                               # [1 / (m/s^2)^2]


def hold_gain(config: CraneConfig) -> np.ndarray:
    """LQR gain on (14) at t_c that holds x = [p - p_d, v, theta, omega] at zero."""
    g, h = discretize(config.plant.l, config.plant.g, config.timing.t_c)
    return lqr_gain(g, h[:, None], HOLD_STATE_WEIGHTS, HOLD_INPUT_WEIGHT)


class EnergySwingMpc(Controller):
    """Shrinking-horizon MPC of the paper; one instance runs one move, starting at t = 0.

    ``command(t, state)`` is called every t_c with the measured state [p, v, theta, omega].
    ``reports`` holds one StepReport per call, ``plan`` the latest predicted states
    x(k..K) [absolute position] and moves a(k+1..K), ``planned_energy_J`` the energy of the
    plan made at the start.
    """

    command_kind = 'acceleration'
    plans_within_limits = True

    def __init__(self, config: CraneConfig, alpha: float | None = None):
        self.config = config
        self.alpha = config.mpc.alpha if alpha is None else alpha
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f'alpha must be in [0, 1], got {self.alpha}')
        self.period = config.timing.t_c
        self.moves = config.control_moves
        self.reports: list[StepReport] = []
        self.plan: tuple[np.ndarray, np.ndarray] | None = None
        self.planned_energy_J: float | None = None
        self.qp: ShrinkingHorizonQp | None = None      # built when the move starts
        self.record_qps = False                         # keep every QP in qp.qp_log
        self._applied = np.zeros(self.moves)
        self._direction = 0.0
        self._last: np.ndarray | None = None            # latest solution z
        self._start_report: tuple | None = None
        self._hold_gain = hold_gain(config)

    def _friction(self, speeds: np.ndarray):
        _, slope, curvature = friction_power(speeds, self.config)
        # |v| = direction v on the move's side of zero
        slope = slope - self.config.friction.f_r0 * (np.sign(speeds) - self._direction)
        return slope, curvature

    def _plan(self, k: int, state: np.ndarray, reference_speed: np.ndarray, rounds: int,
              bound: int):
        """Convexify and solve up to ``rounds`` times: hard first, soft if it must be.

        Each round may spend ``bound`` solver iterations in all (hard and soft try): a bound on
        the work, counted in iterations so that runs stay reproducible.
        """
        qp = self.qp
        warm = self._last
        soft = False
        iterations, solve_time, bound_reached = 0, 0.0, False
        for done in range(1, rounds + 1):
            budget = bound
            p_data, q = qp.energy_terms(k, reference_speed, self._friction)
            result = qp.solve(k, state, self._applied, p_data, q, warm, soft, budget)
            budget -= result.iterations
            if result.status not in SOLVED and not soft and budget > 0:
                soft = True
                iterations += result.iterations
                solve_time += result.solve_time_s
                result = qp.solve(k, state, self._applied, p_data, q, warm, soft, budget)
                budget -= result.iterations
            iterations += result.iterations
            solve_time += result.solve_time_s
            if result.z is None or result.status not in SOLVED:
                bound_reached = budget <= 0
                break
            speeds = result.z[qp.layout.x[:, 1]]
            change = float(np.max(np.abs(speeds[k + 1:] - reference_speed[k + 1:])))
            reference_speed, warm = speeds, result.z
            if change <= self.config.mpc.plan_tolerance:
                break
        return result, iterations, solve_time, done, bound_reached

    def start(self, state: Sequence[float]) -> None:
        """Plan the move from ``state`` at t = 0; raise InfeasibleTaskError if it cannot be."""
        with numeric_errors("the MPC's plan"):
            self._start(state)

    def _start(self, state: Sequence[float]) -> None:
        cfg, limits = self.config, self.config.limits
        distance = cfg.task.p_d - float(state[0])
        self._direction = math.copysign(1.0, distance) if distance != 0.0 else 0.0
        check_reachable(cfg, distance)
        # (29) 0 <= v <= v_max for the paper's forward move; mirrored for a move backwards
        speed_range = {1.0: (0.0, limits.v_max), -1.0: (-limits.v_max, 0.0),
                       0.0: (-limits.v_max, limits.v_max)}[self._direction]
        self.qp = ShrinkingHorizonQp(cfg, self.alpha, speed_range, distance)
        if self.record_qps:
            self.qp.qp_log = []
        reference = np.full(self.moves + 1, distance / cfg.task.T)   # the mean speed
        # before the move: no plan to fall back on, so a hard and a soft try in full per round
        result, iterations, solve_time, rounds, _ = self._plan(
            0, self._relative(state), reference, cfg.mpc.plan_iterations,
            2 * cfg.mpc.max_iterations)
        if result.z is None or result.status not in SOLVED or result.softened:
            raise InfeasibleTaskError(
                f'no plan moves the crane to p_d = {cfg.task.p_d} m in task.T = {cfg.task.T} s '
                f'with the swing within limits.theta_max = {limits.theta_max} rad '
                f'({cfg.mpc.solver}: {result.status})')
        self._last = result.z
        self._set_plan(0)
        self.planned_energy_J = self.predicted_energy()
        self._start_report = (result.status, iterations, solve_time, rounds)

    def update_plant(self, plant: PlantParams) -> None:
        """Take measured plant parameters (rope length, masses) into the model from now on."""
        self.config = replace(self.config, plant=plant)
        self._hold_gain = hold_gain(self.config)
        if self.qp is not None:
            self.qp.set_plant(plant)

    def _relative(self, state: Sequence[float]) -> np.ndarray:
        return np.array([state[0] - self.config.task.p_d, state[1], state[2], state[3]],
                        dtype=float)

    def command(self, time: float, state: Sequence[float]) -> float:
        """Return the acceleration to hold over [t, t + t_c) [m/s^2]; always finite, in limits."""
        a_max = self.config.limits.a_max
        if self.qp is None:
            self.start(state)
        k = int(round(time / self.period))
        if self._start_report is not None and k == 0:     # the first move is the start plan's
            status, iterations, solve_time, rounds = self._start_report
            self._start_report = None
            accel = float(np.clip(self._last[self.qp.layout.a[0]], -a_max, a_max))
            self._applied[0] = accel
            self.reports.append(StepReport(time, status, iterations, solve_time, False, rounds,
                                           accel))
            return accel
        x = self._relative(state)
        if k >= self.moves:
            accel = float(np.clip(-self._hold_gain @ x, -a_max, a_max))
            self.reports.append(StepReport(time, 'hold', 0, 0.0, False, 0, accel))
            return accel
        moves = self.qp.layout.a
        result, iterations, solve_time, rounds, bound_reached = self._plan(
            k, x, self._last[self.qp.layout.x[:, 1]], 1, self.config.mpc.period_iterations)
        if result.z is not None and result.status in SOLVED:
            self._last = result.z
        # else the previous plan's move for this period stands
        accel = float(self._last[moves[k]])
        accel = float(np.clip(accel, -a_max, a_max)) if math.isfinite(accel) else 0.0
        self._applied[k] = accel
        self._set_plan(k)
        self.reports.append(StepReport(time, result.status, iterations, solve_time,
                                       result.softened, rounds, accel, bound_reached))
        return accel

    def _set_plan(self, k: int) -> None:
        lay = self.qp.layout
        self.plan = (self._last[lay.x[k:]] + np.array([self.config.task.p_d, 0.0, 0.0, 0.0]),
                     self._last[lay.a[k:]])

    def predicted_energy(self) -> float:
        """E over [k, K) of the latest plan from (25): Delta E_mech + trapezoid of F_r v [J]."""
        states, _ = self.plan
        dissipation, _, _ = friction_power(states[:, 1], self.config)
        mech = mechanical_energy_form(self.config)
        relative = states - np.array([self.config.task.p_d, 0.0, 0.0, 0.0])
        change = 0.5 * (relative[-1] @ mech @ relative[-1] - relative[0] @ mech @ relative[0])
        return float(change + self.period * (np.sum(dissipation) - 0.5 * dissipation[0]
                                             - 0.5 * dissipation[-1]))


class OpenLoopPlan(Controller):
    """The paper's open-loop baseline: the MPC's problem solved once at t = 0, played back."""

    command_kind = 'acceleration'
    plans_within_limits = True

    def __init__(self, config: CraneConfig, alpha: float | None = None):
        self._mpc = EnergySwingMpc(config, alpha)
        self.period = self._mpc.period
        self.plan: tuple[np.ndarray, np.ndarray] | None = None
        self.planned_energy_J: float | None = None

    def start(self, state: Sequence[float]) -> None:
        """Plan the move from ``state``; raise InfeasibleTaskError if it cannot be."""
        self._mpc.start(state)
        self.plan, self.planned_energy_J = self._mpc.plan, self._mpc.planned_energy_J

    def command(self, time: float, state: Sequence[float]) -> float:
        """Return the planned move of this period; zero after T (nothing is corrected)."""
        if self.plan is None:
            self.start(state)
        moves = self.plan[1]
        k = int(round(time / self.period))
        return float(moves[k]) if k < len(moves) else 0.0
