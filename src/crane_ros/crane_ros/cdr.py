"""The graph's busiest messages as CDR bytes, read and written without rclpy's message objects.

rclpy publishes bytes as they are (``Publisher.publish(bytes)``) and hands a ``raw``
subscription the bytes it received: a node that writes and reads them itself skips building
a Python message, converting it to C and (de)serializing it, for each of the thousands of
ground-truth samples, measurements and clock ticks of a move (``./crane bench --profile``
prints what each publish costs). What is written here is the message rclpy serializes
(little-endian CDR, an empty frame_id), but for the bytes rclpy leaves unset: its padding
holds whatever its buffer held, and it rounds the length up. Any CDR reader reads the same
message from either (tested with rclpy and rosbags); the readers here take either byte
order. Fields align to their size, counted from the end of the 4-byte encapsulation header.
"""

from functools import lru_cache
import struct
from typing import NamedTuple, Sequence

NS = 1_000_000_000
_CDR_ENDIAN = {b'\x00\x01': '<', b'\x00\x00': '>'}      # encapsulation: CDR_LE, CDR_BE
_CDR_LE = b'\x00\x01\x00\x00'
_ARRAYS = 3                                             # position, velocity, effort
_CLOCK = struct.Struct('<4siI')                         # rosgraph_msgs/Clock
# geometry_msgs/WrenchStamped: the stamp, frame_id '' (length 1, its NUL, 3 bytes to align
# the doubles), force and torque
_WRENCH_STAMPED = struct.Struct('<4siII4x6d')


class RawJointState(NamedTuple):
    """The fields of a serialized sensor_msgs/JointState, read without building the message."""

    stamp_ns: int
    name: list[str]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def cdr_endian(data: bytes) -> str:
    """Return the struct byte order of a CDR-serialized message; ValueError if not CDR."""
    endian = _CDR_ENDIAN.get(bytes(data[:2]))
    if endian is None:
        raise ValueError('not a CDR-encapsulated message')
    return endian


def stamp_ns(data: bytes) -> int:
    """Return header.stamp [ns] of a CDR-serialized stamped message; ValueError if short."""
    try:
        sec, nanosec = struct.unpack_from(cdr_endian(data) + 'iI', data, 4)
    except struct.error as error:
        raise ValueError(f'not a stamped message: {error}') from None
    return sec * NS + nanosec


def read_joint_state(data: bytes) -> RawJointState:
    """Read a CDR-serialized JointState; ValueError if it is not one."""
    endian = cdr_endian(data)
    try:
        sec, nanosec, length = struct.unpack_from(endian + 'iII', data, 4)
        offset = 16 + length                                  # past header.frame_id
        offset += -offset % 4
        (count,) = struct.unpack_from(endian + 'I', data, offset)
        offset += 4
        names = []
        for _ in range(count):
            offset += -offset % 4
            (length,) = struct.unpack_from(endian + 'I', data, offset)
            if length < 1 or offset + 4 + length > len(data):
                raise ValueError('a joint name runs past the message')
            names.append(bytes(data[offset + 4:offset + 3 + length]).decode())
            offset += 4 + length
        arrays = []
        for _ in range(_ARRAYS):
            offset += -offset % 4
            (count,) = struct.unpack_from(endian + 'I', data, offset)
            offset += 4
            if count:
                offset += -(offset - 4) % 8
            arrays.append(struct.unpack_from(f'{endian}{count}d', data, offset))
            offset += 8 * count
    except (struct.error, UnicodeDecodeError) as error:
        raise ValueError(f'not a serialized JointState: {error}') from None
    return RawJointState(sec * NS + nanosec, names, *arrays)


@lru_cache(maxsize=16)
def _joint_state_layout(names: tuple[str, ...],
                        counts: tuple[int, ...]) -> tuple[struct.Struct, bytes]:
    """Return the Struct of a JointState with these names and array lengths, its fixed bytes.

    The Struct packs the encapsulation, sec, nanosec, the fixed bytes (frame_id '' and the
    names), then each array's length and its doubles.
    """
    fixed = bytearray(struct.pack('<I', 1) + b'\x00')      # frame_id '': length 1, its NUL

    def align(size: int) -> None:
        fixed.extend(bytes(-(8 + len(fixed)) % size))     # 8: after the stamp
    align(4)
    fixed += struct.pack('<I', len(names))
    for name in names:
        align(4)
        encoded = name.encode() + b'\x00'
        fixed += struct.pack('<I', len(encoded)) + encoded
    layout, offset = f'<4siI{len(fixed)}s', 8 + len(fixed)
    for count in counts:
        layout += f'{-offset % 4}xI'
        offset += -offset % 4 + 4
        if count:
            layout += f'{-offset % 8}x{count}d'
            offset += -offset % 8 + 8 * count
    return struct.Struct(layout), bytes(fixed)


def joint_state_data(stamp: int, names: Sequence[str], position: Sequence[float],
                     velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
    """Serialize a sensor_msgs/JointState stamped ``stamp`` [ns] (frame_id '')."""
    layout, names_bytes = _joint_state_layout(tuple(names), (len(position), len(velocity),
                                                             len(effort)))
    sec, nanosec = divmod(stamp, NS)
    return layout.pack(_CDR_LE, sec, nanosec, names_bytes, len(position), *position,
                       len(velocity), *velocity, len(effort), *effort)


def clock_data(stamp: int) -> bytes:
    """Serialize a rosgraph_msgs/Clock at ``stamp`` [ns]."""
    return _CLOCK.pack(_CDR_LE, *divmod(stamp, NS))


def wrench_stamped_data(stamp: int, force_x: float) -> bytes:
    """Serialize a geometry_msgs/WrenchStamped: force.x [N] at ``stamp`` [ns], frame_id ''."""
    sec, nanosec = divmod(stamp, NS)
    return _WRENCH_STAMPED.pack(_CDR_LE, sec, nanosec, 1, force_x, 0.0, 0.0, 0.0, 0.0, 0.0)
