"""Input shaping: a rest-to-rest trapezoidal move convolved with a ZV or ZVD shaper.

The reference is a trapezoidal speed profile (accelerate at ``baselines.shaping_accel`` or
a_max, whichever is smaller, cruise, brake at the same rate) whose shaped version ends at
T. The shaper is a train of impulses A_i at t_i, designed for the undamped swing of the
linear model (9), w_n = sqrt(g/l) (the payload has no damping of its own; friction acts on
the trolley):

* ZV: A = [1/2, 1/2] at t = [0, pi / w_n] (half a swing period);
* ZVD: A = [1/4, 1/2, 1/4] at t = [0, pi / w_n, 2 pi / w_n], which also has zero derivative of
  the residual vibration with respect to the frequency, so it tolerates a wrong rope length.

The shaped acceleration sum A_i a_ref(t - t_i) leaves no swing after the move on the linear
model with a rigid drive. The impulses are positive and sum to one, so the shaped move stays
within the trapezoid's own speed and acceleration: |a| <= shaping_accel <= a_max and
0 <= v <= the cruise speed <= v_max. The cruise speed is the one that ends the shaped move at
T, capped at v_max (the move then ends sooner); InfeasibleTaskError when no trapezoid at
shaping_accel can do it in time.

Feedback on position: the trolley tracks the shaped reference with a critically damped PD on
position and speed, bandwidth ``baselines.shaping_feedback_bandwidth``, added to the shaped
acceleration. Without a disturbance it has nothing to correct; after one, it brings the
trolley to p_d at the end of the move and holds it there. The command is saturated to the
limits (|a| <= a_max, and the speed range of (29) over [0, T]) by ``clip_acceleration``; there
is no integral state. The swing is not fed back: a swing excited by a disturbance stays.
"""

import math
from typing import Sequence

from crane_core.command_limits import clip_acceleration
from crane_core.config import CraneConfig
from crane_core.controller import Controller, InfeasibleTaskError

SHAPERS = ('zv', 'zvd')


def shaper_impulses(kind: str, natural_frequency: float) -> tuple[tuple, tuple]:
    """Return the amplitudes and times [s] of the undamped ZV or ZVD shaper at w_n [rad/s]."""
    half_period = math.pi / natural_frequency
    if kind == 'zv':
        return (0.5, 0.5), (0.0, half_period)
    if kind == 'zvd':
        return (0.25, 0.5, 0.25), (0.0, half_period, 2.0 * half_period)
    raise ValueError(f'unknown shaper {kind!r}: choose one of {", ".join(SHAPERS)}')


class Trapezoid:
    """Rest-to-rest move over ``distance`` [m] >= 0 at ``accel`` [m/s^2], cruising at ``speed``."""

    def __init__(self, distance: float, accel: float, speed: float):
        self.accel, self.speed = accel, speed
        self.ramp = speed / accel                               # time to reach the cruise
        self.duration = (2.0 * self.ramp + (distance - speed * self.ramp) / speed
                         if distance > 0.0 else 0.0)
        self.distance = distance

    def at(self, time: float) -> tuple[float, float]:
        """Return position [m] and speed [m/s] at ``time`` [s]."""
        if time <= 0.0:
            return 0.0, 0.0
        if time >= self.duration:
            return self.distance, 0.0
        if time < self.ramp:
            return 0.5 * self.accel * time**2, self.accel * time
        left = self.duration - time
        if left > self.ramp:
            return self.speed * (time - 0.5 * self.ramp), self.speed
        return self.distance - 0.5 * self.accel * left**2, self.accel * left


def trapezoid_for(distance: float, duration: float, accel: float, v_max: float) -> Trapezoid:
    """Return the trapezoid at ``accel`` that covers ``distance`` in ``duration`` (or less).

    The cruise speed solves distance = v (duration - v / accel), the smaller root; capped at
    v_max. Raise InfeasibleTaskError when even a triangle at ``accel`` is too slow.
    """
    discriminant = duration**2 - 4.0 * distance / accel
    if duration <= 0.0 or discriminant < 0.0:
        raise InfeasibleTaskError(
            f'a trapezoidal move of {distance:.4g} m at baselines.shaping_accel = {accel} m/s^2 '
            f'takes at least {2.0 * math.sqrt(distance / accel):.4g} s, more than the '
            f'{max(duration, 0.0):.4g} s that task.T leaves beside the shaper')
    speed = 0.5 * accel * (duration - math.sqrt(discriminant))
    return Trapezoid(distance, accel, min(speed, v_max))


class ShapedMove(Controller):
    """A ZV- or ZVD-shaped trapezoid with position feedback; one instance runs one move."""

    command_kind = 'acceleration'

    def __init__(self, config: CraneConfig, kind: str):
        settings = config.baselines
        self.config = config
        self.period = settings.shaping_period
        self.amplitudes, self.delays = shaper_impulses(kind, config.plant.natural_frequency)
        self._bandwidth = settings.shaping_feedback_bandwidth
        self._accel = min(settings.shaping_accel, config.limits.a_max)
        self._start: float | None = None       # position at the first call [m]
        self._direction = 0.0
        self.trapezoid: Trapezoid | None = None

    def _plan(self, position: float) -> None:
        distance = self.config.task.p_d - position
        self._start = position
        self._direction = math.copysign(1.0, distance) if distance != 0.0 else 0.0
        self.trapezoid = trapezoid_for(abs(distance), self.config.task.T - self.delays[-1],
                                       self._accel, self.config.limits.v_max)

    def reference(self, time: float) -> tuple[float, float]:
        """Return the shaped position [m] and speed [m/s] at ``time`` [s]."""
        position, speed = self._start, 0.0
        for amplitude, delay in zip(self.amplitudes, self.delays):
            p, v = self.trapezoid.at(time - delay)
            position += self._direction * amplitude * p
            speed += self._direction * amplitude * v
        return position, speed

    def command(self, time: float, state: Sequence[float]) -> float:
        """Return the acceleration to hold over [t, t + period) [m/s^2]."""
        if self.trapezoid is None:
            self._plan(state[0])
        position, speed = self.reference(time)
        # The shaped acceleration averaged over the period: held, it gives the reference speed
        # exactly at the end of the period.
        accel = (self.reference(time + self.period)[1] - speed) / self.period
        w = self._bandwidth
        accel += w * w * (position - state[0]) + 2.0 * w * (speed - state[1])
        during_task = time < self.config.task.T        # (29) holds over the task only
        return clip_acceleration(accel, state[1], self.period, self.config.limits,
                                 self._direction if during_task else 0.0)
