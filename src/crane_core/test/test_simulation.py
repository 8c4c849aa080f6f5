import math

import numpy as np
import pytest

from crane_core.controller import command_pair, Controller, CosineProfile, InfeasibleTaskError
from crane_core.metrics import compute_metrics
from crane_core.plant import actuating_force_for
from crane_core.simulation import LostSamplesError, sampled_trajectory, simulate


class ConstantForce(Controller):
    command_kind = 'force'

    def __init__(self, force, period=0.1):
        self.force, self.period = force, period

    def command(self, time, state):
        return self.force


def test_cosine_profile_moves_rest_to_rest(config):
    run = simulate(config, CosineProfile(config))
    metrics = compute_metrics(run, config, alpha=0.01)
    assert run.time[-1] == pytest.approx(10.0) and len(run.time) == 20001
    assert metrics['final_position_m'] == pytest.approx(0.6, abs=2e-3)
    assert abs(metrics['final_velocity_mps']) < 1e-6
    assert metrics['max_swing_rad'] < config.limits.theta_max
    assert np.max(run.state[:, 1]) <= 2 * 0.6 / 7 + 1e-6       # the profile's peak speed
    # Energy is about Coulomb friction times distance: the inertial work is given back.
    assert metrics['energy_J'] == pytest.approx(4.4 * 0.6, rel=0.01)


def test_commands_are_held_for_the_controller_period(config):
    controller = CosineProfile(config)
    run = simulate(config, controller)
    per_period = run.command[:14000].reshape(70, 200)
    assert np.all(per_period == per_period[:, :1])
    assert not np.all(per_period[:, 0] == per_period[0, 0])


def test_force_commands_within_the_limits_are_applied_as_they_are(load):
    config = load('friction.f_r0=0', 'friction.k_p=0', 'friction.k_r=0', 'limits.v_max=10')
    run = simulate(config, ConstantForce(0.8025))
    assert np.all(run.actuating_force == 0.8025)
    # Without friction the horizontal momentum of trolley and payload grows as F t.
    p = config.plant
    v, theta, omega = run.state[-1, 1:]
    momentum = (p.M + p.m) * v + p.m * p.l * math.cos(theta) * omega
    assert momentum == pytest.approx(0.8025 * run.time[-1], rel=1e-9)
    assert abs(run.state[-1, 2]) > 1e-3                        # and the payload swings


def test_disturbance_pushes_the_open_loop_move_off_target(load):
    for kind in ('random', 'impulse', 'sine'):
        config = load(f'disturbance.kind={kind}')
        run = simulate(config, CosineProfile(config))
        assert np.any(run.disturbance != 0.0)
        metrics = compute_metrics(run, config, alpha=0.01)
        assert not metrics['terminal_met'], kind


def test_rope_change_changes_the_swing_frequency(load):
    def swing_period(config):
        run = simulate(config, ConstantForce(0.0))
        swing = run.state[:, 2]
        crossings = np.flatnonzero((swing[:-1] < 0) & (swing[1:] >= 0))
        late = crossings[run.time[crossings] > 2.0]
        return np.mean(np.diff(run.time[late]))
    base = ['friction.f_r0=0', 'friction.k_p=0', 'friction.k_r=0']
    free = swing_period(load(*base, 'disturbance.kind=impulse'))
    longer = swing_period(load(*base, 'disturbance.kind=impulse', 'changes=[{time: 0.5, l: 1.0}]'))
    assert longer / free == pytest.approx(math.sqrt(1.0 / 0.75), rel=2e-3)


def test_bad_controllers_are_rejected(config):
    with pytest.raises(ValueError, match='whole multiple'):
        simulate(config, ConstantForce(0.0, period=0.00075))
    unknown = ConstantForce(0.0)
    unknown.command_kind = 'torque'
    with pytest.raises(ValueError, match='command kind'):
        simulate(config, unknown)


def test_profile_rejects_an_infeasible_task(load):
    at_rest = (0.0, 0.0, 0.0, 0.0)
    with pytest.raises(InfeasibleTaskError, match='limits.a_max'):
        CosineProfile(load('task.T=1', 'metrics.residual_window=0.5')).start(at_rest)
    with pytest.raises(InfeasibleTaskError, match='limits.v_max'):
        CosineProfile(load('limits.v_max=0.15')).start(at_rest)
    # the distance from where the move starts counts, not p_d: 0.6 m from 0.5 m is 0.1 m
    CosineProfile(load('limits.v_max=0.15')).start((0.5, 0.0, 0.0, 0.0))


def test_command_pair_keeps_every_command_within_the_limits(config):
    state, period = (0.1, 0.1, 0.01, 0.0), 0.1
    accel, force = command_pair('force', 40.0, state, config, period)     # a 40 N push
    assert accel == config.limits.a_max
    assert force == pytest.approx(actuating_force_for(state, accel, config.plant,
                                                      config.friction))   # not 40 N
    accel, force = command_pair('force', 5.0, state, config, period)      # within a_max
    assert 0.0 < accel < config.limits.a_max and force == 5.0
    accel, force = command_pair('acceleration', 0.1, state, config, period)
    assert accel == 0.1 and force > 0.1 * (config.plant.M + config.plant.m)  # friction too
    near_v_max = (0.1, config.limits.v_max - 0.01, 0.0, 0.0)         # 0.1 s at 0.2 m/s^2
    accel, _ = command_pair('acceleration', 0.2, near_v_max, config, period)
    assert accel == pytest.approx(0.1)                              # ends at v_max
    assert command_pair('acceleration', -5.0, state, config, period)[0] == -config.limits.a_max


def samples(indices):
    return {n: ((0.001 * n, 0.1, 0.0, 0.0), 2.0 + n) for n in indices}


def test_ground_truth_rebuilds_the_run(load):
    run, lost = sampled_trajectory(samples(range(100, 111)), 100, 110, load(), fill_gaps=False)
    assert lost == 0 and len(run.state) == 11 and len(run.actuating_force) == 10
    # a sample's effort is the force over the interval before it
    assert run.actuating_force[0] == 2.0 + 101
    np.testing.assert_allclose(run.state[:, 0], 0.001 * np.arange(100, 111))


def test_lost_samples_fail_where_all_are_needed_and_are_filled_where_not(load):
    gappy = samples([n for n in range(0, 11) if n not in (4, 5)])
    with pytest.raises(LostSamplesError, match='2 ground-truth samples were lost, first 4'):
        sampled_trajectory(gappy, 0, 10, load(), fill_gaps=False)
    run, lost = sampled_trajectory(gappy, 0, 10, load(), fill_gaps=True)
    assert lost == 2
    assert run.state[4, 0] == pytest.approx(0.004) and run.actuating_force[3] == pytest.approx(6.0)
    run, lost = sampled_trajectory(samples(range(1, 10)), 0, 10, load(), fill_gaps=True)
    assert lost == 2                                   # the ends are held
    assert run.state[0, 0] == pytest.approx(0.001) and run.state[10, 0] == pytest.approx(0.009)
    with pytest.raises(LostSamplesError):              # nothing after the start to hold
        sampled_trajectory(samples([0]), 0, 10, load(), fill_gaps=True)
