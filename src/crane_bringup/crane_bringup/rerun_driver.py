"""The node that feeds a bag's measurements and moves to fresh nodes and takes their commands."""

from bisect import bisect_left
import time as wall

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from crane_bag.reader import BagMessage
from crane_bringup.errors import GraphError
from crane_bringup.goal_client import GoalClient
from crane_bringup.orchestrate import GRAPH_TIMEOUT_S
from crane_bringup.rerun_recording import COMMAND_TOPICS, PACING, Recorded
from crane_bringup.spun_node import CHECK_S, SpunNode
from crane_core.config import CraneConfig
from crane_ros.messages import (AcceptedMove, EVERY_MEASUREMENT_QOS, LATCHED_QOS, RELIABLE_QOS,
                                SampleClock)
from crane_ros.topics import CLOCK_TOPIC

# realtime: the fresh estimator's input, the recorded commands (its cmd/accel remapped here)
RECORDED_COMMANDS = 'rerun/recorded/cmd/accel'
# realtime: the fresh controller's input, the estimates the driver forwards (its estimate
# remapped here)
FORWARDED_ESTIMATES = 'rerun/estimate'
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
        self.sim_time: Clock | None = None          # the latest /clock published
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
        for status in self.crane_statuses(message):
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
        gets it: the same here, the /clock first. A node's sim time comes from a best-effort
        volatile subscription, which can match after the first /clock went out: the node
        would then drop every stamp more than a second past its time zero as impossible.
        ``repeat`` None: nothing to repeat.
        """
        deadline = wall.monotonic() + GRAPH_TIMEOUT_S
        while not self.wait_until(done, CHECK_S, check):
            if repeat is None or wall.monotonic() > deadline:
                raise GraphError(f'the fresh nodes sent no {what} within '
                                 f'{GRAPH_TIMEOUT_S:.0f} s')
            if self.sim_time is not None:
                self.clock_publisher.publish(self.sim_time)
            repeat()

    def _tick(self, sample: int) -> None:
        """Publish /clock at ``sample``, the time of what goes out next."""
        self.sim_time = Clock(clock=self.clock.stamp(sample))
        self.clock_publisher.publish(self.sim_time)

    def _publish(self, message: BagMessage, sample: int) -> None:
        self._tick(sample)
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
        self._tick(start)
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
