"""``./crane replay``: a bag's messages on their topics, as ``ros2 bag play`` plays them.

The recorded messages, raw CDR, with their recorded timing (log times, scaled by ``rate``)
and a QoS chosen from what their publishers offered; optionally ``/clock`` from the bag's
time instead of the recorded one. The re-run of a recorded move is crane_bringup/rerun.py.
"""

from dataclasses import dataclass
import math
import time as wall

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock

from crane_bag.qos import playback_profile
from crane_bag.reader import Bag
from crane_bringup.errors import GraphError
from crane_bringup.orchestrate import GRAPH_TIMEOUT_S
from crane_bringup.progress import bar
from crane_bringup.spun_node import SpunNode
from crane_ros.messages import LATCHED_QOS
from crane_ros.topics import CLOCK_TOPIC, message_class, profile_from_dict


@dataclass
class PlayOptions:
    rate: float = 1.0
    loop: bool = False
    start_offset_s: float = 0.0
    topics: list[str] | None = None            # None: every topic
    remaps: dict[str, str] | None = None       # recorded name -> published name
    clock_hz: float = 0.0                      # > 0: publish the bag's time on /clock
    wait_for: list[str] | None = None          # start once these topics have a subscriber


def parse_remap(text: str) -> tuple[str, str]:
    """Split ``FROM:=TO`` (ValueError if it is not one)."""
    source, separator, target = text.partition(':=')
    if not separator or not source or not target:
        raise ValueError(f'a remap is FROM:=TO, got {text!r}')
    return source, target


class Player(SpunNode):
    """Publishes a bag's messages with their recorded timing and QoS."""

    def __init__(self, bag: Bag, options: PlayOptions):
        if not options.rate > 0.0 or not math.isfinite(options.rate):
            raise ValueError(f'the rate must be a positive number, got {options.rate}')
        known = {topic.name: topic for topic in bag.topics}
        chosen = options.topics if options.topics is not None else list(known)
        unknown = [name for name in chosen if name not in known]
        if unknown:
            raise ValueError(f'the bag has no topic {", ".join(unknown)}; it has '
                             f'{", ".join(known)}')
        super().__init__('crane_player')          # the options are good: join the graph
        self.bag, self.options = bag, options
        remaps = options.remaps or {}
        if options.clock_hz > 0.0:                # the bag's time replaces the recorded clock
            chosen = [name for name in chosen if name != CLOCK_TOPIC]
            self.clock_publisher = self.node.create_publisher(Clock, CLOCK_TOPIC,
                                                              LATCHED_QOS)
        self.publishers = {}
        for name in chosen:
            topic = known[name]
            qos = profile_from_dict(playback_profile(topic.qos_profiles or []))
            self.publishers[name] = self.node.create_publisher(
                message_class(topic.type), remaps.get(name, name), qos)
        self._start()

    def _wait_for_subscribers(self) -> None:
        for name in self.options.wait_for or []:
            publisher = self.publishers.get(name)
            if publisher is None:
                raise ValueError(f'--wait-for {name}: not a topic being played')
            if not self.wait_for(lambda: publisher.get_subscription_count() > 0,
                                 GRAPH_TIMEOUT_S):
                raise GraphError(f'no subscriber of {name} within {GRAPH_TIMEOUT_S:.0f} s')

    def play(self) -> int:
        """Play the bag (again and again with ``loop``); return how many messages went out."""
        self._wait_for_subscribers()
        published = 0
        while True:
            published += self._play_once()
            if not self.options.loop:
                return published

    def _play_once(self) -> int:
        first_ns = self.bag.start_ns + round(self.options.start_offset_s * 1e9)
        started = wall.monotonic()
        next_clock = started
        published = 0

        def due(log_time_ns: int) -> float:
            return started + (log_time_ns - first_ns) / 1e9 / self.options.rate

        chosen = list(self.publishers)
        total = sum(topic.message_count for topic in self.bag.topics if topic.name in chosen)
        for message in bar(self.bag.messages(chosen), 'replay', total, unit='message'):
            if message.log_time_ns < first_ns:
                continue
            target = due(message.log_time_ns)
            while True:                                 # pace, ticking /clock meanwhile
                now = wall.monotonic()
                if self.options.clock_hz > 0.0 and now >= next_clock:   # never past the bag
                    self._publish_clock(min(first_ns + round((now - started)
                                                             * self.options.rate * 1e9),
                                            self.bag.start_ns + self.bag.duration_ns))
                    next_clock += 1.0 / self.options.clock_hz
                    continue
                if now >= target:
                    break
                wall.sleep((min(target, next_clock) if self.options.clock_hz > 0.0
                            else target) - now)
            self.publishers[message.topic].publish(message.data)
            published += 1
        return published

    def _publish_clock(self, nanoseconds: int) -> None:
        self.clock_publisher.publish(Clock(clock=Time(sec=nanoseconds // 1_000_000_000,
                                                      nanosec=nanoseconds % 1_000_000_000)))


def play(bag: Bag, options: PlayOptions) -> int:
    """Play ``bag`` with ``options``; return how many messages went out."""
    player = Player(bag, options)
    try:
        return player.play()
    finally:
        player.close()
