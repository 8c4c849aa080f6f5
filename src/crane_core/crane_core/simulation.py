"""Batch closed-loop simulation without ROS, and the simulated crane it steps.

The plant is integrated every t_0. The controller is asked for a command every one of its
periods and the command is held in between. It is given the true state when
``sensing.ideal`` is true (as in the paper), otherwise the estimator's state from the sensor
model. An acceleration command goes through the drive model, which applies the inverse
dynamics (10)-(12) with the nominal parameters at every plant sample, as a drive's inner
force loop would; a force command is applied as it is. Commands come through a ``Move``,
which limits and supervises them; with ``timing.prepare_ahead`` each one is computed at the
instant before its own, from the state seen there predicted to its instant. With
``sensing.parameter_changes: measured`` the drive, the estimator and the controller are told
of each parameter step when it happens.

The ROS nodes step the same objects (SimulatedCrane, SensorModel, StateEstimator and the
Move) on the same samples, so a lockstep run of the node graph is this computation.
"""

from dataclasses import dataclass
import math

import numpy as np

from crane_core.config import CraneConfig, PlantParams
from crane_core.controller import COMMAND_KINDS, Controller
from crane_core.disturbance import Disturbance
from crane_core.move import Move
from crane_core.numerics import numeric_errors, NumericalError
from crane_core.plant import actuating_force_for, friction_force, ParameterSchedule, rk4_step
from crane_core.sensing import SensorModel, StateEstimator


@dataclass(frozen=True)
class Trajectory:
    """A sampled run. Sample n is at ``time[n] = n t_0``.

    ``state`` (n + 1, 4) holds [p, v, theta, omega] at each sample. The per-interval arrays,
    of length n, hold what acted over [time[n], time[n + 1]): the actuating force F_a [N], the
    friction F_r(v) at the start of the interval [N], the disturbance d [N], and the command
    (m/s^2 or N, per ``command_kind``).
    """

    time: np.ndarray
    state: np.ndarray
    actuating_force: np.ndarray
    friction: np.ndarray
    disturbance: np.ndarray
    command: np.ndarray
    command_kind: str
    stop_reason: str | None = None      # why the move was stopped, if it was


@dataclass(frozen=True)
class Step:
    """What acted over one plant interval [n, n + 1): F_a, friction, disturbance [N]."""

    force: float
    friction: float
    disturbance: float


class SimulatedCrane:
    """The nonlinear crane of (1)-(4) with its drive, advanced one plant sample at a time."""

    def __init__(self, config: CraneConfig, friction_compensation: bool = True,
                 state: tuple = (0.0, 0.0, 0.0, 0.0)):
        self._config = config
        self._t_0 = config.timing.t_0
        self._schedule = ParameterSchedule(config.plant, config.changes)
        self._disturbance = Disturbance(config.disturbance)
        self._drive_friction = config.friction if friction_compensation else None
        self._measured = config.sensing.parameter_changes == 'measured'
        self.plant = self.drive_plant = config.plant
        self.sample = 0
        self.state = tuple(float(x) for x in state)     # [p, v, theta, omega]
        self.command_kind, self.command = 'force', 0.0
        self.braking = False

    def set_command(self, kind: str, value: float) -> None:
        """Hold ``value`` (m/s^2 or N, per ``kind``) from this sample on; ends a quick stop."""
        if kind not in COMMAND_KINDS:
            raise ValueError(f'command kind {kind!r} is not one of {COMMAND_KINDS}')
        if not math.isfinite(value):
            raise ValueError(f'non-finite command {value!r} at sample {self.sample}')
        self.command_kind, self.command, self.braking = kind, float(value), False

    def quick_stop(self) -> None:
        """Brake the trolley to rest within a_max and hold it there, as a drive does itself.

        A crane drive stops on its own ramp when its commands stop coming (command timeout):
        it knows its own speed, so the ramp is closed on the true speed, sample by sample.
        The next ``set_command`` ends it.
        """
        self.command_kind, self.braking = 'acceleration', True

    def parameter_step(self) -> PlantParams | None:
        """Apply a parameter step due at this sample; return it if it is measured."""
        plant = self._schedule.at(self.sample * self._t_0)
        if plant is self.plant:
            return None
        self.plant = plant
        if self._measured:
            self.drive_plant = plant
            return plant
        return None

    def step(self) -> Step:
        """Integrate one t_0 with the held command; return what acted over the interval."""
        t_0, state = self._t_0, self.state
        if self.braking:
            a_max = self._config.limits.a_max
            self.command = max(-a_max, min(a_max, -state[1] / t_0))
        if self.command_kind == 'acceleration':
            # The drive holds its force over the step: it compensates friction at the step's
            # mid-point speed, which the stiff tanh of (4) makes matter near rest.
            midpoint = (state[0], state[1] + 0.5 * self.command * t_0, state[2], state[3])
            force = actuating_force_for(midpoint, self.command, self.drive_plant,
                                        self._drive_friction)
        else:
            force = self.command
        push = self._disturbance.force(self.sample * t_0)
        acted = Step(force, friction_force(state[1], self._config.friction), push)
        self.state = rk4_step(state, force, push, t_0, self.plant, self._config.friction)
        self.sample += 1
        return acted


def simulate(config: CraneConfig, controller: Controller, friction_compensation: bool = True,
             supervised: bool = True, start_state: tuple = (0.0, 0.0, 0.0, 0.0)) -> Trajectory:
    """Run the task from ``start_state`` (default at rest at p = 0) over [0, T] and its hold.

    The controller is driven by a ``Move`` (crane_core.move): commands limited, and with
    ``supervised`` the move stopped when the crane leaves the limits; ``stop_reason`` of the
    trajectory says why a move was stopped. A run whose numbers leave floating point stops
    with a NumericalError at that sample.
    """
    with numeric_errors('the simulation'):
        return _simulate(config, controller, friction_compensation, supervised, start_state)


def _simulate(config: CraneConfig, controller: Controller, friction_compensation: bool,
              supervised: bool, start_state: tuple) -> Trajectory:
    t_0 = config.timing.t_0
    move = Move(config, controller, 0, supervised)
    samples = round((config.task.T + config.metrics.hold_window) / t_0)
    crane = SimulatedCrane(config, friction_compensation, start_state)
    sensors = None if config.sensing.ideal else SensorModel(config)
    estimator = None if config.sensing.ideal else StateEstimator(config, start_state)

    states = np.empty((samples + 1, 4))
    forces, frictions, disturbances, commands = (np.empty(samples) for _ in range(4))
    states[0] = crane.state
    prepared = None          # prepare_ahead: the command for the next instant, made at this one
    for n in range(samples):
        measured_plant = crane.parameter_step()
        if measured_plant is not None:
            move.update_plant(measured_plant)
            if estimator is not None:
                estimator.update_plant(measured_plant)
        if sensors is not None:
            for measurement in sensors.observe(n, crane.state):
                estimator.measure(measurement)
        if move.due(n):
            seen = crane.state if estimator is None else estimator.estimate(n)
            command = prepared or move.command(n, seen)
            crane.set_command(command.kind, command.value)
            if estimator is not None:
                estimator.command(n, command.accel)
            if move.prepare_ahead and n + move.samples_per_command < samples:
                prepared = move.command(n + move.samples_per_command, seen, observed_at=n)
        acted = crane.step()
        forces[n], frictions[n], disturbances[n] = acted.force, acted.friction, acted.disturbance
        commands[n] = crane.command
        states[n + 1] = crane.state
        if not all(math.isfinite(x) for x in crane.state):
            raise NumericalError(f'the simulated crane left floating point at t = {n * t_0} s: '
                                 'a configuration value is outside the range the model can '
                                 'compute with')
    return Trajectory(time=np.arange(samples + 1) * t_0, state=states, actuating_force=forces,
                      friction=frictions, disturbance=disturbances, command=commands,
                      command_kind=controller.command_kind, stop_reason=move.stop_reason)


class LostSamplesError(ValueError):
    """Ground-truth samples missing from a recorded run."""


def sampled_trajectory(samples: dict[int, tuple], start: int, end: int, config,
                       fill_gaps: bool, step: int = 1) -> tuple[Trajectory, int]:
    """Rebuild the sampled run [start, end] from the ground truth (sample -> state, effort).

    The ground truth comes every ``step`` plant samples (at the multiples of it); the
    trajectory has those samples, its time counted from ``start``. A sample's effort is the
    force that acted over the interval before it (as the plant node publishes it). Where
    every sample must be there (``fill_gaps`` false), a lost one is an error; a reader of the
    plant's samples may lose some, and then (``fill_gaps``) they are interpolated, held at
    the ends, and counted.
    """
    indices = np.arange(-(-start // step) * step, end + 1, step)
    have = np.array([n in samples for n in indices])
    lost = int(np.sum(~have))
    if (lost and not fill_gaps) or not np.any(have[1:]):
        raise LostSamplesError(f'{lost} ground-truth samples were lost, first '
                               f'{indices[~have][0]}')
    known = indices[have]
    states = np.column_stack([
        np.interp(indices, known, [samples[n][0][j] for n in known]) for j in range(4)])
    forces = np.interp(indices[1:], known[known > start],
                       [samples[n][1] for n in known[known > start]])
    frictions = np.array([friction_force(v, config.friction) for v in states[:-1, 1]])
    zeros = np.zeros(len(forces))
    return Trajectory(time=(indices - start) * config.timing.t_0, state=states,
                      actuating_force=forces, friction=frictions, disturbance=zeros,
                      command=zeros, command_kind='acceleration'), lost
