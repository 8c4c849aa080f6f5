"""A damaged or cut-off bag is named, never changed, and what is intact in it is recovered."""

import os
from pathlib import Path
import random
import shutil

import pytest
from rosbags.highlevel import AnyReader

from crane_bag.damage import chunk_offset, flip_bytes_in_chunk
from crane_bag.metadata import BagError, load_metadata
from crane_bag.reader import Bag
from crane_bag.recovery import recover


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
        bag_samples,         tmp_path, damage, chunk, problem):
    bag = tmp_path / 'bag'
    offset = damage(bag_samples.ten_chunks(bag), chunk)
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
    read = bag_samples.read_with_rosbags(tmp_path / 'bag-recovered')
    assert [s.effort[0] for _, s in read['/state']] == \
        [i for i in range(1000) if i // 100 != chunk]     # the chunks after it too
    assert len(read['/diagnostics']) == 9
    assert load_metadata(tmp_path / 'bag-recovered')['custom_data'] == \
        {'crane.controller': 'mpc'}
    assert Bag(tmp_path / 'bag-recovered').information['message_count'] == 909


def test_a_file_cut_in_half_is_named_and_recovered_up_to_the_cut(bag_samples, tmp_path):
    bag = tmp_path / 'bag'
    path = bag_samples.ten_chunks(bag)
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
    states = bag_samples.read_with_rosbags(recovered)['/state']
    whole_chunks = len(states) // 100
    assert 1 <= whole_chunks < 10
    assert [s.effort[0] for _, s in states] == list(range(100 * whole_chunks))
    assert entry.kept == 101 * whole_chunks
    assert entry.lost == 1010 - entry.kept and entry.counted_by == 'metadata.yaml'
    assert (recovered / 'metrics.json').read_text() == '{"energy_J": 2.6}'


def test_a_file_cut_in_its_summary_is_named_and_recovered_whole(bag_samples, tmp_path):
    bag = tmp_path / 'bag'
    path = bag_samples.ten_chunks(bag)
    os.truncate(path, path.stat().st_size - 20)
    with pytest.raises(BagError, match='bag_0.mcap is damaged: truncated'):
        Bag(bag)
    [entry] = recover(bag).files
    assert (entry.kept, entry.lost) == (1010, 0)


def test_an_empty_file_is_named_and_the_other_files_are_recovered(bag_samples, tmp_path):
    bag = tmp_path / 'bag'
    bag_samples.write_bag(bag, 3000, chunk_size=4096, max_file_bytes=20_000).close()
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
    assert sum(len(m) for m in bag_samples.read_with_rosbags(recovered).values()) == kept


def test_a_bag_with_nothing_readable_is_not_recovered(bag_samples, tmp_path):
    bag = tmp_path / 'bag'
    bag_samples.ten_chunks(bag).write_bytes(b'')
    with pytest.raises(BagError, match='nothing in .* can be recovered .*empty'):
        recover(bag)
    assert not (tmp_path / 'bag-recovered').exists()


def test_a_file_that_is_not_mcap_is_named(bag_samples, tmp_path):
    bag = tmp_path / 'bag'
    bag_samples.ten_chunks(bag).write_text('not a bag\n' * 100)
    with pytest.raises(BagError, match='bag_0.mcap is damaged: not an MCAP file'):
        Bag(bag)


def test_a_file_that_disagrees_with_metadata_yaml_is_named(bag_samples, tmp_path):
    bag_samples.write_bag(tmp_path / 'bag', 200).close()
    bag_samples.write_bag(tmp_path / 'other', 100).close()
    shutil.copy(tmp_path / 'other' / 'other_0.mcap', tmp_path / 'bag' / 'bag_0.mcap')
    with pytest.raises(BagError) as opened:
        Bag(tmp_path / 'bag')
    message = str(opened.value)
    assert 'bag_0.mcap: counts differ from metadata.yaml' in message
    assert '101 messages' in message and '202' in message and 'bag recover' in message


def test_changed_bytes_outside_the_chunks_records_are_found_by_the_data_crc(bag_samples, tmp_path):
    path = bag_samples.ten_chunks(tmp_path / 'bag')
    offset = chunk_offset(path, 2)
    data = bytearray(path.read_bytes())
    data[offset + 9] ^= 1                        # the chunk's start time: no chunk CRC on it
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match='bag_0.mcap is damaged: data section CRC mismatch'):
        Bag(tmp_path / 'bag')


def test_a_damaged_summary_is_named_and_every_message_is_recovered(bag_samples, tmp_path):
    bag = tmp_path / 'bag'
    path = bag_samples.ten_chunks(bag)
    data = bytearray(path.read_bytes())
    data[-60] ^= 0xFF                            # in the summary, before the footer
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match='summary CRC mismatch'):
        Bag(bag)
    [entry] = recover(bag).files
    assert (entry.kept, entry.lost) == (1010, 0)
    assert len(bag_samples.read_with_rosbags(tmp_path / 'bag-recovered')['/state']) == 1000


def test_random_damage_anywhere_is_found_and_what_is_intact_recovers(bag_samples, tmp_path):
    whole = bag_samples.ten_chunks(tmp_path / 'whole').read_bytes()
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
