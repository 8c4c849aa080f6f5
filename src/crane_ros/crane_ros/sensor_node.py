"""The sensor model node: the trolley encoder and the swing sensor, from the ground truth.

Subscribes ``state`` (the simulator's ground truth) and publishes ``measurements``
(sensor_msgs/JointState, reliable as REP 2003 asks of a sensor driver: positions [p, theta],
stamped with the time of acquisition; a lost sample carries NaN) with
crane_core.sensing.SensorModel: quantization, noise, delay and dropout, seeded. With
``sensing.ideal`` it publishes the exact state, velocities included, every sensor period. On
a real crane this node is not run: the encoder and the swing sensor publish ``measurements``
themselves.
"""

from sensor_msgs.msg import JointState

from crane_core.sensing import SensorModel
from crane_ros.cdr import read_joint_state
from crane_ros.messages import (EVERY_MEASUREMENT_QOS, full_state, joint_state, SampleClock,
                                STATE_QOS)
from crane_ros.runtime import CraneNode, Health, load_crane_config, main_for


class SensorNode(CraneNode):
    NAME = 'crane_sensors'

    def __init__(self):
        super().__init__(self.NAME)
        self.config = load_crane_config(self)
        self.clock = SampleClock(self.config.timing.t_0)
        self.model = SensorModel(self.config)
        self.ideal = self.config.sensing.ideal
        self.last_sample = -1
        self.last_published: list[bytes] = []      # serialized JointStates
        self.health = Health(self, {'dropped_inputs': 0})
        self.publisher = self.create_publisher(JointState, 'measurements', EVERY_MEASUREMENT_QOS)
        self.create_subscription(JointState, 'state', self._on_raw_state, STATE_QOS, raw=True)

    def _on_raw_state(self, serialized: bytes) -> None:
        """Take a ground-truth sample, read from its CDR bytes (crane_ros.cdr, less CPU).

        The sensor samples (and, its delay being whole sensor periods, delivers) every
        ``decimation`` plant samples; the ground truth comes at that rate or faster.
        """
        try:
            message = read_joint_state(serialized)
            sample = self.clock.sample_at(message.stamp_ns)
        except ValueError:
            message, sample = None, -1                  # not a JointState
        state = full_state(message) if message is not None else None
        if state is None or self.stamp_impossible(sample, self.clock):
            self.health.count('dropped_inputs')
            self.get_logger().warn('dropped a malformed, non-finite or impossibly stamped '
                                   'state sample', throttle_duration_sec=5.0)
            return
        if sample % self.model.decimation and sample != self.last_sample:
            return                                   # between two of the sensor's samples
        if sample == self.last_sample:               # the simulator waits: say it again
            for measurement in self.last_published:
                self.publisher.publish(measurement)
            return
        if sample < self.last_sample:
            return
        self.last_sample = sample
        if self.ideal:
            p, v, theta, omega = state
            outgoing = [joint_state(self.clock, sample, (p, theta), (v, omega))]
        else:
            outgoing = [joint_state(self.clock, m.sample, (m.position, m.swing))
                        for m in self.model.observe(sample, state)]
        for measurement in outgoing:
            self.publisher.publish(measurement)
        if outgoing:
            self.last_published = outgoing


def main() -> None:
    main_for(SensorNode)


if __name__ == '__main__':
    main()
