"""Bags written by crane_bag, read back by rosbags (a reader we did not write) and by ours."""

import os
from pathlib import Path
import random
import shutil
import subprocess
import sys

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
import yaml

from crane_bag.damage import chunk_offset, flip_bytes_in_chunk
from crane_bag.definitions import DefinitionError, message_type
from crane_bag.metadata import BagError, load_metadata
from crane_bag.qos import playback_profile, profile
from crane_bag.reader import Bag, describe
from crane_bag.recovery import recover
from crane_bag.writer import BagWriter

STORE = get_typestore(Stores.ROS2_JAZZY)
JointState = STORE.types['sensor_msgs/msg/JointState']
Header = STORE.types['std_msgs/msg/Header']
Time = STORE.types['builtin_interfaces/msg/Time']
DiagnosticArray = STORE.types['diagnostic_msgs/msg/DiagnosticArray']
DiagnosticStatus = STORE.types['diagnostic_msgs/msg/DiagnosticStatus']
KeyValue = STORE.types['diagnostic_msgs/msg/KeyValue']
STATE_TYPE = 'sensor_msgs/msg/JointState'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
T0_NS = 1_800_000_000_000_000_000


def joint_state(index: int) -> bytes:
    message = JointState(Header(Time(index // 200, index % 200 * 5_000_000), ''),
                         ['trolley', 'swing'], np.array([0.001 * index, -1e-4 * index]),
                         np.array([0.5, 0.0]), np.array([float(index)]))
    return bytes(STORE.serialize_cdr(message, STATE_TYPE))


def diagnostics(index: int) -> bytes:
    status = DiagnosticStatus(0, 'crane_controller', f'step {index}', '',
                              [KeyValue('solve_time_ms', '0.5')])
    message = DiagnosticArray(Header(Time(index, 0), ''), [status])
    return bytes(STORE.serialize_cdr(message, DIAGNOSTICS_TYPE))


def write_bag(directory, states: int, flush_every: int = 0, **options) -> BagWriter:
    writer = BagWriter(directory, custom_data={'crane.controller': 'mpc'}, **options)
    writer.add_topic('/state', STATE_TYPE, [profile(history='keep_all', depth=0)])
    writer.add_topic('/diagnostics', DIAGNOSTICS_TYPE, [profile(depth=50)])
    for index in range(states):
        writer.write('/state', T0_NS + index * 5_000_000, joint_state(index))
        if index % 100 == 0:
            writer.write('/diagnostics', T0_NS + index * 5_000_000 + 1, diagnostics(index))
        if flush_every and index % flush_every == flush_every - 1:
            writer.flush()
    return writer


def read_with_rosbags(directory) -> dict[str, list]:
    read: dict[str, list] = {}
    with AnyReader([directory], default_typestore=STORE) as reader:
        for connection, timestamp, data in reader.messages():
            read.setdefault(connection.topic, []).append(
                (timestamp, reader.deserialize(data, connection.msgtype)))
    return read


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_rosbags_reads_every_message_and_the_counts_are_the_metadata(tmp_path, compression):
    bag = tmp_path / 'bag'
    write_bag(bag, 1000, compression=compression).close()
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap', 'metadata.yaml']
    read = read_with_rosbags(bag)
    states = read['/state']
    assert [s.position[0] for _, s in states] == pytest.approx([0.001 * i for i in range(1000)])
    assert states[999][1].header.stamp.sec == 4 and states[999][1].effort[0] == 999.0
    assert read['/diagnostics'][3][1].status[0].message == 'step 300'
    information = load_metadata(bag)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in information['topics_with_message_count']}
    assert counts == {topic: len(messages) for topic, messages in read.items()}
    assert information['message_count'] == 1010
    assert information['starting_time']['nanoseconds_since_epoch'] == T0_NS
    assert information['duration']['nanoseconds'] == 999 * 5_000_000
    assert information['custom_data'] == {'crane.controller': 'mpc'}


def test_the_metadata_is_rosbag2_version_9(tmp_path):
    write_bag(tmp_path / 'bag', 10).close()
    information = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert information['version'] == 9 and information['storage_identifier'] == 'mcap'
    assert information['ros_distro'] == 'jazzy'
    assert information['relative_file_paths'] == ['bag_0.mcap']
    assert information['files'][0]['message_count'] == 11
    state = information['topics_with_message_count'][0]['topic_metadata']
    assert state['offered_qos_profiles'][0]['history'] == 'keep_all'
    assert state['offered_qos_profiles'][0]['deadline'] == {'sec': 9223372036,
                                                            'nsec': 854775807}
    assert state['type_description_hash'] == STORE.hash_rihs01(STATE_TYPE)


def test_schemas_hold_every_dependency_and_hash_as_rosbags_computes(tmp_path):
    for type_name in (STATE_TYPE, DIAGNOSTICS_TYPE, 'rcl_interfaces/msg/ParameterEvent'):
        definition = message_type(type_name)
        assert definition.type_hash == STORE.hash_rihs01(type_name)
    text = message_type(DIAGNOSTICS_TYPE).definition
    for dependency in ('diagnostic_msgs/DiagnosticStatus', 'diagnostic_msgs/KeyValue',
                       'std_msgs/Header', 'builtin_interfaces/Time'):
        assert f'{"=" * 80}\nMSG: {dependency}\n' in text


def test_files_split_by_size_and_by_duration(tmp_path):
    by_size = tmp_path / 'by_size'
    write_bag(by_size, 3000, chunk_size=4096, max_file_bytes=20_000).close()
    by_duration = tmp_path / 'by_duration'
    write_bag(by_duration, 3000, max_file_duration_ns=5_000_000_000).close()
    for bag, files in ((by_size, None), (by_duration, 3)):
        information = load_metadata(bag)
        names = information['relative_file_paths']
        assert names[:2] == [f'{bag.name}_0.mcap', f'{bag.name}_1.mcap']
        assert files is None or len(names) == files        # 15 s in 5 s files
        assert sum(f['message_count'] for f in information['files']) == 3030
        states = read_with_rosbags(bag)['/state']
        assert [s.effort[0] for _, s in states] == list(range(3000))   # in order, all there
    assert len(load_metadata(by_size)['relative_file_paths']) > 2
    assert [m.log_time_ns for m in Bag(by_size).messages(['/state'])] == [
        T0_NS + i * 5_000_000 for i in range(3000)]


def test_a_file_cut_after_a_flush_is_recovered_to_that_flush(tmp_path):
    bag = tmp_path / 'bag'
    writer = write_bag(bag, 1000, flush_every=250)      # flushed after 250, 500, 750, 1000
    for index in range(1000, 1100):                      # then 100 more, never flushed
        writer.write('/state', T0_NS + index * 5_000_000, joint_state(index))
    killed = tmp_path / 'killed'
    killed.mkdir()
    shutil.copy(bag / 'bag_0.mcap', killed / 'killed_0.mcap')     # as SIGKILL leaves it
    with pytest.raises(BagError, match='recover'):
        Bag(killed)
    recovery = recover(killed)
    recovered = tmp_path / 'killed-recovered'
    assert recovery.directory == recovered
    assert [(r.kept, r.target) for r in recovery.files] == [
        (1010, recovered / 'killed-recovered_0.mcap')]
    assert 'not closed' in recovery.files[0].problems[0]
    states = read_with_rosbags(recovered)['/state']
    assert [s.effort[0] for _, s in states] == list(range(1000))
    assert load_metadata(recovered)['custom_data'] == {'crane.controller': 'mpc'}
    assert sorted(p.name for p in killed.iterdir()) == ['killed_0.mcap']    # as it was
    with pytest.raises(BagError, match='already exists'):
        recover(killed)                                  # never over a recovered bag


def test_a_bag_is_never_written_over_and_an_unwritable_place_is_named(tmp_path):
    write_bag(tmp_path / 'bag', 1).close()
    with pytest.raises(BagError, match='not empty'):
        BagWriter(tmp_path / 'bag')
    (tmp_path / 'file').write_text('')
    with pytest.raises(BagError, match=r'cannot create the bag directory .*file/bag'):
        BagWriter(tmp_path / 'file' / 'bag')
    with pytest.raises(BagError, match='compression'):
        BagWriter(tmp_path / 'other', compression='gzip')
    with pytest.raises(BagError, match='no_such_msgs'):
        BagWriter(tmp_path / 'third').add_topic('/x', 'no_such_msgs/msg/X', [])
    with pytest.raises(DefinitionError, match='pkg/msg/Type'):
        message_type('JointState')


def test_a_full_disk_is_a_clear_error_and_the_flushed_part_recovers(tmp_path):
    # the file size limit makes the file system refuse writes as a full disk does
    script = f"""
import resource, signal, sys
sys.path[:0] = {sys.path!r}
from test_bag import write_bag
from crane_bag.metadata import BagError
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))
try:
    write_bag(__import__('pathlib').Path({str(tmp_path / 'bag')!r}), 100_000, flush_every=100)
except BagError as error:
    print(error)
    sys.exit(3)
"""
    done = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          cwd=Path(__file__).parent)
    assert done.returncode == 3, done.stderr
    assert 'cannot write' in done.stdout and 'bag_0.mcap' in done.stdout
    assert 'File too large' in done.stdout
    recover(tmp_path / 'bag')
    states = read_with_rosbags(tmp_path / 'bag-recovered')['/state']
    assert len(states) >= 100 and len(states) % 100 == 0      # whole flushes, in order
    assert [s.effort[0] for _, s in states] == list(range(len(states)))


def ten_chunks(directory) -> Path:
    """Write a closed bag of ten chunks: states 100k..100k+99 and one diagnostics each."""
    write_bag(directory, 1000, flush_every=100).close()
    return directory / f'{directory.name}_0.mcap'


def contents(path: Path) -> tuple[bytes, ...]:
    """Every file of a bag directory, name and bytes, to show it was not changed."""
    return tuple(sorted((p.name, p.read_bytes()) for p in path.iterdir()))


def flip_chunk_length(path: Path, chunk: int) -> int:
    """Change the top byte of a chunk record's length: where the next record starts is lost."""
    offset = chunk_offset(path, chunk)
    data = bytearray(path.read_bytes())
    data[offset + 8] ^= 0x40
    path.write_bytes(bytes(data))
    return offset


@pytest.mark.parametrize('damage, chunk, problem', [
    (flip_bytes_in_chunk, 3, 'CRC mismatch in the chunk at offset'),
    (flip_bytes_in_chunk, 0, 'CRC mismatch in the chunk at offset'),   # with the channels
    (flip_chunk_length, 3, 'unreadable record at offset'),
])
def test_a_damaged_chunk_is_named_and_the_recovery_keeps_every_other_chunk(
        tmp_path, damage, chunk, problem):
    bag = tmp_path / 'bag'
    offset = damage(ten_chunks(bag), chunk)
    before = contents(bag)
    with pytest.raises(BagError) as opened:
        Bag(bag)
    message = str(opened.value)
    assert f'{bag / "bag_0.mcap"} is damaged: {problem} {offset}' in message
    assert f'./crane bag recover {bag}' in message and '\n' not in message
    recovery = recover(bag)
    assert contents(bag) == before                          # the original, byte for byte
    [entry] = recovery.files
    assert (entry.kept, entry.lost) == (909, 101)
    assert [c.offset for c in entry.lost_chunks] == [offset]
    read = read_with_rosbags(tmp_path / 'bag-recovered')
    assert [s.effort[0] for _, s in read['/state']] == \
        [i for i in range(1000) if i // 100 != chunk]     # the chunks after it too
    assert len(read['/diagnostics']) == 9
    assert load_metadata(tmp_path / 'bag-recovered')['custom_data'] == \
        {'crane.controller': 'mpc'}
    assert Bag(tmp_path / 'bag-recovered').information['message_count'] == 909


def test_a_file_cut_in_half_is_named_and_recovered_up_to_the_cut(tmp_path):
    bag = tmp_path / 'bag'
    path = ten_chunks(bag)
    (bag / 'metrics.json').write_text('{"energy_J": 2.6}')
    os.truncate(path, path.stat().st_size // 2)
    before = contents(bag)
    with pytest.raises(BagError) as opened:
        Bag(bag)
    assert f'{path} is damaged: truncated' in str(opened.value)
    assert f'./crane bag recover {bag}' in str(opened.value)
    [entry] = recover(bag).files
    assert contents(bag) == before
    recovered = tmp_path / 'bag-recovered'
    states = read_with_rosbags(recovered)['/state']
    whole_chunks = len(states) // 100
    assert 1 <= whole_chunks < 10
    assert [s.effort[0] for _, s in states] == list(range(100 * whole_chunks))
    assert entry.kept == 101 * whole_chunks
    assert entry.lost == 1010 - entry.kept and entry.counted_by == 'metadata.yaml'
    assert (recovered / 'metrics.json').read_text() == '{"energy_J": 2.6}'


def test_a_file_cut_in_its_summary_is_named_and_recovered_whole(tmp_path):
    bag = tmp_path / 'bag'
    path = ten_chunks(bag)
    os.truncate(path, path.stat().st_size - 20)
    with pytest.raises(BagError, match='bag_0.mcap is damaged: truncated'):
        Bag(bag)
    [entry] = recover(bag).files
    assert (entry.kept, entry.lost) == (1010, 0)


def test_an_empty_file_is_named_and_the_other_files_are_recovered(tmp_path):
    bag = tmp_path / 'bag'
    write_bag(bag, 3000, chunk_size=4096, max_file_bytes=20_000).close()
    files = load_metadata(bag)['files']
    assert len(files) >= 3
    (bag / 'bag_1.mcap').write_bytes(b'')
    with pytest.raises(BagError) as opened:
        Bag(bag)
    assert f'{bag / "bag_1.mcap"} is damaged: empty' in str(opened.value)
    recovery = recover(bag)
    assert [entry.target is None for entry in recovery.files] == \
        [index == 1 for index in range(len(files))]
    assert recovery.files[1].lost == files[1]['message_count']
    recovered = tmp_path / 'bag-recovered'
    assert 'bag-recovered_1.mcap' not in load_metadata(recovered)['relative_file_paths']
    kept = sum(f['message_count'] for f in files) - files[1]['message_count']
    assert sum(len(m) for m in read_with_rosbags(recovered).values()) == kept


def test_a_bag_with_nothing_readable_is_not_recovered(tmp_path):
    bag = tmp_path / 'bag'
    ten_chunks(bag).write_bytes(b'')
    with pytest.raises(BagError, match='nothing in .* can be recovered .*empty'):
        recover(bag)
    assert not (tmp_path / 'bag-recovered').exists()


def test_a_file_that_is_not_mcap_is_named(tmp_path):
    bag = tmp_path / 'bag'
    ten_chunks(bag).write_text('not a bag\n' * 100)
    with pytest.raises(BagError, match='bag_0.mcap is damaged: not an MCAP file'):
        Bag(bag)


def test_a_file_that_disagrees_with_metadata_yaml_is_named(tmp_path):
    write_bag(tmp_path / 'bag', 200).close()
    write_bag(tmp_path / 'other', 100).close()
    shutil.copy(tmp_path / 'other' / 'other_0.mcap', tmp_path / 'bag' / 'bag_0.mcap')
    with pytest.raises(BagError) as opened:
        Bag(tmp_path / 'bag')
    message = str(opened.value)
    assert 'bag_0.mcap: counts differ from metadata.yaml' in message
    assert '101 messages' in message and '202' in message and 'bag recover' in message


def test_changed_bytes_outside_the_chunks_records_are_found_by_the_data_crc(tmp_path):
    path = ten_chunks(tmp_path / 'bag')
    offset = chunk_offset(path, 2)
    data = bytearray(path.read_bytes())
    data[offset + 9] ^= 1                        # the chunk's start time: no chunk CRC on it
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match='bag_0.mcap is damaged: data section CRC mismatch'):
        Bag(tmp_path / 'bag')


def test_a_damaged_summary_is_named_and_every_message_is_recovered(tmp_path):
    bag = tmp_path / 'bag'
    path = ten_chunks(bag)
    data = bytearray(path.read_bytes())
    data[-60] ^= 0xFF                            # in the summary, before the footer
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match='summary CRC mismatch'):
        Bag(bag)
    [entry] = recover(bag).files
    assert (entry.kept, entry.lost) == (1010, 0)
    assert len(read_with_rosbags(tmp_path / 'bag-recovered')['/state']) == 1000


def test_random_damage_anywhere_is_found_and_what_is_intact_recovers(tmp_path):
    whole = ten_chunks(tmp_path / 'whole').read_bytes()
    chosen = random.Random(7)
    for trial in range(24):
        data = bytearray(whole)
        start = chosen.randrange(len(data))
        if trial % 3 == 0:
            del data[start:]                                   # cut off
        else:
            for position in range(start, min(start + chosen.randint(1, 40), len(data))):
                data[position] ^= chosen.randint(1, 255)       # changed
        bag = tmp_path / f'trial{trial}' / 'whole'
        bag.mkdir(parents=True)
        shutil.copy(tmp_path / 'whole' / 'metadata.yaml', bag)
        (bag / 'whole_0.mcap').write_bytes(bytes(data))
        with pytest.raises(BagError, match=f'{bag}/whole_0.mcap is damaged: .*bag recover'):
            Bag(bag)
        try:
            [entry] = recover(bag).files
        except BagError as error:
            assert 'nothing in' in str(error)
            continue
        with AnyReader([bag.parent / 'whole-recovered']) as reader:
            assert sum(1 for _ in reader.messages()) == entry.kept


def test_info_lists_topics_types_counts_and_duration(tmp_path):
    write_bag(tmp_path / 'bag', 200).close()
    text = describe(Bag(tmp_path / 'bag'))
    assert 'Duration:          0.995000000s' in text
    assert 'Messages:          202' in text
    assert 'Topic: /state       | Type: sensor_msgs/msg/JointState | Count: 200' in text
    assert 'Topic: /diagnostics | Type: diagnostic_msgs/msg/DiagnosticArray | Count: 2' in text
    assert 'Checked:           every record and CRC' in text


def test_playback_keeps_latching_when_publishers_disagreed():
    volatile, latched = profile(depth=1), profile(depth=1, durability='transient_local')
    assert playback_profile([volatile, latched])['durability'] == 'transient_local'
    best_effort = profile(reliability='best_effort')
    assert playback_profile([best_effort, volatile])['reliability'] == 'reliable'
    assert playback_profile([best_effort])['reliability'] == 'best_effort'
