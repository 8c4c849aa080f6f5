"""Small rclpy clients of a running graph: set a node's parameter, watch the ground truth.

There is no ros2cli here (no ``ros2 param set``, no ``ros2 topic echo``): these are what the
fault matrix, the tests and the command line use instead.
"""

import time as wall
from typing import Callable

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from crane_ros.messages import full_state, STATE_QOS

SERVICE_WAIT_S = 10.0


def side_node(context: rclpy.Context, name: str):
    """Return a node of ``context`` and an executor that the calling thread spins itself.

    A monitor's own node is spun by its thread: entities made on it from another thread
    would race with that thread, so a client makes a node of its own.
    """
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return node, executor


def set_parameter(monitor, node_name: str, name: str, value) -> SetParametersResult:
    """Set ``name`` of the crane node ``node_name`` (its namespace the monitor's) to ``value``.

    Through the monitor's client of the node's set_parameters service. The result says
    whether the node took it, and if not, why. A node that does not answer within
    SERVICE_WAIT_S is a failed result saying so.
    """
    client = monitor.parameter_clients.get(node_name)
    if client is None:
        return SetParametersResult(successful=False, reason=f'{node_name} is no crane node')
    service = client.service_name
    if not client.wait_for_service(timeout_sec=SERVICE_WAIT_S):
        return SetParametersResult(successful=False, reason=f'no {service} service')
    response = monitor.call(client, SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()]), SERVICE_WAIT_S)
    if response is None:
        return SetParametersResult(successful=False, reason=f'{service} did not answer')
    return response.results[0]


def watch_ground_truth(domain_id: int, condition: Callable[[tuple], bool],
                       timeout: float) -> bool:
    """Watch ``state`` on ``domain_id`` until ``condition(state)`` holds; False at timeout."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node, executor = side_node(context, 'crane_watch')
    seen = []

    def on_state(message: JointState) -> None:
        state = full_state(message)
        if state is not None and condition(state):
            seen.append(state)
    node.create_subscription(JointState, 'state', on_state, STATE_QOS)
    deadline = wall.monotonic() + timeout
    try:
        while not seen and wall.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return bool(seen)
