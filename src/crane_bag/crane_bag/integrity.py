"""Check an MCAP file record by record, and hand on what is intact in a damaged one.

A bag file can be cut off (a killed recorder, a full disk, a copy that stopped) or have
bytes changed in it (a bad disk or copy). ``scan`` walks the file as it lies on disk and
checks what the format lets a reader check: the magic at both ends, that every record fits
in the file, each chunk's CRC of its uncompressed records, the data section CRC of the
DataEnd record, the summary CRC of the footer, and that the summary counts the messages and
indexes the chunks that the walk found. A chunk that fails is skipped and counted (the
message index records after it say how many messages it held). When a damaged length field
hides where the next record starts, the walk looks for the next chunk whose CRC holds, so
the chunks after the damage are still found. The records of the intact chunks go to
``keep`` in file order: that is how the recovery copies them.
"""

import mmap
import os
from pathlib import Path
import struct
from typing import Callable
import zlib

from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, McapRecord, Message, MessageIndex, Metadata, Schema
from mcap.summary import Summary

from crane_bag.mcap_records import (DamagedLength, decode_chunk, FileScan, FIRST_PRIVATE_OPCODE,
                                    FOOTER, FOOTER_LENGTH, KNOWN_OPCODES,
                                    LostChunk, MAGIC, read_record, record_name, RECORD_START,
                                    UNREADABLE)
from crane_bag.metadata import CUSTOM_DATA_RECORD


class _Walk:
    """One pass over a mapped file, filling a FileScan."""

    def __init__(self, stream, data: mmap.mmap, scan: FileScan,
                 keep: Callable[[McapRecord], None] | None):
        self.stream, self.data, self.scan = stream, data, scan
        self.keep = keep or (lambda record: None)
        self.summary: Summary | None = None
        self.data_end = len(data)          # where the data section ends at the latest
        # the last chunk and, if it is intact, its message index entries per channel
        self.last_chunk: LostChunk | tuple[int, dict[int, list]] | None = None

    def run(self) -> None:
        start = self.data[:len(MAGIC)]
        if start != MAGIC:
            if len(start) < len(MAGIC) and MAGIC.startswith(start):
                self._truncated('inside the MCAP magic')
            else:
                self._problem('not an MCAP file (it does not begin with the MCAP magic)')
            return
        self._read_footer()
        self._walk_data_section()
        if not self.scan.closed and not self.scan.problems:
            self._truncated('after its data section, without a whole summary and footer')
        self._compare_with_summary()

    def _problem(self, text: str) -> None:
        self.scan.problems.append(text)

    def _truncated(self, where: str) -> None:
        self.scan.truncated_at = len(self.data)
        self._problem(f'truncated: it ends at byte {len(self.data)}, {where}')

    def _read_footer(self) -> None:
        """Check the footer and the summary CRC; keep a summary that holds."""
        size = len(self.data)
        footer = size - len(MAGIC) - FOOTER.size
        if footer < len(MAGIC) or self.data[size - len(MAGIC):] != MAGIC:
            return                             # no footer: the walk finds where it stops
        opcode, length, summary_start, _, summary_crc = FOOTER.unpack_from(self.data, footer)
        if opcode != Opcode.FOOTER or length != FOOTER_LENGTH:
            return
        covered_from = summary_start or footer
        if not len(MAGIC) <= covered_from <= footer:
            self._problem(f'the footer is damaged (summary start {summary_start})')
            return
        if summary_crc and zlib.crc32(self.data[covered_from:footer + FOOTER.size - 4]) \
                != summary_crc:
            self._problem(f'summary CRC mismatch (the summary at offset {covered_from} '
                          'is damaged)')
            return
        self.data_end = covered_from
        if summary_start:
            try:
                self.stream.seek(0)
                self.summary = SeekingReader(self.stream).get_summary()
            except UNREADABLE as error:
                self._problem(f'the summary at offset {summary_start} is unreadable ({error})')
                return
            statistics = self.summary.statistics if self.summary else None
            self.scan.summary_count = statistics.message_count if statistics else None
        self.scan.closed = True

    def _walk_data_section(self) -> None:
        position, crc = len(MAGIC), zlib.crc32(MAGIC)
        while position is not None:
            if position + RECORD_START.size > self.data_end:
                self._stopped(position)
                return
            opcode, length = RECORD_START.unpack_from(self.data, position)
            end = position + RECORD_START.size + length
            if (opcode not in KNOWN_OPCODES and opcode < FIRST_PRIVATE_OPCODE) \
                    or end > self.data_end:
                self._unreadable(position, opcode, length)
                position, crc = self._next_chunk(position + 1), None
                continue
            if opcode == Opcode.DATA_END:
                self._check_data_crc(self.data[position + RECORD_START.size:end], crc)
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                return
            try:
                self._take_record(opcode, self.data[position + RECORD_START.size:end],
                                  position)
            except DamagedLength:
                self._unreadable(position, opcode, length)
                position, crc = self._next_chunk(position + 1), None
                continue
            if crc is not None:
                crc = zlib.crc32(self.data[position:end], crc)
            position = end

    def _stopped(self, position: int) -> None:
        """Say why the data section stops at ``position``, before its DataEnd record."""
        size = len(self.data)
        if self.scan.closed:
            self._problem(f'unreadable record at offset {position}: the data section '
                          'ends before its data end record')
        elif position >= size:
            self._truncated('without its data end, summary and footer (it was not closed)')
        else:
            self._truncated(f'inside the record at offset {position}')

    def _unreadable(self, position: int, opcode: int, length: int) -> None:
        """Say why the record at ``position`` cannot be read: cut off, or damaged."""
        size = len(self.data)
        if not self.scan.closed and opcode in KNOWN_OPCODES \
                and position + RECORD_START.size + length > size:
            self._truncated(f'inside the {record_name(opcode)} record at offset {position}')
            reason = f'cut off at byte {size}'
        else:
            self._problem(f'unreadable record at offset {position} ({record_name(opcode)}, length '
                          f'{length}): its bytes are damaged')
            reason = 'its length is damaged'
        if opcode == Opcode.CHUNK:
            self.scan.lost_chunks.append(LostChunk(position, reason))
        self.last_chunk = None

    def _next_chunk(self, start: int) -> int | None:
        """Find the next chunk record from ``start`` whose CRC holds (None if there is none)."""
        position = start
        while True:
            position = self.data.find(bytes([Opcode.CHUNK]), position,
                                      self.data_end - RECORD_START.size)
            if position < 0:
                return None
            _, length = RECORD_START.unpack_from(self.data, position)
            end = position + RECORD_START.size + length
            if end <= self.data_end:
                try:
                    if decode_chunk(self.data[position + RECORD_START.size:end])[0]:
                        return position
                except DamagedLength:
                    pass                           # not a chunk's start
            position += 1

    def _check_data_crc(self, body: bytes, crc: int | None) -> None:
        expected = struct.unpack_from('<I', body)[0] if len(body) >= 4 else 0
        if expected and crc is not None and crc != expected:
            self._problem("data section CRC mismatch (bytes outside the chunks' messages "
                          'are damaged: a chunk header, a message index or a metadata record)')

    def _take_record(self, opcode: int, body: bytes, position: int) -> None:
        if opcode == Opcode.CHUNK:
            self._take_chunk(body, position)
            return
        try:
            record = read_record(opcode, body)
        except UNREADABLE:
            self._problem(f'unreadable {record_name(opcode)} record at offset {position}')
            return
        if isinstance(record, MessageIndex):
            self._check_message_index(record, position)
        elif record is not None:               # not an attachment, index, private record
            self._take(record)

    def _take_chunk(self, body: bytes, position: int) -> None:
        records, reason = decode_chunk(body)
        if records is None:
            self.last_chunk = LostChunk(position, reason)
            self.scan.lost_chunks.append(self.last_chunk)
            self._problem(f'CRC mismatch in the chunk at offset {position}'
                          if reason == 'CRC mismatch' else
                          f'the chunk at offset {position} {reason}')
            return
        entries: dict[int, list[tuple[int, int]]] = {}
        for offset, record in records:
            if isinstance(record, Message):
                entries.setdefault(record.channel_id, []).append((record.log_time, offset))
            self._take(record)
        self.scan.chunks.append(position)
        self.last_chunk = (position, entries)

    def _check_message_index(self, index: MessageIndex, position: int) -> None:
        """Count a lost chunk's messages; check that an intact chunk's index matches it."""
        if isinstance(self.last_chunk, LostChunk):
            self.last_chunk.messages = (self.last_chunk.messages or 0) + len(index.records)
        elif self.last_chunk is not None:
            chunk, entries = self.last_chunk
            if sorted(index.records) != sorted(entries.get(index.channel_id, [])):
                self._problem(f'the message index at offset {position} does not match the '
                              f'chunk at offset {chunk}')

    def _known_channel(self, channel_id: int) -> Channel | None:
        """Return the channel of a message: read before it, or in a summary that holds."""
        if channel_id not in self.scan.channels and self.summary is not None \
                and channel_id in self.summary.channels:
            self._take(self.summary.channels[channel_id])
        return self.scan.channels.get(channel_id)

    def _take(self, record: McapRecord) -> None:
        """Count one record of an intact part of the file and hand it to ``keep``."""
        scan = self.scan
        if isinstance(record, Schema):
            if record.id in scan.schemas:
                return
            scan.schemas[record.id] = record
        elif isinstance(record, Channel):
            if record.id in scan.channels:
                return
            if record.schema_id and record.schema_id not in scan.schemas and \
                    self.summary is not None and record.schema_id in self.summary.schemas:
                self._take(self.summary.schemas[record.schema_id])
            scan.channels[record.id] = record
        elif isinstance(record, Message):
            if self._known_channel(record.channel_id) is None:
                scan.orphans += 1
                return
            if not scan.counts:
                scan.start_ns = scan.end_ns = record.log_time
            scan.start_ns = min(scan.start_ns, record.log_time)
            scan.end_ns = max(scan.end_ns, record.log_time)
            scan.counts[record.channel_id] = scan.counts.get(record.channel_id, 0) + 1
        elif isinstance(record, Metadata) and record.name == CUSTOM_DATA_RECORD:
            scan.custom_data.update(record.metadata)
        self.keep(record)

    def _compare_with_summary(self) -> None:
        """Check that a sound file's summary counts and indexes what the walk found."""
        if self.summary is None or self.scan.problems:
            return
        statistics = self.summary.statistics
        if statistics is not None and (statistics.message_count != self.scan.message_count
                                       or dict(statistics.channel_message_counts)
                                       != self.scan.counts):
            self._problem(f'the summary counts {statistics.message_count} messages, the '
                          f'chunks hold {self.scan.message_count}')
        indexed = sorted(index.chunk_start_offset for index in self.summary.chunk_indexes)
        if indexed != sorted(self.scan.chunks):
            self._problem(f'the summary indexes {len(indexed)} chunks, the file holds '
                          f'{len(self.scan.chunks)} at other offsets')


def scan(path: Path, keep: Callable[[McapRecord], None] | None = None) -> FileScan:
    """Read one MCAP file whole and say what it holds and what is wrong with it.

    ``keep`` gets the schema, channel, message and metadata records of its intact parts,
    in file order, each schema and channel before the first record that needs it. A file
    that cannot be opened is a problem of the scan, as a damaged one is; what ``keep``
    raises is not caught.
    """
    path = Path(path)
    result = FileScan(path)
    try:
        stream = path.open('rb')
    except OSError as error:
        result.problems.append(f'cannot be read ({error.strerror or error})')
        return result
    with stream:
        result.size = os.fstat(stream.fileno()).st_size
        if result.size == 0:
            result.problems.append('empty (0 bytes)')
            return result
        try:
            data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as error:
            result.problems.append(f'cannot be read ({error.strerror or error})')
            return result
        with data:
            _Walk(stream, data, result, keep).run()
    return result
