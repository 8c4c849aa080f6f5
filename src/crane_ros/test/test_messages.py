"""The JointState reader that the recorder and the run's monitor use for the ground truth."""

import math
import random

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from crane_ros.cdr import (clock_data, joint_state_data, read_joint_state, stamp_ns,
                           wrench_stamped_data)
from crane_ros.messages import (accepted_move, accepted_status, AcceptedMove, answers,
                                ground_truth, joint_state, rejected_status, SampleClock)

STORE = get_typestore(Stores.ROS2_JAZZY)


def random_joint_states(count: int, seed: int = 7):
    """Yield JointStates whose strings and arrays put every field at every alignment."""
    rng = random.Random(seed)
    for _ in range(count):
        message = JointState()
        message.header.stamp.sec = rng.randrange(2**31)
        message.header.stamp.nanosec = rng.randrange(10**9)
        message.header.frame_id = 'f' * rng.randrange(9)
        message.name = ['j' * rng.randrange(9) for _ in range(rng.randrange(4))]
        for field in ('position', 'velocity', 'effort'):
            setattr(message, field, [rng.uniform(-1e3, 1e3) for _ in range(rng.randrange(4))])
        yield message


def test_reads_what_rclpy_serialized():
    for message in random_joint_states(500):
        read = read_joint_state(serialize_message(message))
        stamp = message.header.stamp
        assert read.stamp_ns == stamp.sec * 1_000_000_000 + stamp.nanosec
        assert read.name == list(message.name)
        for field in ('position', 'velocity', 'effort'):
            assert list(getattr(read, field)) == list(getattr(message, field)), field


def test_reads_big_endian_cdr_too():
    # rclpy writes the host's order; another host may write the other one
    for message in random_joint_states(50, seed=8):
        theirs = STORE.types['sensor_msgs/msg/JointState'](
            header=STORE.types['std_msgs/msg/Header'](
                stamp=STORE.types['builtin_interfaces/msg/Time'](
                    sec=message.header.stamp.sec, nanosec=message.header.stamp.nanosec),
                frame_id=message.header.frame_id),
            name=list(message.name), position=np.array(message.position),
            velocity=np.array(message.velocity), effort=np.array(message.effort))
        data = bytes(STORE.serialize_cdr(theirs, 'sensor_msgs/msg/JointState',
                                         little_endian=False))
        assert data[:2] == b'\x00\x00'
        assert read_joint_state(data) == read_joint_state(serialize_message(message))
        assert stamp_ns(data) == read_joint_state(data).stamp_ns


@pytest.mark.parametrize('data', [
    b'', b'\x00\x01\x00\x00', b'\x00\x02\x00\x00' + bytes(40), b'\x00\x01\x00\x00' + bytes(11)])
def test_what_is_not_a_joint_state_is_refused(data):
    with pytest.raises(ValueError):
        read_joint_state(data)
    if len(data) < 12:                      # nor a stamped message
        with pytest.raises(ValueError):
            stamp_ns(data)


def test_every_cut_of_a_message_is_refused_not_misread():
    data = joint_state(SampleClock(0.0005), 3, (0.1, 0.2), (0.3, 0.4), (5.0, 0.0))
    for end in range(len(data)):
        with pytest.raises(ValueError):
            read_joint_state(data[:end])


def test_ground_truth_is_the_sample_the_state_and_the_force():
    clock = SampleClock(0.0005)
    data = joint_state(clock, 1234, (0.5, -0.01), (0.2, 0.03), (4.5, 0.0))
    assert ground_truth(data, clock) == (1234, (0.5, 0.2, -0.01, 0.03), 4.5)
    bad = [joint_state(clock, 1, (math.nan, 0.0), (0.0, 0.0)),          # non-finite
           joint_state(clock, 1, (0.0, 0.0), (0.0, 0.0), (math.inf,)),
           joint_state(clock, 1, (0.0, 0.0), ())]                        # no velocities
    renamed = joint_state_data(clock.t_0_ns, ['swing', 'trolley'], (0.0, 0.0), (0.0, 0.0))
    for data in [*bad, renamed]:
        assert ground_truth(data, clock) is None
    assert ground_truth(b'\x00\x01\x00\x00garbage', clock) is None


def test_a_client_matches_its_own_answer_on_goal_status_only():
    # a refusal before the goal had a UUID is matched by its target and duration
    refused = rejected_status('crane_controller', 'a move is running', 0.1, 3.0)
    assert answers(refused, '', 0.1, 3.0)
    assert not answers(refused, '', 0.1, 4.0) and not answers(refused, '', 0.2, 3.0)
    assert answers(rejected_status('c', 'not finite', math.nan, 3.0), '', math.nan, 3.0)
    accepted = accepted_status('c', 'ok', AcceptedMove(0, 0.1, 3.0, 0.01), 'ab' * 16)
    assert answers(accepted, 'ab' * 16, 0.1, 3.0)
    assert not answers(accepted, 'cd' * 16, 0.1, 3.0) and not answers(accepted, '', 0.1, 3.0)
    assert accepted_move(accepted) == AcceptedMove(0, 0.1, 3.0, 0.01)


def test_what_the_nodes_write_is_what_rclpy_reads():
    # rclpy's own bytes differ only in padding it leaves unset and a tail it rounds up
    for message in random_joint_states(500, seed=9):
        message.header.frame_id = ''                # the only frame_id the nodes write
        stamp = message.header.stamp
        data = joint_state_data(stamp.sec * 1_000_000_000 + stamp.nanosec, message.name,
                                message.position, message.velocity, message.effort)
        assert deserialize_message(data, JointState) == message
        theirs = STORE.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
        assert list(theirs.name) == list(message.name)
        assert list(theirs.effort) == list(message.effort)
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 12, 500_000
    assert deserialize_message(clock_data(12_000_500_000), Clock) == clock
    wrench = WrenchStamped()
    wrench.header.stamp.sec, wrench.header.stamp.nanosec = 3, 9
    wrench.wrench.force.x = -2.5
    assert deserialize_message(wrench_stamped_data(3_000_000_009, -2.5), WrenchStamped) == wrench
