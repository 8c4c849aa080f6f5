import math

import numpy as np
import pytest

from crane_core.controller import (config_for_goal, Controller, InfeasibleTaskError,
                                   MAX_MOVE_DURATION, SafeStop)
from crane_core.metrics import compute_metrics
from crane_core.move import Move, Supervisor
from crane_core.prediction import CommandedAccelerations
from crane_core.registry import BASELINE_NAMES, CONTROLLER_NAMES, make_controller, \
    start_controller
from crane_core.simulation import simulate

AT_REST = (0.0, 0.0, 0.0, 0.0)


class Failing(Controller):
    """Commands ``accel`` until ``fail_at`` [s], then raises or returns ``bad``."""

    def __init__(self, period=0.1, accel=0.1, fail_at=1.0, bad=math.nan):
        self.period, self.accel, self.fail_at, self.bad = period, accel, fail_at, bad

    def command(self, time, state):
        if time < self.fail_at:
            return self.accel
        if isinstance(self.bad, Exception):
            raise self.bad
        return self.bad


def test_every_controller_derives_from_the_base_class(config):
    for name in CONTROLLER_NAMES:
        controller = make_controller(name, config)
        assert isinstance(controller, Controller), name
        assert controller.command_kind in ('acceleration', 'force')


@pytest.mark.parametrize('name', BASELINE_NAMES + ('profile',))
def test_a_goal_beyond_the_limits_is_rejected_by_every_controller(load, name):
    # the force laws and the LQR used to take any goal: eem to p_d = 100 m reached 31 m/s
    with pytest.raises(InfeasibleTaskError, match=r'limits\.(v_max|a_max)'):
        start_controller(name, load('task.p_d=100'), None, AT_REST)
    start_controller(name, load(), None, AT_REST)                    # the paper's task: fine


def test_a_goal_is_judged_from_where_the_crane_is(load):
    config = load('task.p_d=10.3')
    start_controller('eem', config, None, (10.0, 0.0, 0.0, 0.0))     # 0.3 m to go
    with pytest.raises(InfeasibleTaskError):
        start_controller('eem', config, None, AT_REST)


def test_a_law_that_would_swing_beyond_theta_max_is_rejected(load):
    # with 2 mrad allowed, every law's predicted swing is beyond it
    with pytest.raises(InfeasibleTaskError, match=r'limits\.theta_max'):
        start_controller('eem', load('limits.theta_max=0.002'), None, AT_REST)


def test_the_supervisor_trips_beyond_trip_factor_times_the_limits(config):
    supervisor, limits = Supervisor(config), config.limits
    assert supervisor.fault((0.0, limits.v_max, limits.theta_max, 0.0)) is None
    assert 'v_max' in supervisor.fault((0.0, -1.11 * limits.v_max, 0.0, 0.0))
    assert 'theta_max' in supervisor.fault((0.0, 0.0, 1.11 * limits.theta_max, 0.0))
    assert 'v_max' in supervisor.fault((0.0, math.nan, 0.0, 0.0))            # not finite
    assert 'theta_max' in supervisor.fault((0.0, 0.0, math.inf, 0.0))


def test_a_push_beyond_the_limits_stops_the_move_and_brakes_within_a_max(load):
    # 40 N for 0.2 s late in the move: the trolley is knocked past 1.1 v_max
    config = load('disturbance.kind=impulse', 'disturbance.window_start=6.5',
                  'disturbance.window_end=6.7', 'disturbance.impulse_force=40')
    run = simulate(config, make_controller('mpc', config))
    assert run.stop_reason.startswith('supervisor: the speed')
    stop = int(np.argmax(np.abs(run.state[:, 1]) > 1.1 * config.limits.v_max))
    after_push = round(6.7 / config.timing.t_0)
    commands = run.command[after_push:]
    assert np.max(np.abs(commands)) <= config.limits.a_max
    assert stop > 0 and abs(run.state[-1, 1]) < 1e-3                   # at rest at the end
    unsupervised = simulate(config, make_controller('mpc', config), supervised=False)
    assert unsupervised.stop_reason is None


@pytest.mark.parametrize('bad', [math.nan, math.inf, ArithmeticError('division by zero'),
                                 ValueError('no solution')])
def test_a_failing_controller_hands_the_crane_to_the_safe_stop(config, bad):
    move = Move(config, Failing(bad=bad))
    state = (0.0, 0.2, 0.0, 0.0)
    assert move.command(0, state).value == pytest.approx(0.1)
    command = move.command(round(1.0 / config.timing.t_0), state)
    assert move.stop_reason is not None and command.value == -config.limits.a_max
    assert all(math.isfinite(x) for x in (command.value, command.accel, command.force))


def test_a_goal_no_one_checked_is_not_a_failure(load):
    move = Move(load('task.p_d=100'), make_controller('mpc', load('task.p_d=100')))
    with pytest.raises(InfeasibleTaskError):
        move.command(0, AT_REST)


def test_a_stop_keeps_its_first_reason_and_a_blind_stop_brakes_by_its_own_commands(config):
    move = Move(config, Failing(fail_at=100.0))
    move.stop('stale estimate', 0.3, blind=True)
    move.stop('a stop signal came', 0.0)
    assert move.stop_reason == 'stale estimate'
    speeds = [0.3]
    for k in range(5):                    # the state handed in says nothing new: stale
        speeds.append(speeds[-1] + move.command(k * 200, (0.0, 0.3, 0.0, 0.0)).accel * 0.1)
    assert speeds[-1] == pytest.approx(0.3 - 5 * 0.1 * config.limits.a_max)


def test_a_blind_stop_brakes_the_commanded_speed_to_exactly_zero(config):
    # stopped closed on the estimate (0.05 m/s), then blind with the drive's reference at
    # 0.053 m/s: the braking ends the reference at 0, not at the 3 mm/s between the two,
    # which a velocity-mode drive would creep at
    stop = SafeStop(config, 0.1, 0.05)
    reference = 0.053
    reference += 0.1 * stop.command(0.0, (0.0, 0.05, 0.0, 0.0))
    stop.blind(reference)
    for k in range(1, 10):
        reference += 0.1 * stop.command(0.1 * k, (0.0, 0.05, 0.0, 0.0))
    assert reference == pytest.approx(0.0, abs=1e-15) and stop.at_rest


def test_the_safe_stop_closed_on_the_state_ends_at_rest(config):
    stop = SafeStop(config, 0.1, 0.05)
    commands = [stop.command(0.0, (0.0, speed, 0.0, 0.0)) for speed in (0.05, 0.03)]
    assert commands == [-config.limits.a_max] * 2 and not stop.at_rest
    assert stop.command(0.0, (0.0, 0.01, 0.0, 0.0)) == pytest.approx(-0.1)   # 0 at its end
    assert stop.at_rest


def test_a_goal_longer_than_a_move_may_be_is_refused(config):
    # a fuzzed goal of 2^31 s made the MPC plan billions of periods
    with pytest.raises(InfeasibleTaskError, match='longer than a move may be'):
        config_for_goal(config, 0.3, MAX_MOVE_DURATION + 1.0)
    assert config_for_goal(config, 0.3, MAX_MOVE_DURATION).task.T == MAX_MOVE_DURATION


@pytest.mark.parametrize('name', CONTROLLER_NAMES)
def test_a_move_is_the_same_wherever_it_starts(load, name):
    # Moves back to back start where the last one ended. The profile planned its amplitude
    # from p_d as if the move started at 0: sent from 0.4 m back to 0, it stood still.
    move = ('task.T=5', 'metrics.residual_window=1', 'metrics.hold_window=0.5')
    back = load('task.p_d=0.0', *move)
    returned = simulate(back, make_controller(name, back), start_state=(0.4, 0.0, 0.0, 0.0))
    away = load('task.p_d=-0.4', *move)
    from_zero = simulate(away, make_controller(name, away))
    shifted = returned.state - np.array([0.4, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(shifted, from_zero.state, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize('name', ['mpc', 'open_loop', 'profile', 'zv'])
def test_a_move_from_a_slowly_moving_swinging_crane_arrives(load, name):
    # A move starts where the last one left the crane: creeping at 0.4 mm/s and swinging.
    # The open-loop profile planned rest to rest and kept the creep: 1.4 mm short.
    config = load('task.p_d=0.2', 'task.T=3', 'metrics.residual_window=1',
                  'metrics.hold_window=0.5')
    run = simulate(config, make_controller(name, config), start_state=(0.0, -4e-4, 3e-3, 0.0))
    arrival = compute_metrics(run, config, config.mpc.alpha)['arrival_time_s']
    assert arrival is not None and arrival <= config.task.T      # 2.93-3.00 s here


class Recording(Controller):
    """A constant acceleration that records the states it is given, by time."""

    def __init__(self, period=0.1, accel=0.05):
        self.period, self.accel, self.seen = period, accel, {}

    def command(self, time, state):
        self.seen[round(time / self.period)] = np.array(state, dtype=float)
        return self.accel if time < 2.0 else -self.accel


@pytest.mark.parametrize('prepare_ahead', [False, True])
def test_a_prepared_command_plans_from_the_state_predicted_to_its_instant(load, prepare_ahead):
    config = load('task.T=4', 'metrics.hold_window=0.5',
                  f'timing.prepare_ahead={str(prepare_ahead).lower()}')
    controller = Recording()
    run = simulate(config, controller)
    per_period = config.timing.samples_per_control
    commanded = CommandedAccelerations(config.timing.t_0, config.plant)
    for k in range(1, 40):
        commanded.command((k - 1) * per_period, controller.accel if k - 1 < 20
                          else -controller.accel)
        true_state = run.state[k * per_period]
        if not prepare_ahead:          # the paper's zero delay: the state at the instant
            np.testing.assert_array_equal(controller.seen[k], true_state)
            continue
        before = run.state[(k - 1) * per_period]
        predicted = commanded.predict(before, (k - 1) * per_period, k * per_period)
        np.testing.assert_allclose(controller.seen[k], predicted, rtol=0, atol=1e-12)
        assert not np.array_equal(controller.seen[k], true_state)   # friction: not exact
