"""./crane run and demo through the node graph, and their checks before anything starts."""

import csv
import json
from pathlib import Path
import shutil

import pytest

from crane_bag.reader import Bag
from crane_bringup import cli
from crane_bringup.processes import discovery_scope
from crane_core.metrics import METRIC_KEYS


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
    assert Bag(bag).information['message_count'] > 0
    assert cli.main(['bag', 'info', str(bag)]) == 0
    info = capsys.readouterr().out
    assert 'Storage id:        mcap' in info and '| Type: sensor_msgs/msg/JointState |' in info
    assert cli.main(['report', str(bag), '--out', str(tmp_path / 'report')]) == 0
    assert f'| {tmp_path.name} | mpc | lockstep | {metrics["final_position_m"]:.4g} |' \
        in capsys.readouterr().out
    assert (tmp_path / 'report' / 'swing.png').stat().st_size > 1000
    assert cli.main(['replay', str(bag), '--rerun', '--out', str(tmp_path / 'rerun')]) == 0
    assert cli.main(['replay', str(bag), '--rerun', '--set', 'mpc.alpha=1',
                     '--out', str(tmp_path / 'rerun_alpha')]) == 1
    assert cli.main(['demo', '--bag', str(bag), '--out', str(tmp_path)]) == 2
    assert f'--bag: {bag}: ' in capsys.readouterr().err


def test_a_namespace_ros_would_refuse_is_refused_before_anything_is_touched(tmp_path,
                                                                            capsys):
    (tmp_path / 'bag').mkdir()                     # the last run's bag: must stay
    assert cli.main(['run', '--namespace', 'crane1', '--out', str(tmp_path)]) == 2
    assert "--namespace: crane1: namespace must be absolute, it must lead with a '/'" \
        in capsys.readouterr().err
    assert (tmp_path / 'bag').is_dir()


def test_a_bad_node_parameter_stops_the_run_before_any_node_starts(tmp_path, monkeypatch,
                                                                   capsys, config_dir):
    config = tmp_path / 'config'
    shutil.copytree(config_dir, config)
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


def test_discovery_is_this_host_and_the_named_static_peers():
    assert discovery_scope({}) == 'this host only'
    assert discovery_scope({'ROS_STATIC_PEERS': '10.0.0.2;10.0.0.3'}) == \
        'this host and the static peers 10.0.0.2, 10.0.0.3'
