"""The base class every controller derives from, the command pair, and the safe stop.

A controller is asked for a command every ``period`` seconds with the time and the state it is
given (measured or estimated) ``[p, v, theta, omega]``. ``command_kind`` says what the command
is: ``'acceleration'``, the trolley acceleration [m/s^2] that a drive turns into force, or
``'force'``, the actuating force F_a [N] itself. The capabilities a controller may lack
(planning at the start, a plan to show, solver reports, parameter steps) are methods and
attributes of the base class that default to nothing.
"""

import math
from typing import Sequence

from crane_core.command_limits import clip_acceleration
from crane_core.config import CraneConfig, PlantParams, replace
from crane_core.plant import accelerations, actuating_force_for, friction_force

COMMAND_KINDS = ('acceleration', 'force')


class Controller:
    """Time and state in, one command out, at the controller's own rate."""

    command_kind = 'acceleration'
    period: float
    # a plan made at the start keeps the move within the limits (the MPC's constraints); the
    # others are checked on a predicted run before a goal is accepted (crane_core.move)
    plans_within_limits = False
    plan = None                 # (predicted states, moves) to show, if the controller plans
    reports: Sequence = ()      # one solver report per command, if the controller solves

    def start(self, state: Sequence[float]) -> None:
        """Prepare the move from ``state``; raise InfeasibleTaskError if it cannot be done."""

    def update_plant(self, plant: PlantParams) -> None:
        """Take measured plant parameters (rope length, masses) from now on."""

    def command(self, time: float, state: Sequence[float]) -> float:
        """Return the command to hold from ``time`` [s] for one period."""
        raise NotImplementedError


def command_pair(kind: str, value: float, state: Sequence[float], config: CraneConfig,
                 period: float) -> tuple[float, float]:
    """Return (acceleration [m/s^2], actuating force [N]) of a command in ``state``, in limits.

    Every command path comes through here: the acceleration is clipped so that |a| <= a_max
    and the speed at the end of the ``period`` stays within |v| <= v_max
    (``clip_acceleration``, (7)-(8)). An acceleration command's force is what the drive
    applies at the period's start, from the inverse dynamics (10)-(12) with friction
    compensation. A force command's acceleration is what (1)-(4) give for it; when that is
    out of limits the force becomes the one that gives the clipped acceleration (the force
    laws do not keep to the limits themselves). The acceleration is the estimator's input.
    """
    limits = config.limits
    if kind == 'acceleration':
        accel = clip_acceleration(value, state[1], period, limits, 0.0)
        return accel, actuating_force_for(state, accel, config.plant, config.friction)
    net = value - friction_force(state[1], config.friction)          # (3), d = 0
    free = accelerations(state, net, config.plant)[0]
    accel = clip_acceleration(free, state[1], period, limits, 0.0)
    if accel == free:
        return accel, value
    return accel, actuating_force_for(state, accel, config.plant, config.friction)


class InfeasibleTaskError(ValueError):
    """The task cannot be done within the limits; the message names the limit."""


def minimum_move_time(distance: float, v_max: float, a_max: float) -> float:
    """Shortest rest-to-rest time over ``distance`` within the speed and acceleration limits."""
    if distance <= v_max**2 / a_max:
        return 2.0 * math.sqrt(distance / a_max)
    return distance / v_max + v_max / a_max


def check_reachable(config: CraneConfig, distance: float) -> None:
    """Raise InfeasibleTaskError unless a rest-to-rest move over ``distance`` fits in T."""
    limits, task = config.limits, config.task
    needed = minimum_move_time(abs(distance), limits.v_max, limits.a_max)
    if needed > task.T + 1e-9:
        limit = ('limits.v_max' if abs(distance) > limits.v_max**2 / limits.a_max
                 else 'limits.a_max')
        raise InfeasibleTaskError(
            f'p_d = {task.p_d} m is {abs(distance):.4g} m away: that takes at least '
            f'{needed:.4g} s under limits.v_max = {limits.v_max} m/s and limits.a_max = '
            f'{limits.a_max} m/s^2 ({limit} binds), more than task.T = {task.T} s')


class CosineProfile(Controller):
    """Open-loop move to rest at p_d with a(t) = A sin(w t) + B (1 - cos(w t)), w = 2 pi / T.

    Planned from where the move starts (``start``, or the first command's state), at p(0)
    with speed v(0): the sine term moves the trolley, the ramp term takes the start speed
    away. Over [0, T] the sine adds no speed and A T^2 / (2 pi) of distance, the ramp B T and
    B T^2 / 2, so B = -v(0) / T and A = 2 pi (p_d - p(0) - v(0) T / 2) / T^2. From rest that
    is the plain sine, A = 2 pi p_d / T^2 with a peak speed of 2 p_d / T. Acceleration is zero
    at both ends, so a move much slower than the pendulum leaves little swing. After T it
    commands zero: it does not correct anything.
    """

    def __init__(self, config: CraneConfig):
        self.period = config.timing.t_c
        self._duration = config.task.T
        self._target = config.task.p_d
        self._limits = config.limits
        self._amplitude: float | None = None       # A and B, planned at the start
        self._ramp = 0.0

    def start(self, state: Sequence[float]) -> None:
        """Plan the move from ``state``; InfeasibleTaskError if it needs more than the limits.

        The limits are checked on bounds of the peaks, exact from rest: |a| <= |A| + 2 |B|
        and |v| <= |v(0)| + 2 |A| / w + |B| T.
        """
        duration = self._duration
        distance, speed = self._target - float(state[0]), float(state[1])
        ramp = -speed / duration
        amplitude = 2.0 * math.pi * (distance - 0.5 * speed * duration) / duration**2
        peak_accel = abs(amplitude) + 2.0 * abs(ramp)
        peak_speed = 2.0 * abs(speed) + abs(amplitude) * duration / math.pi
        if peak_accel > self._limits.a_max:
            raise InfeasibleTaskError(
                f'the move needs a peak acceleration of {peak_accel:.4g} m/s^2, '
                f'above limits.a_max = {self._limits.a_max} m/s^2')
        if peak_speed > self._limits.v_max:
            raise InfeasibleTaskError(
                f'the move needs a peak speed of {peak_speed:.4g} m/s, '
                f'above limits.v_max = {self._limits.v_max} m/s')
        self._amplitude, self._ramp = amplitude, ramp

    def command(self, time: float, state: Sequence[float]) -> float:
        if self._amplitude is None:
            self.start(state)
        if time >= self._duration:
            return 0.0
        # Mean of a(t) over the period starting at `time`, so that the held moves integrate
        # to exactly the distance and zero speed at T.
        w = 2.0 * math.pi / self._duration
        end = min(time + self.period, self._duration)
        sine = (math.cos(w * time) - math.cos(w * end)) / w
        ramp = (end - time) - (math.sin(w * end) - math.sin(w * time)) / w
        return (self._amplitude * sine + self._ramp * ramp) / self.period


# The MPC plans every period of the move before it starts, and the planning grows steeply
# with them: for 0.3 m, start_controller('mpc') took 0.46 s at 20 s, 1.2 s at 30 s, 2.9 s at
# 40 s, 18 s at 60 s and 138 s at 120 s here, the controller deaf meanwhile (a fuzzed goal of
# 100 s outlasted its stop). At v_max = 0.4 m/s, 30 s crosses a 12 m bay; the other
# controllers are checked on a predicted run of all of it.
MAX_MOVE_DURATION = 30.0


def config_for_goal(config: CraneConfig, target: float, duration: float) -> CraneConfig:
    """Return the configuration of a move to ``target`` [m] in ``duration`` [s].

    Raise InfeasibleTaskError with the reason when the goal cannot be a task: a non-finite
    number, a duration that is not a positive whole number of control periods, shorter than
    the residual-swing window or longer than MAX_MOVE_DURATION.
    """
    t_c = config.timing.t_c
    if not (math.isfinite(target) and math.isfinite(duration)):
        raise InfeasibleTaskError(f'the goal must be finite, got p_d = {target}, T = {duration}')
    if duration > MAX_MOVE_DURATION:
        raise InfeasibleTaskError(f'the duration {duration:.4g} s is longer than a move may be '
                                  f'({MAX_MOVE_DURATION:g} s: the MPC plans every period of it)')
    periods = duration / t_c
    if duration <= 0.0 or abs(periods - round(periods)) > 1e-6:
        raise InfeasibleTaskError(f'the duration must be a positive whole number of control '
                                  f'periods t_c = {t_c} s, got {duration} s')
    if duration < config.metrics.residual_window:
        raise InfeasibleTaskError(f'the duration {duration} s is shorter than '
                                  f'metrics.residual_window = {config.metrics.residual_window} s')
    return replace(config, task=replace(config.task, p_d=target, T=round(periods) * t_c))


class SafeStop(Controller):
    """Bring the trolley to rest within a_max, then hold it there.

    Each period it commands the deceleration that zeroes the speed by the period's end, at
    most a_max: closed on the speed of the state it is given, or, once the state is no
    longer known (``blind``: a stale estimate), on the speed its own commands leave.
    """

    def __init__(self, config: CraneConfig, period: float, speed: float):
        self.period = period
        self._a_max = config.limits.a_max
        self._speed = speed
        self._blind = False

    def blind(self, speed: float) -> None:
        """Track the speed from here on by the commands alone, from ``speed``: the state is stale.

        ``speed`` is what the commands so far left the drive's reference at, not a stale
        estimate's: braking it to exactly 0 leaves a velocity-mode drive no reference to creep at.
        """
        self._speed = speed
        self._blind = True

    def command(self, time: float, state: Sequence[float]) -> float:
        speed = self._speed if self._blind else state[1]
        accel = max(-self._a_max, min(self._a_max, -speed / self.period))
        self._speed = speed + accel * self.period
        return accel

    @property
    def at_rest(self) -> bool:
        """Whether its last command left the trolley at rest (as far as it knows)."""
        return abs(self._speed) < 1e-9
