"""The plant simulator node: the nonlinear crane of crane_core, its drive and disturbances.

Publishes ``state`` (sensor_msgs/JointState, every plant sample t_0: positions, velocities,
and as the trolley's effort the actuating force that acted over the interval *before* the
sample), ``actuating_force`` and ``disturbance`` (geometry_msgs/WrenchStamped, force.x [N])
and ``/clock`` every 10 ms of sim time. Takes ``cmd/accel`` (geometry_msgs/AccelStamped,
accel.linear.x [m/s^2], through the drive) or ``cmd/force`` (geometry_msgs/WrenchStamped,
force.x [N]), chosen by ``command_input``.

``mode: lockstep``: time stands at each command instant until the command stamped with it
arrives, then the plant advances one command period: runs are deterministic and faster
than real time. ``mode: realtime``: the plant keeps pace with a steady wall clock and holds
the latest command; without a command for ``command_timeout`` it applies zero force.
"""

import time as wall

from geometry_msgs.msg import AccelStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from crane_core.simulation import SimulatedCrane
from crane_ros.messages import (all_finite, joint_state, LATCHED_QOS, RELIABLE_QOS,
                                SampleClock, STATE_QOS)
from crane_ros.runtime import (declare, Health, load_crane_config, main_for, steady_clock,
                               stop_requested)

HEARTBEAT_S = 0.2
CLOCK_PERIOD_S = 0.01      # /clock, actuating_force and disturbance: 100 Hz of sim time


class PlantNode(Node):
    NAME = 'crane_plant'

    def __init__(self):
        super().__init__(self.NAME)
        self.config = load_crane_config(self)
        timing = self.config.timing
        self.mode = declare(self, 'mode', 'lockstep')
        self.command_input = declare(self, 'command_input', 'acceleration')
        command_period = declare(self, 'command_period', timing.t_c)
        self.command_timeout = declare(self, 'command_timeout', 0.5)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.samples_per_command = round(command_period / timing.t_0)
        self.samples_per_clock = round(CLOCK_PERIOD_S / timing.t_0)
        self.clock = SampleClock(timing.t_0)
        self.crane = SimulatedCrane(self.config)
        self.health = Health(self, {'dropped_inputs': 0, 'command_timeouts': 0,
                                    'state_publish_waits': 0, 'dropped_states': 0})
        self.last_command_sample: int | None = None
        self.state_publisher = self.create_publisher(JointState, 'state', STATE_QOS)
        self.force_publisher = self.create_publisher(WrenchStamped, 'actuating_force',
                                                     RELIABLE_QOS)
        self.disturbance_publisher = self.create_publisher(WrenchStamped, 'disturbance',
                                                           RELIABLE_QOS)
        self.clock_publisher = self.create_publisher(Clock, '/clock', LATCHED_QOS)
        if self.command_input == 'acceleration':
            self.create_subscription(AccelStamped, 'cmd/accel',
                                     lambda m: self._on_command(m, m.accel.linear.x),
                                     RELIABLE_QOS)
        else:
            self.create_subscription(WrenchStamped, 'cmd/force',
                                     lambda m: self._on_command(m, m.wrench.force.x),
                                     RELIABLE_QOS)
        self.last_force, self.last_disturbance = 0.0, 0.0
        self._publish_sample()
        if self.mode == 'lockstep':
            self.create_timer(HEARTBEAT_S, self._publish_sample, clock=steady_clock())
        else:
            self.started = wall.monotonic()
            self.create_timer(self.config.sensing.period, self._keep_pace,
                              clock=steady_clock())

    def _check_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name in ('mode', 'command_input', 'command_period'):
                return SetParametersResult(successful=False,
                                           reason=f'{parameter.name} is fixed at start')
        return SetParametersResult(successful=True)

    def _on_command(self, message, value: float) -> None:
        if not all_finite([value]):
            self.health.count('dropped_inputs')
            self.get_logger().warn('dropped a non-finite command', throttle_duration_sec=5.0)
            return
        sample = self.clock.sample(message.header.stamp)
        if self.mode == 'lockstep':
            if sample != self.crane.sample:
                return                      # not the command this instant waits for
            self.crane.set_command(self.command_input, value)
            self.last_command_sample = sample
            self._advance(self.samples_per_command)
        else:
            self.crane.set_command(self.command_input, value)
            self.last_command_sample = self.crane.sample

    def _keep_pace(self) -> None:
        target = int((wall.monotonic() - self.started) / self.config.timing.t_0)
        timeout = round(self.command_timeout / self.config.timing.t_0)
        if (self.last_command_sample is not None and self.crane.command != 0.0
                and self.crane.sample - self.last_command_sample > timeout):
            self.get_logger().error('no command for command_timeout: zero actuating force')
            self.crane.set_command('force', 0.0)
            self.health.count('command_timeouts')
        self._advance(max(0, target - self.crane.sample))

    def _advance(self, samples: int) -> None:
        for _ in range(samples):
            self.crane.parameter_step()
            acted = self.crane.step()
            self.last_force, self.last_disturbance = acted.force, acted.disturbance
            self._publish_sample()

    def _publish_sample(self) -> None:
        sample, (p, v, theta, omega) = self.crane.sample, self.crane.state
        self._publish_state(joint_state(self.clock, sample, (p, theta), (v, omega),
                                        (self.last_force, 0.0)))
        if sample % self.samples_per_clock == 0:
            stamp = self.clock.stamp(sample)
            self.clock_publisher.publish(Clock(clock=stamp))
            for publisher, value in ((self.force_publisher, self.last_force),
                                     (self.disturbance_publisher, self.last_disturbance)):
                wrench = WrenchStamped()
                wrench.header.stamp = stamp
                wrench.wrench.force.x = value
                publisher.publish(wrench)

    def _publish_state(self, message: JointState) -> None:
        """Publish a ground-truth sample to its reliable keep-all readers.

        A write fails when a reader has fallen so far behind that its history is full (after
        Fast DDS's max_blocking_time, 100 ms). In lockstep the plant waits for the reader,
        since every sample must reach the record, until a stop signal comes (the reader may
        never catch up); in realtime it drops and counts the sample.
        """
        while True:
            try:
                self.state_publisher.publish(message)
                return
            except RuntimeError:                    # rclpy's RCLError: cannot publish data
                if self.mode != 'lockstep' or stop_requested():
                    self.health.count('dropped_states')
                    return
                self.get_logger().warn('a state reader is behind: waiting for it',
                                       throttle_duration_sec=5.0)
                self.health.count('state_publish_waits')


def main() -> None:
    main_for(PlantNode)


if __name__ == '__main__':
    main()
