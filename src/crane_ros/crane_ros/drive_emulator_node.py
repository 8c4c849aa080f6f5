"""The drive emulator node: a velocity-mode crane drive and its sensors, on the host clock.

Not the project's plant: its own model and integration (``crane_core.drive_emulator``), the
reference implementation of the driver contract (README, "Connecting a real crane") that
hardware mode is tested against. Every ``tick`` (steady clock) it integrates up to the host
clock's now and sends what is due:

- ``measurements`` (sensor_msgs/JointState: positions [p, theta], no velocities), best effort
  (sensor-data QoS) at 100 Hz, stamped at acquisition on the host clock, with jittered
  acquisition and send instants and dropouts (a measurement not sent);
- ``state`` (JointState: the true p, v, theta, omega; effort the drive's force [N]) at
  ``sensors.state_period``, for tests and bags.

It takes ``cmd/velocity`` (geometry_msgs/TwistStamped, twist.linear.x the speed reference
for the end of the interval from the stamp) or, with ``drive.command_input: acceleration``,
``cmd/accel``. A command that is not finite, beyond the limits or stamped further than
``command_window`` from the host clock is dropped and counted (``dropped_inputs`` on
/diagnostics), as is one that came more than ``command_timeout`` after its instant
(``stale_commands`` too; ``latest_applied_late_ms``: the most an applied one came late);
none for ``command_timeout`` and the drive stops the crane at a_max (``command_timeouts``).
Its configuration is ``drive_file`` (config/drive_emulator.yaml).
"""

from geometry_msgs.msg import AccelStamped, TwistStamped
from sensor_msgs.msg import JointState

from crane_core.config import ConfigError
from crane_core.drive_emulator import DriveEmulator, load_drive_config
from crane_ros.messages import JOINTS, MEASUREMENT_QOS, RELIABLE_QOS, STATE_QOS
from crane_ros.runtime import CraneNode, declare, Health, main_for, steady_clock


def _stamped(stamp_ns: int, positions, velocities=(), efforts=()) -> JointState:
    message = JointState(name=JOINTS, position=[float(x) for x in positions],
                         velocity=[float(x) for x in velocities],
                         effort=[float(x) for x in efforts])
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return message


class DriveEmulatorNode(CraneNode):
    NAME = 'crane_drive'

    def __init__(self):
        super().__init__(self.NAME)
        path = declare(self, 'drive_file', '')
        if not path:
            raise ConfigError('--ros-args', 'drive_file', 'parameter is empty')
        if self.get_parameter('use_sim_time').value:
            raise ConfigError('--ros-args', 'use_sim_time', 'the drive runs on the host clock')
        self.config = load_drive_config(path)
        self.emulator = DriveEmulator(self.config, self._now_ns())
        self.health = Health(self, {'dropped_inputs': 0, 'command_timeouts': 0, 'dropouts': 0,
                                    'stale_commands': 0, 'latest_applied_late_ms': 0.0})
        self.measurements = self.create_publisher(JointState, 'measurements', MEASUREMENT_QOS)
        self.states = self.create_publisher(JointState, 'state', STATE_QOS)
        if self.config.drive.command_input == 'velocity':
            self.create_subscription(TwistStamped, 'cmd/velocity',
                                     lambda m: self._on_command(m, m.twist.linear.x),
                                     RELIABLE_QOS)
        else:
            self.create_subscription(AccelStamped, 'cmd/accel',
                                     lambda m: self._on_command(m, m.accel.linear.x),
                                     RELIABLE_QOS)
        self.create_timer(self.config.drive.tick, self._tick, clock=steady_clock())

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_command(self, message, value: float) -> None:
        stamp = message.header.stamp
        reason = self.emulator.command(stamp.sec * 1_000_000_000 + stamp.nanosec, value,
                                       self._now_ns())
        if reason is not None:
            self.health.count('dropped_inputs')
            self.get_logger().warn(f'dropped a command: {reason}', throttle_duration_sec=5.0)

    def _tick(self) -> None:
        readings, states = self.emulator.advance(self._now_ns())
        for reading in readings:
            self.measurements.publish(_stamped(reading.stamp_ns,
                                               (reading.position, reading.swing)))
        for true in states:
            p, v, theta, omega = true.state
            self.states.publish(_stamped(true.stamp_ns, (p, theta), (v, omega),
                                         (true.force, 0.0)))
        counters, emulator = self.health.counters, self.emulator
        now = {'command_timeouts': emulator.timeouts, 'dropouts': emulator.dropouts,
               'stale_commands': emulator.stale_commands,
               'latest_applied_late_ms': round(emulator.latest_applied_late_ns / 1e6, 1)}
        if any(counters[key] != value for key, value in now.items()):
            if emulator.timeouts != counters['command_timeouts']:
                self.get_logger().error(f'no command for {self.config.drive.command_timeout} s:'
                                        ' the drive brakes to rest within a_max')
            counters.update(now)
            self.health.publish()


def main() -> None:
    main_for(DriveEmulatorNode)


if __name__ == '__main__':
    main()
