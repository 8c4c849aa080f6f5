"""One move of the crane, as every driver runs it: the batch simulator and the controller node.

A ``Move`` holds a started controller and is stepped with (sample, state) at the controller's
command instants. It applies measured parameter steps, asks the controller for a command and
limits it (``command_pair``: a_max, and v_max at the period's end), and it supervises: when the
speed or the swing leaves the limits by more than ``limits.trip_factor`` (v_max and theta_max
are limits of the move, the trip is the protection), or the controller fails (an exception, a
non-finite command), the move stops. Stopping, also asked for by a driver (a stale estimate, a
stop signal, a cancel), hands the crane to ``SafeStop``: braking to rest within a_max, then
holding, with the reason kept in ``stop_reason``.

With ``timing.prepare_ahead`` a driver asks at each instant t_j for the command of t_(j+1)
(the first command of a move excepted: nothing before it could prepare it). The move then
predicts the state it is given to t_(j+1) by (14) with the accelerations it has commanded
(``CommandedAccelerations``), and the controller plans from that prediction: the command is
ready one period before the drive applies it (the preparation/feedback split of real-time
MPC). The supervisor always judges the state as it was given.
"""

from dataclasses import dataclass
import math
from typing import Sequence

from crane_core.config import CraneConfig, PlantParams
from crane_core.controller import (COMMAND_KINDS, command_pair, Controller,
                                   InfeasibleTaskError, SafeStop)
from crane_core.prediction import CommandedAccelerations


@dataclass(frozen=True)
class Command:
    """A limited command: ``value`` of the controller's ``kind``, and what it amounts to."""

    kind: str          # 'acceleration' [m/s^2] or 'force' [N]: what the plant takes
    value: float
    accel: float       # the trolley acceleration [m/s^2] it gives: the estimator's input
    force: float       # the actuating force F_a [N]


class Supervisor:
    """Says why a state is beyond the protection limits, or None while it is within them."""

    def __init__(self, config: CraneConfig):
        limits = config.limits
        self.speed_trip = limits.trip_factor * limits.v_max
        self.swing_trip = limits.trip_factor * limits.theta_max

    def fault(self, state: Sequence[float]) -> str | None:
        speed, swing = abs(state[1]), abs(state[2])
        if not math.isfinite(speed) or speed > self.speed_trip:
            return (f'the speed {speed:.4g} m/s is beyond {self.speed_trip:.4g} m/s '
                    '(limits.trip_factor x limits.v_max)')
        if not math.isfinite(swing) or swing > self.swing_trip:
            return (f'the swing {swing:.4g} rad is beyond {self.swing_trip:.4g} rad '
                    '(limits.trip_factor x limits.theta_max)')
        return None


class Move:
    """One move from ``start_sample``: commands every controller period, supervised."""

    def __init__(self, config: CraneConfig, controller: Controller, start_sample: int = 0,
                 supervised: bool = True, commanded: CommandedAccelerations | None = None):
        """Run ``controller`` from ``start_sample``.

        ``commanded``: the accelerations commanded before the move (by the move before it),
        which the prediction of its states starts from; default the crane at rest.
        """
        t_0 = config.timing.t_0
        self.samples_per_command = round(controller.period / t_0)
        if (self.samples_per_command < 1
                or abs(self.samples_per_command * t_0 - controller.period) > 1e-9):
            raise ValueError(f'controller period {controller.period} s is not a whole multiple '
                             f'of timing.t_0 = {t_0} s')
        if controller.command_kind not in COMMAND_KINDS:
            raise ValueError(f'controller command kind {controller.command_kind!r} is not one '
                             f'of {COMMAND_KINDS}')
        self.config, self.controller = config, controller
        self.start_sample = start_sample
        self.end_sample = start_sample + round(config.task.T / t_0)      # t = T
        self.supervisor = Supervisor(config) if supervised else None
        self.stopping: SafeStop | None = None
        self.stop_reason: str | None = None
        self.prepare_ahead = config.timing.prepare_ahead
        self.commanded = commanded or CommandedAccelerations(t_0, config.plant)
        self.started = False             # a failure before the first command is the goal's

    def time(self, sample: int) -> float:
        """Time since the move's start [s] of a plant sample."""
        return (sample - self.start_sample) * self.config.timing.t_0

    def due(self, sample: int) -> bool:
        """Whether ``sample`` is one of the move's command instants."""
        offset = sample - self.start_sample
        return offset >= 0 and offset % self.samples_per_command == 0

    def update_plant(self, plant: PlantParams) -> None:
        """Hand a measured parameter step (rope length, masses) to the controller."""
        self.controller.update_plant(plant)
        self.commanded.update_plant(plant)

    def _predicted(self, state: Sequence[float], observed_at: int, instant: int):
        """Return ``state`` of plant sample ``observed_at`` predicted to ``instant`` by (14)."""
        if instant == observed_at:
            return state
        return tuple(self.commanded.predict(state, observed_at, instant))

    def next_instant(self, sample: int) -> int:
        """Return the first command instant after ``sample``."""
        offset = sample - self.start_sample
        return self.start_sample + max(0, offset // self.samples_per_command + 1) \
            * self.samples_per_command

    def stop(self, reason: str, speed: float, blind: bool = False) -> None:
        """Brake to rest within a_max and hold, from ``speed`` [m/s]; the first reason stays.

        ``blind``: the state is stale, so the braking tracks the speed by its own commands,
        from ``speed``, the speed they commanded (``SafeStop.blind``).
        """
        if self.stopping is None:
            self.stopping = SafeStop(self.config, self.controller.period, speed)
            self.stop_reason = reason
        if blind:
            self.stopping.blind(speed)

    def command(self, instant: int, state: Sequence[float],
                observed_at: int | None = None) -> Command:
        """Return the limited command for the period that starts at plant sample ``instant``.

        ``state`` is of plant sample ``observed_at`` (default ``instant``); the controller is
        given it predicted to the instant.
        """
        fault = self.supervisor.fault(state) if self.supervisor else None
        if fault is not None:
            self.stop(f'supervisor: {fault}', state[1])
        state = self._predicted(state, instant if observed_at is None else observed_at, instant)
        value = math.nan
        if self.stopping is None:
            try:
                value = float(self.controller.command(self.time(instant), state))
            except (ArithmeticError, ValueError) as error:
                if isinstance(error, InfeasibleTaskError) or not self.started:
                    raise                # the goal was not checked: there is no move to stop
                self.stop(f'the controller failed: {error}', state[1])
            else:
                if not math.isfinite(value):
                    self.stop(f'the controller commanded {value} at t = '
                              f'{self.time(instant):.4g} s', state[1])
        self.started = True
        kind = self.controller.command_kind
        if self.stopping is not None:
            accel = self.stopping.command(self.time(instant), state)
            accel, force = command_pair('acceleration', accel, state, self.config,
                                        self.controller.period)
        else:
            accel, force = command_pair(kind, value, state, self.config, self.controller.period)
        self.commanded.command(instant, accel)
        self.commanded.forget_before(instant - self.samples_per_command)
        return Command(kind, accel if kind == 'acceleration' else force, accel, force)
