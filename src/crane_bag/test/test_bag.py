"""Bags written by crane_bag, read back by rosbags (a reader we did not write) and by ours."""

from pathlib import Path
import shutil
import subprocess
import sys

import pytest
import yaml

from crane_bag.definitions import DefinitionError, message_type
from crane_bag.metadata import BagError, load_metadata
from crane_bag.qos import playback_profile, profile
from crane_bag.reader import Bag, describe
from crane_bag.recovery import recover
from crane_bag.writer import BagWriter


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_rosbags_reads_every_message_and_the_counts_are_the_metadata(bag_samples, tmp_path,
                                                                     compression):
    bag = tmp_path / 'bag'
    bag_samples.write_bag(bag, 1000, compression=compression).close()
    assert sorted(p.name for p in bag.iterdir()) == ['bag_0.mcap', 'metadata.yaml']
    read = bag_samples.read_with_rosbags(bag)
    states = read['/state']
    assert [s.position[0] for _, s in states] == pytest.approx([0.001 * i for i in range(1000)])
    assert states[999][1].header.stamp.sec == 4 and states[999][1].effort[0] == 999.0
    assert read['/diagnostics'][3][1].status[0].message == 'step 300'
    information = load_metadata(bag)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in information['topics_with_message_count']}
    assert counts == {topic: len(messages) for topic, messages in read.items()}
    assert information['message_count'] == 1010
    assert information['starting_time']['nanoseconds_since_epoch'] == bag_samples.T0_NS
    assert information['duration']['nanoseconds'] == 999 * 5_000_000
    assert information['custom_data'] == {'crane.controller': 'mpc'}


def test_the_metadata_is_rosbag2_version_9(bag_samples, tmp_path):
    bag_samples.write_bag(tmp_path / 'bag', 10).close()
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
    assert state['type_description_hash'] == bag_samples.STORE.hash_rihs01(bag_samples.STATE_TYPE)


def test_schemas_hold_every_dependency_and_hash_as_rosbags_computes(bag_samples, tmp_path):
    for type_name in (bag_samples.STATE_TYPE, bag_samples.DIAGNOSTICS_TYPE,
                      'rcl_interfaces/msg/ParameterEvent'):
        definition = message_type(type_name)
        assert definition.type_hash == bag_samples.STORE.hash_rihs01(type_name)
    text = message_type(bag_samples.DIAGNOSTICS_TYPE).definition
    for dependency in ('diagnostic_msgs/DiagnosticStatus', 'diagnostic_msgs/KeyValue',
                       'std_msgs/Header', 'builtin_interfaces/Time'):
        assert f'{"=" * 80}\nMSG: {dependency}\n' in text


def test_files_split_by_size_and_by_duration(bag_samples, tmp_path):
    by_size = tmp_path / 'by_size'
    bag_samples.write_bag(by_size, 3000, chunk_size=4096, max_file_bytes=20_000).close()
    by_duration = tmp_path / 'by_duration'
    bag_samples.write_bag(by_duration, 3000, max_file_duration_ns=5_000_000_000).close()
    for bag, files in ((by_size, None), (by_duration, 3)):
        information = load_metadata(bag)
        names = information['relative_file_paths']
        assert names[:2] == [f'{bag.name}_0.mcap', f'{bag.name}_1.mcap']
        assert files is None or len(names) == files        # 15 s in 5 s files
        assert sum(f['message_count'] for f in information['files']) == 3030
        states = bag_samples.read_with_rosbags(bag)['/state']
        assert [s.effort[0] for _, s in states] == list(range(3000))   # in order, all there
    assert len(load_metadata(by_size)['relative_file_paths']) > 2
    assert [m.log_time_ns for m in Bag(by_size).messages(['/state'])] == [
        bag_samples.T0_NS + i * 5_000_000 for i in range(3000)]


def test_a_file_cut_after_a_flush_is_recovered_to_that_flush(bag_samples, tmp_path):
    bag = tmp_path / 'bag'
    writer = bag_samples.write_bag(bag, 1000, flush_every=250)   # flushed at 250, 500, 750, 1000
    for index in range(1000, 1100):                      # then 100 more, never flushed
        writer.write('/state', bag_samples.T0_NS + index * 5_000_000,
                     bag_samples.joint_state(index))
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
    states = bag_samples.read_with_rosbags(recovered)['/state']
    assert [s.effort[0] for _, s in states] == list(range(1000))
    assert load_metadata(recovered)['custom_data'] == {'crane.controller': 'mpc'}
    assert sorted(p.name for p in killed.iterdir()) == ['killed_0.mcap']    # as it was
    with pytest.raises(BagError, match='already exists'):
        recover(killed)                                  # never over a recovered bag


def test_a_bag_is_never_written_over_and_an_unwritable_place_is_named(bag_samples, tmp_path):
    bag_samples.write_bag(tmp_path / 'bag', 1).close()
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


def test_a_full_disk_is_a_clear_error_and_the_flushed_part_recovers(bag_samples, tmp_path):
    # the file size limit makes the file system refuse writes as a full disk does
    script = f"""
import resource, signal, sys
sys.path[:0] = {sys.path!r}
from conftest import write_bag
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
    states = bag_samples.read_with_rosbags(tmp_path / 'bag-recovered')['/state']
    assert len(states) >= 100 and len(states) % 100 == 0      # whole flushes, in order
    assert [s.effort[0] for _, s in states] == list(range(len(states)))


def test_info_lists_topics_types_counts_and_duration(bag_samples, tmp_path):
    bag_samples.write_bag(tmp_path / 'bag', 200).close()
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
