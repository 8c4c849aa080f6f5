"""The state estimator node: [p, v, theta, omega] from the encoder and the swing sensor.

Subscribes ``measurements`` (sensor_msgs/JointState: positions [p, theta], stamped at
acquisition; NaN = lost) and ``cmd/accel`` (the commanded acceleration, the filter's input),
and publishes ``estimate`` (sensor_msgs/JointState, positions and velocities) for every
measurement, predicted to the time it arrived (its stamp plus ``measurement_delay``); in
lockstep runs only for the measurements that arrive at a command instant. It
needs nothing of the simulator. With ``sensing.ideal`` a measurement carries the velocities
too, the full state, and is passed through; otherwise velocities (a drive's speed) are not
used. On sim time the filter starts at time 0 at rest at the origin, as the simulated crane
does; on the host clock (a real crane, use_sim_time false) at the first finite measurement,
at rest where it says the crane is: epoch times are far from 0, and the crane anywhere.

With ``wait_for_commands`` (lockstep runs) a measurement is held until the command for the
interval it closes has arrived, so that the filter always predicts with the right input, and
the measurements are subscribed reliably, so that a run on a busy machine is the same run;
otherwise with sensor-data QoS (best effort, REP 2003), as a real crane's would be.

``initial_state``, ``initial_sample``, ``initial_covariance`` and ``initial_measured_from``
start the filter where another one was (the re-run of a recording takes over the recorded
filter's state and covariance); by default it starts at rest at p = 0 at sample 0 with the
configuration's initial_std.
"""

from collections import deque
import math

from geometry_msgs.msg import AccelStamped
from sensor_msgs.msg import JointState

from crane_core.command_limits import acceleration_in_limits
from crane_core.config import ConfigError
from crane_core.sensing import (covariance_after, Measurement, StateEstimator,
                                steady_covariance)
from crane_ros.cdr import read_joint_state
from crane_ros.messages import (EVERY_MEASUREMENT_QOS, full_state, joint_state,
                                measured_positions, MEASUREMENT_QOS, RELIABLE_QOS,
                                SampleClock)
from crane_ros.runtime import (CraneNode, declare, Health, load_crane_config, main_for,
                               MeasuredParameters)


class EstimatorNode(CraneNode):
    NAME = 'crane_estimator'

    def __init__(self):
        super().__init__(self.NAME)
        self.config = load_crane_config(self)
        t_0 = self.config.timing.t_0
        self.clock = SampleClock(t_0)
        delay = declare(self, 'measurement_delay', self.config.sensing.delay)
        command_period = declare(self, 'command_period', self.config.timing.t_c)
        self.wait_for_commands = declare(self, 'wait_for_commands', True)
        self.delay_samples = round(delay / t_0)
        self.samples_per_command = round(command_period / t_0)
        self.on_sim_time = self.get_parameter('use_sim_time').value
        self.filter = self._start_filter()
        self.parameters = MeasuredParameters(self.config)
        self.latest_command = -1
        self.last_sample = -1
        self.waiting: deque[Measurement] = deque()
        self.last_estimate: bytes | None = None      # serialized JointState
        self.health = Health(self, {'dropped_inputs': 0, 'lost_measurements': 0})
        self.publisher = self.create_publisher(JointState, 'estimate', RELIABLE_QOS)
        self.create_subscription(
            JointState, 'measurements', self._on_measurement,
            EVERY_MEASUREMENT_QOS if self.wait_for_commands else MEASUREMENT_QOS, raw=True)
        self.create_subscription(AccelStamped, 'cmd/accel', self._on_command, RELIABLE_QOS)

    def _start_filter(self) -> StateEstimator | None:
        """Return the filter as the initial_* parameters start it (a re-run's), on sim time.

        On the host clock (hardware mode) there is none until the first reading starts it.
        """
        state = declare(self, 'initial_state', [0.0, 0.0, 0.0, 0.0])
        sample = declare(self, 'initial_sample', 0)
        named = declare(self, 'initial_covariance', 'initial_std')
        measured_from = declare(self, 'initial_measured_from', -1)
        if not self.on_sim_time:
            return None
        if len(state) != 4:
            raise ConfigError('--ros-args', 'initial_state',
                              f'must hold 4 numbers (p, v, theta, omega), got {state!r}')
        covariance = steady_covariance(self.config) if named == 'steady' else None
        if measured_from >= 0:
            try:
                covariance = covariance_after(self.config, covariance, measured_from, sample)
            except ValueError as error:
                raise ConfigError('--ros-args', 'initial_measured_from', str(error)) from None
        return StateEstimator(self.config, state, sample, covariance)

    def _on_command(self, message: AccelStamped) -> None:
        if self.filter is None:
            return                                  # no move runs before an estimate
        accel = message.accel.linear.x
        sample = self.clock.sample(message.header.stamp)
        if (not acceleration_in_limits(accel, self.config.limits)
                or self.stamp_impossible(sample, self.clock)):
            self.health.count('dropped_inputs')
            return
        self.filter.command(sample, accel)
        self.latest_command = max(self.latest_command, sample)
        self._process_waiting()

    def _on_measurement(self, data: bytes) -> None:
        """Take a measurement, read from its CDR bytes (crane_ros.cdr, less CPU than rclpy)."""
        try:
            message = read_joint_state(data)
        except ValueError:
            self.health.count('dropped_inputs')
            return
        sample = self.clock.sample_at(message.stamp_ns)
        ideal = self.config.sensing.ideal            # ideal sensing: the state itself
        reading = full_state(message) if ideal else measured_positions(message)
        if reading is None or self.stamp_impossible(sample, self.clock):
            self.health.count('dropped_inputs')
            return
        if self.filter is None and not ideal:
            if math.isnan(reading[0]):
                return                              # lost: start from a reading
            self.filter = StateEstimator(self.config, (reading[0], 0.0, reading[1], 0.0),
                                         sample)
        if sample == self.last_sample and self.last_estimate is not None and not self.waiting:
            self.publisher.publish(self.last_estimate)     # a repeat: the graph is waiting
            return
        if sample <= self.last_sample:
            return
        self.last_sample = sample
        if ideal:
            p, v, theta, omega = reading
            self._publish(joint_state(self.clock, sample, (p, theta), (v, omega)))
            return
        self.waiting.append(Measurement(sample, *reading))
        self._process_waiting()

    def _process_waiting(self) -> None:
        while self.waiting:
            arrival = self.waiting[0].sample + self.delay_samples
            needed = ((arrival - 1) // self.samples_per_command) * self.samples_per_command
            if self.wait_for_commands and arrival > 0 and self.latest_command < needed:
                return
            measurement = self.waiting.popleft()
            plant = self.parameters.step_at(arrival)
            if plant is not None:
                self.filter.update_plant(plant)
            self.filter.measure(measurement)        # counts a lost (NaN) sample itself
            if self.filter.dropped != self.health.counters['lost_measurements']:
                self.health.counters['lost_measurements'] = self.filter.dropped
                self.health.publish()
            if self.wait_for_commands and arrival % self.samples_per_command:
                continue                            # lockstep: only command instants matter
            p, v, theta, omega = self.filter.estimate(arrival)
            self._publish(joint_state(self.clock, arrival, (p, theta), (v, omega)))

    def _publish(self, estimate: bytes) -> None:
        self.publisher.publish(estimate)
        self.last_estimate = estimate


def main() -> None:
    main_for(EstimatorNode)


if __name__ == '__main__':
    main()
