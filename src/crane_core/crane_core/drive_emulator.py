"""A crane's drive as the stack meets it on real hardware: speed loop, crane, sensors, timeout.

The reference implementation of the driver contract (README, "Connecting a real crane") and
the test bench of hardware mode. It is independent of the simulator (``crane_core/plant.py``
and its RK4): its own equations, its own fixed-step integrator and its own sensors, so that a
move that lands here is a check of the stack, not of the model against itself.

- The drive is in velocity mode, as most crane inverters are: a first-order speed loop
  dv/dt = (v_ref - v) / tau follows the speed reference v_ref (the force it takes, friction
  (4) included, is the drive's business and is only reported). A ``cmd/velocity`` command
  stamped t_k with value x ramps v_ref linearly from where it is at t_k to x at
  t_k + ``command_period``; a ``cmd/accel`` command (acceleration mode) ramps it at the
  commanded rate until the next one. The ramp's rate is within a_max, v_ref within v_max.
- The payload swings by eq. (2) under the trolley's acceleration; integrated by RK4 at
  ``drive.step`` (1 ms), each step cut at the next event (a command's instant, a ramp's end,
  an acquisition), so that every event happens at its exact instant.
- No command received for ``command_timeout`` and the drive ramps v_ref to 0 within a_max,
  then holds: the crane brakes to rest on its own when the controller dies (or the link to
  it is down). A command that arrives more than ``command_timeout`` after its instant is
  stale and refused: after a link's cut a reliable topic delivers the commands it held back.
- The sensors sample at ``sensors.period`` (100 Hz) on the host clock's grid, each
  acquisition jittered by up to ``stamp_jitter`` and sent up to ``send_delay`` after it,
  lost (not sent) with probability ``dropout``; the encoder quantizes, the swing sensor is
  noisy. Seeded: the same seed gives the same draws.
"""

import math
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np
from pydantic import model_validator

from crane_core.config import document_config, FrictionParams, PlantParams, read_yaml
from crane_core.config_models import Fraction, NonNegative, Positive, Section, Seed
from crane_core.config_rules import disagreement
from crane_core.speed_loop_crane import NS, SpeedLoopCrane, State
from crane_core.stamped_commands import StampedCommands

COMMAND_INPUTS = ('velocity', 'acceleration')


class DriveParams(Section):
    """The drive: its input, speed loop, limits, watchdog and integration step (``drive``)."""

    command_input: Literal[COMMAND_INPUTS]
    command_period: Positive    # a velocity command's ramp lasts this [s]
    tau: Positive               # speed loop time constant [s]
    step: Positive              # RK4 step [s]
    v_max: Positive             # [m/s]
    a_max: Positive             # [m/s^2]
    command_timeout: Positive   # [s]
    command_window: Positive    # a stamp further from the host clock: dropped [s]
    tick: Positive              # the node integrates and publishes this often [s]


class SensorParams(Section):
    """The encoder, the swing sensor, their timing and the true-state topic (``sensors``)."""

    period: Positive                # nominal acquisition period [s]
    stamp_jitter: NonNegative       # acquisition: nominal +- this [s]
    send_delay: NonNegative         # sent within this after acquisition [s]
    dropout: Fraction
    encoder_resolution: Positive    # [m]
    swing_noise: NonNegative        # standard deviation [rad]
    state_period: Positive          # the true state on ``state`` [s]
    seed: Seed


class DriveConfig(Section):
    """Everything the emulator needs: the crane, its friction, the drive, the sensors."""

    plant: PlantParams
    friction: FrictionParams
    drive: DriveParams
    sensors: SensorParams

    @model_validator(mode='after')
    def _consistent(self) -> 'DriveConfig':
        drive, sensors = self.drive, self.sensors
        if drive.step >= drive.tau:
            raise disagreement({'drive.step': drive.step, 'drive.tau': drive.tau},
                               {'drive.step': 'must be below {others} (RK4 follows the speed '
                                              'loop)'})
        if 2.0 * sensors.stamp_jitter >= sensors.period:
            raise disagreement(
                {'sensors.stamp_jitter': sensors.stamp_jitter, 'sensors.period': sensors.period},
                {'sensors.stamp_jitter': 'must be under half of {others}'})
        return self


def load_drive_config(path: str | Path) -> DriveConfig:
    """Read config/drive_emulator.yaml; a ConfigError names the file and the key."""
    return document_config(DriveConfig, read_yaml(Path(path)), str(path))


class Reading(NamedTuple):
    """A measurement: acquired at ``stamp_ns``, to be sent at ``send_ns`` (host clock)."""

    stamp_ns: int
    send_ns: int
    position: float        # [m], quantized
    swing: float           # [rad], noisy


class TrueState(NamedTuple):
    """The emulated crane's true state at ``stamp_ns``, and the drive's force [N]."""

    stamp_ns: int
    state: State
    force: float


def _next_on_grid(time_ns: int, period_ns: int) -> int:
    return (time_ns // period_ns + 1) * period_ns


class DriveEmulator:
    """The drive's whole behaviour over host time: commands in, readings and true states out."""

    def __init__(self, config: DriveConfig, now_ns: int, position: float = 0.0):
        self.config = config
        drive, sensors = config.drive, config.sensors
        self.crane = SpeedLoopCrane(config, now_ns, position)
        self._commands = StampedCommands()
        self._period_ns = round(sensors.period * NS)
        self._state_period_ns = round(sensors.state_period * NS)
        self._timeout_ns = round(drive.command_timeout * NS)
        self._window_ns = round(drive.command_window * NS)
        self._random = np.random.default_rng(sensors.seed)
        self._nominal_ns = _next_on_grid(now_ns, self._period_ns)
        self._acquisition_ns, self._pending = self._schedule(self._nominal_ns)
        self._next_state_ns = _next_on_grid(now_ns, self._state_period_ns)
        self._outgoing: list[Reading] = []
        self.last_command_ns: int | None = None     # when the latest command was received
        self.braking = False                        # the command timeout's stop
        self.timeouts = 0
        self.dropouts = 0
        self.stale_commands = 0                     # refused: older than the command timeout
        self.latest_applied_late_ns = 0             # the most an applied one came late [ns]

    def _schedule(self, nominal_ns: int) -> tuple[int, tuple[int, bool, float]]:
        """Draw an acquisition's instant, send delay, loss and noise (always all four)."""
        sensors = self.config.sensors
        jitter, delay, lost, noise = self._random.random(3).tolist() + [self._random.normal()]
        acquisition = nominal_ns + round((2.0 * jitter - 1.0) * sensors.stamp_jitter * NS)
        return acquisition, (round(delay * sensors.send_delay * NS), lost < sensors.dropout,
                             sensors.swing_noise * noise)

    def command(self, stamp_ns: int, value: float, received_ns: int) -> str | None:
        """Queue a command of the configured kind for ``stamp_ns``; None, or why it is refused."""
        drive = self.config.drive
        limit = drive.v_max if drive.command_input == 'velocity' else drive.a_max
        if not math.isfinite(value) or abs(value) > limit * (1.0 + 1e-9):
            return f'{value!r} is beyond the {drive.command_input} limit {limit}'
        if abs(stamp_ns - received_ns) > self._window_ns:
            return (f'stamped {(stamp_ns - received_ns) / NS:+.3f} s from the host clock, '
                    f'beyond drive.command_window = {drive.command_window} s')
        late_ns = received_ns - stamp_ns
        if late_ns > self._timeout_ns:
            # a backlog a reliable topic delivers after a link came back: the drive's own
            # stop has taken over from commands this old
            self.stale_commands += 1
            return (f'stale: it came {late_ns / NS:.3f} s after its instant, more than '
                    f'drive.command_timeout = {drive.command_timeout} s')
        self.latest_applied_late_ns = max(self.latest_applied_late_ns, late_ns)
        self._commands.add(max(stamp_ns, self.crane.time_ns), value)   # a late one acts now
        self.last_command_ns = received_ns
        self.braking = False
        return None

    def _apply(self, value: float) -> None:
        if self.config.drive.command_input == 'velocity':
            self.crane.ramp(value, self.config.drive.command_period)
        else:
            self.crane.accelerate(value)

    def advance(self, now_ns: int) -> tuple[list[Reading], list[TrueState]]:
        """Run to ``now_ns``; return the readings due to be sent by then, and the true states."""
        states = []
        while True:
            events = [self._acquisition_ns, self._next_state_ns]
            queued = self._commands.next_instant()
            if queued is not None:
                events.append(queued)
            deadline = None
            if self.last_command_ns is not None and not self.braking:
                deadline = self.last_command_ns + self._timeout_ns
                events.append(deadline)
            event = min(events)
            if event > now_ns:
                break
            self.crane.advance_to(max(event, self.crane.time_ns))
            time = self.crane.time_ns
            value = self._commands.due(time)
            if value is not None:
                self._apply(value)
            if deadline is not None and time >= deadline:
                self.braking = True         # what a dead controller left queued is dropped
                self.timeouts += 1
                self._commands = StampedCommands()
                self.crane.brake()
            if time >= self._acquisition_ns:
                self._acquire()
            if time >= self._next_state_ns:
                states.append(TrueState(time, self.crane.state, self.crane.force()))
                self._next_state_ns += self._state_period_ns
        self.crane.advance_to(now_ns)
        due = sorted(r for r in self._outgoing if r.send_ns <= now_ns)
        self._outgoing = [r for r in self._outgoing if r.send_ns > now_ns]
        return due, states

    def _acquire(self) -> None:
        delay, lost, noise = self._pending
        if lost:
            self.dropouts += 1
        else:
            p, _, theta, _ = self.crane.state
            resolution = self.config.sensors.encoder_resolution
            self._outgoing.append(Reading(self.crane.time_ns, self.crane.time_ns + delay,
                                          resolution * round(p / resolution), theta + noise))
        self._nominal_ns += self._period_ns
        self._acquisition_ns, self._pending = self._schedule(self._nominal_ns)
