"""``./crane fuzz``: generated messages on every topic a node subscribes, while a move runs.

hypothesis generates the messages: values from the ordinary to NaN, inf and 1e308, arrays of
any length, wrong and swapped joint names, huge frame ids, stamps anywhere in the int32 range
and stamps near the graph's own time (duplicated, out of order, a little ahead). They go to a
live realtime graph, a topic after another, while moves run (a new one whenever the last has
ended). A checker takes every command the controller publishes. The fuzz passes when no node
crashed (all alive, all exit 0 at the stop), every command was finite and within the limits,
and each node that was sent bad input counted some: every message a node rejects is counted
(DDS may drop messages of a flood before a node takes them, so counted <= sent).
"""

from dataclasses import dataclass, field
import math

from builtin_interfaces.msg import Time
from crane_interfaces.action import MoveTrolley
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, WrenchStamped
from hypothesis import given, HealthCheck, Phase, settings, strategies as st
from rclpy.action import ActionClient
from sensor_msgs.msg import JointState

from crane_bringup.clients import side_node
from crane_bringup.errors import GraphError
from crane_bringup.fault_bench import Bench
from crane_bringup.progress import bar, say
from crane_bringup.spun_node import SpunNode
from crane_bringup.tables import markdown
from crane_core.command_limits import acceleration_in_limits, force_in_limits
from crane_core.config import CraneConfig
from crane_ros.messages import JOINTS, LATCHED_QOS, RELIABLE_QOS

MOVE = ('task.T=10', 'metrics.residual_window=1', 'metrics.hold_window=0.5')
TARGETS = (0.3, 0.0)                 # the moves go there and back
INT32, UINT32 = 2**31, 2**32

values = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0,
                                    5e-324]), st.floats(-2.0, 2.0), st.floats())
arrays = st.lists(values, max_size=4)
joint_names = st.sampled_from([tuple(JOINTS), tuple(reversed(JOINTS)), (), ('trolley',),
                               ('a', 'b'), (*JOINTS, 'hoist'), ('x' * 5000, 'swing')])
frame_ids = st.sampled_from(['', 'base_link', 'f' * 100_000])
# ('near', offset): that many samples from the graph's latest; ('at', sec, nanosec): anywhere
stamps = st.one_of(st.tuples(st.just('near'), st.integers(-4000, 4000)),
                   st.tuples(st.just('at'), st.integers(-INT32, INT32 - 1),
                             st.integers(0, UINT32 - 1)))
SPECS = {
    'state': st.tuples(stamps, joint_names, arrays, arrays, arrays, frame_ids),
    'measurements': st.tuples(stamps, joint_names, arrays, arrays, arrays, frame_ids),
    'estimate': st.tuples(stamps, joint_names, arrays, arrays, arrays, frame_ids),
    'move_trolley': st.tuples(values, st.one_of(values, st.integers(-5, 200).map(float))),
    'goal/status': st.tuples(st.sampled_from([0, 1, 2, 3]), st.lists(st.tuples(
        st.sampled_from(['start_sample', 'target', 'duration', 'alpha', 'x']),
        st.one_of(st.sampled_from(['nan', 'inf', '1e308', '-1', '0', '', 'x']),
                  st.integers(-2**63, 2**63).map(str), values.map(repr))), max_size=5)),
    'cmd/accel': st.tuples(stamps, values, frame_ids),
}
TYPES = {'state': JointState, 'measurements': JointState, 'estimate': JointState,
         'move_trolley': MoveTrolley.Goal, 'goal/status': DiagnosticStatus,
         'cmd/accel': AccelStamped}
# the nodes that take each topic (whose counters must show what they rejected)
READERS = {'state': ('crane_sensors',), 'measurements': ('crane_estimator',),
           'estimate': ('crane_controller',), 'move_trolley': ('crane_controller',),
           'goal/status': ('crane_plant',), 'cmd/accel': ('crane_plant', 'crane_estimator')}
# cmd/accel goes last: from then on the controller's commands are told apart on cmd/force
ORDER = ('state', 'measurements', 'estimate', 'move_trolley', 'goal/status', 'cmd/accel')


def stamp_of(spec, monitor) -> Time:
    if spec[0] == 'near':
        return monitor.clock.stamp(max(0, monitor.latest_sample + spec[1]))
    return Time(sec=spec[1], nanosec=spec[2])


def message_of(topic: str, spec, monitor):
    """Build the ROS message of a generated ``spec`` for ``topic``."""
    if topic in ('state', 'measurements', 'estimate'):
        stamp, names, positions, velocities, efforts, frame = spec
        message = JointState(name=list(names), position=positions, velocity=velocities,
                             effort=efforts)
    elif topic == 'cmd/accel':
        stamp, value, frame = spec
        message = AccelStamped()
        message.accel.linear.x = value
    elif topic == 'move_trolley':
        return MoveTrolley.Goal(target_position=spec[0], duration=spec[1])
    else:
        level, pairs = spec
        return DiagnosticStatus(level=bytes([level]), name='crane_controller', message='fuzz',
                                values=[KeyValue(key=k, value=v) for k, v in pairs])
    message.header.stamp = stamp_of(stamp, monitor)
    message.header.frame_id = frame
    return message


class GoalSender:
    """Sends generated goals to the move_trolley action as a publisher sends messages."""

    def __init__(self, node):
        self.action = ActionClient(node, MoveTrolley, 'move_trolley')

    def get_subscription_count(self) -> int:
        return int(self.action.server_is_ready())

    def publish(self, goal) -> None:
        self.action.send_goal_async(goal)        # the answers are the controller's counts


class CommandChecker(SpunNode):
    """Takes every command on cmd/accel and cmd/force and keeps the ones out of the limits."""

    def __init__(self, config: CraneConfig, namespace: str = ''):
        super().__init__('crane_fuzz_checker', namespace)
        self.config = config
        self.checking_accel = True           # false while the fuzz itself publishes cmd/accel
        self.checked = {'cmd/accel': 0, 'cmd/force': 0}
        self.bad: list[str] = []
        self.node.create_subscription(AccelStamped, 'cmd/accel', self._on_accel, RELIABLE_QOS)
        self.node.create_subscription(WrenchStamped, 'cmd/force', self._on_force, RELIABLE_QOS)
        self._start()

    def _on_accel(self, message: AccelStamped) -> None:
        if self.checking_accel:
            self._check('cmd/accel', message.accel.linear.x,
                        acceleration_in_limits(message.accel.linear.x, self.config.limits))

    def _on_force(self, message: WrenchStamped) -> None:
        force = message.wrench.force.x
        self._check('cmd/force', force, force_in_limits(force, self.config))

    def _check(self, topic: str, value: float, ok: bool) -> None:
        self.checked[topic] += 1
        if not ok:
            self.bad.append(f'{topic} {value!r}')


@dataclass
class FuzzResult:
    sent: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, dict[str, int]] = field(default_factory=dict)   # topic -> node -> n
    checked: dict[str, int] = field(default_factory=dict)
    bad_commands: list[str] = field(default_factory=list)
    moves: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return not self.problems and not self.bad_commands and all(
            all(count > 0 for count in nodes.values()) for nodes in self.rejected.values())


def rejections(monitor, node: str) -> int:
    """Count what ``node`` rejected so far: its dropped inputs and refused goals."""
    values = monitor.health.get(node, {})
    return sum(int(values.get(key, 0)) for key in ('dropped_inputs', 'rejected_goals'))


def publish_generated(topic: str, publisher, monitor, count: int) -> int:
    """Publish ``count`` messages hypothesis generates for ``topic``; return how many."""
    sent = [0]

    @settings(max_examples=count, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(SPECS[topic])
    def publish(spec):
        publisher.publish(message_of(topic, spec, monitor))
        sent[0] += 1
    publish()
    return sent[0]


def keep_moving(graph, moves: int) -> int:
    """Start the next move unless one runs; return how many were started.

    Any answer but an acceptance leaves the count: a move runs, or the answer was one of the
    fuzzed goal/status messages still arriving (a node that died is the next check's).
    """
    try:
        graph.send_goal(TARGETS[moves % 2], graph.config.task.T)
    except GraphError:
        return moves
    return moves + 1


def fuzz(bench: Bench, messages_per_topic: int, progress=say) -> FuzzResult:
    """Run the fuzz on a realtime graph, a bar over the topics; ``progress`` told of each."""
    result = FuzzResult()
    graph = bench.graph('fuzz', *MOVE, mode='realtime')
    with graph:
        graph.wait_connected()
        monitor = graph.monitor
        checker = CommandChecker(graph.config)
        node, executor = side_node(monitor.context, 'crane_fuzz')
        publishers = {topic: GoalSender(node) if topic == 'move_trolley'
                      else node.create_publisher(TYPES[topic], topic, LATCHED_QOS
                                                 if topic == 'goal/status' else RELIABLE_QOS)
                      for topic in ORDER}
        try:
            monitor.wait_for(lambda: all(p.get_subscription_count()
                                         for p in publishers.values()), 30.0)
            for topic in bar(ORDER, 'fuzz', unit='topic'):
                result.moves = keep_moving(graph, result.moves)
                checker.checking_accel = topic != 'cmd/accel'
                before = {reader: rejections(monitor, reader) for reader in READERS[topic]}
                sent = publish_generated(topic, publishers[topic], monitor,
                                         messages_per_topic)
                graph.check_alive()
                monitor.wait_for(lambda: all(rejections(monitor, reader) > before[reader]
                                             for reader in before), 5.0)
                result.sent[topic] = sent
                result.rejected[topic] = {reader: rejections(monitor, reader) - before[reader]
                                          for reader in before}
                progress(f'{topic}: {sent} sent, rejected {result.rejected[topic]}')
            result.checked = dict(checker.checked)
            result.bad_commands = list(checker.bad)
        except GraphError as error:
            result.problems.append(str(error))
        finally:
            executor.shutdown()
            node.destroy_node()
            checker.close()
    unclean = graph.unclean_exits()
    result.problems += [f'{name}: {text}' for name, text in unclean.items()]
    return result


def format_result(result: FuzzResult) -> str:
    table = markdown(('topic', 'generated messages', 'rejected and counted, by node'),
                     [(topic, result.sent[topic],
                       ', '.join(f'{n} {c}' for n, c in result.rejected[topic].items()))
                      for topic in result.sent])
    bad = (f' ({", ".join(result.bad_commands[:5])})' if result.bad_commands else '')
    problems = f' ({"; ".join(result.problems)})' if result.problems else ''
    return '\n'.join([
        table, f'commands checked: {result.checked.get("cmd/accel", 0)} on cmd/accel, '
        f'{result.checked.get("cmd/force", 0)} on cmd/force; non-finite or out of limits: '
        f'{len(result.bad_commands)}{bad}',
        f'moves started: {result.moves}; node crashes and unclean exits: '
        f'{len(result.problems)}{problems}'])
