"""A bag directory's files and its ``metadata.yaml``, as Jazzy's rosbag2 writes them.

A bag is a directory ``NAME/`` holding ``NAME_0.mcap``, ``NAME_1.mcap``, ... and
``metadata.yaml`` (top-level key ``rosbag2_bagfile_information``, version 9). The metadata is
computed from the MCAP files' own summaries, so the writer and the crash recovery say the same.
"""

from dataclasses import dataclass, field
from pathlib import Path
import re

from mcap.exceptions import McapError
from mcap.reader import make_reader
import yaml

from crane_bag.qos import load_profiles

VERSION = 9
METADATA_FILE = 'metadata.yaml'
CUSTOM_DATA_RECORD = 'custom_data'     # an MCAP metadata record: the bag's custom_data map


class BagError(Exception):
    """A bag that cannot be written or read, with the path and the reason."""


@dataclass
class TopicSummary:
    name: str
    type: str
    offered_qos_profiles: str          # YAML, as in the MCAP channel metadata
    type_description_hash: str
    message_count: int = 0


@dataclass
class FileSummary:
    path: Path
    start_ns: int
    end_ns: int
    message_count: int
    topics: dict[str, TopicSummary]
    custom_data: dict[str, str] = field(default_factory=dict)


def file_index(path: Path) -> int | None:
    """N of a file named ``<anything>_<N>.mcap`` (the names ``ros2 bag reindex`` knows)."""
    match = re.fullmatch(r'.+_(\d+)\.mcap', path.name)
    return int(match.group(1)) if match else None


def bag_files(directory: Path) -> list[Path]:
    """List the bag's MCAP files in split order."""
    files = [p for p in directory.glob('*.mcap') if file_index(p) is not None]
    return sorted(files, key=file_index)


def summarize(path: Path) -> FileSummary:
    """Read the topics, counts and time span of one closed MCAP file (BagError if not)."""
    try:
        with path.open('rb') as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise BagError(f'{path} has no summary: it was not closed '
                               '(run ./crane bag recover on its directory)')
            custom = {}
            for record in reader.iter_metadata():
                if record.name == CUSTOM_DATA_RECORD:
                    custom.update(record.metadata)
    except (OSError, McapError, ValueError) as error:
        raise BagError(f'cannot read {path}: {error}') from None
    statistics = summary.statistics
    return FileSummary(path, statistics.message_start_time, statistics.message_end_time,
                       statistics.message_count,
                       topic_summaries(summary.channels, summary.schemas,
                                       statistics.channel_message_counts), custom)


def topic_summaries(channels: dict, schemas: dict, counts: dict[int, int]
                    ) -> dict[str, TopicSummary]:
    """Name, type, QoS, hash and message count of each topic, from MCAP channel records.

    ``channels`` and ``schemas`` map ids to records, ``counts`` channel ids to messages; a
    topic written on several channels counts the messages of all of them.
    """
    topics: dict[str, TopicSummary] = {}
    for channel_id, channel in channels.items():
        schema = schemas.get(channel.schema_id)
        topic = topics.setdefault(channel.topic, TopicSummary(
            channel.topic, schema.name if schema else '',
            channel.metadata.get('offered_qos_profiles', ''),
            channel.metadata.get('topic_type_hash', '')))
        topic.message_count += counts.get(channel_id, 0)
    return topics


def bag_information(directory: Path, files: list[FileSummary], ros_distro: str) -> dict:
    """Build the ``rosbag2_bagfile_information`` map of a bag made of ``files``."""
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    topics: dict[str, TopicSummary] = {}
    custom: dict[str, str] = {}
    for summary in files:
        custom.update(summary.custom_data)
        for topic in summary.topics.values():
            total = topics.setdefault(topic.name, TopicSummary(
                topic.name, topic.type, topic.offered_qos_profiles,
                topic.type_description_hash))
            total.message_count += topic.message_count
    return {
        'version': VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name, 'type': t.type, 'serialization_format': 'cdr',
                'offered_qos_profiles': load_profiles(t.offered_qos_profiles),
                'type_description_hash': t.type_description_hash},
             'message_count': t.message_count}
            for t in topics.values()],
        'compression_format': '',      # MCAP compresses its chunks itself
        'compression_mode': '',
        'relative_file_paths': [f.path.name for f in files],
        'files': [{'path': f.path.name,
                   'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                   'duration': {'nanoseconds': f.end_ns - f.start_ns},
                   'message_count': f.message_count} for f in files],
        'custom_data': custom,
        'ros_distro': ros_distro,
    }


def file_counts(information: dict) -> dict[str, int]:
    """Messages per file name that a ``rosbag2_bagfile_information`` map counts."""
    entries = information.get('files')
    return {entry['path']: entry['message_count'] for entry in
            (entries if isinstance(entries, list) else [])
            if isinstance(entry, dict) and isinstance(entry.get('path'), str)
            and isinstance(entry.get('message_count'), int)}


def topic_counts(information: dict) -> dict[str, int]:
    """Messages per topic name that a ``rosbag2_bagfile_information`` map counts."""
    entries = information.get('topics_with_message_count')
    counts = {}
    for entry in entries if isinstance(entries, list) else []:
        topic = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if isinstance(topic, dict) and isinstance(entry.get('message_count'), int):
            counts[topic.get('name')] = entry['message_count']
    return counts


def dump_information(information: dict) -> str:
    return yaml.safe_dump(information, sort_keys=False, default_flow_style=False)


def write_metadata(directory: Path, information: dict) -> Path:
    """Write ``metadata.yaml`` atomically (a crash leaves the old one or the new one)."""
    path = directory / METADATA_FILE
    partial = path.with_suffix('.yaml.partial')
    try:
        partial.write_text(dump_information({'rosbag2_bagfile_information': information}))
        partial.replace(path)
    except OSError as error:
        raise BagError(f'cannot write {path}: {error.strerror}') from None
    return path


def load_metadata(directory: Path) -> dict:
    """Read the ``rosbag2_bagfile_information`` of a bag directory (BagError if bad)."""
    path = directory / METADATA_FILE
    if not path.exists():
        hint = ' (after a crash: ./crane bag recover)' if bag_files(directory) else ''
        raise BagError(f'{directory} is not a bag: it has no {METADATA_FILE}{hint}')
    try:
        information = yaml.safe_load(path.read_text())['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, TypeError, KeyError) as error:
        raise BagError(f'{path} is not a rosbag2 metadata file: {error}') from None
    if information.get('version') != VERSION or information.get('storage_identifier') != 'mcap':
        raise BagError(f'{path}: need version {VERSION} with storage mcap, got version '
                       f'{information.get("version")} with '
                       f'{information.get("storage_identifier")}')
    return information
