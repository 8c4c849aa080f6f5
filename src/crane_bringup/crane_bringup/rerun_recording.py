"""What a re-run takes from a bag: its configuration, feed, moves and commands to compare.

Read in log order; for a realtime bag also where the recorded filter started and which
measurements it took (crane_bringup/rerun.py drives the re-run with them).
"""

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import AccelStamped, TwistStamped, WrenchStamped
import numpy as np
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import parameter_value_to_python
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

from crane_bag.reader import Bag, BagMessage
from crane_bringup.errors import GraphError
from crane_core.config import build_config, config_document, CraneConfig, parse_config
from crane_core.sensing import identify_filter_start, measured_state, Measurement
from crane_ros.cdr import read_joint_state, stamp_ns
from crane_ros.messages import accepted_move, AcceptedMove, SampleClock
from crane_ros.parameters import config_backed

# command topic -> (message type, its value, unit); cmd/velocity for velocity-mode drives
COMMAND_TOPICS = {
    'cmd/accel': (AccelStamped, lambda message: message.accel.linear.x, 'm/s^2'),
    'cmd/force': (WrenchStamped, lambda message: message.wrench.force.x, 'N'),
    'cmd/velocity': (TwistStamped, lambda message: message.twist.linear.x, 'm/s'),
}
PACING = ('cmd/accel', 'cmd/force')    # every controller sends these: the feed waits on them


def first_lost_sample(samples: list[int], step: int) -> int | None:
    """Return the first sample missing from a stream due every ``step`` samples, or None.

    The sensor publishes a lost reading as NaN, so a gap in a recorded ``measurements``
    stream is a message the recorder did not get (from a best-effort sensor, or too far behind).
    Repeats (the graph was waiting) are not gaps.
    """
    for previous, sample in zip(samples, samples[1:]):
        if sample - previous > step:
            return previous + step
    return None


def recorded_config(bag: Bag, overrides: list[str]) -> CraneConfig:
    """Return the bag's configuration with ``overrides`` (``--set``) laid over it."""
    text = bag.custom_data.get('crane.config_yaml')
    if not text:
        raise GraphError(f'{bag.path} holds no crane configuration (custom_data '
                         'crane.config_yaml): it was not recorded by ./crane run')
    source = f'{bag.path}: crane.config_yaml'
    return build_config([(config_document(parse_config(text, source)), source)], overrides)


def recorded_controller_settings(bag: Bag, clock: SampleClock) -> dict:
    """Return what the recorded controller was set to before the first goal (name: value).

    From ``/parameter_events``: its declared values and every change, in order, of
    ``controller_type``, ``alpha`` and the configuration's tunables. The bag's configuration
    is the run's start, so a re-run that ignored a set made before the goal would use the
    old values; one made after the first goal cannot be re-run with one configuration, and
    is a GraphError naming it.
    """
    topics = [t.name for t in bag.topics if t.name.endswith('parameter_events')]
    goal_topics = [t.name for t in bag.topics if t.name.endswith('/goal/status')]
    tunable = {'controller_type', 'alpha', *config_backed('crane_controller')}
    starts = [move.start_sample for move in (
        accepted_move(deserialize_message(m.data, DiagnosticStatus))
        for m in bag.messages(goal_topics)) if move is not None]
    # by the events' own stamps (the controller's clock), not the order the recorder took
    # them in from two topics
    first_start = min(starts, default=None)
    settings = {}
    for message in bag.messages(topics) if topics else ():
        event = deserialize_message(message.data, ParameterEvent)
        if not event.node.endswith('/crane_controller'):
            continue
        goal_seen = first_start is not None and clock.sample(event.stamp) > first_start
        for parameter in [*event.new_parameters, *event.changed_parameters]:
            if parameter.name not in tunable:
                continue
            value = parameter_value_to_python(parameter.value)
            if goal_seen and settings.get(parameter.name) != value:
                raise GraphError(f"{bag.path}: the controller's {parameter.name} was set to "
                                 f'{value!r} after the first goal: a re-run replays every goal '
                                 'with one configuration')
            settings[parameter.name] = value
    return settings


@dataclass
class Recorded:
    """What a re-run takes from a bag: the feed, the moves and the commands to compare."""

    measurements: list[tuple[BagMessage, int]]   # in log order, with their samples
    moves: list[AcceptedMove]                    # accepted, in order
    decided_on: dict[int, int]                   # realtime: move start -> estimate sample
    planned_from: dict[int, tuple]               # plan stamp -> its first state (p, theta, ...)
    commands: dict[str, dict[int, float]]        # topic suffix -> instant -> value
    estimated: dict[int, tuple]                  # sample -> recorded estimate (p, v, ...)
    accel_messages: list[BagMessage]             # cmd/accel as recorded, in log order
    # realtime: instant -> the sample of the estimate its command was computed from (the
    # controller's /diagnostics, estimate_sample; empty in a bag recorded without it)
    computed_from: dict[int, int]
    estimate_data: dict[int, bytes]              # sample -> the recorded estimate, raw


def read_recording(bag: Bag, clock: SampleClock) -> Recorded:
    """Read the measurements, estimates, accepted moves and commands of a bag, in log order.

    The estimate a realtime move was decided on is the latest one recorded before its
    acceptance on goal/status (the controller decides on its latest estimate), unless the
    move's first plan says which (``RerunDriver.decided_on``). The estimate each command was
    computed from is on /diagnostics (the controller's ``instant`` and ``estimate_sample``).
    """
    suffixes = ('measurements', 'estimate', 'goal/status', 'plan', 'diagnostics',
                *COMMAND_TOPICS)
    names = {}
    for suffix in suffixes:
        name = next((t.name for t in bag.topics if t.name.endswith('/' + suffix)), None)
        if name is not None:
            names[name] = suffix
    missing = [suffix for suffix in ('measurements', 'goal/status', *PACING)
               if suffix not in names.values()]
    if missing:
        raise GraphError(f'{bag.path} has no {", ".join(missing)} topic to re-run from')
    recorded = Recorded([], [], {}, {}, {}, {}, [], {}, {})
    latest_estimate = None
    for message in bag.messages(list(names)):
        suffix = names[message.topic]
        if suffix == 'measurements':
            recorded.measurements.append((message, clock.sample_at(stamp_ns(message.data))))
        elif suffix == 'estimate':
            estimate = read_joint_state(message.data)
            latest_estimate = clock.sample_at(estimate.stamp_ns)
            recorded.estimated[latest_estimate] = estimate.position + estimate.velocity
            recorded.estimate_data[latest_estimate] = message.data
        elif suffix == 'diagnostics':
            for status in deserialize_message(message.data, DiagnosticArray).status:
                values = {value.key: value.value for value in status.values}
                if 'instant' in values and 'estimate_sample' in values:
                    recorded.computed_from.setdefault(int(values['instant']),
                                                      int(values['estimate_sample']))
        elif suffix == 'goal/status':
            move = accepted_move(deserialize_message(message.data, DiagnosticStatus))
            if move is not None:
                recorded.moves.append(move)
                recorded.decided_on[move.start_sample] = latest_estimate
        elif suffix == 'plan':
            plan = deserialize_message(message.data, JointTrajectory)
            if plan.points:
                recorded.planned_from.setdefault(clock.sample(plan.header.stamp), (
                    *plan.points[0].positions, *plan.points[0].velocities))
        else:
            if suffix == 'cmd/accel':
                recorded.accel_messages.append(message)
            kind, value, _ = COMMAND_TOPICS[suffix]
            command = deserialize_message(message.data, kind)
            recorded.commands.setdefault(suffix, {})[clock.sample(command.header.stamp)] = \
                value(command)
    if not recorded.moves:
        raise GraphError(f'{bag.path} holds no accepted move on goal/status')
    return recorded


def recorded_move_end(moves: list[AcceptedMove], config: CraneConfig) -> float:
    """Return the sample the last recorded move's hold window ends at.

    A command from there on acts after the move: the recorded graph went on holding, and at
    the stop signal its controller braked (at that very sample, on a busy machine), which a
    re-run cannot reproduce.
    """
    return moves[-1].start_sample + round((moves[-1].duration + config.metrics.hold_window)
                                          / config.timing.t_0)


# realtime: the recorded filter's age is identified from the bag's first estimates, up to
IDENTIFY_ESTIMATES = 20
IDENTIFY_MAX_AGE = 400       # measurements (2 s at 200 Hz); an older filter's is near steady


def realtime_start(recorded: Recorded, config: CraneConfig) -> tuple[int, np.ndarray]:
    """Return the sample and state [p, v, theta, omega] of the recorded filter at its start.

    That is the measurement of the bag's first estimate, or of its last before the bag's
    first measurement: the fresh filter starts there, from that state (a realtime estimator
    ran before the recorder subscribed, which may have taken the estimates first).
    """
    if not recorded.estimated or not recorded.measurements:
        raise GraphError('the bag holds no estimate or no measurement: a realtime re-run '
                         'starts from an estimate and takes the measurements after it')
    delay_samples = round(config.sensing.delay / config.timing.t_0)
    first_measured = min(sample for _, sample in recorded.measurements) + delay_samples
    arrival = max([s for s in recorded.estimated if s < first_measured],
                  default=min(recorded.estimated))
    return (arrival - delay_samples,
            measured_state(config, as_state(recorded.estimated[arrival]), delay_samples))


def recorded_filter_start(recorded: Recorded, start: int, state: np.ndarray,
                          feed: list[tuple[BagMessage, int]],
                          config: CraneConfig) -> tuple[str, int, float]:
    """Return how the recorded filter started: its covariance at sample 0, first measurement.

    Its covariance at the bag's start depends on them (the recorded filter took its first
    measurements before the recorder subscribed), not on the measurements' values: found
    from the bag's first estimates (``identify_filter_start``), with the largest estimate
    difference of the fit.
    """
    measurements = []
    for message, sample in feed[:IDENTIFY_ESTIMATES]:
        p, theta = read_joint_state(message.data).position
        measurements.append(Measurement(sample, p, theta))
    return identify_filter_start(
        config, state, start, sorted(recorded.commands['cmd/accel'].items()), measurements,
        {sample: as_state(estimate) for sample, estimate in recorded.estimated.items()},
        round(config.sensing.delay / config.timing.t_0), IDENTIFY_MAX_AGE)


def as_state(estimate: tuple) -> tuple:
    """Return [p, v, theta, omega] of an estimate's (p, theta, v, omega) (its JointState)."""
    p, theta, v, omega = estimate
    return p, v, theta, omega


def realtime_feed(recorded: Recorded, start: int,
                  delay_samples: int) -> tuple[list[tuple[BagMessage, int]], int | None]:
    """Return the measurements a realtime estimator took after ``start``; where the bag lost one.

    A realtime estimator takes its measurements best effort: one with no estimate at its
    arrival (recorded, or one a recorded command came from) never reached it, and is left
    out, as it was. From such an estimate without its measurement on, the bag cannot say what
    the estimator took: the re-run stops there.
    """
    taken = set(recorded.estimated) | set(recorded.computed_from.values())
    fed = [(message, sample) for message, sample in recorded.measurements
           if sample > start and sample + delay_samples in taken]
    measured = {sample + delay_samples for _, sample in recorded.measurements}
    lost = sorted(arrival for arrival in taken
                  if arrival > start + delay_samples and arrival not in measured)
    lost_from = lost[0] - delay_samples if lost else None
    return [(m, s) for m, s in fed if lost_from is None or s < lost_from], lost_from
