"""./crane bag info and recover, and what a damaged bag does to every command that reads one."""

import os
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from crane_bag.damage import flip_bytes_in_chunk
from crane_bag.metadata import load_metadata
from crane_bag.qos import profile
from crane_bag.writer import BagWriter
from crane_bringup import cli


@pytest.mark.parametrize('argv, message', [
    (['bag', 'info', 'no/such/bag'], 'no/such/bag: no such bag'),
    (['bag', 'recover', '.'], 'holds no bag files'),
    (['replay', 'no/such/bag'], 'no such bag'),
    (['report', 'no/such/bag'], 'no such bag'),
])
def test_bag_commands_name_what_is_wrong(capsys, argv, message):
    assert cli.main(argv) == 2
    assert message in capsys.readouterr().err


def flushed_bag(directory: Path) -> Path:
    """Write a bag of 300 states (1 ms apart) in three chunks, with custom data and metrics."""
    writer = BagWriter(directory, custom_data={'crane.controller_type': 'mpc'})
    writer.add_topic('/state', 'sensor_msgs/msg/JointState', [profile()])
    for index in range(300):
        state = JointState(name=['trolley', 'swing'], position=[0.001 * index, 0.0],
                           velocity=[0.1, 0.0], effort=[1.0])
        state.header.stamp.nanosec = 1_000_000 * index
        writer.write('/state', 1_000_000 * index + 1, serialize_message(state))
        if index % 100 == 99:
            writer.flush()
    writer.close()
    (directory / 'metrics.json').write_text('{"energy_J": 2.64}')
    return directory


DAMAGES = {
    'bytes flipped in a chunk': lambda path: flip_bytes_in_chunk(path, 1),
    'cut in half': lambda path: os.truncate(path, path.stat().st_size // 2),
    'emptied': lambda path: path.write_bytes(b''),
}


@pytest.mark.parametrize('damage', DAMAGES)
@pytest.mark.parametrize('command', [
    ['bag', 'info', 'BAG'], ['report', 'BAG', '--out', 'OUT'], ['replay', 'BAG'],
    ['replay', 'BAG', '--rerun', '--out', 'OUT']])
def test_a_damaged_bag_stops_each_command_naming_the_file_and_the_recovery(
        tmp_path, capsys, damage, command):
    bag = flushed_bag(tmp_path / 'bag')
    assert cli.main(['report', str(bag), '--out', str(tmp_path / 'whole')]) == 0
    DAMAGES[damage](bag / 'bag_0.mcap')
    capsys.readouterr()
    paths = {'BAG': str(bag), 'OUT': str(tmp_path / 'out')}
    assert cli.main([paths.get(word, word) for word in command]) == 2
    error = capsys.readouterr().err
    assert f'{bag / "bag_0.mcap"} is damaged' in error
    assert f'./crane bag recover {bag}' in error and len(error.splitlines()) == 1
    assert not (tmp_path / 'out').exists()


def test_recover_writes_a_new_bag_beside_and_says_what_it_kept_and_lost(tmp_path, capsys):
    bag = flushed_bag(tmp_path / 'bag')
    offset = flip_bytes_in_chunk(bag / 'bag_0.mcap', 1)
    original = {path.name: path.read_bytes() for path in bag.iterdir()}
    assert cli.main(['bag', 'recover', str(bag)]) == 0
    printed = capsys.readouterr().out
    assert f'CRC mismatch in the chunk at offset {offset}' in printed
    assert 'kept 200 messages' in printed and '100 messages' in printed
    assert {path.name: path.read_bytes() for path in bag.iterdir()} == original
    recovered = tmp_path / 'bag-recovered'
    assert sorted(path.name for path in recovered.iterdir()) == [
        'bag-recovered_0.mcap', 'metadata.yaml', 'metrics.json']
    with AnyReader([recovered]) as reader:
        assert sum(1 for _ in reader.messages()) == 200
    assert load_metadata(recovered)['custom_data'] == {'crane.controller_type': 'mpc'}
    assert cli.main(['bag', 'info', str(recovered)]) == 0
    assert 'Count: 200' in capsys.readouterr().out
    assert cli.main(['bag', 'recover', str(bag)]) == 2
    assert f'{recovered} already exists' in capsys.readouterr().err


@pytest.mark.parametrize('options, status, message', [
    (['--remap', '/cmd/accel'], 2, 'a remap is FROM:=TO'),              # bad input
    (['--rate', '0'], 2, 'the rate must be a positive number'),
    (['--topics', '/nope'], 2, 'the bag has no topic /nope'),
    (['--rerun'], 1, 'holds no crane configuration'),                  # the re-run failed
])
def test_replay_rejects_bad_options_with_the_reason(tmp_path, capsys, small_bag, options,
                                                    status, message):
    small_bag(tmp_path / 'bag')
    assert cli.main(['replay', str(tmp_path / 'bag'), *options,
                     '--out', str(tmp_path / 'out')]) == status
    assert message in capsys.readouterr().err
