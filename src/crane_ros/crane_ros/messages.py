"""Conversions between crane_core's arrays and the ROS messages of the graph, and the QoS.

Joint names and signs (REP 103, SI): ``trolley`` is prismatic, its position p [m] along the
bridge, velocity v [m/s] and effort the actuating force F_a [N]; ``swing`` is revolute, the
angle theta [rad] of the rope from the vertical, positive when the payload is ahead of the
trolley (at p + l sin(theta)), and its rate omega [rad/s].

Times are plant samples: a stamp is sample n at n t_0 of sim time, exactly, in nanoseconds.
"""

import json
import math
from typing import NamedTuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from sensor_msgs.msg import JointState

from crane_core.plant import physical
from crane_ros.cdr import joint_state_data, RawJointState, read_joint_state

JOINTS = ['trolley', 'swing']

# Ground truth, 50 s of it at 200 Hz kept for readers that lag (the recorder on a busy
# machine). Keep last, not keep all: a keep-all writer blocks on a reader whose history is
# full, and a reader that dies (a recorder killed) would then stall the plant, and the crane.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10_000,
                       reliability=ReliabilityPolicy.RELIABLE)
# REP 2003: a sensor driver publishes reliably, so that a recorder or a lockstep estimator
# can take every sample; a consumer that wants only the newest subscribes with sensor-data
# QoS (best effort), which matches it. Five seconds at 200 Hz: a reader that lags a busy
# machine's lockstep run by that much loses nothing.
EVERY_MEASUREMENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                   reliability=ReliabilityPolicy.RELIABLE)
MEASUREMENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                             reliability=qos_profile_sensor_data.reliability,
                             durability=qos_profile_sensor_data.durability)
RELIABLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                          reliability=ReliabilityPolicy.RELIABLE)
NEWEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class SampleClock:
    """Plant samples to ROS times and back, for a plant period t_0 [s]."""

    def __init__(self, t_0: float):
        self.t_0 = t_0
        self.t_0_ns = round(t_0 * 1e9)

    def stamp(self, sample: int) -> Time:
        nanoseconds = sample * self.t_0_ns
        return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)

    def sample(self, stamp: Time) -> int:
        return self.sample_at(stamp.sec * 1_000_000_000 + stamp.nanosec)

    def sample_at(self, nanoseconds: int) -> int:
        return round(nanoseconds / self.t_0_ns)


def joint_state(clock: SampleClock, sample: int, positions, velocities=(), efforts=()) -> bytes:
    """Serialize the crane's JointState at ``sample``: the bytes its nodes publish (cdr)."""
    return joint_state_data(sample * clock.t_0_ns, JOINTS, positions, velocities, efforts)


def full_state(message: JointState | RawJointState) -> tuple[float, float, float, float] | None:
    """[p, v, theta, omega] of a JointState with both joints' positions and velocities.

    None if a joint or a value is missing, or the state cannot be a crane's (non-finite, or
    beyond ``crane_core.plant.physical``): such a message is dropped and counted.
    """
    if list(message.name) != JOINTS or len(message.position) != 2 or len(message.velocity) != 2:
        return None
    p, theta = message.position
    v, omega = message.velocity
    return (p, v, theta, omega) if physical((p, v, theta, omega)) else None


def measured_positions(message: JointState) -> tuple[float, float] | None:
    """(p [m], theta [rad]) of a ``measurements`` sample; NaN marks a lost reading.

    None if a joint is missing or a value is neither NaN nor a crane's (inf, 1e308).
    """
    if list(message.name) != JOINTS or len(message.position) != 2:
        return None
    p, theta = message.position
    if math.isnan(p) and math.isnan(theta):
        return p, theta
    return (p, theta) if physical((p, 0.0, theta, 0.0)) else None


def ground_truth(data: bytes, clock: SampleClock):
    """Return (sample, [p, v, theta, omega], F_a) of a serialized ``state`` message.

    None if it is malformed, lacks a joint or holds a non-finite value.
    """
    try:
        message = read_joint_state(data)
    except ValueError:
        return None
    state = full_state(message)
    effort = message.effort[0] if message.effort else 0.0
    if state is None or not math.isfinite(effort):
        return None
    return clock.sample_at(message.stamp_ns), state, effort


def node_status(node, level: bytes, message: str, values: dict) -> DiagnosticStatus:
    """Return a node's status for /diagnostics: its name, its crane's namespace as hardware_id.

    Every crane in a domain reports on the one /diagnostics; the namespace (``/crane1``, or
    ``/`` at the root) tells a crane's statuses from another's (``of_crane``).
    """
    return DiagnosticStatus(level=level, name=node.get_name(), message=message,
                            hardware_id=node.get_namespace(),
                            values=[KeyValue(key=key, value=str(value))
                                    for key, value in values.items()])


def of_crane(status: DiagnosticStatus, namespace: str) -> bool:
    """Say whether a /diagnostics status is of the crane in ``namespace`` (or says no crane)."""
    return status.hardware_id in ('', namespace or '/')


def all_finite(values) -> bool:
    return all(math.isfinite(x) for x in values)


class AcceptedMove(NamedTuple):
    """A move as the controller announces it on ``goal/status`` when it accepts the goal."""

    start_sample: int
    target: float          # p_d [m]
    duration: float        # T [s]
    alpha: float           # the weight of J (27) the move is judged by


def accepted_status(name: str, text: str, move: AcceptedMove,
                    goal_id: str = '') -> DiagnosticStatus:
    """Return the OK ``goal/status`` of an accepted move, its figures as key-values.

    ``hardware_id`` holds the UUID of the action goal it answers (32 hex digits).
    """
    return DiagnosticStatus(level=DiagnosticStatus.OK, name=name, message=text,
                            hardware_id=goal_id, values=[
                                KeyValue(key=key, value=repr(value))
                                for key, value in move._asdict().items()])


def rejected_status(name: str, reason: str, target: float, duration: float,
                    goal_id: str = '') -> DiagnosticStatus:
    """Return the ERROR ``goal/status`` of a refused goal: the reason, and what was asked.

    A goal refused before it was accepted has no UUID yet (rclpy's goal callback is not
    given it): its client matches the target and the duration instead (``answers``).
    """
    return DiagnosticStatus(level=DiagnosticStatus.ERROR, name=name, hardware_id=goal_id,
                            message=f'goal rejected: {reason}', values=[
                                KeyValue(key='target', value=repr(float(target))),
                                KeyValue(key='duration', value=repr(float(duration)))])


def answers(status: DiagnosticStatus, goal_id: str, target: float, duration: float) -> bool:
    """Say whether a ``goal/status`` answers the goal ``goal_id`` to ``target`` in ``duration``."""
    if status.hardware_id:
        return status.hardware_id == goal_id
    values = {value.key: value.value for value in status.values}
    return (status.level == DiagnosticStatus.ERROR
            and values.get('target') == repr(float(target))
            and values.get('duration') == repr(float(duration)))


def accepted_move(status: DiagnosticStatus) -> AcceptedMove | None:
    """Return the move of an OK ``goal/status``; None for a rejection or a malformed status."""
    values = {value.key: value.value for value in status.values}
    if status.level != DiagnosticStatus.OK:
        return None
    try:
        move = AcceptedMove(int(values['start_sample']), float(values['target']),
                            float(values['duration']), float(values['alpha']))
    except (KeyError, ValueError):
        return None
    return move if all_finite(move[1:]) else None


def metrics_status(start_sample: int, metrics: dict) -> DiagnosticStatus:
    """Return a move's metrics as the plant publishes them on ``move/metrics`` (JSON values)."""
    values = [KeyValue(key='start_sample', value=str(start_sample))]
    values += [KeyValue(key=key, value=json.dumps(value)) for key, value in metrics.items()]
    return DiagnosticStatus(level=DiagnosticStatus.OK, name='move', message='complete',
                            values=values)


def metrics_of(status: DiagnosticStatus) -> tuple[int, dict] | None:
    """Return (start_sample, metrics) of a ``move/metrics`` status; None if malformed."""
    values = {value.key: value.value for value in status.values}
    try:
        start = int(values.pop('start_sample'))
        return start, {key: json.loads(text) for key, text in values.items()}
    except (KeyError, ValueError):
        return None
