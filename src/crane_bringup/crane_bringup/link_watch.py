"""The node of the two-host check: the goal client, the drive's true state, the diagnostics.

It keeps the drive's true state, the latest estimate, the drive's counters and when each
command was sent and arrived, for ``crane_bringup.link_check``.
"""

import time as wall

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python
from sensor_msgs.msg import JointState

from crane_bringup.errors import GraphError
from crane_bringup.goal_client import GoalClient
from crane_bringup.move_command import ANSWER_QOS
from crane_bringup.spun_node import SpunNode
from crane_ros.messages import ground_truth, RELIABLE_QOS, SampleClock

NS = 1_000_000_000
WAIT_S = 60.0               # for discovery, an answer, a move's result on a busy machine


class LinkWatch(SpunNode):
    """The check's node: the goal client, the drive's true state, the crane's diagnostics."""

    def __init__(self, clock: SampleClock, namespace: str):
        super().__init__('crane_link_check', namespace)
        self.clock = clock
        self.goals = GoalClient(self, ANSWER_QOS)
        self.truth: list[tuple[int, tuple]] = []    # (stamp [ns], [p, v, theta, omega])
        self.estimate: tuple[int, tuple] | None = None
        self.drive: dict[str, str] = {}             # the drive's latest counters
        self.drive_stamp_ns = 0                     # and when it sent them
        self.sent: dict[int, int] = {}              # command instant -> sent [ns], host clock
        self.arrived: dict[int, int] = {}           # command instant -> arrived here [ns]
        self.move_time = None                       # of the latest feedback [s]
        node = self.node
        node.create_subscription(JointState, 'state', self._on_truth, RELIABLE_QOS, raw=True)
        node.create_subscription(JointState, 'estimate', self._on_estimate, RELIABLE_QOS,
                                 raw=True)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                 RELIABLE_QOS)
        node.create_subscription(TwistStamped, 'cmd/velocity', self._on_command, RELIABLE_QOS)
        self.parameters = node.create_client(GetParameters, 'crane_controller/get_parameters')
        self._start()

    def _on_truth(self, data: bytes) -> None:
        truth = ground_truth(data, self.clock)
        if truth is not None:
            self.truth.append((truth[0] * self.clock.t_0_ns, truth[1]))
            self._notify()

    def _on_estimate(self, data: bytes) -> None:
        estimate = ground_truth(data, self.clock)
        if estimate is not None:
            self.estimate = (estimate[0] * self.clock.t_0_ns, estimate[1])
            self._notify()

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        for status in self.crane_statuses(message):
            values = {item.key: item.value for item in status.values}
            if status.name == 'crane_drive':
                self.drive = values
                stamp = message.header.stamp
                self.drive_stamp_ns = stamp.sec * NS + stamp.nanosec
            elif status.name == 'crane_controller' and 'sent_ns' in values:
                self.sent[int(values['instant'])] = int(values['sent_ns'])
        self._notify()

    def _on_command(self, message: TwistStamped) -> None:
        self.arrived.setdefault(self.clock.sample(message.header.stamp), wall.time_ns())

    def on_feedback(self, message) -> None:
        self.move_time = message.feedback.time
        self._notify()

    def fresh_estimate(self, within_s: float = 1.0) -> bool:
        """Whether the latest estimate is from the last ``within_s`` (host clock)."""
        return (self.estimate is not None
                and wall.time_ns() - self.estimate[0] <= within_s * NS)

    def controller_parameters(self, names: list[str]) -> dict:
        """Return the controller's values of ``names`` (GraphError if it does not answer)."""
        if not self.parameters.wait_for_service(timeout_sec=WAIT_S):
            raise GraphError('no crane_controller/get_parameters service')
        response = self.call(self.parameters, GetParameters.Request(names=names), WAIT_S)
        if response is None:
            raise GraphError('crane_controller did not answer get_parameters')
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, response.values)}

    def truth_after(self, stamp_ns: int) -> tuple:
        """Wait for the drive's first true state at or after ``stamp_ns``; return it."""
        if not self.wait_for(lambda: self.truth and self.truth[-1][0] >= stamp_ns, WAIT_S):
            raise GraphError("the drive's true state (state) stopped coming")
        return next(state for stamp, state in self.truth if stamp >= stamp_ns)
