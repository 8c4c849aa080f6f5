"""The controller's move_trolley action over DDS, and ./crane move, against live node graphs."""

import io
import json
import math
import os
import signal
import subprocess
import sys

from action_msgs.msg import GoalStatus
import pytest

from crane_bringup.errors import GraphError
from crane_bringup.move_command import move
from crane_core.metrics import METRIC_KEYS
from crane_ros.controller_goals import CANCELLED

WAIT_S = 30.0


def result_metrics(result) -> dict:
    return {item.key: json.loads(item.value) for item in result.metrics}


def test_a_goal_gets_feedback_every_period_and_its_result_at_the_end_of_the_hold(
        graph, short_move):
    config, running = graph(*short_move)            # lockstep
    with running:
        running.wait_connected()
        monitor, goals = running.monitor, running.monitor.goals
        feedback, answered_at = [], []
        start = goals.send(0.2, 3.0, WAIT_S, running.check_alive,
                           lambda message: feedback.append(message.feedback)).start_sample
        goals.result.add_done_callback(lambda _: answered_at.append(monitor.latest_sample))
        result, status = goals.wait_result(WAIT_S, running.check_alive)
        plant = monitor.wait_metrics(start, WAIT_S, running.check_alive)
    assert status == GoalStatus.STATUS_SUCCEEDED and result.success, result.reason
    assert result.start_sample == start
    hold_end = start + round((3.0 + 0.5) / config.timing.t_0)
    assert answered_at[0] >= hold_end                 # not before the hold's end
    # one feedback a period, from the move's first to the end of the hold
    times = [round(message.time / config.timing.t_c) for message in feedback]
    assert times == list(range(len(times))) and times[-1] >= round(3.5 / config.timing.t_c) - 1
    assert all(message.controller == 'mpc' for message in feedback)
    metrics = result_metrics(result)
    assert set(METRIC_KEYS) <= set(metrics) and metrics['terminal_met'] is True
    # judged on the estimate, which the plant's ground truth confirms
    assert metrics['final_position_m'] == pytest.approx(plant['final_position_m'], abs=1e-3)
    assert metrics['max_swing_rad'] == pytest.approx(plant['max_swing_rad'], rel=0.1)


def test_goals_it_cannot_do_are_rejected_with_the_reason(graph, short_move):
    _, running = graph(*short_move)
    with running:
        running.wait_connected()
        monitor = running.monitor
        with pytest.raises(GraphError, match=r'goal rejected: .*limits\.v_max'):
            monitor.send_goal(5.0, 7.0, WAIT_S, running.check_alive)
        with pytest.raises(GraphError, match='goal rejected: the goal must be finite'):
            monitor.send_goal(math.nan, 3.0, WAIT_S, running.check_alive)
        with pytest.raises(GraphError, match='goal rejected: the duration must be a positive'):
            monitor.send_goal(0.1, -1.0, WAIT_S, running.check_alive)
        assert monitor.latest_state() == (0.0, 0.0, 0.0, 0.0)      # the crane stays
        first = monitor.goals.handle
        running.start_move()
        with pytest.raises(GraphError, match='goal rejected: a move is running'):
            monitor.send_goal(0.1, 3.0, WAIT_S, running.check_alive)
        assert monitor.goals.handle is not first
        metrics, _ = running.finish_move()                  # the first move goes on
    assert metrics['terminal_met']


def test_a_cancel_brings_the_crane_to_rest_within_v_max_over_a_max(graph):
    config, running = graph('task.T=5', 'task.p_d=0.4', 'metrics.residual_window=1',
                            'metrics.hold_window=0.5', mode='realtime')
    t_0, limits = config.timing.t_0, config.limits
    with running:
        running.wait_connected()
        monitor, goals = running.monitor, running.monitor.goals
        start = monitor.send_goal(0.4, 5.0, WAIT_S, running.check_alive)
        monitor.wait_sample(start + round(2.0 / t_0), WAIT_S, running.check_alive)  # at speed
        cancelled_at = monitor.latest_sample
        speed = monitor.latest_state()[1]
        goals.cancel(WAIT_S, running.check_alive)
        result, status = goals.wait_result(WAIT_S, running.check_alive)
        answered_at = monitor.latest_sample
        samples = dict(monitor.samples)
    assert speed > 0.1                                           # it was moving
    assert status == GoalStatus.STATUS_CANCELED and not result.success
    assert 'cancelled by the client' in result.reason
    after = sorted(n for n in samples if n >= cancelled_at)
    moving = [n for n in after if abs(samples[n][0][1]) > config.metrics.velocity_tolerance]
    at_rest_s = (moving[-1] - cancelled_at) * t_0 if moving else 0.0
    print(f'cancel at v = {speed:.3f} m/s: at rest {at_rest_s:.3f} s later')
    assert at_rest_s <= limits.v_max / limits.a_max + 0.5
    assert not moving or answered_at > moving[-1]               # the result once at rest
    assert abs(samples[answered_at][0][1]) <= config.metrics.velocity_tolerance


def test_a_realtime_goal_starts_at_the_instant_it_asks_for_and_not_in_the_past(
        graph, short_move):
    config, running = graph(*short_move, mode='realtime')
    t_0 = config.timing.t_0
    with running:
        running.wait_connected()
        monitor, goals = running.monitor, running.monitor.goals
        past = monitor.clock.stamp(max(1, monitor.latest_sample - round(1.0 / t_0)))
        with pytest.raises(GraphError, match=r'goal rejected: the goal asks to start at'):
            goals.send(0.2, 3.0, WAIT_S, running.check_alive, start=past)
        asked = monitor.latest_sample + round(0.5 / t_0)
        move_ = goals.send(0.2, 3.0, WAIT_S, running.check_alive,
                           start=monitor.clock.stamp(asked))
        result, status = goals.wait_result(WAIT_S, running.check_alive)
    assert move_.start_sample == asked and result.start_sample == asked
    assert status == GoalStatus.STATUS_SUCCEEDED, result.reason


def test_crane_move_sends_the_goal_shows_progress_and_succeeds(graph, short_move):
    config, running = graph(*short_move, mode='realtime')
    with running:
        running.wait_connected()                        # its domain is this process's now
        out, err = io.StringIO(), io.StringIO()
        status = move(0.2, 3.0, out=out, err=err)
        refused = io.StringIO()
        status_refused = move(5.0, 7.0, out=io.StringIO(), err=refused)
        state = running.monitor.latest_state()
    assert status == 0, err.getvalue()
    printed = dict(line.split(maxsplit=1) for line in out.getvalue().splitlines()
                   if line.startswith('  '))
    assert abs(float(printed['final_position_m']) - 0.2) <= config.metrics.goal_position_tolerance
    assert set(METRIC_KEYS) <= set(printed)                # every metric, with its value
    progress = err.getvalue().splitlines()
    assert len(progress) >= 3 and all(line.startswith('[') for line in progress)
    assert '\r' not in err.getvalue() and '\x1b' not in err.getvalue()   # not a terminal
    assert abs(state[0] - 0.2) < 2e-3
    assert status_refused == 1 and 'limits.v_max' in refused.getvalue()


def test_ctrl_c_of_crane_move_cancels_and_waits_for_rest(graph, short_move):
    config, running = graph('task.T=5', 'task.p_d=0.4', 'metrics.residual_window=1',
                            'metrics.hold_window=0.5', mode='realtime')
    with running:
        running.wait_connected()
        monitor = running.monitor
        client = subprocess.Popen(
            [sys.executable, '-m', 'crane_bringup.cli', 'move', '--to', '0.4', '--in', '5'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
        try:
            assert monitor.wait_for(lambda: abs(monitor.latest_state()[1]) > 0.1, WAIT_S)
            client.send_signal(signal.SIGINT)
            out, err = client.communicate(timeout=WAIT_S)
        finally:
            client.kill()
        state = monitor.latest_state()
    assert client.returncode == 130, err
    assert CANCELLED in err                          # the controller's reason, relayed
    assert abs(state[1]) <= config.metrics.velocity_tolerance


def test_crane_move_without_a_controller_is_a_clear_error(domain_id, monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    err = io.StringIO()
    assert move(0.2, 3.0, out=io.StringIO(), err=err) == 1
    assert 'no move_trolley action server' in err.getvalue()


def test_a_running_goal_leaves_the_servers_executor_waiting_and_its_result_comes_at_the_end(
        domain_id):
    """No task polls while a goal runs (EndedGoalServer makes the result's task at ``finish``).

    rclpy resumes an awaiting task by polling it: with one pending, the events executor's
    spin_once returned at once, and a core spun at 100 %.
    """
    import time as wall

    from crane_interfaces.action import MoveTrolley
    import rclpy
    from rclpy.action import ActionClient
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from crane_ros.move_goal import EndedGoalServer

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    made = []           # destroyed before the context: a node left would outlive the test
    try:
        server_node, client_node = (Node(name, context=context)
                                    for name in ('goal_server', 'goal_client'))
        made += [server_node, client_node]
        handles = []
        server = EndedGoalServer(server_node, MoveTrolley, 'move_trolley',
                                 handle_accepted_callback=lambda h: (h.execute(),
                                                                     handles.append(h)))
        client = ActionClient(client_node, MoveTrolley, 'move_trolley')
        made += [server, client]
        executor = EventsExecutor(context=context)
        executor.add_node(server_node)
        executor.add_node(client_node)
        made.append(executor)

        def spin_until(done):
            deadline = wall.monotonic() + WAIT_S
            while not done() and wall.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            assert done()
        spin_until(lambda: client.server_is_ready())
        sent = client.send_goal_async(MoveTrolley.Goal(target_position=0.2, duration=3.0))
        spin_until(lambda: sent.done() and handles)
        result = sent.result().get_result_async()
        spins, started = 0, wall.monotonic()
        while wall.monotonic() - started < 0.5:
            executor.spin_once(timeout_sec=0.05)
            spins += 1
        assert spins < 100, f'{spins} spins in 0.5 s while the goal ran: a task is polled'
        assert handles[0].status == GoalStatus.STATUS_EXECUTING and not result.done()
        handles[0].succeed()
        server.finish(handles[0], MoveTrolley.Result(success=True, reason='arrived'))
        spin_until(result.done)
        assert result.result().status == GoalStatus.STATUS_SUCCEEDED
        assert result.result().result.reason == 'arrived'
    finally:
        for entity in reversed(made):       # executor, action client and server, nodes
            if isinstance(entity, Node):
                entity.destroy_node()
            elif isinstance(entity, (ActionClient, EndedGoalServer)):
                entity.destroy()
            else:
                entity.shutdown()
        rclpy.try_shutdown(context=context)
