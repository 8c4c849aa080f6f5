"""Bags for the tests: written with our writer, read back with rosbags (a reader we did not write).

The ``bag_samples`` fixture hands this module to the tests of both files (with
``--import-mode=importlib`` a test module cannot import another).
"""

from pathlib import Path
import sys

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from crane_bag.qos import profile
from crane_bag.writer import BagWriter

STORE = get_typestore(Stores.ROS2_JAZZY)
JointState = STORE.types['sensor_msgs/msg/JointState']
Header = STORE.types['std_msgs/msg/Header']
Time = STORE.types['builtin_interfaces/msg/Time']
DiagnosticArray = STORE.types['diagnostic_msgs/msg/DiagnosticArray']
DiagnosticStatus = STORE.types['diagnostic_msgs/msg/DiagnosticStatus']
KeyValue = STORE.types['diagnostic_msgs/msg/KeyValue']
STATE_TYPE = 'sensor_msgs/msg/JointState'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
T0_NS = 1_800_000_000_000_000_000


def joint_state(index: int) -> bytes:
    """Return a JointState of sample ``index``: position, speed and effort tell which one it is."""
    message = JointState(Header(Time(index // 200, index % 200 * 5_000_000), ''),
                         ['trolley', 'swing'], np.array([0.001 * index, -1e-4 * index]),
                         np.array([0.5, 0.0]), np.array([float(index)]))
    return bytes(STORE.serialize_cdr(message, STATE_TYPE))


def diagnostics(index: int) -> bytes:
    """Return a controller's DiagnosticArray of step ``index``."""
    status = DiagnosticStatus(0, 'crane_controller', f'step {index}', '',
                              [KeyValue('solve_time_ms', '0.5')])
    message = DiagnosticArray(Header(Time(index, 0), ''), [status])
    return bytes(STORE.serialize_cdr(message, DIAGNOSTICS_TYPE))


def write_bag(directory, states: int, flush_every: int = 0, **options) -> BagWriter:
    """Write ``states`` states (5 ms apart) and a diagnostics every 100; flush every so many."""
    writer = BagWriter(directory, custom_data={'crane.controller': 'mpc'}, **options)
    writer.add_topic('/state', STATE_TYPE, [profile(history='keep_all', depth=0)])
    writer.add_topic('/diagnostics', DIAGNOSTICS_TYPE, [profile(depth=50)])
    for index in range(states):
        writer.write('/state', T0_NS + index * 5_000_000, joint_state(index))
        if index % 100 == 0:
            writer.write('/diagnostics', T0_NS + index * 5_000_000 + 1, diagnostics(index))
        if flush_every and index % flush_every == flush_every - 1:
            writer.flush()
    return writer


def read_with_rosbags(directory) -> dict[str, list]:
    """Return every message of a bag by topic, (log time, message), as rosbags reads them."""
    read: dict[str, list] = {}
    with AnyReader([directory], default_typestore=STORE) as reader:
        for connection, timestamp, data in reader.messages():
            read.setdefault(connection.topic, []).append(
                (timestamp, reader.deserialize(data, connection.msgtype)))
    return read


def ten_chunks(directory) -> Path:
    """Write a closed bag of ten chunks: states 100k..100k+99 and one diagnostics each."""
    write_bag(directory, 1000, flush_every=100).close()
    return directory / f'{directory.name}_0.mcap'


@pytest.fixture
def bag_samples():
    """Return this module: the sample messages, ``write_bag`` and ``read_with_rosbags``."""
    return sys.modules[__name__]
