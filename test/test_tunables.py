"""The controller's tunables (limits, gains, MPC settings) as ROS parameters of a live node.

Declared with their descriptions and ranges (read over the describe_parameters service), a
set checked by rclpy's range and then by the configuration's own rules, refused during a
move, and used by the next goal when set while idle. The installed console script starts
from a params file that sets them.
"""

import os
from pathlib import Path
import subprocess

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters
import rclpy

from crane_bag.reader import Bag
from crane_bringup.clients import set_parameter, side_node
from crane_bringup.errors import GraphError
from crane_bringup.processes import node_executable
from crane_bringup.rerun import rerun
from crane_core.config import config_value
from crane_core.controller import config_for_goal
from crane_ros.parameters import config_backed, NODE_PARAMETERS

TUNABLES = config_backed('crane_controller')
SPECS = NODE_PARAMETERS['crane_controller']
# installed where `ros2 run crane_ros crane_controller` finds it
CONTROLLER = str(node_executable('controller_node'))
KINDS = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
         str: ParameterType.PARAMETER_STRING}
CALL_TIMEOUT_S = 10.0


def call(monitor, service_type, service: str, request):
    """Call the controller's ``service`` from a node of the monitor's context; the response."""
    node, executor = side_node(monitor.context, 'crane_test')
    try:
        client = node.create_client(service_type, f'crane_controller/{service}')
        assert client.wait_for_service(timeout_sec=CALL_TIMEOUT_S)
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=CALL_TIMEOUT_S)
        assert future.done(), f'{service} did not answer'
        return future.result()
    finally:
        executor.shutdown()
        node.destroy_node()


def test_every_tunable_is_described_with_its_range_and_the_configs_value(graph):
    config, running = graph()
    assert {'limits.v_max', 'limits.a_max', 'limits.theta_max', 'limits.trip_factor',
            'baselines.e2_kp', 'baselines.lqr_input_weight', 'mpc.solver'} <= set(TUNABLES)
    with running:
        running.wait_connected()
        names = [*TUNABLES, 'alpha', 'controller_type', 'estimate_timeout']
        described = call(running.monitor, DescribeParameters, 'describe_parameters',
                         DescribeParameters.Request(names=names)).descriptors
        values = call(running.monitor, GetParameters, 'get_parameters',
                      GetParameters.Request(names=TUNABLES)).values
    for descriptor in described:
        spec = SPECS[descriptor.name]
        assert descriptor.description == spec.description and descriptor.description
        assert not descriptor.read_only
        if spec.low is None:
            assert not descriptor.floating_point_range and not descriptor.integer_range
            continue
        (bounds,) = descriptor.floating_point_range or descriptor.integer_range
        assert (bounds.from_value, bounds.to_value) == (spec.low, spec.high), descriptor.name
    assert SPECS['limits.theta_max'].high == pytest.approx(np.pi / 2)   # the rule's (0, pi/2)
    for name, value in zip(TUNABLES, values):
        assert value.type == KINDS[SPECS[name].kind], name
        held = {ParameterType.PARAMETER_DOUBLE: value.double_value,
                ParameterType.PARAMETER_INTEGER: value.integer_value,
                ParameterType.PARAMETER_STRING: value.string_value}[value.type]
        assert held == config_value(config, name), name


BAD_SETS = [
    ('limits.a_max', -0.1, 'out of range'),                         # rclpy: the descriptor
    ('limits.a_max', 0.0, 'set_parameters: limits.a_max: must be > 0, got 0.0'),   # the rule
    ('limits.theta_max', 1.5707963267948966, 'must be in (0, pi/2)'),
    ('mpc.solver', 'cplex', "must be one of ('osqp', 'daqp')"),
    ('baselines.e2_kp', 1, 'type'),                                 # a whole number
    # a combination: the kinetic energy at v_max of this crane's masses overflows
    ('limits.v_max', 1e200, 'the kinetic energy at full speed (M + m) v_max^2 / 2 overflows '
     '(with plant.M = 7.0'),
]


def test_a_bad_set_is_rejected_with_the_reason_and_the_value_kept(graph):
    config, running = graph()
    with running:
        running.wait_connected()
        for name, value, reason in BAD_SETS:
            result = set_parameter(running.monitor, 'crane_controller', name, value)
            kept = call(running.monitor, GetParameters, 'get_parameters',
                        GetParameters.Request(names=[name])).values[0]
            assert not result.successful and reason in result.reason, result.reason
            assert (kept.string_value or kept.double_value) == config_value(config, name)


def peak_acceleration(trajectory) -> float:
    """Return the largest |dv/dt| of the ground truth between two samples [m/s^2]."""
    return float(np.max(np.abs(np.diff(trajectory.state[:, 1]) / np.diff(trajectory.time))))


def test_a_limit_set_while_idle_is_used_by_the_next_move_and_refused_during_one(graph,
                                                                                short_move):
    config, running = graph(*short_move, 'sensing.ideal=true')
    with running:
        running.wait_connected()
        monitor = running.monitor
        running.start_move()
        during = set_parameter(monitor, 'crane_controller', 'limits.a_max', 0.1)
        _, first = running.finish_move()
        lower = 0.8 * peak_acceleration(first)
        idle = set_parameter(monitor, 'crane_controller', 'limits.a_max', lower)
        running.config = config_for_goal(config, 0.0, config.task.T)       # and back
        metrics, second = running.run_move()
    assert not during.successful and 'a move is running' in during.reason
    assert idle.successful, idle.reason
    # the first move reached a_max (0.2), so 0.8 of it binds; measured 0.16003 for 0.16
    assert peak_acceleration(first) == pytest.approx(config.limits.a_max, rel=1e-3)
    assert peak_acceleration(second) <= lower * (1.0 + 1e-3)
    assert abs(metrics['final_position_m']) <= config.metrics.position_tolerance


def test_a_set_is_in_the_bag_and_a_rerun_uses_it(graph, short_move, tmp_path):
    # 0.8 a_max binds on this move (above): a re-run with the bag's start values would differ
    bag = tmp_path / 'bag'
    config, running = graph(*short_move, bag=bag, out=tmp_path / 'run')
    lower = 0.16                                    # 0.8 a_max
    with running:
        running.wait_connected()
        assert set_parameter(running.monitor, 'crane_controller', 'limits.a_max',
                             lower).successful
        running.run_move()
    same = rerun(Bag(bag), None, [], tmp_path / 'rerun')
    assert same.compared > 0 and same.within(1e-9)
    assert not rerun(Bag(bag), None, [f'limits.a_max={config.limits.a_max}'],
                     tmp_path / 'rerun_old').within(1e-9)     # --set still comes last
    bag = tmp_path / 'bag_changed'
    _, running = graph(*short_move, bag=bag, out=tmp_path / 'run_changed')
    with running:
        running.wait_connected()
        running.run_move()
        assert set_parameter(running.monitor, 'crane_controller', 'limits.a_max',
                             lower).successful
    # the controller, stopped first, waits until its readers (the recorder) have the event
    with pytest.raises(GraphError, match=r'limits\.a_max was set to 0\.16 after the first'):
        rerun(Bag(bag), None, [], tmp_path / 'rerun_changed')


def test_the_console_script_starts_from_a_params_file_that_sets_tunables(tmp_path, domain_id):
    root = Path(__file__).resolve().parents[1]
    params = tmp_path / 'controller.yaml'
    params.write_text('/**/crane_controller:\n  ros__parameters:\n'
                      f'    config_file: {root / "config" / "crane.yaml"}\n'
                      '    limits.a_max: 0.15\n    baselines.e2_kp: 0.7\n'
                      '    mpc.solver: osqp\n')
    environment = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                       ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    node = subprocess.Popen([CONTROLLER, '--ros-args', '--params-file', str(params)],
                            env=environment, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    client_node, executor = side_node(context, 'crane_test')
    try:
        client = client_node.create_client(GetParameters, '/crane_controller/get_parameters')
        assert client.wait_for_service(timeout_sec=30.0), node.poll()
        future = client.call_async(GetParameters.Request(
            names=['limits.a_max', 'baselines.e2_kp', 'mpc.solver', 'limits.v_max']))
        executor.spin_until_future_complete(future, timeout_sec=CALL_TIMEOUT_S)
        values = future.result().values
    finally:
        executor.shutdown()
        client_node.destroy_node()
        rclpy.try_shutdown(context=context)
        node.terminate()
        try:
            node.wait(timeout=10.0)
        except subprocess.TimeoutExpired:       # rclpy sometimes hangs at SIGTERM
            node.kill()
            node.wait()
    assert [v.double_value for v in values[:2]] == [0.15, 0.7]
    assert (values[2].string_value, values[3].double_value) == ('osqp', 0.4)
    assert node.returncode == 0, node.stderr.read()


def test_the_console_script_names_the_file_and_key_of_a_bad_tunable(tmp_path):
    params = tmp_path / 'controller.yaml'
    params.write_text('/**/crane_controller:\n  ros__parameters:\n    limits.a_max: 0.0\n')
    finished = subprocess.run([CONTROLLER, '--ros-args', '--params-file', str(params)],
                              capture_output=True, text=True, timeout=60,
                              env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    assert finished.returncode == 2 and 'Traceback' not in finished.stderr
    assert finished.stderr.strip() == (f'crane_controller: {params}: /**/crane_controller: '
                                       'limits.a_max: must be > 0, got 0.0')
