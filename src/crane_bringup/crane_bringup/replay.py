"""Replay a bag (``./crane replay``), and re-run a recorded move through fresh nodes.

``play``: the recorded messages, raw CDR, on their topics with their recorded timing (log
times, scaled by ``rate``) and a QoS chosen from what their publishers offered, as
``ros2 bag play`` does; optionally ``/clock`` from the bag's time instead of the recorded one.

``rerun``: the bag's measurements and accepted goal go into a fresh estimator and controller (in
lockstep, as recorded), and their commands are compared with the recorded ones: a regression
test of a controller change against a recorded run.
"""

from dataclasses import dataclass
import math
import os
from pathlib import Path
import time as wall

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import AccelStamped, WrenchStamped
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import parameter_value_to_python
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
import yaml

from crane_bag.qos import playback_profile
from crane_bag.reader import Bag, BagMessage
from crane_bringup.domain import claim_domain
from crane_bringup.goal_client import GoalClient
from crane_bringup.monitor import CHECK_S, SpunNode
from crane_bringup.orchestrate import (GRAPH_TIMEOUT_S, GraphError, params_file, Processes,
                                       ros_environment, RunOptions)
from crane_core.config import config_document, CraneConfig, load_config
from crane_core.registry import make_controller
from crane_ros.messages import (accepted_move, AcceptedMove, EVERY_MEASUREMENT_QOS,
                                LATCHED_QOS, RELIABLE_QOS, SampleClock, stamp_ns)
from crane_ros.parameters import config_backed
from crane_ros.topics import message_class, profile_from_dict

CLOCK_TOPIC = '/clock'
RERUN_NODES = ('estimator_node', 'controller_node')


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
class RerunResult:
    domain_id: int                 # the ROS domain the fresh nodes ran on
    compared: int                  # command instants compared
    missing: list[int]             # recorded command samples the fresh nodes did not answer
    beyond_the_bag: int            # recorded commands whose measurements the bag lacks
    lost_from: int | None          # the first measurement sample the recording lost, if any
    after_the_move: int            # recorded commands after the move's hold: not compared
    max_accel_difference: float    # [m/s^2]
    max_force_difference: float    # [N]

    def within(self, tolerance: float) -> bool:
        return not self.missing and self.compared > 0 and max(
            self.max_accel_difference, self.max_force_difference) <= tolerance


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


def recorded_config(bag: Bag, overrides: list[str], out: Path) -> tuple[Path, CraneConfig]:
    """Write the bag's configuration (with ``overrides``) to OUT/config.yaml; load it."""
    text = bag.custom_data.get('crane.config_yaml')
    if not text:
        raise GraphError(f'{bag.path} holds no crane configuration (custom_data '
                         'crane.config_yaml): it was not recorded by ./crane run')
    out.mkdir(parents=True, exist_ok=True)
    recorded = out / 'recorded_config.yaml'
    recorded.write_text(text)
    config = load_config(recorded, [], overrides)
    path = out / 'config.yaml'
    path.write_text(yaml.safe_dump(config_document(config), sort_keys=False))
    return path, config


def recorded_controller_settings(bag: Bag) -> dict:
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
    settings, goal_seen = {}, False
    for message in bag.messages(topics + goal_topics) if topics else ():
        if message.topic in goal_topics:
            goal_seen = goal_seen or accepted_move(
                deserialize_message(message.data, DiagnosticStatus)) is not None
            continue
        event = deserialize_message(message.data, ParameterEvent)
        if not event.node.endswith('/crane_controller'):
            continue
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


class RerunDriver(SpunNode):
    """Feeds the recorded measurements and goal to the fresh nodes; collects their commands.

    A measurement goes out once the fresh controller has sent the command of the interval it
    closes, as the estimator would hold it otherwise (``wait_for_commands``): the same rule,
    so the fresh nodes see what the recorded ones saw, in the same order.
    """

    def __init__(self, config: CraneConfig, period: float):
        super().__init__('crane_rerun')
        self.clock = SampleClock(config.timing.t_0)
        self.delay_samples = round(config.sensing.delay / config.timing.t_0)
        self.samples_per_command = round(period / config.timing.t_0)
        self.accels: dict[int, float] = {}
        self.forces: dict[int, float] = {}
        self.measurements = self.node.create_publisher(JointState, 'measurements',
                                                       EVERY_MEASUREMENT_QOS)
        self.goals = GoalClient(self, RELIABLE_QOS)
        # the sim time of each measurement, as the recorded plant's /clock gave it
        self.clock_publisher = self.node.create_publisher(Clock, CLOCK_TOPIC, LATCHED_QOS)
        self.node.create_subscription(AccelStamped, 'cmd/accel', self._on_accel, RELIABLE_QOS)
        self.node.create_subscription(WrenchStamped, 'cmd/force', self._on_force, RELIABLE_QOS)
        self.estimates = 0
        self.node.create_subscription(JointState, 'estimate', self._on_estimate, RELIABLE_QOS)
        self._start()

    def _on_estimate(self, message: JointState) -> None:
        self.estimates += 1
        self._notify()

    def _on_accel(self, message: AccelStamped) -> None:
        self.accels[self.clock.sample(message.header.stamp)] = message.accel.linear.x
        self._notify()

    def _on_force(self, message: WrenchStamped) -> None:
        self.forces[self.clock.sample(message.header.stamp)] = message.wrench.force.x
        self._notify()

    def wait_connected(self, check) -> None:
        def connected() -> bool:
            return (self.measurements.get_subscription_count() > 0
                    and self.goals.action.server_is_ready()
                    and self.node.count_subscribers('estimate') >= 2
                    and self.node.count_publishers('cmd/force') > 0)
        if not self.wait_until(connected, GRAPH_TIMEOUT_S, check):
            raise GraphError('the fresh estimator and controller did not connect within '
                             f'{GRAPH_TIMEOUT_S:.0f} s')

    def needed_command(self, sample: int) -> int | None:
        arrival = sample + self.delay_samples
        if arrival <= 0:
            return None
        return ((arrival - 1) // self.samples_per_command) * self.samples_per_command

    def _wait_repeating(self, done, measurement: BagMessage | None, check, what: str) -> None:
        """Wait until ``done()``, repeating the latest measurement meanwhile.

        The plant repeats its sample while it waits, so a subscriber that matched late still
        gets it: the same here.
        """
        deadline = wall.monotonic() + GRAPH_TIMEOUT_S
        while not self.wait_until(done, CHECK_S, check):
            if measurement is None or wall.monotonic() > deadline:
                raise GraphError(f'the fresh nodes sent no {what} within '
                                 f'{GRAPH_TIMEOUT_S:.0f} s')
            self.measurements.publish(measurement.data)

    def send_goal(self, move: AcceptedMove, check) -> None:
        """Send the bag's accepted goal to the fresh controller, as an action goal.

        Only the acceptance is waited for: in lockstep the controller may decide the start on
        an estimate still to come, from measurements this driver has yet to feed.
        """
        if not self.goals.request(move.target, move.duration, GRAPH_TIMEOUT_S, check).accepted:
            raise GraphError(f'the fresh controller refused the recorded goal: p_d = '
                             f'{move.target} m in T = {move.duration} s (see its log)')

    def feed(self, recorded: list[tuple[str, BagMessage, int | None]], check) -> int:
        """Publish the goal and the measurements (with their samples); return the last one's."""
        last, latest_sent = None, None
        for kind, message, sample in recorded:
            if kind == 'goal':                      # decided on an estimate, as recorded
                self._wait_repeating(lambda: self.estimates > 0, latest_sent, check,
                                     'estimate')
                self.send_goal(message, check)
                continue
            if sample == last:                      # the recorded graph was waiting: a repeat
                continue
            needed = self.needed_command(sample)
            if needed is not None:
                self._wait_repeating(lambda: max(self.accels, default=-1) >= needed
                                     and max(self.forces, default=-1) >= needed, latest_sent,
                                     check, f'command for sample {needed}')
            self.clock_publisher.publish(Clock(clock=self.clock.stamp(sample)))
            self.measurements.publish(message.data)
            last, latest_sent = sample, message
        return last


def recorded_move_end(bag: Bag, config: CraneConfig) -> float:
    """Return the sample the recorded move's hold window ends at (inf if the bag lacks it).

    A command from there on acts after the move: the recorded graph went on holding, and at
    the stop signal its controller braked (at that very sample, on a busy machine), which a
    re-run cannot reproduce.
    """
    topic = next((t.name for t in bag.topics if t.name.endswith('/goal/status')), None)
    moves = [] if topic is None else [
        move for move in (accepted_move(deserialize_message(m.data, DiagnosticStatus))
                          for m in bag.messages([topic])) if move is not None]
    if not moves:
        return math.inf
    return moves[-1].start_sample + round((moves[-1].duration + config.metrics.hold_window)
                                          / config.timing.t_0)


def rerun(bag: Bag, controller: str | None, overrides: list[str], out: Path,
          domain_id: int | None = None) -> RerunResult:
    """Re-run the recorded move through a fresh estimator and controller; compare commands.

    The nodes run on ``domain_id``, or the environment's ROS_DOMAIN_ID, or a free domain
    (``claim_domain``), held until they stopped.
    """
    if bag.custom_data.get('crane.mode', 'lockstep') != 'lockstep':
        raise GraphError('a re-run reproduces lockstep recordings; this bag was recorded in '
                         f'{bag.custom_data.get("crane.mode")} mode')
    settings = recorded_controller_settings(bag)
    if 'alpha' in settings:                     # the goal's weight: mpc.alpha in a re-run
        settings['mpc.alpha'] = settings.pop('alpha')
    recorded_sets = [f'{name}={value}' for name, value in settings.items()
                     if name != 'controller_type']
    config_path, config = recorded_config(bag, recorded_sets + overrides, out)
    domain = claim_domain(domain_id)
    options = RunOptions(config_file=config_path, scenario_file=None, overrides=[],
                         controller=controller or settings.get('controller_type')
                         or bag.custom_data.get('crane.controller_type', 'mpc'),
                         mode='lockstep', out=out, domain_id=domain.domain_id)
    names = {suffix: next((t.name for t in bag.topics if t.name.endswith(suffix)), None)
             for suffix in ('/measurements', '/goal/status', '/cmd/accel', '/cmd/force')}
    move_end = recorded_move_end(bag, config)
    if None in names.values():
        missing = [suffix for suffix, name in names.items() if name is None]
        raise GraphError(f'{bag.path} has no {", ".join(missing)} topic to re-run from')
    recorded_accels, recorded_forces, feed = {}, {}, []
    clock = SampleClock(config.timing.t_0)
    for message in bag.messages(list(names.values())):
        if message.topic == names['/cmd/accel']:
            command = deserialize_message(message.data, AccelStamped)
            recorded_accels[clock.sample(command.header.stamp)] = command.accel.linear.x
        elif message.topic == names['/cmd/force']:
            command = deserialize_message(message.data, WrenchStamped)
            recorded_forces[clock.sample(command.header.stamp)] = command.wrench.force.x
        elif message.topic == names['/goal/status']:
            move = accepted_move(deserialize_message(message.data, DiagnosticStatus))
            if move is not None:                    # the accepted goal, sent as recorded
                feed.append(('goal', move, None))
        else:
            feed.append(('measurement', message, clock.sample_at(stamp_ns(message.data))))
    # the fresh estimator cannot go past a measurement the bag lost: feed up to it
    lost_from = first_lost_sample([sample for kind, _, sample in feed if kind == 'measurement'],
                                  round(config.sensing.period / config.timing.t_0))
    if lost_from is not None:
        feed = [entry for entry in feed if entry[0] == 'goal' or entry[2] < lost_from]
    os.environ.update(ros_environment(domain.domain_id))
    processes = Processes(options, [params_file(options, config)],
                          ros_environment(domain.domain_id), RERUN_NODES)
    driver = RerunDriver(config, make_controller(options.controller, config).period)
    check = processes.check_alive
    try:
        driver.wait_connected(check)
        last_fed = driver.feed(feed, check)
        # a command whose estimate needs measurements after the bag's last one (the sensor
        # stopped first) cannot be re-run: those are left out, and said so
        reproducible = {s for s in recorded_accels if s in recorded_forces
                        and s - driver.delay_samples <= last_fed and s < move_end}
        last = max(reproducible, default=-1)
        driver.wait_until(lambda: max(driver.accels, default=-1) >= last
                          and max(driver.forces, default=-1) >= last, GRAPH_TIMEOUT_S, check)
    finally:
        driver.close()
        processes.stop()
        domain.release()
    compared = sorted(s for s in reproducible if s in driver.accels and s in driver.forces)
    return RerunResult(
        domain_id=domain.domain_id,
        compared=len(compared),
        missing=sorted(reproducible - set(compared)),
        beyond_the_bag=len({s for s in recorded_accels if s < move_end} - reproducible),
        after_the_move=sum(s >= move_end for s in recorded_accels),
        lost_from=lost_from,
        max_accel_difference=max((abs(driver.accels[s] - recorded_accels[s])
                                  for s in compared), default=math.inf),
        max_force_difference=max((abs(driver.forces[s] - recorded_forces[s])
                                  for s in compared), default=math.inf))
