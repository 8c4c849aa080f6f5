"""A reference optimum of the task: the moves a(1..K) optimized on the nonlinear plant.

The yardstick of the MPC, which plans on the linear model (9) with convexified friction: J
(27) under (29) for the nonlinear crane (1)-(4) as the simulation drives it. Its drive turns
the commanded acceleration into force by the inverse dynamics (10)-(12), so the trolley
follows the moves, the swing follows (2) and the energy is the work of that F_a, friction (4)
with its tanh included. Both are integrated by RK4 at SUBSTEPS per control period, for the
moves and each of its forward-difference perturbations at once; max |theta| is an epigraph
variable over that grid (26). scipy's SLSQP starts from the moves it is given (the MPC's
plan), so the optimum is a local one near the MPC's.
"""

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np
from scipy.optimize import minimize

from crane_core.config import CraneConfig
from crane_core.controller import Controller

SUBSTEPS = 5                # RK4 steps per control period (w_n t_c / 5 = 0.07 nominal)
DIFFERENCE_STEP = 1e-6      # forward-difference step of a move, in units of a_max
MAX_ITERATIONS = 300


@dataclass(frozen=True)
class MoveOptimum:
    """The optimized moves a(1..K) [m/s^2] and J (27) of the model for them and the start."""

    moves: np.ndarray
    objective: float
    start_objective: float
    success: bool
    message: str
    iterations: int


class Playback(Controller):
    """Plays moves a(1..K) back, one each t_c, and zero after T (nothing is corrected)."""

    command_kind = 'acceleration'
    plans_within_limits = True

    def __init__(self, config: CraneConfig, moves: Sequence[float]):
        self.period = config.timing.t_c
        self.moves = np.asarray(moves, dtype=float)

    def command(self, time: float, state: Sequence[float]) -> float:
        """Return the move of this period; zero after T."""
        k = int(round(time / self.period))
        return float(self.moves[k]) if k < len(self.moves) else 0.0


def rollout(config: CraneConfig, moves: np.ndarray) -> dict[str, np.ndarray]:
    """Integrate the driven crane for each row of ``moves`` (B, K), from rest at p = 0.

    Returns the swing angle on the grid after t = 0 (B, K SUBSTEPS), the speed at t_c..T
    (B, K), the terminal state [p, v, theta, omega] (B, 4) and the work of F_a (B,) [J].
    """
    plant, friction = config.plant, config.friction
    h = config.timing.t_c / SUBSTEPS

    def derivative(state, accel):
        _, v, theta, omega, _ = state
        sin, cos = np.sin(theta), np.cos(theta)
        # (10)-(12): the force the drive applies for p'' = accel, friction (4) compensated
        force = ((plant.M + plant.m * sin * sin) * accel
                 - plant.m * sin * (plant.g * cos + plant.l * omega * omega)
                 + friction.f_r0 * np.tanh(v / friction.xi) + friction.k_p * v
                 + friction.k_r * np.abs(v) * v)
        swing = -(cos * accel + plant.g * sin) / plant.l                  # (2)
        return v, accel, omega, swing, force * v

    def advanced(state, slope, step):
        return tuple(x + step * dx for x, dx in zip(state, slope))

    batch, count = moves.shape
    state = tuple(np.zeros(batch) for _ in range(5))       # p, v, theta, omega, work
    swings, speeds = np.empty((batch, count * SUBSTEPS)), np.empty((batch, count))
    for i in range(count):
        accel = moves[:, i]
        for j in range(SUBSTEPS):
            k1 = derivative(state, accel)
            k2 = derivative(advanced(state, k1, 0.5 * h), accel)
            k3 = derivative(advanced(state, k2, 0.5 * h), accel)
            k4 = derivative(advanced(state, k3, h), accel)
            state = tuple(x + h / 6.0 * (a + 2.0 * (b + c) + d)
                          for x, a, b, c, d in zip(state, k1, k2, k3, k4))
            swings[:, i * SUBSTEPS + j] = state[2]
        speeds[:, i] = state[1]
    return {'swing': swings, 'speed': speeds, 'terminal': np.column_stack(state[:4]),
            'energy': state[4]}


def optimize_moves(config: CraneConfig, alpha: float, start: Sequence[float]) -> MoveOptimum:
    """Minimize J (27) over the moves under (29) on the driven nonlinear crane, from ``start``.

    Variables are the moves in units of a_max and the epigraph s of max |theta| in units of
    a_max / g; J in units of its value at the start. Constraints: the terminal state (29)
    with omega(K) = 0 (6), as the MPC's, in units of the terminal tolerances; 0 <= v <= v_max
    (mirrored for a move backwards) at the control instants; |a| <= a_max; s <= theta_max.
    """
    limits, tol = config.limits, config.metrics
    moves_count = config.control_moves
    a_unit, s_unit = limits.a_max, limits.a_max / config.plant.g
    direction = math.copysign(1.0, config.task.p_d)
    terminal_units = np.array([tol.position_tolerance, tol.velocity_tolerance,
                               tol.swing_tolerance,
                               tol.swing_tolerance * config.plant.natural_frequency])
    target = np.array([config.task.p_d, 0.0, 0.0, 0.0])
    step = DIFFERENCE_STEP
    cache: dict[bytes, dict] = {}

    def evaluated(x: np.ndarray) -> dict:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            base = x[:moves_count] * a_unit
            batch = np.vstack([base, base + step * a_unit * np.eye(moves_count)])
            run = rollout(config, batch)
            cache[key] = {name: (values[0], (values[1:] - values[0]) / step)
                          for name, values in run.items()}
        return cache[key]

    def objective_of(x: np.ndarray) -> float:
        return alpha * evaluated(x)['energy'][0] + (1.0 - alpha) * x[-1] * s_unit

    start_x = np.append(np.asarray(start, dtype=float) / a_unit, 0.0)
    start_x[-1] = np.max(np.abs(evaluated(start_x)['swing'][0])) / s_unit
    scale = objective_of(start_x)

    def with_s(gradient: np.ndarray, s_column) -> np.ndarray:
        """Stack a gradient over the moves (rows: values, columns: moves) with its s column."""
        return np.column_stack([np.atleast_2d(gradient.T), s_column])

    def objective_gradient(x):
        gradient = alpha * evaluated(x)['energy'][1]
        return np.append(gradient, (1.0 - alpha) * s_unit) / scale

    def terminal(x):
        return (evaluated(x)['terminal'][0] - target) / terminal_units

    def terminal_gradient(x):
        return with_s(evaluated(x)['terminal'][1] / terminal_units, np.zeros(4))

    def swing_margin(x):        # s - theta >= 0 and s + theta >= 0 on the grid (26)
        swing = evaluated(x)['swing'][0] / s_unit
        return np.concatenate([x[-1] - swing, x[-1] + swing])

    def swing_margin_gradient(x):
        swing = evaluated(x)['swing'][1] / s_unit
        ones = np.ones(swing.shape[1])
        return np.vstack([with_s(-swing, ones), with_s(swing, ones)])

    def speed_margin(x):        # (29) 0 <= direction v <= v_max before the end
        speed = direction * evaluated(x)['speed'][0][:-1]
        return np.concatenate([speed, limits.v_max - speed]) / limits.v_max

    def speed_margin_gradient(x):
        speed = direction * evaluated(x)['speed'][1][:, :-1] / limits.v_max
        zeros = np.zeros(speed.shape[1])
        return np.vstack([with_s(speed, zeros), with_s(-speed, zeros)])

    result = minimize(
        lambda x: objective_of(x) / scale, start_x, jac=objective_gradient, method='SLSQP',
        bounds=[(-1.0, 1.0)] * moves_count + [(0.0, limits.theta_max / s_unit)],
        constraints=[{'type': 'eq', 'fun': terminal, 'jac': terminal_gradient},
                     {'type': 'ineq', 'fun': swing_margin, 'jac': swing_margin_gradient},
                     {'type': 'ineq', 'fun': speed_margin, 'jac': speed_margin_gradient}],
        options={'maxiter': MAX_ITERATIONS, 'ftol': 1e-9})
    moves = np.clip(result.x[:moves_count], -1.0, 1.0) * a_unit
    return MoveOptimum(moves, objective_of(result.x), scale, bool(result.success),
                       str(result.message), int(result.nit))
