"""What every verb shares: destinations checked first, quiet on a closed pipe, one-line errors."""

import os
from pathlib import Path
import signal
import subprocess
import sys

import pytest

from crane_bringup import cli


def in_tmp(argv: list[str], tmp_path: Path) -> list[str]:
    """Put the placeholders BAG, OUT and FILE (and paths under them) into tmp_path."""
    return [str(tmp_path / word) if word.split('/')[0] in ('BAG', 'OUT', 'FILE') else word
            for word in argv]


OUT_COMMANDS = [['run'], ['demo'], ['simulate'], ['reproduce'], ['bench', '--recording'],
                ['bench', '--realtime'], ['replay', 'BAG', '--rerun'], ['report', 'BAG']]


@pytest.mark.parametrize('command', OUT_COMMANDS, ids=lambda argv: '_'.join(argv))
@pytest.mark.parametrize('out', ['FILE', 'FILE/out'])
def test_an_out_that_cannot_be_written_is_refused_before_anything_starts(
        tmp_path, capsys, small_bag, command, out):
    # root writes through permission bits: a path whose parent is a file is one that no
    # user can create (a read-only mount gives the same message with its own reason)
    small_bag(tmp_path / 'BAG')
    (tmp_path / 'FILE').write_text('kept\n')
    assert cli.main(in_tmp([*command, '--out', out], tmp_path)) == 2
    error = capsys.readouterr().err
    assert f'--out: {tmp_path / out}: ' in error and 'Traceback' not in error
    assert (tmp_path / 'FILE').read_text() == 'kept\n'


@pytest.mark.parametrize('argv, option, place', [
    (['run', '--out', 'OUT', '--bag', 'FILE/bag'], '--bag', 'FILE/bag'),
    (['demo', '--out', 'OUT', '--bag', 'FILE/bag'], '--bag', 'FILE/bag'),
    (['bench', '--json', 'FILE/bench.json'], '--json', 'FILE/bench.json'),
    (['bench', '--json', 'OUT'], '--json', 'OUT'),          # a directory where a file goes
])
def test_every_place_a_command_writes_is_checked_before_it_starts(tmp_path, capsys, argv,
                                                                  option, place):
    (tmp_path / 'FILE').write_text('')
    (tmp_path / 'OUT').mkdir()
    assert cli.main(in_tmp(argv, tmp_path)) == 2
    error = capsys.readouterr().err
    assert f'{option}: {tmp_path / place}: ' in error and 'Traceback' not in error
    assert list((tmp_path / 'OUT').iterdir()) == []           # no node was started


@pytest.mark.parametrize('argv', [['bag', 'info', 'BAG'],
                                  ['simulate', '--controller', 'zv', '--out', 'OUT']])
def test_output_into_a_closed_pipe_ends_quietly(tmp_path, small_bag, argv):
    small_bag(tmp_path / 'BAG')
    reader, writer = os.pipe()
    os.close(reader)        # the reader is gone before the command writes, as after | head -1
    try:
        finished = subprocess.run([sys.executable, '-m', 'crane_bringup.cli',
                                   *in_tmp(argv, tmp_path)],
                                  stdout=writer, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(writer)
    assert finished.stderr == ''
    assert finished.returncode == 128 + signal.SIGPIPE


def test_a_write_that_fails_after_the_checks_is_one_line(tmp_path, capsys):
    (tmp_path / 'metrics.json').mkdir()          # OUT is writable, but not this file in it
    assert cli.main(['simulate', '--controller', 'zv', '--out', str(tmp_path)]) == 1
    error = capsys.readouterr().err
    assert f'crane: {tmp_path / "metrics.json"}: ' in error and 'Traceback' not in error


def test_firewall_prints_the_rule_set_of_the_shells_domain_for_nft(capsys, monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '5')
    assert cli.main(['firewall', '--peer', '10.0.0.2', '--peer', '10.0.0.3']) == 0
    rules = capsys.readouterr().out
    assert 'udp dport 8650-8899 ip saddr @peers accept' in rules           # 7400 + 250 x 5
    assert 'elements = { 10.0.0.2, 10.0.0.3 }' in rules
    assert cli.main(['firewall', '--domain', '0']) == 0
    assert 'udp dport 7400-7649 drop' in capsys.readouterr().out


def test_a_firewall_peer_that_is_no_ipv4_address_is_refused(capsys):
    assert cli.main(['firewall', '--peer', '10.0.0']) == 2
    error = capsys.readouterr().err
    assert "'10.0.0'" in error and 'Traceback' not in error
