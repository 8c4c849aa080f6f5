"""Replay a bag (``./crane replay``), and re-run a recorded move through fresh nodes.

``play``: the recorded messages, raw CDR, on their topics with their recorded timing (log
times, scaled by ``rate``) and a QoS chosen from what their publishers offered, as
``ros2 bag play`` does; optionally ``/clock`` from the bag's time instead of the recorded one.

``rerun``: the bag's measurements and accepted goal go into a fresh estimator and controller (in
the recorded mode, lockstep or realtime), and their commands are compared with the recorded
ones: a regression test of a controller change against a recorded run.
"""

from bisect import bisect_left
from dataclasses import dataclass
import math
import os
from pathlib import Path
import time as wall

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import AccelStamped, TwistStamped, WrenchStamped
import numpy as np
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import parameter_value_to_python
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
import yaml

from crane_bag.qos import playback_profile
from crane_bag.reader import Bag, BagMessage
from crane_bringup.domain import claim_domain
from crane_bringup.goal_client import GoalClient
from crane_bringup.monitor import CHECK_S, SpunNode
from crane_bringup.orchestrate import (GRAPH_TIMEOUT_S, GraphError, node_key, params_file,
                                       Processes, ros_environment, RunOptions)
from crane_core.config import build_config, config_document, CraneConfig, parse_config
from crane_core.registry import make_controller
from crane_core.sensing import identify_filter_start, measured_state, Measurement
from crane_ros.messages import (accepted_move, AcceptedMove, EVERY_MEASUREMENT_QOS,
                                LATCHED_QOS, read_joint_state, RELIABLE_QOS,
                                SampleClock, stamp_ns)
from crane_ros.parameters import config_backed
from crane_ros.topics import message_class, profile_from_dict

CLOCK_TOPIC = '/clock'
RERUN_NODES = ('estimator_node', 'controller_node')
# realtime: the fresh nodes run at the feed's pace; the controller's watchdog must not stop it
RERUN_ESTIMATE_TIMEOUT_S = 10.0
# realtime: the fresh estimator's input, the recorded commands (its cmd/accel remapped here)
RECORDED_COMMANDS = 'rerun/recorded/cmd/accel'
# realtime: the fresh controller's input, the estimates the driver forwards (its estimate
# remapped here)
FORWARDED_ESTIMATES = 'rerun/estimate'


@dataclass
class PlayOptions:
    rate: float = 1.0
    loop: bool = False
    start_offset_s: float = 0.0
    topics: list[str] | None = None            # None: every topic
    remaps: dict[str, str] | None = None       # recorded name -> published name
    clock_hz: float = 0.0                      # > 0: publish the bag's time on /clock
    wait_for: list[str] | None = None          # start once these topics have a subscriber


def parse_remap(text: str) -> tuple[str, str]:
    """Split ``FROM:=TO`` (ValueError if it is not one)."""
    source, separator, target = text.partition(':=')
    if not separator or not source or not target:
        raise ValueError(f'a remap is FROM:=TO, got {text!r}')
    return source, target


class Player(SpunNode):
    """Publishes a bag's messages with their recorded timing and QoS."""

    def __init__(self, bag: Bag, options: PlayOptions):
        if not options.rate > 0.0 or not math.isfinite(options.rate):
            raise ValueError(f'the rate must be a positive number, got {options.rate}')
        known = {topic.name: topic for topic in bag.topics}
        chosen = options.topics if options.topics is not None else list(known)
        unknown = [name for name in chosen if name not in known]
        if unknown:
            raise ValueError(f'the bag has no topic {", ".join(unknown)}; it has '
                             f'{", ".join(known)}')
        super().__init__('crane_player')          # the options are good: join the graph
        self.bag, self.options = bag, options
        remaps = options.remaps or {}
        if options.clock_hz > 0.0:                # the bag's time replaces the recorded clock
            chosen = [name for name in chosen if name != CLOCK_TOPIC]
            self.clock_publisher = self.node.create_publisher(Clock, CLOCK_TOPIC,
                                                              LATCHED_QOS)
        self.publishers = {}
        for name in chosen:
            topic = known[name]
            qos = profile_from_dict(playback_profile(topic.qos_profiles or []))
            self.publishers[name] = self.node.create_publisher(
                message_class(topic.type), remaps.get(name, name), qos)
        self._start()

    def _wait_for_subscribers(self) -> None:
        for name in self.options.wait_for or []:
            publisher = self.publishers.get(name)
            if publisher is None:
                raise ValueError(f'--wait-for {name}: not a topic being played')
            if not self.wait_for(lambda: publisher.get_subscription_count() > 0,
                                 GRAPH_TIMEOUT_S):
                raise GraphError(f'no subscriber of {name} within {GRAPH_TIMEOUT_S:.0f} s')

    def play(self) -> int:
        """Play the bag (again and again with ``loop``); return how many messages went out."""
        self._wait_for_subscribers()
        published = 0
        while True:
            published += self._play_once()
            if not self.options.loop:
                return published

    def _play_once(self) -> int:
        first_ns = self.bag.start_ns + round(self.options.start_offset_s * 1e9)
        started = wall.monotonic()
        next_clock = started
        published = 0

        def due(log_time_ns: int) -> float:
            return started + (log_time_ns - first_ns) / 1e9 / self.options.rate

        for message in self.bag.messages(list(self.publishers)):
            if message.log_time_ns < first_ns:
                continue
            target = due(message.log_time_ns)
            while True:                                 # pace, ticking /clock meanwhile
                now = wall.monotonic()
                if self.options.clock_hz > 0.0 and now >= next_clock:   # never past the bag
                    self._publish_clock(min(first_ns + round((now - started)
                                                             * self.options.rate * 1e9),
                                            self.bag.start_ns + self.bag.duration_ns))
                    next_clock += 1.0 / self.options.clock_hz
                    continue
                if now >= target:
                    break
                wall.sleep((min(target, next_clock) if self.options.clock_hz > 0.0
                            else target) - now)
            self.publishers[message.topic].publish(message.data)
            published += 1
        return published

    def _publish_clock(self, nanoseconds: int) -> None:
        self.clock_publisher.publish(Clock(clock=Time(sec=nanoseconds // 1_000_000_000,
                                                      nanosec=nanoseconds % 1_000_000_000)))


@dataclass
class CommandPair:
    """One command instant of a re-run: what the bag holds and what the fresh nodes sent."""

    topic: str                     # the command topic's suffix: cmd/accel, ...
    sample: int                    # the instant, in plant samples
    recorded: float
    rerun: float

    @property
    def difference(self) -> float:
        return abs(self.rerun - self.recorded)


# command topic -> (message type, its value, unit); cmd/velocity for velocity-mode drives
COMMAND_TOPICS = {
    'cmd/accel': (AccelStamped, lambda message: message.accel.linear.x, 'm/s^2'),
    'cmd/force': (WrenchStamped, lambda message: message.wrench.force.x, 'N'),
    'cmd/velocity': (TwistStamped, lambda message: message.twist.linear.x, 'm/s'),
}
PACING = ('cmd/accel', 'cmd/force')    # every controller sends these: the feed waits on them
# the largest cmd/accel difference that passes [m/s^2]: the same inputs give the same
# commands. Lockstep, and realtime too: the fresh estimator takes the recorded commands from
# the recorded filter's state and covariance, so its estimates are the recorded ones, and
# the fresh controller takes, of those, the one each recorded command was computed from
TOLERANCE = 1e-9


@dataclass
class RerunResult:
    domain_id: int                 # the ROS domain the fresh nodes ran on
    mode: str                      # the recorded run's: lockstep or realtime
    t_0: float                     # [s] a plant sample
    pairs: list[CommandPair]       # every command compared, by topic and instant
    missing: list[int]             # recorded command samples the fresh nodes did not answer
    beyond_the_bag: int            # recorded commands whose measurements the bag lacks
    lost_from: int | None          # the first measurement sample the recording lost, if any
    after_the_move: int            # recorded commands after the move's hold: not compared
    estimate_difference: float     # fresh vs recorded, the largest component of any estimate
    # realtime: how the recorded filter started (covariance at sample 0, first measurement),
    # as identified from the bag's first estimates
    filter_start: tuple[str, int] | None
    # per topic: its tolerance per unit of the acceleration's (M + m for the force, t_c for
    # the speed: an acceleration difference held over a period)
    scales: dict[str, float]

    @property
    def compared(self) -> int:
        """Command instants compared."""
        return len({pair.sample for pair in self.pairs})

    def largest(self, topic: str) -> CommandPair | None:
        return max((pair for pair in self.pairs if pair.topic == topic),
                   key=lambda pair: pair.difference, default=None)

    @property
    def max_accel_difference(self) -> float:    # [m/s^2]
        pair = self.largest('cmd/accel')
        return math.inf if pair is None else pair.difference

    @property
    def max_force_difference(self) -> float:    # [N]
        pair = self.largest('cmd/force')
        return math.inf if pair is None else pair.difference

    def outside(self, tolerance: float) -> list[CommandPair]:
        """Return the pairs beyond ``tolerance`` [m/s^2], scaled to each topic's unit."""
        return [pair for pair in self.pairs
                if not pair.difference <= tolerance * self.scales[pair.topic]]

    def within(self, tolerance: float) -> bool:
        return not self.missing and self.compared > 0 and not self.outside(tolerance)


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


# a recorded estimate is the one a plan starts from if they differ by at most this (rounding)
PLANNED_FROM = 1e-12


class RerunDriver(SpunNode):
    """Feeds the recorded measurements and moves to the fresh nodes; collects their commands.

    Lockstep: a measurement goes out once the fresh controller has sent the command of the
    interval it closes, as the estimator would hold it otherwise (``wait_for_commands``).
    Realtime: each measurement goes out once the estimate of the one before is in, and the
    fresh controller takes its estimates from this driver (``FORWARDED_ESTIMATES``): for
    each recorded command, the one it was computed from, then the command is waited for; so
    the fresh nodes take the estimates and commands in the recorded order, whatever the time
    each takes here. The fresh estimator's input is the recorded cmd/accel
    (``RECORDED_COMMANDS``), each published before the measurements recorded after it, so
    that it takes what the recorded one took and the fresh controller's commands do not feed
    back into the estimates.
    """

    def __init__(self, config: CraneConfig, period: float, topics: list[str],
                 realtime: bool = False):
        super().__init__('crane_rerun')
        self.clock = SampleClock(config.timing.t_0)
        self.delay_samples = round(config.sensing.delay / config.timing.t_0)
        self.samples_per_command = round(period / config.timing.t_0)
        self.lead = self.samples_per_command if config.timing.prepare_ahead else 0
        self.commands: dict[str, dict[int, float]] = {topic: {} for topic in topics}
        self.measurements = self.node.create_publisher(JointState, 'measurements',
                                                       EVERY_MEASUREMENT_QOS)
        self.goals = GoalClient(self, RELIABLE_QOS)
        self.realtime = realtime
        if realtime:
            self.recorded_commands = self.node.create_publisher(AccelStamped,
                                                                RECORDED_COMMANDS, RELIABLE_QOS)
            self.forwarded = self.node.create_publisher(JointState, FORWARDED_ESTIMATES,
                                                        RELIABLE_QOS)
        # the sim time of each measurement, as the recorded plant's /clock gave it
        self.clock_publisher = self.node.create_publisher(Clock, CLOCK_TOPIC, LATCHED_QOS)
        for topic in topics:
            kind, value, _ = COMMAND_TOPICS[topic]
            self.node.create_subscription(kind, topic, self._collector(topic, value),
                                          RELIABLE_QOS)
        self.estimates: dict[int, tuple] = {}      # sample -> fresh (p, theta, v, omega)
        self.estimate_messages: dict[int, JointState | bytes] = {}     # realtime: to forward
        self.node.create_subscription(JointState, 'estimate', self._on_estimate, RELIABLE_QOS)
        self.controller_estimate = -1    # the latest estimate_sample the fresh controller said
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      RELIABLE_QOS)
        self._start()

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        for status in message.status:
            if status.name == 'crane_controller':
                values = {value.key: value.value for value in status.values}
                if 'estimate_sample' in values:
                    self.controller_estimate = int(values['estimate_sample'])
                    self._notify()

    def _on_estimate(self, message: JointState) -> None:
        sample = self.clock.sample(message.header.stamp)
        self.estimates[sample] = (*message.position, *message.velocity)
        if self.realtime:
            self.estimate_messages[sample] = message
        self._notify()

    def _collector(self, topic: str, value):
        def collect(message) -> None:
            self.commands[topic][self.clock.sample(message.header.stamp)] = value(message)
            self._notify()
        return collect

    def send_goal(self, move: AcceptedMove, check) -> None:
        """Send the recorded move as a move_trolley goal: p_d, T, and in realtime its start.

        Only the acceptance is waited for: in lockstep the controller may decide the start on
        an estimate still to come, from measurements this driver has yet to feed.
        """
        start = self.clock.stamp(move.start_sample) if self.realtime else None
        if not self.goals.request(move.target, move.duration, GRAPH_TIMEOUT_S, check,
                                  start=start).accepted:
            raise GraphError(f'the fresh controller refused the recorded goal: p_d = '
                             f'{move.target} m in T = {move.duration} s (see its log)')

    def answered(self, instant: int) -> bool:
        """Whether the fresh controller has sent every pacing command up to ``instant``."""
        return all(max(self.commands[topic], default=-1) >= instant for topic in PACING)

    def wait_connected(self, check) -> None:
        def connected() -> bool:
            return (self.measurements.get_subscription_count() > 0
                    and self.goals.action.server_is_ready()
                    and self.node.count_publishers('cmd/force') > 0
                    and (self.recorded_commands.get_subscription_count() > 0
                         and self.forwarded.get_subscription_count() > 0
                         and self.node.count_publishers('estimate') > 0
                         # both on sim time: one that missed the first /clock (volatile, best
                         # effort) took the recorded commands for stamps from the future
                         and self.clock_publisher.get_subscription_count() >= 2 if self.realtime
                         else self.node.count_subscribers('estimate') >= 2))
        if not self.wait_until(connected, GRAPH_TIMEOUT_S, check):
            raise GraphError('the fresh estimator and controller did not connect within '
                             f'{GRAPH_TIMEOUT_S:.0f} s')

    def needed_command(self, sample: int) -> int | None:
        arrival = sample + self.delay_samples
        if arrival <= 0:
            return None
        return ((arrival - 1) // self.samples_per_command) * self.samples_per_command

    def _wait_repeating(self, done, repeat, check, what: str) -> None:
        """Wait until ``done()``, calling ``repeat()`` (sending the latest input) meanwhile.

        The plant repeats its sample while it waits, so a subscriber that matched late still
        gets it: the same here. ``repeat`` None: nothing to repeat.
        """
        deadline = wall.monotonic() + GRAPH_TIMEOUT_S
        while not self.wait_until(done, CHECK_S, check):
            if repeat is None or wall.monotonic() > deadline:
                raise GraphError(f'the fresh nodes sent no {what} within '
                                 f'{GRAPH_TIMEOUT_S:.0f} s')
            repeat()

    def _publish(self, message: BagMessage, sample: int) -> None:
        self.clock_publisher.publish(Clock(clock=self.clock.stamp(sample)))
        self.measurements.publish(message.data)

    def feed_lockstep(self, measurements, moves: list[AcceptedMove], check) -> int:
        """Feed a lockstep recording; return the last measurement's sample.

        Each move's goal goes out before the measurement whose estimate prepares its first
        instant: the controller keeps it until the estimate of an instant not yet answered,
        at which the plant waits until its command comes.
        """
        last, latest_sent, moves = None, None, list(moves)
        for message, sample in measurements:
            if sample == last:                      # the recorded graph was waiting: a repeat
                continue
            if moves and sample + self.delay_samples >= moves[0].start_sample - self.lead:
                self.send_goal(moves.pop(0), check)     # it waits for its instant's estimate
            needed = self.needed_command(sample)
            if needed is not None:
                self._wait_repeating(lambda: self.answered(needed), latest_sent and (
                    lambda: self.measurements.publish(latest_sent.data)), check,
                    f'command for sample {needed}')
            self._publish(message, sample)
            last, latest_sent = sample, message
        return last

    def decided_on(self, recorded: Recorded, move: AcceptedMove) -> int:
        """Return the recorded estimate a realtime move was decided on.

        The one its first plan starts from (a controller that plans, the MPC, publishes the
        state it planned from at the move's start); else the latest one recorded before its
        acceptance and at least the lead before its start (the controller's rule: the
        recorder may have had a later estimate than the controller when it decided; measured
        on MPC bags, it had one 30-100 ms later).
        """
        planned = recorded.planned_from.get(move.start_sample)
        if planned is not None:
            def distance(sample: int) -> float:
                return max(abs(a - b) for a, b in zip(recorded.estimated[sample], planned))
            closest = min(recorded.estimated, key=distance)
            if distance(closest) <= PLANNED_FROM:
                return closest
        latest = min(recorded.decided_on[move.start_sample], move.start_sample - self.lead)
        return max(sample for sample in recorded.estimated if sample <= latest)

    def command_sources(self, recorded: Recorded, instants: list[int],
                        given: set[int]) -> dict[int, int]:
        """Return, for each recorded command instant, the sample of the estimate it came from.

        As the bag's /diagnostics says (``Recorded.computed_from``); in a bag recorded
        without it, a move's first command from the estimate the move was decided on
        (``decided_on``), every other from the first recorded estimate at or after its
        instant less the lead (the realtime controller's rule, which its newest-only estimate
        subscription breaks after a long solve). Only estimates the re-run ``given`` has: a
        move decided before the first of them goes on that one, the nearest it has; other
        instants are left out.
        """
        starts = {move.start_sample: move for move in recorded.moves}
        estimated = sorted(recorded.estimated)
        sources = {}
        for instant in instants:
            at = bisect_left(estimated, instant - self.lead)
            if instant in recorded.computed_from:
                source = recorded.computed_from[instant]
            elif instant in starts:
                source = self.decided_on(recorded, starts[instant])
            elif at < len(estimated):
                source = estimated[at]
            else:
                continue
            if instant in starts:
                source = max(source, min(given))
            if source in given:
                sources[instant] = source
        return sources

    def feed_realtime(self, measurements, recorded: Recorded, start: int,
                      sources: dict[int, int], check) -> None:
        """Feed a realtime recording from the fresh filter's ``start``, in its recorded order.

        Each measurement goes out once the fresh estimate of the one before is in (the
        recorded commands received before it go to the fresh estimator first). Once the
        fresh estimate a recorded command came from (``sources``) is in, it is forwarded to
        the fresh controller, in the order of the commands, then a move starting at that
        instant is sent as its goal (once the controller's /diagnostics say it has that
        estimate: it serves a goal before an estimate that came with it), and the command is
        waited for. The estimate where the fresh filter starts (it publishes none there) is
        forwarded as recorded.
        """
        goals = {move.start_sample: move for move in recorded.moves}
        pending = sorted(sources.items())
        first = start + self.delay_samples
        self.estimate_messages[first] = recorded.estimate_data[first]
        self.clock_publisher.publish(Clock(clock=self.clock.stamp(start)))
        pending = self._forward_due(pending, first, goals, check)
        inputs = list(recorded.accel_messages)
        last = None
        for message, sample in measurements:
            if sample == last:
                continue
            arrival = sample + self.delay_samples
            while inputs and inputs[0].log_time_ns < message.log_time_ns:
                self.recorded_commands.publish(inputs.pop(0).data)
            self._publish(message, sample)
            self._wait_repeating(lambda: arrival in self.estimates,
                                 lambda: self.measurements.publish(message.data), check,
                                 f'estimate for sample {arrival}')
            last = sample
            pending = self._forward_due(pending, arrival, goals, check)

    def _forward_due(self, pending: list[tuple[int, int]], arrival: int,
                     goals: dict[int, AcceptedMove], check) -> list[tuple[int, int]]:
        """Forward the estimates of the pending (instant, source) up to ``arrival``, in turn.

        Each command is waited for before the next estimate goes (repeating its estimate
        meanwhile: the controller ignores one it already answered); return what is left.
        """
        while pending and pending[0][1] <= arrival:
            (instant, source), pending = pending[0], pending[1:]
            estimate = self.estimate_messages[source]
            self.forwarded.publish(estimate)
            move = goals.pop(instant, None)
            if move is not None:
                # decided on the controller's latest estimate: it must have taken this one
                # (it would serve a goal that came with it first)
                self._wait_repeating(lambda: self.controller_estimate == source,
                                     lambda: self.forwarded.publish(estimate), check,
                                     f'report of the estimate of sample {source}')
                self.send_goal(move, check)
            self._wait_repeating(lambda: self.answered(instant),
                                 lambda: self.forwarded.publish(estimate), check,
                                 f'command for sample {instant}')
        return pending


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


def rerun(bag: Bag, controller: str | None, overrides: list[str], out: Path,
          domain_id: int | None = None) -> RerunResult:
    """Re-run the recorded move through a fresh estimator and controller; compare commands.

    The fresh nodes run in the recorded mode on the bag's time: /clock is each measurement's
    stamp as it is fed. The nodes run on ``domain_id``, or the environment's ROS_DOMAIN_ID,
    or a free domain (``claim_domain``), held until they stopped.
    """
    mode = bag.custom_data.get('crane.mode', 'lockstep')
    if mode not in ('lockstep', 'realtime'):
        raise GraphError(f'{bag.path} was recorded in mode {mode!r}: a re-run knows lockstep '
                         'and realtime')
    recorded_config_only = recorded_config(bag, [])
    clock = SampleClock(recorded_config_only.timing.t_0)
    recorded = read_recording(bag, clock)
    settings = recorded_controller_settings(bag, clock)
    settings.pop('alpha', None)         # the recorded move's own, below
    recorded_sets = [f'{name}={value}' for name, value in settings.items()
                     if name != 'controller_type']
    # the alpha of the recorded move (the node's parameter may have changed it), unless --set
    config = recorded_config(
        bag, [*recorded_sets, f'mpc.alpha={recorded.moves[-1].alpha!r}', *overrides])
    domain = claim_domain(domain_id)
    options = RunOptions(controller=controller or settings.get('controller_type')
                         or bag.custom_data.get('crane.controller_type', 'mpc'),
                         mode=mode, out=out, domain_id=domain.domain_id)
    move_end = recorded_move_end(recorded.moves, config)
    if mode == 'lockstep':
        feed = recorded.measurements
        # the fresh estimator cannot go past a measurement the bag lost: feed up to it
        lost_from = first_lost_sample([sample for _, sample in feed],
                                      round(config.sensing.period / config.timing.t_0))
    else:
        start, state = realtime_start(recorded, config)
        feed, lost_from = realtime_feed(recorded, start,
                                        round(config.sensing.delay / config.timing.t_0))
        covariance, measured_from, _ = recorded_filter_start(recorded, start, state, feed,
                                                             config)
    if lost_from is not None:
        feed = [(message, sample) for message, sample in feed if sample < lost_from]
    params = [params_file(options, config)]
    if mode == 'realtime':                  # the re-run's pace is not a crane's
        params.append(_write_params(out / 'rerun_params.yaml', {
            'crane_controller': {'estimate_timeout': RERUN_ESTIMATE_TIMEOUT_S},
            'crane_estimator': {'initial_state': [float(x) for x in state],
                                'initial_sample': start, 'initial_covariance': covariance,
                                'initial_measured_from': measured_from}}))
    os.environ.update(ros_environment(domain.domain_id))
    # realtime: the fresh estimator takes the recorded commands, and the fresh controller the
    # estimates the recorded one took, as the recorded nodes did
    remaps = {'estimator_node': {'cmd/accel': RECORDED_COMMANDS},
              'controller_node': {'estimate': FORWARDED_ESTIMATES}} if mode == 'realtime' else {}
    processes = Processes(options, params, ros_environment(domain.domain_id), RERUN_NODES,
                          remaps)
    driver = RerunDriver(config, make_controller(options.controller, config).period,
                         list(recorded.commands), realtime=mode == 'realtime')
    check = processes.check_alive
    instants = set(recorded.commands['cmd/accel'])
    moving = sorted(s for s in instants if s < move_end)
    try:
        driver.wait_connected(check)
        if mode == 'lockstep':
            last_fed = driver.feed_lockstep(feed, recorded.moves, check)
            # a command whose estimate needs measurements after the bag's last one (the
            # sensor stopped first) cannot be re-run: left out, and said so
            reproducible = {s for s in moving if s - driver.delay_samples <= last_fed}
        else:
            # realtime: one whose estimate the fresh estimator cannot give
            sources = driver.command_sources(recorded, moving, {
                s + driver.delay_samples for s in [start, *(s for _, s in feed)]})
            driver.feed_realtime(feed, recorded, start, sources, check)
            reproducible = set(sources)
        reproducible = {s for s in reproducible
                        if all(s in recorded.commands[topic] for topic in PACING)}
        last = max(reproducible, default=-1)
        driver.wait_until(lambda: driver.answered(last), GRAPH_TIMEOUT_S, check)
    finally:
        driver.close()
        processes.stop()
        domain.release()
    pairs = [CommandPair(topic, sample, values[sample], driver.commands[topic][sample])
             for topic, values in recorded.commands.items() for sample in sorted(reproducible)
             if sample in values and sample in driver.commands[topic]]
    answered = {pair.sample for pair in pairs}
    return RerunResult(
        domain_id=domain.domain_id, mode=mode, t_0=config.timing.t_0, pairs=pairs,
        missing=sorted(reproducible - answered),
        beyond_the_bag=len({s for s in instants if s < move_end} - reproducible),
        after_the_move=sum(s >= move_end for s in instants),
        lost_from=lost_from,
        estimate_difference=estimate_difference(recorded.estimated, driver.estimates),
        filter_start=(covariance, measured_from) if mode == 'realtime' else None,
        scales={'cmd/accel': 1.0, 'cmd/force': config.plant.M + config.plant.m,
                'cmd/velocity': config.timing.t_c})


def estimate_difference(recorded: dict[int, tuple], fresh: dict[int, tuple]) -> float:
    """Return the largest difference of any estimate both hold (nan if none).

    0 when the fresh estimator reproduced the recorded one: the same inputs and start.
    """
    common = set(recorded) & set(fresh)
    if not common:
        return math.nan
    return max(abs(a - b) for sample in common for a, b in zip(recorded[sample], fresh[sample]))


def _write_params(path: Path, nodes: dict) -> Path:
    path.write_text(yaml.safe_dump({node_key(name): {'ros__parameters': values}
                                    for name, values in nodes.items()}, sort_keys=False))
    return path
