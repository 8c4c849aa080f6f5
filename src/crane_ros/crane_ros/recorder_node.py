"""The recorder node: the graph's topics, as raw CDR, into a rosbag2 bag (storage mcap).

Records ``topics`` (by default every crane topic, ``/clock``, ``/diagnostics`` and
``/parameter_events``) into the bag directory ``bag``: ``NAME/NAME_0.mcap`` (then
``NAME_1.mcap``, ... split by ``max_bag_size`` bytes or ``max_bag_duration`` seconds) and
``metadata.yaml``. A topic is subscribed once a publisher of it is seen, with a QoS that
matches every publisher and loses nothing; the publishers' offered profiles and type hash go
into the bag. Log times are the receive times (system clock, as rosbag2 records by default).

What was received reaches the file every ``flush_period`` (a chunk written and fsynced), so a
crash loses at most that; on SIGINT or SIGTERM the bag is finished (summary, indexes,
metadata.yaml). A write that fails (full disk, unwritable directory) is reported as an ERROR
on ``/diagnostics`` and the recorder carries on counting what it drops: the control loop
never waits for it. Each move's metrics, which the plant publishes on ``move/metrics``, go
into ``metrics.json`` in the bag directory too.
"""

import json
import os
from pathlib import Path
import threading
import time as wall

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.experimental import EventsExecutor
from rclpy.serialization import deserialize_message

from crane_bag.metadata import BagError
from crane_bag.writer import BagWriter
from crane_core.config import ConfigError
from crane_ros.messages import metrics_of, node_status, RELIABLE_QOS
from crane_ros.profiled_node import ProfiledNode
from crane_ros.runtime import (bad_input_exits, declare, spin_a_while, steady_clock,
                               stop_on_signals)
from crane_ros.topics import (message_class, profile_dict, RECORDED_BY_DEFAULT,
                              recording_qos)

DISCOVERY_PERIOD_S = 0.1
# every entity costs each executor wait: no QoS event handlers on the recording subscriptions
NO_EVENT_HANDLERS = SubscriptionEventCallbacks(use_default_callbacks=False)
FLOWING = ('state', 'measurements')
DRAIN_QUIET_S = 0.2        # at a stop: this long without a message, and the queue is empty
DRAIN_MAX_S = 2.0          # ... or this long at most, if the publishers carry on


class RecorderNode(ProfiledNode):
    NAME = 'crane_recorder'

    def __init__(self):
        super().__init__(self.NAME)
        names = declare(self, 'topics', RECORDED_BY_DEFAULT)
        bag = declare(self, 'bag', '')
        compression = declare(self, 'compression', 'zstd')
        max_bytes = declare(self, 'max_bag_size', 0)
        max_duration = declare(self, 'max_bag_duration', 0.0)
        flush_period = declare(self, 'flush_period', 0.5)
        self.niceness = declare(self, 'niceness', 5)
        run_info = {key: declare(self, key, '')
                    for key in ('controller_type', 'mode', 'config_yaml')}
        if not bag:
            raise ConfigError('--ros-args', 'bag', 'parameter is empty')
        self.directory = Path(bag)
        self.topics = {self.resolve_topic_name(name): None for name in names}
        self.received = self.dropped = 0
        self.error = ''
        self.metrics_topic = self.resolve_topic_name('move/metrics')
        # topics that flow before a move starts: a move's bag needs their first samples (a
        # re-run starts from the measurement the goal was decided on, and in realtime from
        # that estimate: lockstep publishes one at command instants only), so they count as
        # unmatched until one has come
        flowing = FLOWING if run_info['mode'] == 'lockstep' else (*FLOWING, 'estimate')
        self.unheard = {self.resolve_topic_name(name) for name in flowing} & set(self.topics)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE_QOS)
        self.writer: BagWriter | None = None
        self.waiting_for: list[str] = list(self.topics)
        try:
            self.writer = BagWriter(
                self.directory, compression=compression, max_file_bytes=max_bytes,
                max_file_duration_ns=round(max_duration * 1e9),
                custom_data={f'crane.{k}': v for k, v in run_info.items() if v})
        except BagError as error:
            self._fail(error)
        self.create_timer(DISCOVERY_PERIOD_S, self._discover, clock=steady_clock())
        self.create_timer(flush_period, self._flush, clock=steady_clock())
        self.create_timer(1.0, self._report, clock=steady_clock())
        self._discover()

    # -- subscriptions ---------------------------------------------------------------------
    def _discover(self) -> None:
        """Subscribe each topic once its publishers are seen; report what is still unmatched."""
        for topic, subscription in self.topics.items():
            if subscription is not None:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            type_name = publishers[0].topic_type
            offered = [p.qos_profile for p in publishers]
            try:
                if self.writer is not None:
                    self.writer.add_topic(topic, type_name, [profile_dict(q) for q in offered])
                self.topics[topic] = self.create_subscription(
                    message_class(type_name), topic,
                    lambda data, topic=topic: self._on_message(topic, data),
                    recording_qos(offered), raw=True, event_callbacks=NO_EVENT_HANDLERS)
            except (BagError, ValueError) as error:
                self.get_logger().error(f'cannot record {topic}: {error}')
                self.topics[topic] = False          # not retried
        waiting = [t for t, s in self.topics.items()
                   if not s or s.get_publisher_count() == 0 or t in self.unheard]
        if waiting != self.waiting_for:
            self.waiting_for = waiting
            self._report()

    # -- messages --------------------------------------------------------------------------
    def _on_message(self, topic: str, data: bytes) -> None:
        received_ns = wall.time_ns()
        self.received += 1
        self.unheard.discard(topic)
        if topic == self.metrics_topic:
            self._write_metrics(data)
        if self.writer is None:
            self.dropped += 1
            return
        try:
            self.writer.write(topic, received_ns, data)
        except BagError as error:
            self._fail(error)

    def _write_metrics(self, data: bytes) -> None:
        move = metrics_of(deserialize_message(data, DiagnosticStatus))
        if move is None or not self.directory.is_dir():
            return                          # malformed, or the bag failed: reported already
        path = self.directory / 'metrics.json'
        try:
            path.write_text(json.dumps(move[1], indent=2) + '\n')
        except OSError as error:
            self._fail(BagError(f'cannot write {path}: {error.strerror}'))

    # -- the file --------------------------------------------------------------------------
    def _flush(self) -> None:
        if self.writer is not None:
            try:
                self.writer.flush()
            except BagError as error:
                self._fail(error)

    def _fail(self, error: BagError) -> None:
        self.error = self.error or str(error)          # the first failure is the cause
        self.writer = None
        self.get_logger().error(f'recording stopped: {error}')
        self._report()

    def _report(self) -> None:
        level = DiagnosticStatus.ERROR if self.error else DiagnosticStatus.OK
        values = {'bag': str(self.directory), 'received': self.received,
                  'dropped': self.dropped, 'waiting_for': ','.join(self.waiting_for)}
        array = DiagnosticArray(status=[node_status(self, level, self.error or 'recording',
                                                    values)])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics.publish(array)

    def drain(self, executor) -> None:
        """Take the messages still queued: spin until DRAIN_QUIET_S pass without one."""
        deadline = wall.monotonic() + DRAIN_MAX_S
        last, quiet_since = self.received, wall.monotonic()
        while wall.monotonic() - quiet_since < DRAIN_QUIET_S and wall.monotonic() < deadline:
            executor.spin_once(timeout_sec=DRAIN_QUIET_S / 4)
            if self.received != last:
                last, quiet_since = self.received, wall.monotonic()

    def finish(self) -> None:
        """Finish the bag: the last chunk, summaries and metadata.yaml (SIGINT, SIGTERM)."""
        if self.writer is not None:
            try:
                information = self.writer.close()
                print(f'crane_recorder: {self.directory}: {information["message_count"]} '
                      'messages', flush=True)
            except BagError as error:
                print(f'crane_recorder: {error}', flush=True)
            self.writer = None


def main() -> None:
    """Record until SIGINT or SIGTERM, take what is still queued, then finish the bag.

    rclpy's own handlers would shut the context down at once and drop the queued messages
    (rosbag2 #1397), so the signals only set a flag here.
    """
    node = executor = None
    with bad_input_exits(RecorderNode.NAME):
        stop = stop_on_signals()
        try:
            node = RecorderNode()
            # Only this thread yields to the control loop: the middleware's receive threads
            # keep their priority and queue what arrives meanwhile, so best-effort data is not
            # dropped.
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), node.niceness)
            # the C++ events executor: less CPU per message than rclpy's Python executors
            executor = EventsExecutor()
            executor.add_node(node)
            while not stop.is_set():
                spin_a_while(executor)
            node.drain(executor)
        finally:
            if node is not None:
                node.finish()
                if executor is not None:
                    executor.shutdown()
                node.destroy_node()
            rclpy.try_shutdown()


if __name__ == '__main__':
    main()
