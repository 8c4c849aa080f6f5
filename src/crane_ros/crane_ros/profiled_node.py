"""Where a node's CPU time goes, per callback and per topic (``./crane bench --profile``).

A ProfiledNode given a profile directory (or with ``CRANE_PROFILE_DIR`` in its environment)
times every callback registered through it, subscriptions and timers, by the CPU time of
the thread that runs it: rclpy's own ``/clock`` subscription (sim time) among them. It counts
and times each publisher's publish calls too (inside the callbacks that make them). When it
is destroyed it writes ``DIR/<node name>.json``: those figures, and the process's CPU time
when the node was made (the imports and rclpy's start) and at the end. Without a directory
it is a plain rclpy Node, and nothing is wrapped.
"""

import json
import os
from pathlib import Path
import resource
import time

from rclpy.node import Node

PROFILE_ENV = 'CRANE_PROFILE_DIR'


def process_cpu_s() -> float:
    """Return this process's CPU time [s], user and system, of all its threads."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


class CallTimes:
    """Calls and CPU time [ns] per kind of call, timed on the thread that makes them."""

    def __init__(self):
        self.by_kind: dict[str, list[int]] = {}     # kind -> [calls, CPU ns]

    def timed(self, kind: str, function):
        entry = self.by_kind.setdefault(kind, [0, 0])

        def call(*args, **kwargs):
            start = time.thread_time_ns()
            try:
                return function(*args, **kwargs)
            finally:
                entry[0] += 1
                entry[1] += time.thread_time_ns() - start
        return call

    def as_dict(self) -> dict:
        return {kind: {'calls': calls, 'cpu_s': cpu_ns * 1e-9}
                for kind, (calls, cpu_ns) in sorted(self.by_kind.items())}


class ProfiledNode(Node):
    """An rclpy Node that, given a profile directory, times its callbacks and publishes."""

    def __init__(self, node_name: str, *args, profile_dir: Path | None = None, **kwargs):
        directory = profile_dir or os.environ.get(PROFILE_ENV)
        self.profile_dir = Path(directory) if directory else None
        self.callbacks, self.publishes = CallTimes(), CallTimes()
        self.cpu_at_start_s = process_cpu_s()
        super().__init__(node_name, *args, **kwargs)    # rclpy's /clock subscription in it

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        if self.profile_dir is not None:
            callback = self.callbacks.timed(
                f'subscription {self.resolve_topic_name(topic)}', callback)
        return super().create_subscription(msg_type, topic, callback, *args, **kwargs)

    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        if self.profile_dir is not None:
            name = getattr(callback, '__name__', type(callback).__name__)
            callback = self.callbacks.timed(f'timer {name}', callback)
        return super().create_timer(timer_period_sec, callback, *args, **kwargs)

    def create_publisher(self, msg_type, topic, *args, **kwargs):
        publisher = super().create_publisher(msg_type, topic, *args, **kwargs)
        if self.profile_dir is not None:
            publisher.publish = self.publishes.timed(publisher.topic_name, publisher.publish)
        return publisher

    def destroy_node(self) -> None:
        if self.profile_dir is not None:
            self.profile_dir.mkdir(parents=True, exist_ok=True)
            figures = {'node': self.get_fully_qualified_name(), 'pid': os.getpid(),
                       'process_cpu_at_start_s': self.cpu_at_start_s,
                       'process_cpu_s': process_cpu_s(),
                       'callbacks': self.callbacks.as_dict(),
                       'publishes': self.publishes.as_dict()}
            (self.profile_dir / f'{self.get_name()}.json').write_text(
                json.dumps(figures, indent=2) + '\n')
        super().destroy_node()
