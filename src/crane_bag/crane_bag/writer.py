"""Write a rosbag2 bag (storage ``mcap``) from raw CDR messages, without rclpy.

Each file: MCAP profile ``ros2``; one schema per type (encoding ``ros2msg``, dependencies
included); one channel per topic (encoding ``cdr``, metadata ``offered_qos_profiles`` and
``topic_type_hash``); chunked, compressed by chunk (zstd, lz4 or none), with message indexes
and statistics, and CRCs of each chunk, of the whole data section and of the summary, so
that a reader finds any changed byte. A file is split off by size or by duration. ``flush``
ends the chunk being built, writes it and fsyncs the file, so that a crash loses only what
came after; ``close`` finishes every file and writes ``metadata.yaml``.
"""

from contextlib import contextmanager
from dataclasses import dataclass, field
import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from crane_bag.definitions import DefinitionError, message_type
from crane_bag.metadata import (bag_files, bag_information, BagError, CUSTOM_DATA_RECORD,
                                file_index, summarize, write_metadata)
from crane_bag.qos import dump_profiles

COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}
LIBRARY = 'crane_bag'


@dataclass
class _Topic:
    name: str
    type_name: str
    qos_profiles: list[dict]


@dataclass
class _OpenFile:
    path: Path
    stream: object
    mcap: Writer
    first_ns: int | None = None
    channels: dict[str, int] = field(default_factory=dict)
    schemas: dict[str, int] = field(default_factory=dict)


class BagWriter:
    """One bag directory being written; BagError (path and reason) on any failure."""

    def __init__(self, directory: Path, compression: str = 'zstd',
                 chunk_size: int = 1 << 20, max_file_bytes: int = 0,
                 max_file_duration_ns: int = 0, custom_data: dict[str, str] | None = None,
                 ros_distro: str = 'jazzy'):
        if compression not in COMPRESSIONS:
            raise BagError(f'compression must be one of {", ".join(COMPRESSIONS)}, '
                           f'got {compression!r}')
        self.directory = Path(directory)
        self.compression = COMPRESSIONS[compression]
        self.chunk_size = chunk_size
        self.max_file_bytes = max_file_bytes
        self.max_file_duration_ns = max_file_duration_ns
        self.custom_data = dict(custom_data or {})
        self.ros_distro = ros_distro
        self.topics: dict[str, _Topic] = {}
        self.sequence: dict[str, int] = {}
        self.closed = False
        if self.directory.exists() and any(self.directory.iterdir()):
            raise BagError(f'{self.directory} already exists and is not empty: '
                           'a bag is never written over')
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise BagError(f'cannot create the bag directory {self.directory}: '
                           f'{error.strerror}') from None
        self.file = self._open(0)

    @contextmanager
    def _guard(self, action: str, path: Path):
        """Turn an OSError (full disk, lost directory) into a BagError; the bag stays shut."""
        try:
            yield
        except OSError as error:
            self.closed = True
            raise BagError(f'cannot {action} {path}: {error.strerror or error}') from None

    def _open(self, index: int) -> _OpenFile:
        path = self.directory / f'{self.directory.name}_{index}.mcap'
        with self._guard('create', path):
            stream = path.open('wb')
            mcap = Writer(stream, chunk_size=self.chunk_size, compression=self.compression,
                          enable_data_crcs=True)
            mcap.start(profile='ros2', library=LIBRARY)
            if self.custom_data:
                mcap.add_metadata(CUSTOM_DATA_RECORD, self.custom_data)
        return _OpenFile(path, stream, mcap)

    def add_topic(self, name: str, type_name: str, qos_profiles: list[dict]) -> None:
        """Declare a topic; its channel is written with its first message."""
        try:
            message_type(type_name)
        except DefinitionError as error:
            raise BagError(f'topic {name}: {error}') from None
        self.topics[name] = _Topic(name, type_name, list(qos_profiles))
        self.sequence.setdefault(name, 0)

    def _channel(self, name: str) -> int:
        channel = self.file.channels.get(name)
        if channel is None:
            topic = self.topics[name]
            definition = message_type(topic.type_name)
            schema = self.file.schemas.get(topic.type_name)
            if schema is None:
                schema = self.file.mcap.register_schema(
                    topic.type_name, 'ros2msg', definition.definition.encode())
                self.file.schemas[topic.type_name] = schema
            channel = self.file.mcap.register_channel(name, 'cdr', schema, {
                'offered_qos_profiles': dump_profiles(topic.qos_profiles),
                'topic_type_hash': definition.type_hash})
            self.file.channels[name] = channel
        return channel

    def write(self, name: str, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Append one message (raw CDR) of a declared topic."""
        if self.closed:
            raise BagError(f'the bag {self.directory} is closed')
        with self._guard('write', self.file.path):
            if self._file_full(log_time_ns):
                self._finish_file()
                self.file = self._open(file_index(self.file.path) + 1)
            if self.file.first_ns is None:
                self.file.first_ns = log_time_ns
            self.sequence[name] += 1
            self.file.mcap.add_message(self._channel(name), log_time_ns, data,
                                       log_time_ns if publish_time_ns is None
                                       else publish_time_ns, self.sequence[name])

    def _file_full(self, log_time_ns: int) -> bool:
        if self.file.first_ns is None:
            return False
        return (self.max_file_bytes > 0 and self.file.stream.tell() >= self.max_file_bytes) \
            or (self.max_file_duration_ns > 0
                and log_time_ns - self.file.first_ns >= self.max_file_duration_ns)

    def flush(self) -> None:
        """Write the chunk being built and fsync: what was written survives a crash."""
        if self.closed:
            return
        with self._guard('write', self.file.path):
            self.file.mcap.flush()
            os.fsync(self.file.stream.fileno())

    def _finish_file(self) -> None:
        self.file.mcap.finish()
        self.file.stream.flush()
        os.fsync(self.file.stream.fileno())
        self.file.stream.close()

    def close(self) -> dict:
        """Finish the last file and write ``metadata.yaml``; return its information."""
        if not self.closed:
            with self._guard('finish', self.file.path):
                self._finish_file()
            self.closed = True
        information = bag_information(
            self.directory, [summarize(p) for p in bag_files(self.directory)], self.ros_distro)
        write_metadata(self.directory, information)
        return information
