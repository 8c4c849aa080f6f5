"""Graph tests: the real node processes over DDS on a private domain, always stopped."""

import math
import signal
import time as wall

from geometry_msgs.msg import AccelStamped
import pytest
from sensor_msgs.msg import JointState

from crane_bringup.clients import set_parameter, side_node
from crane_bringup.errors import GraphError
from crane_core.controller import config_for_goal
from crane_core.metrics import compute_metrics, METRIC_KEYS
from crane_core.registry import make_controller
from crane_core.simulation import simulate
from crane_ros.messages import EVERY_MEASUREMENT_QOS, MEASUREMENT_QOS, RELIABLE_QOS

WAIT_S = 30.0               # for what the graph says next, on a busy machine


@pytest.mark.parametrize('scenario, controller', [
    ('nominal', 'mpc'), ('impulse', 'mpc'), ('rope_change', 'mpc'), ('nominal', 'eem')])
def test_lockstep_run_is_the_batch_run(scenario, controller, graph):
    config, running = graph(scenario=scenario, controller=controller)   # noisy
    with running:
        running.wait_connected()
        metrics, _ = running.run_move()
    assert_batch_metrics(metrics, config, simulate(config, make_controller(controller, config)))
    assert metrics['dropped_inputs'] == 0
    assert running.unclean_exits() == {}                        # stopped by SIGINT, cleanly


def assert_batch_metrics(metrics: dict, config, batch_run) -> None:
    """Assert that a graph's move has the metrics of ``batch_run`` (1e-6)."""
    batch = compute_metrics(batch_run, config, config.mpc.alpha)
    for key in METRIC_KEYS:
        if isinstance(batch[key], float):
            assert metrics[key] == pytest.approx(batch[key], abs=1e-6), key
        else:
            assert metrics[key] == batch[key], key
    assert metrics['terminal_met'] is batch['terminal_met']


def test_periods_that_reach_the_solver_bound_are_counted_and_lockstep_is_still_batch(
        graph, short_move):
    # A bound of one iteration a period binds often; the period applies the last plan's move.
    config, running = graph(*short_move, 'mpc.period_iterations=1')
    mpc = make_controller('mpc', config)
    batch_run = simulate(config, mpc)
    bound = sum(r.bound_reached for r in mpc.reports)
    with running:
        running.wait_connected()
        metrics, _ = running.run_move()
        # the count outlives the move: the controller's idle report (1 Hz) carries it too
        monitor = running.monitor
        assert monitor.wait_for(lambda: 'instant' not in monitor.health['crane_controller'],
                                WAIT_S)
        assert monitor.counter('bound_periods') == bound
    assert_batch_metrics(metrics, config, batch_run)
    assert bound > 0 and metrics['bound_periods'] == bound


def test_a_later_move_is_the_batch_run_from_where_the_last_one_ended(graph, short_move):
    # After a move the controller holds the crane, a command every period. The next goal
    # started at the instant the holding command had already answered, so the plant applied
    # that one instead of the move's first: an open-loop move then missed by millimetres.
    config, running = graph(*short_move, 'sensing.ideal=true', controller='profile')
    with running:
        running.wait_connected()
        running.run_move()
        running.config = config_for_goal(config, 0.0, config.task.T)
        metrics, trajectory = running.run_move()
    back = running.config
    assert_batch_metrics(metrics, back, simulate(back, make_controller('profile', back),
                                                 start_state=tuple(trajectory.state[0])))
    assert metrics['arrival_time_s'] <= back.task.T      # back at the start by T


def test_stopping_in_the_middle_of_a_move_stops_every_node_cleanly(graph, short_move, tmp_path):
    # SIGINT lands while every node is inside a callback, publishing: each must finish it
    # and exit 0, and the recorder must still finish its bag
    _, running = graph(*short_move, bag=tmp_path / 'bag', out=tmp_path / 'run')
    with running:
        running.wait_connected()
        start = running.send_goal(0.2, 3.0)
        running.monitor.wait_sample(start + 1000, 60.0, running.check_alive)   # 0.5 s in
    assert running.unclean_exits() == {}
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()


def test_goal_out_of_reach_is_rejected_and_the_crane_stays(graph):
    _, running = graph()
    with running:
        running.wait_connected()
        with pytest.raises(GraphError, match=r'limits\.v_max'):
            running.send_goal(5.0, 7.0)
        assert running.monitor.latest_sample == 0          # lockstep time never moved
        state, _ = running.monitor.samples[0]
        assert state == (0.0, 0.0, 0.0, 0.0)


def test_switching_controllers_only_while_idle(graph, short_move):
    _, running = graph(*short_move)
    with running:
        running.wait_connected()
        monitor = running.monitor
        assert set_parameter(monitor, 'crane_controller', 'controller_type',
                             'open_loop').successful
        refused = set_parameter(monitor, 'crane_controller', 'controller_type', 'no_such')
        assert not refused.successful and 'must be one of' in refused.reason
        # the lockstep plant steps every 0.1 s, the MPC's period: zv's 0.01 s would stall it
        faster = set_parameter(monitor, 'crane_controller', 'controller_type', 'zv')
        assert not faster.successful and 'zv runs every 0.01 s' in faster.reason
        start = running.send_goal(0.2, 3.0)
        during = set_parameter(monitor, 'crane_controller', 'controller_type', 'mpc')
        assert not during.successful and 'a move is running' in during.reason
        monitor.wait_sample(start + 6100, 60.0, running.check_alive)
        assert set_parameter(monitor, 'crane_controller', 'controller_type', 'mpc').successful


def test_non_finite_inputs_are_dropped_and_counted(graph, short_move):
    _, running = graph(*short_move)
    with running:
        running.wait_connected()
        node, executor = side_node(running.monitor.context, 'crane_test')
        command = AccelStamped()
        command.accel.linear.x = math.nan
        estimate = JointState(name=['trolley', 'swing'], position=[math.nan, 0.0],
                              velocity=[0.0, 0.0])
        commands = node.create_publisher(AccelStamped, 'cmd/accel', RELIABLE_QOS)
        estimates = node.create_publisher(JointState, 'estimate', RELIABLE_QOS)
        assert running.monitor.wait_for(lambda: commands.get_subscription_count() >= 2
                                        and estimates.get_subscription_count() >= 2, 10.0)
        commands.publish(command)          # to the plant and the estimator
        estimates.publish(estimate)        # to the controller and the monitor
        metrics, _ = running.run_move()
        executor.shutdown()
        node.destroy_node()
    assert metrics['dropped_inputs'] >= 2
    assert metrics['terminal_met']


def test_a_realtime_move_lands_with_its_commands_on_time(graph, short_move):
    # Each command is prepared a period ahead and applied by the drive at its instant, so
    # the move does not depend on how long the solve and the transport took (the zero-delay
    # MPC acted on a state that had moved on: 2 cm off with one core busy). Lateness figures
    # are measured by `./crane bench --realtime`, not enforced here.
    _, running = graph(*short_move, mode='realtime')
    with running:
        running.wait_connected()
        metrics, _ = running.run_move()
    assert metrics['command_lateness_p50_ms'] is not None      # the drive timed them
    assert abs(metrics['final_position_m'] - 0.2) < 1e-3
    assert abs(metrics['final_velocity_mps']) < 2e-3


def test_measurements_follow_rep_2003_in_a_realtime_graph(graph, short_move):
    """The sensor publishes reliably, and best-effort readers and writers still match."""
    _, running = graph(*short_move, mode='realtime')
    with running:
        running.wait_connected()
        node, executor = side_node(running.monitor.context, 'crane_test')
        received, received_reliably = [], []
        # a consumer with sensor-data QoS gets the simulated sensor's measurements, and so
        # does one that must have every one of them (a recorder, a lockstep estimator)
        node.create_subscription(JointState, 'measurements', received.append, MEASUREMENT_QOS)
        node.create_subscription(JointState, 'measurements', received_reliably.append,
                                 EVERY_MEASUREMENT_QOS)
        # a real crane's best-effort driver reaches the realtime estimator
        driver = node.create_publisher(JointState, 'measurements', MEASUREMENT_QOS)
        deadline = wall.monotonic() + 10.0
        while not (received and received_reliably and driver.get_subscription_count() >= 2) \
                and wall.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        matched = driver.get_subscription_count()    # the estimator and this node's best effort
        executor.shutdown()
        node.destroy_node()
    assert received and received_reliably and matched == 2


def test_watchdogs_stop_the_crane(graph):
    _, running = graph('task.T=5', 'task.p_d=0.4', 'metrics.residual_window=1',
                       'metrics.hold_window=0.5', mode='realtime')
    with running:
        running.wait_connected()
        monitor = running.monitor
        start = running.send_goal(0.4, 5.0)
        monitor.wait_sample(start + 2000, 30.0, running.check_alive)        # 1 s into it
        estimator = running.processes.running['estimator_node']
        estimator.send_signal(signal.SIGSTOP)                 # estimates go stale
        try:
            assert monitor.wait_for(lambda: any(
                'safe stop' in text for text in monitor.errors_of('crane_controller')), 10.0)
        finally:
            estimator.send_signal(signal.SIGCONT)
        controller = running.processes.running['controller_node']
        controller.send_signal(signal.SIGSTOP)                # commands stop coming
        try:
            def braked_to_rest():                         # the drive's own quick stop
                return (monitor.counter('command_timeouts') > 0
                        and abs(monitor.latest_state()[1]) <= 1e-3)
            assert monitor.wait_for(braked_to_rest, 10.0)
        finally:
            controller.send_signal(signal.SIGCONT)
