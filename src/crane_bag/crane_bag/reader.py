"""Read a bag written by rosbag2 or by crane_bag: a bag directory, or one closed MCAP file.

Opening a bag reads every file whole first (``crane_bag.integrity``): a damaged file, or
files that hold other counts than ``metadata.yaml`` says, stop it with a BagError that names
the file, says what is wrong and how to recover, before anything is read or published.
"""

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

from mcap.exceptions import McapError
from mcap.reader import make_reader

from crane_bag.integrity import scan
from crane_bag.mcap_records import FileScan
from crane_bag.metadata import (bag_information, BagError, file_counts, file_index,
                                load_metadata, METADATA_FILE, topic_counts)
from crane_bag.recovery import recovered_directory


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    message_count: int
    qos_profiles: list
    type_hash: str


@dataclass(frozen=True)
class BagMessage:
    topic: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def recovery_hint(directory: Path) -> str:
    """Say how to recover the bag in ``directory`` and where the result goes."""
    return (f'run ./crane bag recover {directory} (it writes what is intact into '
            f'{recovered_directory(directory)})')


def _checked(path: Path) -> FileScan:
    """Scan one file of a bag; BagError with the file, the problem and the remedy if damaged."""
    found = scan(path)
    if not found.problems:
        return found
    more = len(found.problems) - 1
    also = f' (and {more} more problem{"s" * (more > 1)})' if more else ''
    remedy = recovery_hint(path.parent) if file_index(path) is not None else \
        'put it in a directory NAME as NAME_0.mcap and run ./crane bag recover NAME'
    raise BagError(f'{path} is damaged: {found.problems[0]}{also}; {remedy}')


def _check_counts(directory: Path, information: dict, scans: list[FileScan],
                  contents: dict) -> None:
    """Raise a BagError if the files hold other message counts than ``metadata.yaml``."""
    listed = file_counts(information)
    for found in scans:
        if listed.get(found.path.name) != found.message_count:
            raise BagError(f'{found.path}: counts differ from metadata.yaml: the file holds '
                           f'{found.message_count} messages, metadata.yaml counts '
                           f'{listed.get(found.path.name, "none")}; '
                           f'{recovery_hint(directory)}')
    held, said = topic_counts(contents), topic_counts(information)
    for topic in sorted(held.keys() | said.keys(), key=str):
        if held.get(topic) != said.get(topic):
            raise BagError(f'{directory / METADATA_FILE}: counts differ from the files: '
                           f'{topic} has {held.get(topic, 0)} messages in the files, '
                           f'metadata.yaml counts {said.get(topic, "none")}; '
                           f'{recovery_hint(directory)}')


class Bag:
    """A bag opened for reading; ``messages()`` yields them in log-time order.

    ``information`` is what ``metadata.yaml`` says (for one .mcap file, what the file
    holds), ``contents`` the same map computed from what the files hold; opening checks
    that their counts agree.
    """

    def __init__(self, path: Path):
        path = Path(path)
        if path.is_file():                    # one MCAP file, as ros2 bag play allows
            self.files = [path]
            scans = [_checked(path)]
            self.information = bag_information(path.parent, [s.summary() for s in scans], '')
        elif path.is_dir():
            self.information = load_metadata(path)
            names = self.information.get('relative_file_paths')
            if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
                raise BagError(f'{path / METADATA_FILE} lists no files '
                               f'(relative_file_paths); {recovery_hint(path)}')
            self.files = [path / name for name in names]
            missing = [f.name for f in self.files if not f.exists()]
            if missing:
                raise BagError(f'{path}: files named in metadata.yaml are missing: '
                               f'{", ".join(missing)}')
            scans = [_checked(f) for f in self.files]
        else:
            raise BagError(f'{path}: no such bag (a directory with metadata.yaml, or an '
                           '.mcap file)')
        self.path = path
        self.contents = bag_information(
            path if path.is_dir() else path.parent, [s.summary() for s in scans],
            self.information.get('ros_distro') or '')
        if path.is_dir():
            _check_counts(path, self.information, scans, self.contents)

    @property
    def topics(self) -> list[TopicInfo]:
        return [TopicInfo(t['topic_metadata']['name'], t['topic_metadata']['type'],
                          t['message_count'], t['topic_metadata']['offered_qos_profiles'],
                          t['topic_metadata']['type_description_hash'])
                for t in self.contents['topics_with_message_count']]

    @property
    def custom_data(self) -> dict[str, str]:
        """The run's custom data: the files' own, and what ``metadata.yaml`` adds to it."""
        said = self.information.get('custom_data')
        return {**self.contents['custom_data'], **(said if isinstance(said, dict) else {})}

    @property
    def start_ns(self) -> int:
        return self.contents['starting_time']['nanoseconds_since_epoch']

    @property
    def duration_ns(self) -> int:
        return self.contents['duration']['nanoseconds']

    def messages(self, topics: list[str] | None = None) -> Iterator[BagMessage]:
        """Every message (of ``topics``, if given), file after file, in log-time order."""
        for path in self.files:
            try:
                with path.open('rb') as stream:
                    reader = make_reader(stream, validate_crcs=True)
                    messages = reader.iter_messages(topics=topics, log_time_order=True)
                    for _, channel, message in messages:
                        yield BagMessage(channel.topic, message.log_time,
                                         message.publish_time, message.data)
            except (OSError, McapError, ValueError, KeyError) as error:
                # it changed since it was checked
                raise BagError(f'cannot read {path}: {error!r}; '
                               f'{recovery_hint(path.parent)}') from None


def _time(ns: int) -> str:
    moment = datetime.fromtimestamp(ns // 1_000_000_000, timezone.utc)
    return f'{moment:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} ({ns / 1e9:.9f})'


def describe(bag: Bag) -> str:
    """Describe the bag as ``ros2 bag info`` does, from what its files hold.

    Files, size, times, topics, counts: each read from the files themselves, which opening
    the bag checked against ``metadata.yaml``.
    """
    size = sum(f.stat().st_size for f in bag.files)
    contents = bag.contents
    width = max((len(t.name) for t in bag.topics), default=0)
    lines = [
        f'Files:             {"  ".join(f.name for f in bag.files)}',
        f'Bag size:          {size / 2**20:.1f} MiB',
        f'Storage id:        {contents["storage_identifier"]}',
        f'ROS Distro:        {contents.get("ros_distro") or "unknown"}',
        f'Duration:          {bag.duration_ns / 1e9:.9f}s',
        f'Start:             {_time(bag.start_ns)}',
        f'End:               {_time(bag.start_ns + bag.duration_ns)}',
        f'Messages:          {contents["message_count"]}',
    ]
    for number, topic in enumerate(bag.topics):
        label = 'Topic information: ' if number == 0 else ' ' * 19
        lines.append(f'{label}Topic: {topic.name:<{width}} | Type: {topic.type} | '
                     f'Count: {topic.message_count} | Serialization Format: cdr')
    lines.append('Checked:           every record and CRC (chunks, data section, summary)'
                 + ('; counts agree with metadata.yaml' if bag.path.is_dir() else ''))
    return '\n'.join(lines)
