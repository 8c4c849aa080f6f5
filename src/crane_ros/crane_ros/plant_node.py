"""The plant simulator node: the nonlinear crane of crane_core, its drive and disturbances.

Publishes ``state`` (sensor_msgs/JointState, every ``ground_truth_period``, by default the
sensor's period: positions, velocities, and as the trolley's effort the actuating force that
acted over the plant interval t_0 *before* the sample), ``actuating_force`` and
``disturbance`` (geometry_msgs/WrenchStamped, force.x [N]),
``/clock`` (every 10 ms of sim time in realtime; in lockstep at each command instant, where
time stands until the command comes), and ``move/metrics`` (diagnostic_msgs/DiagnosticStatus)
once per move: the move's metrics from every integration step, so that they never depend on
a reader keeping up. The move is the one the controller announces on ``goal/status``. Takes
``cmd/accel`` (geometry_msgs/AccelStamped, accel.linear.x [m/s^2], through the drive) or
``cmd/force`` (geometry_msgs/WrenchStamped, force.x [N]), chosen by ``command_input``.

The drive applies each command at the instant it is stamped with (one that comes early waits
in ``StampedCommands``; one that comes late acts at once) and holds it until the next.
``mode: lockstep``: time stands at each command instant until the command stamped with it
has arrived, then the plant advances one command period: runs are deterministic and faster
than real time. ``mode: realtime``: the plant keeps pace with a steady wall clock, and each
move's metrics carry how late its commands came (``command_lateness_p50_ms``, ``_p99_ms``,
``_max_ms`` and ``late_commands``, from ``CommandLateness``). Either way the drive watches
its commands as a real one does: none for ``command_timeout`` of sim time (realtime), or
none at a command instant for ``lockstep_command_timeout`` of wall time (lockstep: a dead
controller), and it brakes the trolley to rest within a_max and holds it
(``SimulatedCrane.quick_stop``).

No reader can hold the plant back: ``state`` keeps the last samples for a reader that lags
(STATE_QOS), and a reader that falls further behind, or dies, loses samples, not the crane.
"""

from functools import partial
import time as wall

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import AccelStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from crane_core.command_limits import acceleration_in_limits, force_in_limits
from crane_core.config import ConfigError
from crane_core.controller import config_for_goal, InfeasibleTaskError
from crane_core.metrics import MoveMetrics
from crane_core.simulation import SimulatedCrane
from crane_core.stamped_commands import CommandLateness, StampedCommands
from crane_ros.cdr import clock_data, wrench_stamped_data
from crane_ros.messages import (accepted_move, joint_state, LATCHED_QOS,
                                metrics_status, RELIABLE_QOS, SampleClock, STATE_QOS)
from crane_ros.runtime import (CraneNode, declare, Health, load_crane_config, main_for,
                               steady_clock)
from crane_ros.topics import CLOCK_TOPIC

HEARTBEAT_S = 0.2
FORCE_PERIOD_S = 0.01      # actuating_force, disturbance and realtime /clock: 100 Hz
REST_SPEED = 1e-6          # a quick stop in lockstep runs until the trolley is this slow [m/s]


class PlantNode(CraneNode):
    NAME = 'crane_plant'

    def __init__(self):
        super().__init__(self.NAME)
        self.config = load_crane_config(self)
        timing = self.config.timing
        self.mode = declare(self, 'mode', 'lockstep')
        self.command_input = declare(self, 'command_input', 'acceleration')
        command_period = declare(self, 'command_period', timing.t_c)
        self.command_timeout = declare(self, 'command_timeout', 0.5)
        self.lockstep_command_timeout = declare(self, 'lockstep_command_timeout', 5.0)
        self.samples_per_state = state_decimation(
            declare(self, 'ground_truth_period', 0.0), self.config)
        self.add_on_set_parameters_callback(self._check_parameters)
        # the drive refuses what no controller within the limits sends
        self.accepts = (partial(acceleration_in_limits, limits=self.config.limits)
                        if self.command_input == 'acceleration'
                        else partial(force_in_limits, config=self.config))
        self.samples_per_command = round(command_period / timing.t_0)
        self.samples_per_force = round(FORCE_PERIOD_S / timing.t_0)
        # lockstep: the nodes' sim time a command period at a time, the plant's own pace
        # (each /clock goes to every node: ten a period were a third of the graph's messages)
        self.samples_per_clock = (self.samples_per_command if self.mode == 'lockstep'
                                  else self.samples_per_force)
        self.clock = SampleClock(timing.t_0)
        self.crane = SimulatedCrane(self.config)
        self.metrics = MoveMetrics()
        self.metrics.add(self.crane.sample, self.crane.state, 0.0)      # at rest, no force yet
        self.health = Health(self, {'dropped_inputs': 0, 'command_timeouts': 0,
                                    'dropped_states': 0})
        self.last_command_sample: int | None = None
        self.commands = StampedCommands()
        self.lateness = CommandLateness()
        self.waiting_since = wall.monotonic()       # lockstep: at this command instant
        self.state_publisher = self.create_publisher(JointState, 'state', STATE_QOS)
        self.force_publisher = self.create_publisher(WrenchStamped, 'actuating_force',
                                                     RELIABLE_QOS)
        self.disturbance_publisher = self.create_publisher(WrenchStamped, 'disturbance',
                                                           RELIABLE_QOS)
        self.clock_publisher = self.create_publisher(Clock, CLOCK_TOPIC, LATCHED_QOS)
        self.metrics_publisher = self.create_publisher(DiagnosticStatus, 'move/metrics',
                                                       LATCHED_QOS)
        if self.command_input == 'acceleration':
            self.create_subscription(AccelStamped, 'cmd/accel',
                                     lambda m: self._on_command(m, m.accel.linear.x),
                                     RELIABLE_QOS)
        else:
            self.create_subscription(WrenchStamped, 'cmd/force',
                                     lambda m: self._on_command(m, m.wrench.force.x),
                                     RELIABLE_QOS)
        self.create_subscription(DiagnosticStatus, 'goal/status', self._on_goal_status,
                                 LATCHED_QOS)
        self.last_force, self.last_disturbance = 0.0, 0.0
        self._publish_sample()
        if self.mode == 'lockstep':
            self.create_timer(HEARTBEAT_S, self._heartbeat, clock=steady_clock())
        else:
            self.started = wall.monotonic()
            self.create_timer(self.config.sensing.period, self._keep_pace,
                              clock=steady_clock())

    def _check_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in ('mode', 'command_input', 'command_period'):
                return SetParametersResult(successful=False,
                                           reason=f'{parameter.name} is fixed at start')
        for parameter in parameters:        # the watchdogs read them at each check
            if parameter.name in ('command_timeout', 'lockstep_command_timeout'):
                setattr(self, parameter.name, parameter.value)
        return SetParametersResult(successful=True)

    def _on_goal_status(self, status: DiagnosticStatus) -> None:
        move = accepted_move(status)
        if move is None:
            if status.level == DiagnosticStatus.OK:         # an acceptance it cannot read
                self.health.count('dropped_inputs')
            return
        try:
            config = config_for_goal(self.config, move.target, move.duration)
        except InfeasibleTaskError as error:
            config = None
            self.get_logger().error(f'no metrics for the accepted move: {error}')
        if config is None or not self.metrics.start(move.start_sample, config, move.alpha):
            self.health.count('dropped_inputs')

    def _on_command(self, message, value: float) -> None:
        if not self.accepts(value):
            self.health.count('dropped_inputs')
            self.get_logger().warn(f'dropped a command beyond the limits: {value!r}',
                                   throttle_duration_sec=5.0)
            return
        instant = self.clock.sample(message.header.stamp)
        if self.mode == 'lockstep':
            if instant < self.crane.sample:
                return                      # an instant already passed: a repeat
            self.commands.add(instant, value)
            while self.commands.waiting_at(self.crane.sample):     # the instant waited at
                self.last_command_sample = self.crane.sample
                self._advance(self.samples_per_command)
                self.waiting_since = wall.monotonic()
        else:
            late_ms = 1e3 * (wall.monotonic() - self.started - instant * self.config.timing.t_0)
            self.lateness.add(instant, late_ms)
            if late_ms > 0.0:
                self.get_logger().warn(f'the command for sample {instant} came {late_ms:.1f} ms '
                                       'after its instant', throttle_duration_sec=1.0)
            self.commands.add(instant, value)
            self.last_command_sample = self.crane.sample
            self._apply_due()               # a late command acts at once

    def _heartbeat(self) -> None:
        """Lockstep: say the waiting sample again, and brake if its command never comes."""
        self._publish_sample()
        waited = wall.monotonic() - self.waiting_since
        if (self.last_command_sample is None or self.crane.braking
                or waited < self.lockstep_command_timeout):
            return
        self._command_timeout(f'no command for {waited:.1f} s at sample {self.crane.sample}')
        speed = abs(self.crane.state[1])
        periods = int(speed / self.config.limits.a_max / self.config.timing.t_c) + 2
        while abs(self.crane.state[1]) > REST_SPEED and periods > 0:
            self._advance(self.samples_per_command)
            periods -= 1

    def _keep_pace(self) -> None:
        target = int((wall.monotonic() - self.started) / self.config.timing.t_0)
        self._advance(max(0, target - self.crane.sample))

    def _command_timeout(self, reason: str) -> None:
        self.get_logger().error(f'{reason}: the drive brakes to rest within a_max')
        self.crane.quick_stop()
        self.health.count('command_timeouts')

    def _advance(self, samples: int) -> None:
        realtime = self.mode == 'realtime' and self.last_command_sample is not None
        if realtime:
            deadline = self.last_command_sample + round(self.command_timeout
                                                        / self.config.timing.t_0)
        for _ in range(samples):
            self._apply_due()
            if realtime and not self.crane.braking and self.crane.sample > deadline:
                self._command_timeout(f'no command for {self.command_timeout} s')
            self.crane.parameter_step()
            acted = self.crane.step()
            self.last_force, self.last_disturbance = acted.force, acted.disturbance
            metrics = self.metrics.add(self.crane.sample, self.crane.state, acted.force)
            if metrics is not None:
                start = self.metrics.start_sample
                if self.mode == 'realtime':
                    metrics.update(self.lateness.summary(start, self.crane.sample))
                self.metrics_publisher.publish(metrics_status(start, metrics))
            self._publish_sample()

    def _apply_due(self) -> None:
        value = self.commands.due(self.crane.sample)
        if value is not None:
            self.crane.set_command(self.command_input, value)

    def _publish_sample(self) -> None:
        """Publish the sample's ground truth, and its clock and forces, as CDR bytes (cdr)."""
        sample, (p, v, theta, omega) = self.crane.sample, self.crane.state
        if sample % self.samples_per_state == 0:
            try:
                self.state_publisher.publish(joint_state(self.clock, sample, (p, theta),
                                                         (v, omega), (self.last_force, 0.0)))
            except RuntimeError:        # rclpy's RCLError: the middleware could not take it
                self.health.count('dropped_states')
        stamp = sample * self.clock.t_0_ns
        if sample % self.samples_per_clock == 0:
            self.clock_publisher.publish(clock_data(stamp))
        if sample % self.samples_per_force == 0:
            self.force_publisher.publish(wrench_stamped_data(stamp, self.last_force))
            self.disturbance_publisher.publish(wrench_stamped_data(stamp, self.last_disturbance))


def state_decimation(period: float, config) -> int:
    """Return the plant samples per ``state`` sample: ``period`` [s], or 0 for the sensor's.

    The sensor node takes every sample it acquires from ``state``, so the period must divide
    sensing.period; it must be a whole multiple of t_0. ConfigError naming the parameter.
    """
    t_0, sensing = config.timing.t_0, config.sensing.period
    period = period or sensing
    samples = round(period / t_0)
    if samples < 1 or abs(samples * t_0 - period) > 1e-12 \
            or round(sensing / t_0) % samples:
        raise ConfigError('--ros-args', 'ground_truth_period', f'must be a whole multiple of '
                          f'timing.t_0 = {t_0} s that divides sensing.period = {sensing} s, '
                          f'got {period} s')
    return samples


def main() -> None:
    main_for(PlantNode)


if __name__ == '__main__':
    main()
