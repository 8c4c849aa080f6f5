"""The topics a recorder takes by default, message types by name, QoS profiles in bags.

``RECORDED_BY_DEFAULT``: every crane topic (relative, so a namespace per crane works),
``/clock``, ``/diagnostics`` and ``/parameter_events``; ``RECORDED_IN_HARDWARE_MODE``: those
but the simulator's own, which nothing publishes against a drive.
"""

import importlib

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

# sim time, which rclpy takes from this absolute name; a namespaced crane's nodes are remapped
# to NAMESPACE/clock (crane_bringup.processes), so that cranes in one domain keep their own
CLOCK_TOPIC = '/clock'
RECORDED_BY_DEFAULT = [
    'state', 'actuating_force', 'disturbance', 'measurements', 'estimate', 'cmd/accel',
    'cmd/force', 'cmd/velocity', 'plan', 'goal/status', 'move/metrics', CLOCK_TOPIC,
    '/diagnostics', '/parameter_events']
RECORDED_IN_HARDWARE_MODE = [topic for topic in RECORDED_BY_DEFAULT if topic not in (
    'actuating_force', 'disturbance', 'move/metrics', CLOCK_TOPIC)]
RECORDER_DEPTH = 1000      # history of a best-effort recording subscription


def message_class(name: str):
    """Import the message class of ``pkg/msg/Type`` (ValueError if there is none)."""
    try:
        package, kind, leaf = name.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), leaf)
    except (ValueError, ImportError, AttributeError):
        raise ValueError(f'no message type {name!r} is installed') from None


def _duration(duration: Duration) -> dict:
    nanoseconds = duration.nanoseconds
    return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}


def profile_dict(qos: QoSProfile) -> dict:
    """Return a QoS profile as rosbag2 version 9 metadata writes it."""
    return {'history': qos.history.name.lower(), 'depth': qos.depth,
            'reliability': qos.reliability.name.lower(),
            'durability': qos.durability.name.lower(),
            'deadline': _duration(qos.deadline), 'lifespan': _duration(qos.lifespan),
            'liveliness': qos.liveliness.name.lower(),
            'liveliness_lease_duration': _duration(qos.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': qos.avoid_ros_namespace_conventions}


def profile_from_dict(profile: dict) -> QoSProfile:
    """Return the rclpy profile of a metadata profile (durations left at their defaults)."""
    return QoSProfile(
        history=HistoryPolicy[profile.get('history', 'keep_last').upper()],
        depth=max(1, int(profile.get('depth', 10))),
        reliability=ReliabilityPolicy[profile.get('reliability', 'reliable').upper()],
        durability=DurabilityPolicy[profile.get('durability', 'volatile').upper()],
        liveliness=LivelinessPolicy[profile.get('liveliness', 'automatic').upper()])


def recording_qos(offered: list[QoSProfile]) -> QoSProfile:
    """Choose the subscription that matches every offered profile and loses nothing.

    Reliable with the whole history where every publisher is reliable, else best effort with
    a deep history; transient local (to get what was latched before the recorder joined)
    only where every publisher is, since a transient-local subscription does not match a
    volatile publisher.
    """
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if reliable else HistoryPolicy.KEEP_LAST,
        depth=RECORDER_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
