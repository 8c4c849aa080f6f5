import csv
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys

from geometry_msgs.msg import AccelStamped
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from crane_bag.damage import flip_bytes_in_chunk
from crane_bag.metadata import load_metadata
from crane_bag.qos import profile
from crane_bag.writer import BagWriter
from crane_bringup import cli, orchestrate
from crane_core.metrics import METRIC_KEYS

CONFIG_DIR = Path(__file__).resolve().parents[3] / 'config'


@pytest.fixture(autouse=True)
def repository_config(monkeypatch):
    monkeypatch.setenv('CRANE_CONFIG_DIR', str(CONFIG_DIR))


def write_small_bag(path: Path) -> Path:
    """Write a bag of one command message; return its path."""
    writer = BagWriter(path)
    writer.add_topic('/cmd/accel', 'geometry_msgs/msg/AccelStamped', [profile()])
    writer.write('/cmd/accel', 1, serialize_message(AccelStamped()))
    writer.close()
    return path


def test_demo_runs_the_graph_and_writes_the_metrics(tmp_path, capsys):
    assert cli.main(['demo', '--out', str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    assert tuple(metrics)[:len(METRIC_KEYS)] == METRIC_KEYS
    assert {'wall_time_s', 'real_time_factor', 'deadline_misses', 'command_latency_p99_ms',
            'dropped_inputs'} <= set(metrics)
    assert metrics['terminal_met'] is True
    assert (tmp_path / 'logs' / 'controller_node.log').exists()
    printed = capsys.readouterr().out
    assert f'energy_J                  {metrics["energy_J"]:.6g}' in printed
    with (tmp_path / 'trajectory.csv').open() as stream:
        rows = list(csv.reader(stream))
    assert rows[0][:2] == ['time_s', 'position_m'] and len(rows) == 1 + 2001    # 200 Hz
    assert float(rows[-1][1]) == pytest.approx(metrics['final_position_m'], abs=2e-3)
    # it recorded the run: the bag tools read it back
    bag = tmp_path / 'bag'
    assert f'recorded {bag}: ' in printed
    assert cli.main(['bag', 'info', str(bag)]) == 0
    info = capsys.readouterr().out
    assert 'Storage id:        mcap' in info and '| Type: sensor_msgs/msg/JointState |' in info
    assert cli.main(['report', str(bag), '--out', str(tmp_path / 'report')]) == 0
    assert f'| {tmp_path.name} | mpc | lockstep | {metrics["final_position_m"]:.4g} |' \
        in capsys.readouterr().out
    assert (tmp_path / 'report' / 'swing.png').stat().st_size > 1000
    assert cli.main(['replay', str(bag), '--rerun', '--out', str(tmp_path / 'rerun')]) == 0
    assert 'within 1e-09: yes' in capsys.readouterr().out
    assert cli.main(['replay', str(bag), '--rerun', '--set', 'mpc.alpha=1',
                     '--out', str(tmp_path / 'rerun_alpha')]) == 1
    assert cli.main(['demo', '--bag', str(bag), '--out', str(tmp_path)]) == 2
    assert 'never written over' in capsys.readouterr().err


def test_a_namespace_ros_would_refuse_is_refused_before_anything_is_touched(tmp_path,
                                                                            capsys):
    (tmp_path / 'bag').mkdir()                     # the last run's bag: must stay
    assert cli.main(['run', '--namespace', 'crane1', '--out', str(tmp_path)]) == 2
    assert "--namespace: crane1: namespace must be absolute, it must lead with a '/'" \
        in capsys.readouterr().err
    assert (tmp_path / 'bag').is_dir()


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


def test_set_overrides_reach_the_run(tmp_path):
    assert cli.main(['simulate', '--set', 'task.p_d=0.3', '--out', str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    assert metrics['final_position_m'] == pytest.approx(0.3, abs=2e-3)


@pytest.mark.parametrize('argv, message', [
    (['demo', '--set', 'plant.M=-1'], '--set: plant.M: must be > 0'),
    (['demo', '--set', 'task.T=1', '--set', 'metrics.residual_window=1'], 'limits.a_max'),
    (['simulate', '--scenario', 'no_such_scenario'], 'unknown scenario (known: impulse,'),
    (['simulate', '--scenario', 'missing.yaml'], 'missing.yaml: <file>: cannot be read'),
    (['simulate', '--set', 'task.p_d=5'], 'limits.v_max'),
    # the force laws and the LQR used to take any goal: eem reached 31 m/s and 2.89 rad
    (['simulate', '--controller', 'eem', '--set', 'task.p_d=100'], 'limits.v_max'),
    (['simulate', '--controller', 'lqr', '--set', 'task.p_d=100'], 'limits.v_max'),
    (['run', '--controller', 'eem', '--set', 'task.p_d=100'], 'limits.v_max'),
    (['simulate', '--controller', 'e2', '--set', 'limits.theta_max=0.002'],
     'limits.theta_max'),
    (['simulate', '--set', 'task.T=0.5'], '--set: task.T: '),
    (['simulate', '--set', 'plant.l=1e300'], '--set: plant.l: '),
])
def test_bad_input_is_a_clear_error(tmp_path, capsys, argv, message):
    assert cli.main([*argv, '--out', str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert message in error and 'Traceback' not in error and 'Warning' not in error
    assert not (tmp_path / 'metrics.json').exists()


def test_alpha_outside_its_range_is_rejected(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(['demo', '--alpha', '1.5', '--out', str(tmp_path)])
    assert '--alpha must be in [0, 1]' in capsys.readouterr().err


@pytest.mark.parametrize('moves', ['10', '-5', 'many'])
def test_a_soak_too_short_to_measure_growth_is_refused(tmp_path, capsys, moves):
    with pytest.raises(SystemExit):               # before any graph starts
        cli.main(['soak', '--moves', moves, '--out', str(tmp_path)])
    assert 'must be a whole number above 10' in capsys.readouterr().err


@pytest.mark.parametrize('controller', ['mpc', 'open_loop', 'profile'])
def test_simulate_each_controller(tmp_path, controller):
    out = tmp_path / controller
    assert cli.main(['simulate', '--controller', controller, '--scenario', 'impulse',
                     '--alpha', '0.5', '--out', str(out)]) == 0
    metrics = json.loads((out / 'metrics.json').read_text())
    assert metrics['objective'] == pytest.approx(
        0.5 * metrics['energy_J'] + 0.5 * metrics['max_swing_rad'])
    assert metrics['terminal_met'] is (controller == 'mpc')
    assert (out / 'solver.json').exists() is (controller == 'mpc')
    if controller == 'mpc':
        solver = json.loads((out / 'solver.json').read_text())
        assert solver['periods'] == 70
        assert set(solver['statuses']) <= {'solved', 'solved inaccurate'}


def test_reproduce_writes_results_tables_and_figures(tmp_path, capsys):
    from crane_bringup import reproduce
    assert cli.main(['reproduce', '--out', str(tmp_path)]) == 0
    records = json.loads((tmp_path / 'results.json').read_text())
    assert len(records) == len(reproduce.cases()) == 28
    assert all(set(METRIC_KEYS) <= set(r) for r in records)
    assert {(r['controller'], r['alpha'], r['scenario']) for r in records} >= set(reproduce.PAPER)
    tables = (tmp_path / 'tables.md').read_text()
    # every number of the paper appears beside ours
    for (controller, alpha, scenario), numbers in reproduce.PAPER.items():
        for quantity, value in numbers.items():
            row = f'| {alpha:g} | {scenario} | {controller} | {quantity} | {value:.4f} |'
            assert row in tables
    assert '- [ ]' not in tables, 'a target of the MPC issue is not met'
    figures = sorted((tmp_path / 'figures').glob('*.png'))
    assert len(figures) == 15
    assert (tmp_path / 'figures' / 'controllers_nominal.png') in figures
    baselines = json.loads((tmp_path / 'baselines.json').read_text())
    assert {(r['controller'], r['scenario']) for r in baselines} == set(
        reproduce.baseline_cases())
    assert '## Table 3: the MPC beside the baselines' in tables
    for controller, row in reproduce.TABLE3.items():     # the paper's rows beside ours
        assert f'| {", ".join(f"{x:g}" for x in row)} |' in tables
        assert f'| {controller} | ' in tables
    assert all(path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' for path in figures)
    assert 'target not met' not in capsys.readouterr().out


@pytest.mark.parametrize('controller', ['e2', 'tke', 'eem', 'lqr', 'zv', 'zvd'])
def test_simulate_each_baseline(tmp_path, controller):
    out = tmp_path / controller
    assert cli.main(['simulate', '--controller', controller, '--set', 'sensing.ideal=true',
                     '--set', 'metrics.hold_window=13', '--out', str(out)]) == 0
    metrics = json.loads((out / 'metrics.json').read_text())
    assert tuple(metrics) == METRIC_KEYS
    with (out / 'trajectory.csv').open() as stream:
        last = list(csv.reader(stream))[-1]
    assert abs(float(last[1]) - 0.6) <= 5e-3
    assert metrics['max_swing_rad'] <= 0.0872664626


def test_tune_prints_gains_for_the_config(capsys, monkeypatch):
    from crane_core import gain_tuning
    monkeypatch.setattr(gain_tuning, 'RUNS', 3)
    assert cli.main(['tune', 'eem']) == 0
    printed = capsys.readouterr().out
    assert '# eem: cost' in printed
    for key in gain_tuning.TUNED_GAINS['eem']:
        assert f'  {key}: ' in printed
    with pytest.raises(SystemExit):
        cli.main(['tune', 'pid'])
    assert "'pid' is not one of e2, tke, eem" in capsys.readouterr().err


def test_bench_compares_osqp_with_daqp_and_the_reference_solver():
    from crane_bringup import bench
    result = bench.run(lambda name: cli.load(name, []), scenarios=('nominal',), alphas=(0.01,))
    assert result['periods'] == 69                       # every period after the start plan
    assert result['qps'] >= 70
    for solver in ('osqp', 'daqp', 'clarabel'):
        numbers = result[solver]
        assert 0 < numbers['median_ms'] <= numbers['p99_ms'] <= numbers['max_ms']
    assert result['solver'] == 'daqp'                   # the default: in the loop, recorded
    assert result['objective_gap']['qps_over_1e-3'] == 0
    case = result['per_case'][0]
    # the nominal move never needs the bound: J with it is J with a generous one
    assert case['bound_reached'] == 0 and case['J'] == case['J_generous']
    report = bench.format_report(result)
    assert 'ratio to OSQP' in report and 'reached the bound' in report


@pytest.mark.parametrize('options, status, message', [
    (['--remap', '/cmd/accel'], 2, 'a remap is FROM:=TO'),              # bad input
    (['--rate', '0'], 2, 'the rate must be a positive number'),
    (['--topics', '/nope'], 2, 'the bag has no topic /nope'),
    (['--rerun'], 1, 'holds no crane configuration'),                  # the re-run failed
])
def test_replay_rejects_bad_options_with_the_reason(tmp_path, capsys, options, status,
                                                    message):
    write_small_bag(tmp_path / 'bag')
    assert cli.main(['replay', str(tmp_path / 'bag'), *options,
                     '--out', str(tmp_path / 'out')]) == status
    assert message in capsys.readouterr().err


def in_tmp(argv: list[str], tmp_path: Path) -> list[str]:
    """Put the placeholders BAG, OUT and FILE (and paths under them) into tmp_path."""
    return [str(tmp_path / word) if word.split('/')[0] in ('BAG', 'OUT', 'FILE') else word
            for word in argv]


OUT_COMMANDS = [['run'], ['demo'], ['simulate'], ['reproduce'], ['bench', '--recording'],
                ['bench', '--realtime'], ['replay', 'BAG', '--rerun'], ['report', 'BAG']]


@pytest.mark.parametrize('command', OUT_COMMANDS, ids=lambda argv: '_'.join(argv))
@pytest.mark.parametrize('out', ['FILE', 'FILE/out'])
def test_an_out_that_cannot_be_written_is_refused_before_anything_starts(
        tmp_path, capsys, command, out):
    # root writes through permission bits: a path whose parent is a file is one that no
    # user can create (a read-only mount gives the same message with its own reason)
    write_small_bag(tmp_path / 'BAG')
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
def test_output_into_a_closed_pipe_ends_quietly(tmp_path, argv):
    write_small_bag(tmp_path / 'BAG')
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


def test_a_bad_node_parameter_stops_the_run_before_any_node_starts(tmp_path, monkeypatch,
                                                                   capsys):
    config = tmp_path / 'config'
    shutil.copytree(CONFIG_DIR, config)
    nodes = config / 'nodes.yaml'
    nodes.write_text(nodes.read_text().replace('estimate_timeout: 0.3 ', 'estimate_timeout: 20.0'))
    monkeypatch.setenv('CRANE_CONFIG_DIR', str(config))
    assert cli.main(['run', '--out', str(tmp_path / 'run')]) == 2
    error = capsys.readouterr().err
    assert f'{nodes}: /**/crane_controller: estimate_timeout: ' in error
    assert 'Traceback' not in error and not (tmp_path / 'run').exists()


def test_the_busy_processes_of_the_realtime_bench_run_during_it_and_are_gone_after():
    from crane_bringup.realtime_bench import busy_cores
    with busy_cores(2) as loops:
        assert len(loops) == 2 and all(loop.poll() is None for loop in loops)
        assert all('while True' in Path(f'/proc/{loop.pid}/cmdline').read_text()
                   for loop in loops)
    assert all(loop.returncode is not None for loop in loops)
    assert not any(Path(f'/proc/{loop.pid}').exists() for loop in loops)


def test_a_negative_load_is_refused(capsys):
    assert cli.main(['bench', '--realtime', '--load', '-1']) == 2
    assert '--load: -1: must be a number of processes' in capsys.readouterr().err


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


def test_discovery_is_this_host_and_the_named_static_peers():
    assert orchestrate.discovery_scope({}) == 'this host only'
    assert orchestrate.discovery_scope({'ROS_STATIC_PEERS': '10.0.0.2;10.0.0.3'}) == \
        'this host and the static peers 10.0.0.2, 10.0.0.3'
