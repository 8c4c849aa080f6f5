"""The batch verbs, no ROS graph: simulate, reproduce, tune, bench; their bad input."""

import csv
import json

import pytest

from crane_bringup import bench, cli
from crane_bringup.cli.options import alpha_value, load
from crane_bringup.reproduce_paper import PAPER, TABLE3
from crane_bringup.reproduce_runs import baseline_cases, cases
from crane_core import gain_tuning
from crane_core.metrics import METRIC_KEYS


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


@pytest.mark.parametrize('alpha', ['1.5', '-0.1', 'nan', 'x'])
def test_an_alpha_outside_0_to_1_is_refused_where_it_is_declared(tmp_path, capsys, alpha):
    with pytest.raises(SystemExit) as stopped:
        cli.main(['demo', '--alpha', alpha, '--out', str(tmp_path)])
    assert stopped.value.code == 2
    assert 'argument --alpha: ' in capsys.readouterr().err
    assert not tmp_path.joinpath('metrics.json').exists()


def test_an_alpha_in_0_to_1_is_taken():
    assert [alpha_value(text) for text in ('0', '0.01', '1')] == [0.0, 0.01, 1.0]


@pytest.mark.parametrize('moves', ['10', '-5', 'many'])
def test_a_soak_too_short_to_measure_growth_is_refused(tmp_path, capsys, moves):
    with pytest.raises(SystemExit) as stopped:    # before any graph starts
        cli.main(['soak', '--moves', moves, '--out', str(tmp_path)])
    assert stopped.value.code == 2 and 'argument --moves: ' in capsys.readouterr().err
    assert not tmp_path.joinpath('logs').exists()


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


def test_reproduce_writes_results_tables_and_figures(tmp_path):
    assert cli.main(['reproduce', '--out', str(tmp_path)]) == 0
    records = json.loads((tmp_path / 'results.json').read_text())
    assert len(records) == len(cases()) == 28
    assert all(set(METRIC_KEYS) <= set(r) for r in records)
    assert {(r['controller'], r['alpha'], r['scenario']) for r in records} >= set(PAPER)
    tables = (tmp_path / 'tables.md').read_text()
    # every number of the paper appears beside ours
    for (controller, alpha, scenario), numbers in PAPER.items():
        for quantity, value in numbers.items():
            row = f'| {alpha:g} | {scenario} | {controller} | {quantity} | {value:.4f} |'
            assert row in tables
    assert '- [ ]' not in tables, 'a target of the MPC issue is not met'
    figures = sorted((tmp_path / 'figures').glob('*.png'))
    assert len(figures) == 15
    assert (tmp_path / 'figures' / 'controllers_nominal.png') in figures
    baselines = json.loads((tmp_path / 'baselines.json').read_text())
    assert {(r['controller'], r['scenario']) for r in baselines} == set(
        baseline_cases())
    assert '## Table 3: the MPC beside the baselines' in tables
    for controller, row in TABLE3.items():     # the paper's rows beside ours
        assert f'| {", ".join(f"{x:g}" for x in row)} |' in tables
        assert f'| {controller} | ' in tables
    assert all(path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' for path in figures)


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
    monkeypatch.setattr(gain_tuning, 'RUNS', 3)
    assert cli.main(['tune', 'eem']) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith('# eem: cost ') and float(lines[1].split()[3]) > 0
    gains = dict(line.strip().split(': ') for line in lines[2:])
    assert set(gains) == set(gain_tuning.TUNED_GAINS['eem'])
    assert all(float(value) > 0 for value in gains.values())
    with pytest.raises(SystemExit) as stopped:
        cli.main(['tune', 'pid'])
    assert stopped.value.code == 2 and "'pid'" in capsys.readouterr().err


def test_bench_compares_osqp_with_daqp_and_the_reference_solver():
    result = bench.run(lambda name: load(name, []), scenarios=('nominal',), alphas=(0.01,))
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
    for solver in ('osqp', 'daqp', 'clarabel'):       # a row each: its median, its ratio
        median = result[solver]['median_ms']
        assert f'{median:.3f}' in report and f'{median / result["osqp"]["median_ms"]:.2f}' \
            in report
