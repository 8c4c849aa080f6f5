"""Recover a damaged bag into a new bag beside it: ``./crane bag recover DIR``.

The original is never changed, so a recovery that goes wrong loses nothing. ``DIR-recovered/``
gets ``DIR-recovered_<N>.mcap`` for each ``DIR/<name>_<N>.mcap`` that still holds messages,
and a ``metadata.yaml`` computed from them, so it is a bag that rosbag2 opens. A whole file
is copied as it is. From a damaged one (cut off by a killed recorder or a full disk, or with
changed bytes) every message of every intact chunk is written into a closed file (summary,
indexes, statistics, CRCs); what was lost and why is reported per file. The run's
configuration (``custom_data``, which ``replay --rerun`` uses) comes along from the files'
metadata records and from ``DIR/metadata.yaml`` where that is readable, and so does
``metrics.json``.
"""

from dataclasses import dataclass, field
import json
from pathlib import Path
import shutil

from mcap.records import Channel, McapRecord, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from crane_bag.integrity import scan
from crane_bag.mcap_records import FileScan, LostChunk
from crane_bag.metadata import (bag_files, bag_information, BagError, file_counts,
                                file_index, load_metadata, summarize, write_metadata)

SUFFIX = '-recovered'
METRICS_FILE = 'metrics.json'
LIBRARY = 'crane_bag recover'


def recovered_directory(directory: Path) -> Path:
    """Where ``recover`` writes the bag recovered from ``directory``: beside it."""
    directory = Path(directory)
    return directory.parent / f'{directory.name}{SUFFIX}'


@dataclass
class FileRecovery:
    """What became of one file of the bag."""

    source: Path
    target: Path | None               # None: nothing in the source could be kept
    kept: int                         # messages in target
    problems: list[str]               # what is wrong with source; none: copied as it was
    lost_chunks: list[LostChunk]
    orphans: int                      # messages kept in no chunk: their channel was lost
    expected: int | None              # messages the source held, where something counts them
    counted_by: str                   # what counts them: 'its summary', 'metadata.yaml'
    truncated_at: int | None          # where a cut-off source ends

    @property
    def lost(self) -> int | None:
        """Messages lost, where that is known."""
        if self.expected is not None:
            return max(self.expected - self.kept, 0)
        if self.truncated_at is not None or any(c.messages is None for c in self.lost_chunks):
            return None                       # nothing counts what was after the cut
        return sum(c.messages for c in self.lost_chunks) + self.orphans

    def describe(self) -> str:
        """Say what was wrong, what was kept where, and what was lost and why."""
        if not self.problems:
            return f'{self.source}: whole, copied to {self.target} ({self.kept} messages)'
        lines = [f'{self.source}: {"; ".join(self.problems)}',
                 f'  kept {self.kept} messages' + (f' in {self.target}' if self.target
                                                   else ': nothing to write')]
        lost = self.lost
        count = f'{lost} messages' if lost is not None else 'an unknown number of messages'
        if self.expected is not None:
            count += f' of the {self.expected} that {self.counted_by} counts'
        chunks = len(self.lost_chunks)
        lines.append(f'  lost {chunks} chunk{"s" * (chunks != 1)} and {count}')
        for chunk in self.lost_chunks:
            held = '' if chunk.messages is None else f', {chunk.messages} messages'
            lines.append(f'    the chunk at offset {chunk.offset}: {chunk.reason}{held}')
        if self.orphans:
            lines.append(f'    {self.orphans} messages whose channel was defined in a lost '
                         'chunk')
        if self.truncated_at is not None:
            lines.append(f'    whatever came after byte {self.truncated_at}, where the file '
                         'is cut off')
        return '\n'.join(lines)


@dataclass
class Recovery:
    source: Path
    directory: Path                   # the recovered bag
    files: list[FileRecovery]
    carried: list[str] = field(default_factory=list)     # files carried over beside them
    not_carried: list[str] = field(default_factory=list)  # what was not, and why


class _Copier:
    """Write the records a scan keeps into a new MCAP file, with that file's own ids."""

    def __init__(self, writer: Writer):
        self.writer = writer
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}

    def __call__(self, record: McapRecord) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = self.writer.register_schema(
                record.name, record.encoding, record.data)
        elif isinstance(record, Channel):
            self.channels[record.id] = self.writer.register_channel(
                record.topic, record.message_encoding, self.schemas.get(record.schema_id, 0),
                record.metadata)
        elif isinstance(record, Message):
            self.writer.add_message(self.channels[record.channel_id], record.log_time,
                                    record.data, record.publish_time, record.sequence)
        elif isinstance(record, Metadata):
            self.writer.add_metadata(record.name, record.metadata)


def _salvage(source: Path, target: Path) -> FileScan:
    """Write every message of the intact chunks of ``source`` into the closed ``target``."""
    with target.open('wb') as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD, enable_data_crcs=True)
        writer.start(profile='ros2', library=LIBRARY)
        found = scan(source, keep=_Copier(writer))
        writer.finish()
    return found


def _old_information(directory: Path) -> dict:
    """Return the original ``metadata.yaml``, or an empty map if it is missing or bad."""
    try:
        return load_metadata(directory)
    except BagError:
        return {}


def _recover_file(source: Path, target: Path, expected: int | None) -> FileRecovery:
    found = scan(source)
    if not found.problems:
        shutil.copyfile(source, target)
    else:
        found = _salvage(source, target)
        if not found.message_count:
            target.unlink()
    counted_by = 'its summary' if found.summary_count is not None else 'metadata.yaml'
    if found.summary_count is not None:
        expected = found.summary_count
    return FileRecovery(source, target if found.message_count else None, found.message_count,
                        found.problems, found.lost_chunks, found.orphans,
                        expected, counted_by, found.truncated_at)


def _carry_metrics(directory: Path, recovery: Recovery) -> None:
    """Copy ``metrics.json`` into the recovered bag if it is there and readable."""
    source = directory / METRICS_FILE
    if not source.exists():
        return
    try:
        text = source.read_text()
        json.loads(text)
    except (OSError, ValueError) as error:
        recovery.not_carried.append(f'{source}: unreadable ({error})')
        return
    (recovery.directory / METRICS_FILE).write_text(text)
    recovery.carried.append(METRICS_FILE)


def recover(directory: Path, ros_distro: str = 'jazzy') -> Recovery:
    """Write what is intact in the bag ``directory`` into a new bag beside it.

    BagError if the directory holds no bag files, if the new bag's directory exists (a bag
    is never written over), or if nothing in the files can be kept.
    """
    directory = Path(directory)
    files = bag_files(directory)
    if not files:
        raise BagError(f'{directory} holds no bag files (<name>_<N>.mcap)')
    target = recovered_directory(directory)
    try:
        target.mkdir()
    except FileExistsError:
        raise BagError(f'{target} already exists: a recovery never writes over a bag '
                       '(move it away first)') from None
    except OSError as error:
        raise BagError(f'cannot create {target}: {error.strerror}') from None
    try:
        return _recover_into(directory, files, target, ros_distro)
    except BaseException:
        shutil.rmtree(target, ignore_errors=True)     # nothing half-written is left behind
        raise


def _recover_into(directory: Path, files: list[Path], target: Path,
                  ros_distro: str) -> Recovery:
    old = _old_information(directory)
    expected = file_counts(old)
    recovery = Recovery(directory, target, [])
    for source in files:
        written = target / f'{target.name}_{file_index(source)}.mcap'
        try:
            recovery.files.append(_recover_file(source, written, expected.get(source.name)))
        except OSError as error:
            raise BagError(f'cannot write {written}: {error.strerror or error}') from None
    kept = [entry.target for entry in recovery.files if entry.target is not None]
    if not kept:
        reasons = '; '.join(f'{entry.source.name}: {entry.problems[0]}'
                            for entry in recovery.files if entry.problems)
        raise BagError(f'nothing in {directory} can be recovered ({reasons}): no bag written')
    information = bag_information(target, [summarize(path) for path in kept],
                                  old.get('ros_distro') or ros_distro)
    old_custom = old.get('custom_data')
    if isinstance(old_custom, dict):
        information['custom_data'] = {**old_custom, **information['custom_data']}
    write_metadata(target, information)
    _carry_metrics(directory, recovery)
    return recovery
