"""MCAP records as a checking reader meets them: the file's layout, and what a scan found.

``integrity`` walks a file with these: each record is parsed on its own, so that a damaged
one is named and skipped instead of ending the read, and a chunk is decoded with its CRC
checked.
"""

from dataclasses import dataclass, field
import io
from pathlib import Path
import struct

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, McapRecord, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream
import zstandard

from crane_bag.metadata import FileSummary, topic_summaries

MAGIC = b'\x89MCAP0\r\n'
RECORD_START = struct.Struct('<BQ')                  # opcode, length of what follows
FOOTER = struct.Struct('<BQQQI')       # ... summary start, summary offset start, summary CRC
FOOTER_LENGTH = 20
KNOWN_OPCODES = frozenset(Opcode)
FIRST_PRIVATE_OPCODE = 0x80            # a writer's own records: skipped, as the format says
LARGEST_CHUNK = 1 << 32                # a larger uncompressed size is a damaged field
# what decoding damaged bytes raises: mcap's own errors, a bad string or CRC (ValueError),
# a short field, lz4 (RuntimeError), zstd, or an absurd size
UNREADABLE = (McapError, ValueError, struct.error, RuntimeError, MemoryError,
              zstandard.ZstdError)
RECORD_READERS = {Opcode.CHUNK: Chunk.read, Opcode.SCHEMA: Schema.read,
                  Opcode.CHANNEL: Channel.read, Opcode.METADATA: Metadata.read,
                  Opcode.MESSAGE_INDEX: MessageIndex.read}


@dataclass
class LostChunk:
    """A chunk the scan could not read: where it starts, why, and how many messages it held."""

    offset: int
    reason: str                       # 'CRC mismatch', 'cut off at byte N', ...
    messages: int | None = None       # from its message index records, where readable


@dataclass
class FileScan:
    """What one MCAP file holds, read chunk by chunk, and what is wrong with it."""

    path: Path
    size: int = 0
    problems: list[str] = field(default_factory=list)   # what is wrong, as found
    closed: bool = False              # a footer and a summary whose CRC holds
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)   # messages read, per channel id
    custom_data: dict[str, str] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0
    chunks: list[int] = field(default_factory=list)         # offsets of the intact chunks
    lost_chunks: list[LostChunk] = field(default_factory=list)
    orphans: int = 0                  # messages whose channel record was in a lost chunk
    summary_count: int | None = None  # the messages a closed file's summary counts
    truncated_at: int | None = None   # the size of a file cut off before its end

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> FileSummary:
        """Return the file's topics, counts and times as read (not as its summary says)."""
        return FileSummary(self.path, self.start_ns, self.end_ns, self.message_count,
                           topic_summaries(self.channels, self.schemas, self.counts),
                           dict(self.custom_data))


def record_name(opcode: int) -> str:
    """Say which record an opcode starts: 'chunk', 'message index', ..."""
    try:
        return Opcode(opcode).name.lower().replace('_', ' ')
    except ValueError:
        return f'opcode {opcode:#04x}'


class DamagedLength(Exception):
    """A record whose length disagrees with its own fields: where the next one starts is lost."""


def read_record(opcode: int, body: bytes) -> McapRecord | None:
    """Parse a chunk, schema, channel, message, metadata or message index record's body.

    None for the records that a scan skips; DamagedLength if the fields do not fill the
    body exactly (a message fills any body).
    """
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    reader = RECORD_READERS.get(opcode)
    record = reader(stream) if reader else None
    if record is not None and stream.count != len(body):
        raise DamagedLength(f'{record_name(opcode)} fields of {stream.count} bytes in a record '
                            f'of {len(body)}')
    return record


def decode_chunk(body: bytes) -> tuple[list[tuple[int, McapRecord]] | None, str]:
    """Decompress a chunk record's body and check its CRC.

    Return its records, each with its offset in the uncompressed records (what a message
    index points at), or None and why they cannot be read. DamagedLength if the chunk's
    fields do not fill the record.
    """
    try:
        chunk = read_record(Opcode.CHUNK, body)
    except UNREADABLE as error:                     # its fields run past the record
        raise DamagedLength(f'chunk fields unreadable ({error})') from None
    try:
        if chunk.uncompressed_size > LARGEST_CHUNK:
            return None, f'impossible uncompressed size {chunk.uncompressed_size}'
        stream, length = get_chunk_data_stream(chunk, validate_crc=True)
        records = []
        while stream.count < length:
            offset = stream.count
            opcode, size = stream.read1(), stream.read8()
            record = read_record(opcode, stream.read(size))
            if record is not None:
                records.append((offset, record))
        if stream.count != length:
            raise McapError(f'its last record runs {stream.count - length} bytes past its end')
        return records, ''
    except DamagedLength as error:                 # within the chunk: its content
        return None, f'cannot be parsed ({error})'
    except CRCValidationError:
        return None, 'CRC mismatch'
    except UNREADABLE as error:
        return None, f'cannot be decompressed or parsed ({error or type(error).__name__})'
