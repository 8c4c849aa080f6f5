import math

import numpy as np
import pytest

from crane_core.config import ParameterStep
from crane_core.plant import (accelerations, actuating_force_for, friction_force,
                              mechanical_energy, ParameterSchedule, rk4_step)

T_0 = 0.0005


def run(state, steps, force_of_state, plant, friction=None):
    states = [state]
    for _ in range(steps):
        state = rk4_step(state, force_of_state(state), 0.0, T_0, plant, friction)
        states.append(state)
    return np.array(states)


def crossing_times(signal, dt):
    """Return the times of the upward zero crossings, linearly interpolated between samples."""
    index = np.flatnonzero((signal[:-1] < 0.0) & (signal[1:] >= 0.0))
    return (index + signal[index] / (signal[index] - signal[index + 1])) * dt


def test_frictionless_pendulum_conserves_energy_over_100_s(config):
    plant = config.plant
    start = (0.0, 0.0, 0.1, 0.0)
    states = run(start, round(100.0 / T_0), lambda s: 0.0, plant)
    energies = np.array([mechanical_energy(s, plant) for s in states[::200]])
    swing_energy = plant.m * plant.g * plant.l * (1.0 - math.cos(0.1))
    # Bound: 1e-9 of the swing energy; RK4 at t_0 drifts by about 1e-13 here.
    assert np.max(np.abs(energies - energies[0])) < 1e-9 * swing_energy
    # ... while the swing itself is far from trivial: the trolley and payload exchange momentum.
    assert np.ptp(states[:, 1]) > 0.01


def test_small_angle_period_with_trolley_held(config):
    plant = config.plant
    hold_trolley = lambda s: actuating_force_for(s, 0.0, plant, None)  # noqa: E731
    states = run((0.0, 0.0, 0.01, 0.0), round(20.0 / T_0), hold_trolley, plant)
    # The drive holds its force over each 0.5 ms step, so the trolley creeps a little.
    assert np.max(np.abs(states[:, 1])) < 1e-4
    period = np.mean(np.diff(crossing_times(states[:, 2], T_0)))
    assert period == pytest.approx(2.0 * math.pi * math.sqrt(plant.l / plant.g), rel=1e-3)


def test_free_trolley_swings_faster_by_the_mass_ratio(config):
    plant = config.plant
    states = run((0.0, 0.0, 0.01, 0.0), round(20.0 / T_0), lambda s: 0.0, plant)
    period = np.mean(np.diff(crossing_times(states[:, 2], T_0)))
    frequency = math.sqrt(plant.g * (plant.M + plant.m) / (plant.M * plant.l))
    assert period == pytest.approx(2.0 * math.pi / frequency, rel=1e-3)


@pytest.mark.parametrize('compensate', [True, False])
def test_inverse_dynamics_gives_the_commanded_acceleration(config, compensate):
    rng = np.random.default_rng(3)
    friction = config.friction if compensate else None
    for _ in range(200):
        state = (0.0, rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3), rng.uniform(-1.0, 1.0))
        wanted = rng.uniform(-0.2, 0.2)
        force = actuating_force_for(state, wanted, config.plant, friction)
        resisting = friction_force(state[1], config.friction) if compensate else 0.0
        trolley, swing = accelerations(state, force - resisting, config.plant)
        assert trolley == pytest.approx(wanted, abs=1e-12)
        # and eq. (2) holds for the resulting swing acceleration
        residual = (config.plant.l * swing + math.cos(state[2]) * trolley
                    + config.plant.g * math.sin(state[2]))
        assert residual == pytest.approx(0.0, abs=1e-12)


def test_drive_tracks_acceleration_through_the_integrator(config):
    plant, friction = config.plant, config.friction
    wanted = 0.15
    drive = lambda s: actuating_force_for(s, wanted, plant, friction)  # noqa: E731
    states = run((0.0, 0.05, 0.02, -0.1), round(1.0 / T_0), drive, plant, friction)
    # The force is held over each 0.5 ms step while the swing term changes: 1e-4 m/s after 1 s.
    assert states[-1, 1] - states[0, 1] == pytest.approx(wanted * 1.0, abs=1e-4)


def test_without_compensation_friction_slows_the_trolley(config):
    plant, friction = config.plant, config.friction
    drive = lambda s: actuating_force_for(s, 0.1, plant, None)  # noqa: E731
    states = run((0.0, 0.05, 0.0, 0.0), round(1.0 / T_0), drive, plant, friction)
    assert states[-1, 1] < 0.05   # 4.4 N of Coulomb friction beats 0.8 N of drive force


def test_friction_model_terms(config):
    friction = config.friction
    velocity = 0.2
    expected = (4.4 * math.tanh(velocity / 0.01) + 0.05 * velocity + 0.45 * velocity**2)
    assert friction_force(velocity, friction) == pytest.approx(expected, rel=1e-15)
    assert friction_force(-velocity, friction) == pytest.approx(-expected, rel=1e-15)
    assert friction_force(0.0, friction) == 0.0


def test_parameter_schedule_steps(config):
    schedule = ParameterSchedule(config.plant, [ParameterStep(time=1.0, name='l', value=1.0),
                                                ParameterStep(time=4.0, name='m', value=1.2)])
    assert schedule.at(0.9999).l == 0.75
    assert schedule.at(1.0).l == 1.0 and schedule.at(1.0).m == 1.025
    assert schedule.at(5.0).l == 1.0 and schedule.at(5.0).m == 1.2
    assert schedule.at(5.0).M == config.plant.M
