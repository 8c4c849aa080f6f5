"""Damage bag files on purpose, as a bad disk or a bad copy does.

For the tests of every package that opens bags: the format's CRCs must find the damage, and
the recovery must work around it.
"""

from pathlib import Path

from mcap.reader import make_reader


def chunk_offset(path: Path, chunk: int) -> int:
    """Where chunk number ``chunk`` of a closed MCAP file starts, from the file's summary.

    Read with mcap's reader, not ours, so a test does not find its damage with the code
    it tests.
    """
    with Path(path).open('rb') as stream:
        return make_reader(stream).get_summary().chunk_indexes[chunk].chunk_start_offset


def flip_bytes_in_chunk(path: Path, chunk: int = 0, count: int = 16) -> int:
    """Invert ``count`` bytes in the middle of chunk number ``chunk``; return its offset."""
    path = Path(path)
    offset = chunk_offset(path, chunk)
    data = bytearray(path.read_bytes())
    length = int.from_bytes(data[offset + 1:offset + 9], 'little')
    middle = offset + length // 2
    data[middle:middle + count] = bytes(byte ^ 0xFF for byte in data[middle:middle + count])
    path.write_bytes(bytes(data))
    return offset
