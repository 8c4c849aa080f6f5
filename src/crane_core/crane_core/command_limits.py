"""Commands within the limits: the saturation to (7)-(8) and (29), what a drive accepts."""

import math

from crane_core.config import CraneConfig, Limits
from crane_core.plant import friction_force


def clip_acceleration(accel: float, speed: float, period: float, limits: Limits,
                      direction: float) -> float:
    """Return the command within the limits, for a command held over ``period`` [s].

    The speed reached at the end of the period, speed + accel period, is kept within
    |v| <= v_max and, for ``direction`` +1 (-1), within 0 <= v (v <= 0): the paper's
    0 <= v <= v_max of (29) for a forward move; ``direction`` 0 allows both ways. Then
    |a| <= a_max, which wins when the two disagree (a disturbance pushed v out of range).
    """
    low = 0.0 if direction > 0.0 else -limits.v_max
    high = 0.0 if direction < 0.0 else limits.v_max
    accel = min(max(accel, (low - speed) / period), (high - speed) / period)
    return min(max(accel, -limits.a_max), limits.a_max)


def acceleration_in_limits(accel: float, limits: Limits) -> bool:
    """Say whether an acceleration [m/s^2] is one a controller may send: finite, in a_max."""
    return math.isfinite(accel) and abs(accel) <= limits.a_max * (1.0 + 1e-9)


def rated_force(config: CraneConfig) -> float:
    """Return the largest actuating force [N] a command within the limits can ask for.

    Masses at trip_factor x a_max (3), friction (4) at trip_factor x v_max and the swing's
    pull at trip_factor x theta_max: a drive refuses a larger force command.
    """
    plant, limits = config.plant, config.limits
    return ((plant.M + plant.m) * limits.trip_factor * limits.a_max
            + friction_force(limits.trip_factor * limits.v_max, config.friction)
            + plant.m * plant.g * math.sin(limits.trip_factor * limits.theta_max))


def force_in_limits(force: float, config: CraneConfig) -> bool:
    """Say whether a force command [N] is finite and within ``rated_force``."""
    return math.isfinite(force) and abs(force) <= rated_force(config)


class SpeedReference:
    """The speed reference of a velocity-mode drive: the integral of the commanded accelerations.

    ``cmd/velocity`` stamped t_k carries v_ref(t_k + period) = v_ref(t_k) + a_k period, the
    speed the drive's reference ramps to, linearly, over the command's interval; a move's
    reference starts at the estimated speed. Kept within +-v_max, and finite: a_k is a
    limited command.
    """

    def __init__(self, speed: float, limits: Limits):
        self._limits = limits
        self.speed = self._clipped(speed)

    def _clipped(self, speed: float) -> float:
        return min(max(speed, -self._limits.v_max), self._limits.v_max)

    def after(self, accel: float, period: float) -> float:
        """Return the reference at the end of a ``period`` [s] commanded at ``accel``."""
        self.speed = self._clipped(self.speed + accel * period)
        return self.speed
