"""Discrete LQR on the linear model (9), regulating the crane to p_d, with an integral state.

The model (9) is discretized exactly at the controller's own period (15)-(16) and augmented
with the integral of the position error, z(k + 1) = z(k) + period (p(k) - p_d), so that a
steady push on the trolley (a friction model error, a constant disturbance) leaves no offset.
The gain is the infinite-horizon LQR of (G, H) with the weights of ``baselines``; the command
is the trolley acceleration [m/s^2], held over the period, which the drive turns into force
with friction compensation.

Limits, all by saturating the command:

* |a| <= a_max;
* |v| <= v_max: the command is clipped so that the speed reached at the end of the period,
  v + a period, stays within it;
* 0 <= v of (29) is not imposed: a linear regulator damps the swing by moving the trolley
  both ways, and clipped to v >= 0 it ratchets forwards past p_d at every swing (1 to 2 cm on
  the nominal task with these weights). It backs up by about 1 cm/s at most (reproduce
  reports the lowest speed);
* |theta| <= theta_max is not enforced: the weights keep the swing well inside it (tested).

The integral does not wind up (conditional integration): it integrates only within
``baselines.lqr_integral_zone`` of p_d, where a steady offset is what is left to remove (the
error of a 0.6 m step would otherwise fill it during the approach and overshoot), and while
the command is saturated it is frozen whenever its next step would push the unsaturated
command further beyond the limit ("clamping").
"""

from typing import Sequence

import numpy as np
from scipy import linalg

from crane_core.command_limits import clip_acceleration
from crane_core.config import CraneConfig, PlantParams
from crane_core.controller import Controller
from crane_core.linear_model import discretize
from crane_core.numerics import numeric_errors


def lqr_gain(g: np.ndarray, h: np.ndarray, weights: np.ndarray,
             input_weight: np.ndarray) -> np.ndarray:
    """Return K (n,) of u = -K x, the infinite-horizon LQR of x(k + 1) = G x(k) + H u(k).

    ``h`` is (n, 1). No finite gain (a swing the input cannot reach in floating point, as
    with a rope of 1e17 m) is a NumericalError instead of SciPy's warnings and LinAlgError.
    """
    with numeric_errors('the LQR gain'):
        cost_to_go = linalg.solve_discrete_are(g, h, weights, input_weight)
        return np.linalg.solve(input_weight + h.T @ cost_to_go @ h, h.T @ cost_to_go @ g)[0]


def integral_lqr_gain(config: CraneConfig, plant: PlantParams) -> np.ndarray:
    """Return K (5,) of u = -K [p - p_d, v, theta, omega, z] at ``baselines.lqr_period``."""
    settings = config.baselines
    period = settings.lqr_period
    g, h = discretize(plant.l, plant.g, period)                     # (15)-(16)
    g_aug = np.zeros((5, 5))
    g_aug[:4, :4] = g
    g_aug[4, 0] = period                                            # z(k + 1) = z(k) + t e(k)
    g_aug[4, 4] = 1.0
    h_aug = np.append(h, 0.0)[:, None]
    weights = np.diag([settings.lqr_position_weight, settings.lqr_speed_weight,
                       settings.lqr_swing_weight, settings.lqr_swing_rate_weight,
                       settings.lqr_integral_weight])
    return lqr_gain(g_aug, h_aug, weights, np.array([[settings.lqr_input_weight]]))


class IntegralLqr(Controller):
    """LQR with integral action and saturation without wind-up; one instance runs one move.

    ``integral`` is the integral of p - p_d [m s] accumulated so far.
    """

    command_kind = 'acceleration'

    def __init__(self, config: CraneConfig):
        self.config = config
        self.period = config.baselines.lqr_period
        self.integral = 0.0
        self._zone = config.baselines.lqr_integral_zone
        self._gain = integral_lqr_gain(config, config.plant)

    def update_plant(self, plant: PlantParams) -> None:
        """Recompute the gain for measured plant parameters (the rope length enters (9))."""
        self._gain = integral_lqr_gain(self.config, plant)

    def command(self, time: float, state: Sequence[float]) -> float:
        """Return the acceleration to hold over [t, t + period) [m/s^2]."""
        error = state[0] - self.config.task.p_d
        x = np.array([error, state[1], state[2], state[3], self.integral])
        free = float(-self._gain @ x)
        accel = clip_acceleration(free, state[1], self.period, self.config.limits, 0.0)
        # Conditional integration: only near p_d, and while saturated only if the step eases
        # the saturation (its effect on the command, -K_z t e, points back inside the limits).
        step = self.period * error
        if abs(error) <= self._zone and (accel == free
                                         or (free - accel) * (-self._gain[4] * step) < 0.0):
            self.integral += step
        return accel
