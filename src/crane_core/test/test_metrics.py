import numpy as np
import pytest

from crane_core.controller import CosineProfile
from crane_core.metrics import (compute_metrics, EstimatedMoveMetrics, IDLE_HISTORY, METRIC_KEYS,
                                MoveMetrics)
from crane_core.simulation import simulate, Trajectory


@pytest.fixture
def coarse(load):
    """Load a config sampled every 0.5 s, T = 2 s, p_d = 1 m, 1 s residual and hold windows."""
    return load('timing.t_0=0.5', 'timing.t_c=0.5', 'task.T=2', 'task.p_d=1',
                'metrics.residual_window=1', 'metrics.hold_window=1', 'sensing.period=0.5')


def trajectory(final_swing=0.0005, last_position=1.0):
    position = [0.0, 0.25, 0.75, 1.0, 1.0, 1.0, last_position]
    velocity = [0.0, 1.0, 1.0, 0.5, 0.0, 0.0, 0.0]
    swing = [0.0, -0.1, 0.2, -0.05, final_swing, 0.3, 0.001]
    return Trajectory(
        time=np.arange(7) * 0.5,
        state=np.column_stack([position, velocity, swing, np.zeros(7)]),
        actuating_force=np.array([2.0, 1.0, -1.0, -2.0, 0.0, 0.0]),
        friction=np.array([0.0, 0.5, 0.5, 0.2, 0.0, 0.0]),
        disturbance=np.zeros(6), command=np.zeros(6), command_kind='force')


def test_metrics_of_a_hand_computed_run(coarse):
    metrics = compute_metrics(trajectory(), coarse, alpha=0.5)
    assert tuple(metrics) == METRIC_KEYS
    expected = {
        'energy_J': 2 * 0.25 + 1 * 0.5 - 1 * 0.25 - 2 * 0.0,   # F_a times the displacement
        'energy_positive_J': 1.0,
        'max_swing_rad': 0.2,                                  # over [0, T] only
        'residual_swing_rad': (0.2 + 0.05 + 0.0005) / 3,       # mean |theta| on [1 s, 2 s]
        'residual_swing_after_rad': 0.3,
        'final_position_m': 1.0, 'final_velocity_mps': 0.0, 'final_swing_rad': 0.0005,
        'arrival_time_s': 2.0,
        'max_force_N': 2.0,
        'max_inertial_force_N': 2.2,                           # |-2 - 0.2|
        'objective': 0.5 * 0.75 + 0.5 * 0.2,
        'terminal_met': True,
    }
    for key, value in expected.items():
        assert metrics[key] == pytest.approx(value, abs=1e-15), key


def test_terminal_swing_outside_tolerance(coarse):
    metrics = compute_metrics(trajectory(final_swing=0.002), coarse, alpha=0.5)
    assert metrics['terminal_met'] is False


def test_no_arrival_when_the_run_ends_away(coarse):
    metrics = compute_metrics(trajectory(last_position=1.01), coarse, alpha=0.5)
    assert metrics['arrival_time_s'] is None
    assert metrics['terminal_met'] is True     # the terminal check is at T, not at the end


def test_no_hold_window(load):
    config = load('timing.t_0=0.5', 'timing.t_c=0.5', 'task.T=2', 'task.p_d=1',
                  'metrics.residual_window=1', 'metrics.hold_window=0', 'sensing.period=0.5')
    run = trajectory()
    short = Trajectory(run.time[:5], run.state[:5], *(a[:4] for a in (
        run.actuating_force, run.friction, run.disturbance, run.command)), 'force')
    assert compute_metrics(short, config, alpha=0.5)['residual_swing_after_rad'] is None


def test_move_metrics_are_those_of_the_samples_and_survive_a_late_start(load):
    config = load('metrics.hold_window=0.5')
    run = simulate(config, CosineProfile(config))
    metrics = MoveMetrics()
    end = len(run.state) - 1
    effort = [0.0, *run.actuating_force]
    for n in range(0, 30):                    # the move's first samples, before the news
        assert metrics.add(n, tuple(run.state[n]), effort[n]) is None
    assert metrics.start(0, config, config.mpc.alpha)
    results = [metrics.add(n, tuple(run.state[n]), effort[n]) for n in range(30, end + 1)]
    assert all(r is None for r in results[:-1])
    expected = compute_metrics(run, config, config.mpc.alpha)
    for key in METRIC_KEYS:
        assert results[-1][key] == pytest.approx(expected[key]), key


def test_a_move_whose_start_is_not_kept_is_refused_and_memory_stays_bounded(load):
    # an announcement from the future (or from before what is kept) used to open a move that
    # never ended, and the samples of it piled up for ever
    config = load('metrics.hold_window=0.5')
    metrics = MoveMetrics()
    for n in range(100):
        metrics.add(n, (0.0,) * 4, 0.0)
    assert not metrics.start(10**12, config, 0.01)               # the future
    assert not metrics.start(-5, config, 0.01)                    # never kept
    for n in range(100, 100 + 5 * IDLE_HISTORY):
        metrics.add(n, (0.0,) * 4, 0.0)
    assert len(metrics.samples) <= 2 * IDLE_HISTORY
    assert not metrics.start(50, config, 0.01)                    # dropped from the history
    assert metrics.start(100 + 5 * IDLE_HISTORY - 1, config, 0.01)


def test_a_move_announced_before_its_first_instant_is_measured(load):
    # a controller that prepares its commands announces the move a period ahead (realtime)
    config = load('metrics.hold_window=0.5', 'task.T=2')
    metrics = MoveMetrics()
    metrics.add(0, (0.0,) * 4, 0.0)
    assert metrics.start(200, config, 0.01)
    end = metrics.end_sample
    results = [metrics.add(n, (0.0,) * 4, 0.0) for n in range(1, end + 1)]
    assert all(r is None for r in results[:-1])
    assert (results[-1]['final_position_m'], results[-1]['energy_J']) == (0.0, 0.0)   # at rest
    assert not MoveMetrics().start(IDLE_HISTORY + 1, config, 0.01)    # too far ahead


def test_a_controller_measures_its_move_from_its_estimates_and_commands(load):
    # what a controller has on a real crane: the state every sensor period and the force it
    # commanded each control period (here the batch run's, held over the period)
    config = load('task.T=3', 'task.p_d=0.2', 'metrics.residual_window=1',
                  'metrics.hold_window=0.5')
    run = simulate(config, CosineProfile(config))
    t_0 = config.timing.t_0
    step, per_command = round(config.sensing.period / t_0), round(config.timing.t_c / t_0)
    start, end = 400, 400 + len(run.state) - 1          # the move from plant sample 400 on
    estimated = EstimatedMoveMetrics(config, config.mpc.alpha, start, step)
    for n in range(0, len(run.state), step):
        if n % per_command == 0 and n < len(run.actuating_force):
            estimated.command(start + n, float(run.actuating_force[n]))
        estimated.add(start + n, tuple(run.state[n]))
    assert estimated.metrics(start + 5) == {}                   # no estimate after the start
    metrics, expected = estimated.metrics(end), compute_metrics(run, config, config.mpc.alpha)
    assert metrics['terminal_met'] is expected['terminal_met']    # the profile leaves swing
    for key in ('final_position_m', 'final_velocity_mps', 'max_swing_rad', 'final_swing_rad'):
        assert metrics[key] == pytest.approx(expected[key], abs=1e-4), key
    assert metrics['energy_J'] == pytest.approx(expected['energy_J'], rel=0.01)
    cut = estimated.metrics(start + round(1.0 / t_0))             # stopped 1 s in
    assert cut['complete'] is False and cut['ended_at_s'] == pytest.approx(1.0)


def test_a_goal_is_judged_settle_time_after_t_within_the_goal_tolerances(coarse):
    """T = 2 s, settle 1 s: the estimate of 3 s (or the latest before it) decides the goal."""
    config = coarse
    estimated = EstimatedMoveMetrics(config, 0.5, 0, 1)
    assert estimated.goal_reached() == (False, None)              # no estimate yet
    for sample, position, swing in ((4, 1.0, 0.0), (5, 0.997, 0.0015), (6, 1.02, 0.0)):
        estimated.add(sample, (position, 0.0, swing, 0.0))     # 2 s, 2.5 s, 3 s
    assert estimated.goal_reached() == (False, (1.02, 0.0, 0.0, 0.0))   # 20 mm off at 3 s
    estimated.samples.pop(6)
    assert estimated.goal_reached() == (True, (0.997, 0.0, 0.0015, 0.0))    # 3 mm, 1.5 mrad
    estimated.add(5, (1.0, 0.0, 0.0025, 0.0))
    assert estimated.goal_reached()[0] is False                   # 2.5 mrad of swing


def test_a_goal_is_judged_at_the_end_of_the_hold_if_it_is_sooner(load):
    config = load('timing.t_0=0.5', 'timing.t_c=0.5', 'task.T=2', 'metrics.hold_window=1',
                  'metrics.settle_time=5', 'sensing.period=0.5')
    assert EstimatedMoveMetrics(config, 0.5, 10, 1).settled_sample() == 10 + 6
