import csv
from pathlib import Path

from distributed import LocalCluster
import pytest
import yaml

from crane_bringup import cli
from crane_bringup.sweep.report import sweep_report
from crane_bringup.sweep.runner import RESULTS, run_sweep, TIMING_COLUMNS
from crane_bringup.sweep.spec import cases, load_spec
from crane_core.config import ConfigError

SMALL = {                             # 6 quick cases, one of them impossible
    'controllers': ['zv', 'mpc'],
    'alphas': [0.01],
    'scenarios': ['random'],
    'set': ['sensing.ideal=true', 'metrics.hold_window=0.5'],
    'grid': {'task.p_d': [0.3, 0.5, 50.0]},
}


def write_spec(path: Path, spec: dict) -> Path:
    path.write_text(yaml.safe_dump(spec))
    return path


def table(out: Path) -> dict[str, dict]:
    """Rows by case id, the measured columns left out."""
    with (out / RESULTS).open(newline='') as stream:
        rows = list(csv.DictReader(stream))
    by_id = {row['case_id']: {k: v for k, v in row.items() if k not in TIMING_COLUMNS}
             for row in rows}
    assert len(by_id) == len(rows), 'a case has two rows'
    return by_id


def test_a_spec_expands_to_every_combination_with_seeded_draws(tmp_path):
    spec = {'controllers': ['mpc', 'lqr'], 'alphas': [0.0, 1.0], 'scenarios': ['nominal'],
            'grid': {'plant.m': [0.8, 1.2], 'plant.l': {'linspace': [0.5, 1.0, 3]}},
            'random': {'samples': 4, 'seed': 3,
                       'values': {'disturbance.seed': {'integers': [0, 1000]},
                                  'friction.f_r0': {'uniform': [4.0, 5.0]}}}}
    every = cases(load_spec(write_spec(tmp_path / 'a.yaml', spec)))
    assert len(every) == (2 + 1) * 2 * 3 * 4          # the LQR has no alpha
    assert len({case.case_id for case in every}) == len(every)
    assert [case.alpha for case in every[::24]] == [0.0, 1.0, None]
    assert {dict(case.values)['plant.l'] for case in every} == {0.5, 0.75, 1.0}
    draws = [dict(case.values)['disturbance.seed'] for case in every[:4]]
    assert len(set(draws)) == 4                       # four samples ...
    assert draws == [dict(case.values)['disturbance.seed'] for case in every[4:8]]  # ... shared
    again = cases(load_spec(write_spec(tmp_path / 'b.yaml', spec)))
    assert [case.case_id for case in again] == [case.case_id for case in every]
    spec['random']['seed'] = 4
    other = cases(load_spec(write_spec(tmp_path / 'c.yaml', spec)))
    assert dict(other[0].values)['disturbance.seed'] != draws[0]


@pytest.mark.parametrize('change, key', [
    ({'controllers': ['mpc', 'pid']}, 'controllers'),
    ({'alphas': [1.5]}, 'alphas'),
    ({'grids': {}}, 'grids'),
    ({'random': {'samples': 0, 'seed': 1, 'values': {}}}, 'random.samples'),
])
def test_a_bad_spec_names_its_file_and_key(tmp_path, change, key):
    path = write_spec(tmp_path / 'bad.yaml', {**SMALL, **change})
    with pytest.raises(ConfigError) as error:
        load_spec(path)
    assert (error.value.source, error.value.key) == (str(path), key)


def test_a_bad_key_stops_the_sweep_before_any_case_runs(tmp_path):
    spec = write_spec(tmp_path / 'spec.yaml', {**SMALL, 'grid': {'plant.mass': [1.0]}})
    with pytest.raises(ConfigError) as error:
        run_sweep(spec, tmp_path / 'out', workers=1)
    assert error.value.key == 'plant.mass'
    assert not (tmp_path / 'out' / RESULTS).exists()


def test_one_and_two_workers_and_dask_give_the_same_rows(tmp_path):
    spec = write_spec(tmp_path / 'spec.yaml', SMALL)
    one = run_sweep(spec, tmp_path / 'one', workers=1)
    assert (one['cases'], one['skipped'], one['failed']) == (6, 0, 2)
    rows = table(tmp_path / 'one')
    failed = [row for row in rows.values() if row['status'] != 'ok']
    assert {row['task.p_d'] for row in failed} == {'50.0'}
    assert all('InfeasibleTaskError' in row['error'] for row in failed)
    ok = [row for row in rows.values() if row['status'] == 'ok']
    assert all(abs(float(row['final_position_m']) - float(row['task.p_d'])) < 0.01
               for row in ok)
    run_sweep(spec, tmp_path / 'two', workers=2)
    assert table(tmp_path / 'two') == rows
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        dask = run_sweep(spec, tmp_path / 'dask', scheduler=cluster.scheduler_address)
    assert dask['executor'] == f'the Dask scheduler {cluster.scheduler_address}'
    assert table(tmp_path / 'dask') == rows


def test_an_interrupted_sweep_resumes_with_the_cases_left(tmp_path):
    spec = write_spec(tmp_path / 'spec.yaml', SMALL)
    out = tmp_path / 'out'
    run_sweep(spec, out, workers=2)
    complete = table(out)
    lines = (out / RESULTS).read_text().splitlines(keepends=True)
    # a crash: two rows never written, the last one cut in the middle
    (out / RESULTS).write_text(''.join(lines[:3]) + lines[3][:20])
    resumed = run_sweep(spec, out, workers=2)
    assert (resumed['skipped'], resumed['cases']) == (2, 6)
    assert table(out) == complete


def test_a_results_directory_of_another_spec_is_refused(tmp_path):
    out = tmp_path / 'out'
    run_sweep(write_spec(tmp_path / 'a.yaml', {**SMALL, 'controllers': ['zv']}), out, workers=1)
    with pytest.raises(ConfigError, match='another spec'):
        run_sweep(write_spec(tmp_path / 'b.yaml', SMALL), out, workers=1)


def test_the_report_lists_the_worst_and_failed_cases_with_their_commands(tmp_path):
    out = tmp_path / 'out'
    run_sweep(write_spec(tmp_path / 'spec.yaml', SMALL), out, workers=2)
    document = sweep_report(out)
    for figure in ('trade_off.png', 'terminal_miss.png'):
        assert (out / figure).read_bytes().startswith(b'\x89PNG')
        assert f']({figure})' in document
    rows = table(out)
    worst = max((row for row in rows.values() if row['status'] == 'ok'),
                key=lambda row: float(row['terminal_miss_m']))
    command = (f'./crane simulate --controller {worst["controller"]} --scenario random --set '
               f'sensing.ideal=true --set metrics.hold_window=0.5')
    assert command in document.split('## The')[1].splitlines()[2]
    assert document.count('--set task.p_d=50.0') == 2      # the failed cases
    summary = {cells[0]: cells for cells in (
        [cell.strip() for cell in line.strip('|').split('|')]
        for line in document.splitlines() if line.startswith('| mpc') or line.startswith('| zv'))}
    ok = [row for row in rows.values() if row['status'] == 'ok']
    for controller in ('mpc', 'zv'):
        mine = [row for row in ok if row['controller'] == controller]
        assert summary[controller][2] == str(len(mine))                      # runs
        largest = max(float(row['terminal_miss_m']) for row in mine)
        assert summary[controller][5] == f'{largest:.2g}'


def test_the_commands_run_a_sweep_and_report_it(tmp_path, capsys):
    spec = write_spec(tmp_path / 'spec.yaml', SMALL)
    out = tmp_path / 'out'
    assert cli.main(['sweep', str(spec), '--workers', '2', '--out', str(out)]) == 1  # 2 failed
    assert len(table(out)) == 6
    assert cli.main(['sweep', str(spec), '--out', str(out)]) == 1      # nothing left to run
    assert cli.main(['sweep-report', str(out)]) == 0
    assert (out / 'sweep-report.md').is_file()
    bad = write_spec(tmp_path / 'bad.yaml', {**SMALL, 'alphas': [2.0]})
    assert cli.main(['sweep', str(bad), '--out', str(tmp_path / 'bad')]) == 2
    assert f'{bad}: alphas:' in capsys.readouterr().err
    with pytest.raises(SystemExit) as refused:
        cli.main(['sweep', str(spec), '--workers', '0'])
    assert refused.value.code == 2
