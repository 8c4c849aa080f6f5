"""Graph tests of faults: whatever dies or goes wrong, the crane comes to rest and we are told.

Each test starts the real node processes (or ``./crane run`` itself) on a free ROS domain,
breaks something in the middle of a move, and checks the crane's ground truth and what the
user is told. They reproduce the defects of the fault issue: each failed before its fix.
"""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time as wall

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from crane_bringup.orchestrate import GraphError
from crane_core.metrics import compute_metrics, METRIC_KEYS
from crane_core.registry import make_controller
from crane_core.simulation import simulate
from crane_ros.messages import STATE_QOS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
A_MAX = 0.2                # limits.a_max of config/crane.yaml [m/s^2]
REST_SPEED = 1e-3          # metrics.velocity_tolerance [m/s]


def side_node(context, name='crane_test'):
    """Return a node of ``context`` and an executor that this thread spins itself."""
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return node, executor


def into_the_move(running, seconds: float) -> int:
    """Connect, send the configured goal and wait ``seconds`` into the move; return its start."""
    running.wait_connected()
    config = running.config
    start = running.start_move()
    running.monitor.wait_sample(start + round(seconds / config.timing.t_0), 60.0,
                                running.check_alive)
    return start


def largest_deceleration(states: np.ndarray, t_0: float) -> float:
    """Largest |dv/dt| [m/s^2] of the trolley over a record of [p, v, theta, omega] rows."""
    return float(np.max(np.abs(np.diff(states[:, 1])) / t_0))


def test_a_stalled_state_reader_does_not_hold_back_the_lockstep_plant(graph, short_move):
    # A reader of the ground truth that never takes a sample (a dead or stuck recorder) used
    # to fill the plant's keep-all history, and the plant waited for it for ever.
    config, running = graph(*short_move)
    with running:
        running.wait_connected()
        node, executor = side_node(running.monitor.context)
        stalled = node.create_subscription(JointState, 'state', lambda _: None, STATE_QOS)
        assert running.monitor.wait_for(lambda: stalled.get_publisher_count() >= 1, 10.0)
        metrics, _ = running.run_move()
        executor.shutdown()
        node.destroy_node()
    batch = compute_metrics(simulate(config, make_controller('mpc', config)), config,
                            config.mpc.alpha)
    for key in METRIC_KEYS:
        assert metrics[key] == pytest.approx(batch[key], abs=1e-6), key
    assert running.monitor.counter('dropped_states') == 0


def test_killing_the_recorder_mid_move_leaves_the_move_alone(graph, short_move, tmp_path):
    # Killed, the recorder used to back-pressure the plant: the realtime loop stalled and the
    # trolley ran away (the issue saw it end at -1.57 m at -0.93 m/s).
    bag = tmp_path / 'bag'
    config, running = graph(*short_move, mode='realtime', bag=bag, out=tmp_path / 'run')
    with running:
        into_the_move(running, 1.0)
        running.processes.running['recorder_node'].send_signal(signal.SIGKILL)
        metrics, trajectory = running.finish_move()
    assert abs(metrics['final_position_m'] - config.task.p_d) < 0.05
    assert np.max(np.abs(trajectory.state[:, 1])) <= config.limits.v_max
    assert running.monitor.counter('command_timeouts') == 0       # commands kept coming
    problem = running.recording_problem()
    assert 'SIGKILL' in problem and f'./crane bag recover {bag}' in problem


@pytest.mark.parametrize('node, mode', [
    ('estimator_node', 'realtime'), ('sensor_node', 'realtime'),
    ('controller_node', 'realtime'), ('controller_node', 'lockstep')])
def test_a_node_killed_mid_move_leaves_the_crane_at_rest_and_says_why(graph, node, mode):
    # The estimator or the sensors gone: the controller's estimate timeout brakes the crane;
    # the controller gone: the drive's command timeout does. The stop order used to stop the
    # plant first, which left the crane moving at about 0.1 m/s.
    config, running = graph('task.T=5', 'task.p_d=0.4', 'metrics.residual_window=1',
                            'metrics.hold_window=0.5', mode=mode)
    with running:
        into_the_move(running, 1.5)
        running.processes.running[node].send_signal(signal.SIGKILL)
        with pytest.raises(GraphError) as failure:
            running.finish_move()
    assert f'node {node} was killed by SIGKILL' in str(failure.value)
    assert running.rest.startswith('at rest'), running.rest
    metrics, trajectory = running.partial_move()
    assert abs(metrics['final_velocity_mps']) <= REST_SPEED and not metrics['complete']
    assert largest_deceleration(trajectory.state, config.timing.t_0) <= 1.05 * A_MAX


def test_an_intruder_on_the_domain_stops_the_run_naming_it(graph, short_move):
    _, running = graph(*short_move)
    with running:
        running.wait_connected()
        intruder, executor = side_node(running.monitor.context, 'intruder')
        with pytest.raises(GraphError, match='/intruder'):
            running.run_move()
        executor.shutdown()
        intruder.destroy_node()


def start_run(out, *arguments, domain_id=None):
    """Start ``./crane run`` as the user does, SIGINT at its default (a foreground job)."""
    environment = dict(os.environ)
    environment.pop('ROS_DOMAIN_ID', None)
    if domain_id is not None:
        environment['ROS_DOMAIN_ID'] = str(domain_id)
    return subprocess.Popen(
        [sys.executable, '-m', 'crane_bringup.cli', 'run', *arguments, '--out', str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=environment, cwd=ROOT,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def domain_of(run) -> int:
    """Read the ROS domain from the first line ``./crane run`` prints."""
    header = run.stdout.readline()
    found = re.search(r'ROS_DOMAIN_ID=(\d+)', header)
    assert found, header
    return int(found.group(1))


def wait_for_speed(domain_id: int, speed: float, timeout: float) -> bool:
    """Watch the crane's ground truth on ``domain_id`` until the trolley is this fast."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node, executor = side_node(context, 'crane_watch')
    fastest = [0.0]
    node.create_subscription(JointState, 'state', lambda m: fastest.__setitem__(
        0, max(fastest[0], abs(m.velocity[0]) if m.velocity else 0.0)), STATE_QOS)
    deadline = wall.monotonic() + timeout
    try:
        while fastest[0] < speed and wall.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return fastest[0] >= speed


@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_mid_move_brings_the_crane_to_rest_and_keeps_the_record(
        tmp_path, number):
    # Ctrl-C used to print a traceback, stop the plant first (the crane left moving), and
    # throw the partial move away; SIGTERM killed ./crane run without any of the stop.
    run = start_run(tmp_path, '--mode', 'realtime', '--set', 'task.T=5',
                    '--set', 'task.p_d=0.4')
    try:
        assert wait_for_speed(domain_of(run), 0.05, 60.0)
        run.send_signal(number)
        _, errors = run.communicate(timeout=120)
    finally:
        run.kill()
    assert run.returncode == 130, errors
    assert 'Traceback' not in errors
    assert 'the crane was at rest' in errors
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    assert metrics['complete'] is False and abs(metrics['final_velocity_mps']) <= REST_SPEED
    assert metrics['stopped_by']
    rows = np.loadtxt(tmp_path / 'trajectory.csv', delimiter=',', skiprows=1,
                      usecols=(1, 2, 3, 4))
    assert largest_deceleration(rows, 0.0005) <= 1.05 * A_MAX
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()              # the bag finished


def test_two_runs_asking_for_one_domain_do_not_share_it(tmp_path):
    # The domain id came from the PID, unchecked, and a ROS_DOMAIN_ID the user set was
    # ignored: two runs on one domain mixed their topics and both exited 0.
    first = start_run(tmp_path / 'first', '--no-bag', domain_id=57)
    try:
        assert domain_of(first) == 57
        second = start_run(tmp_path / 'second', '--no-bag', domain_id=57)
        _, refused = second.communicate(timeout=60)
        free = start_run(tmp_path / 'free', '--no-bag')
        free_domain = domain_of(free)
        free.communicate(timeout=120)
        first.communicate(timeout=120)
    finally:
        first.kill()
    assert second.returncode != 0 and 'ROS_DOMAIN_ID=57 is in use' in refused
    assert first.returncode == 0 and free.returncode == 0 and free_domain != 57
    for out in ('first', 'free'):
        metrics = json.loads((tmp_path / out / 'metrics.json').read_text())
        assert metrics['terminal_met'] and math.isfinite(metrics['energy_J'])
