"""Run a sweep's cases on a local process pool or a Dask cluster; one CSV row per case.

Each case is the batch path of ``./crane simulate``: the configuration built from crane.yaml,
the case's scenario and overrides, the controller started on it, ``simulate``, the metrics.
A case is deterministic, so its row is the same whoever runs it (but the columns in
``TIMING_COLUMNS``, which are measured). Rows are appended and flushed as cases finish, so a
crash loses at most the cases running; a sweep started again on the same directory skips the
cases whose rows are there. A case that fails is a row with its error.
"""

from concurrent.futures import as_completed, ProcessPoolExecutor
import csv
import json
import os
from pathlib import Path
import time as wall
import traceback

from crane_bringup.sweep.spec import Case, cases, load_spec, SweepSpec
from crane_core.config import ConfigError, load_config
from crane_core.metrics import compute_metrics, METRIC_KEYS
from crane_core.registry import start_controller
from crane_core.simulation import simulate

SOLVER_COLUMNS = ('periods', 'softened_periods', 'max_iterations', 'start_plan_rounds',
                  'start_plan_ms', 'median_solve_ms', 'max_solve_ms')
TIMING_COLUMNS = ('start_plan_ms', 'median_solve_ms', 'max_solve_ms', 'wall_s')
RESULTS = 'results.csv'
SPEC_COPY = 'spec.json'


def columns(spec: SweepSpec) -> list[str]:
    """Return the table's columns: the case's inputs, its outcome, metrics, solver figures."""
    keys = [*spec.grid, *(spec.random.values if spec.random else ())]
    return ['case_id', 'controller', 'alpha', 'scenario', *dict.fromkeys(keys), 'status',
            'error', 'stop_reason', 'p_d_m', 'T_s', 'terminal_miss_m', *METRIC_KEYS,
            *SOLVER_COLUMNS, 'wall_s']


def solver_figures(reports) -> dict:
    """Per-period solver figures of a run (the start-of-move plan apart); {} without reports."""
    periods = [report for report in reports if report.status != 'hold']
    if not periods:
        return {}
    times = sorted(report.solve_time_s for report in periods[1:])
    return {'periods': len(periods),
            'softened_periods': sum(report.softened for report in periods),
            'max_iterations': max((report.iterations for report in periods[1:]), default=None),
            'start_plan_rounds': periods[0].convexification_rounds,
            'start_plan_ms': 1e3 * periods[0].solve_time_s,
            'median_solve_ms': 1e3 * times[len(times) // 2] if times else None,
            'max_solve_ms': 1e3 * times[-1] if times else None}


def case_config(config_dir: Path, case: Case, fixed: list[str]):
    """Build a case's configuration from crane.yaml, its scenario and its overrides."""
    overlays = [config_dir / 'scenarios' / f'{case.scenario}.yaml'] if case.scenario else []
    return load_config(config_dir / 'crane.yaml', overlays, case.overrides(fixed))


def inputs(case: Case) -> dict:
    """Return the cells of a case's inputs."""
    return {'case_id': case.case_id, 'controller': case.controller, 'alpha': case.alpha,
            'scenario': case.scenario or '', **dict(case.values)}


def run_case(config_dir: Path, case: Case, fixed: list[str]) -> dict:
    """Simulate one case; its row (inputs, outcome, metrics, solver figures). Never raises."""
    row = inputs(case)
    started = wall.perf_counter()
    try:
        config = case_config(config_dir, case, fixed)
        controller = start_controller(case.controller, config, None, (0.0, 0.0, 0.0, 0.0))
        trajectory = simulate(config, controller)
        metrics = compute_metrics(trajectory, config, config.mpc.alpha)
        row.update(metrics, **solver_figures(controller.reports), status='ok',
                   stop_reason=trajectory.stop_reason or '', p_d_m=config.task.p_d,
                   T_s=config.task.T,
                   terminal_miss_m=abs(metrics['final_position_m'] - config.task.p_d))
    except Exception as error:      # noqa: B902 (a failed case is a row, whatever failed)
        row.update(status='failed', error=' '.join(
            traceback.format_exception_only(type(error), error)).strip())
    row['wall_s'] = wall.perf_counter() - started
    return row


def cell(value) -> str:
    """Format a value so that reading it back gives the same one (floats by repr)."""
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value)
    return str(value)


class ResultTable:
    """The sweep's results.csv: rows appended and flushed as cases finish."""

    def __init__(self, out: Path, spec: SweepSpec):
        self.path = out / RESULTS
        self.columns = columns(spec)
        self.done = self._recovered()
        new = not self.path.exists()
        self.stream = self.path.open('a', newline='')
        self.writer = csv.DictWriter(self.stream, self.columns, extrasaction='raise')
        if new:
            self.writer.writeheader()

    def _recovered(self) -> set[str]:
        """Return the ids of the cases done; a row cut short by a crash is dropped."""
        if not self.path.exists():
            return set()
        with self.path.open(newline='') as stream:
            reader = csv.reader(stream)
            header = next(reader, None)
            if header != self.columns:
                raise ConfigError(str(self.path), '<header>', 'is not the table of this spec')
            rows = [row for row in reader if len(row) == len(self.columns)]
        with self.path.open('w', newline='') as stream:
            writer = csv.writer(stream)
            writer.writerows([self.columns, *rows])
        return {row[0] for row in rows}

    def add(self, row: dict) -> None:
        self.writer.writerow({key: cell(value) for key, value in row.items()})
        self.stream.flush()
        os.fsync(self.stream.fileno())

    def close(self) -> None:
        self.stream.close()


def _local(todo: list[Case], config_dir: Path, fixed: list[str], workers: int):
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_case, config_dir, case, fixed): case for case in todo}
        for future in as_completed(futures):
            yield futures[future], future


def _dask(todo: list[Case], config_dir: Path, fixed: list[str], address: str):
    from distributed import as_completed as dask_completed, Client   # only with --scheduler
    with Client(address, timeout='30s') as client:
        futures = {client.submit(run_case, config_dir, case, fixed, key=f'case-{case.case_id}'):
                   case for case in todo}
        for future in dask_completed(futures):
            yield futures[future], future


def run_sweep(spec_path: Path, out: Path, workers: int | None = None,
              scheduler: str | None = None, progress=lambda total, done: lambda: None) -> dict:
    """Run the cases of the spec not yet in ``out``; return counts (cases, skipped, failed).

    ``progress(total, done)`` returns a callable advanced once per finished case (a bar).
    """
    spec = load_spec(spec_path)
    config_dir = Path(os.environ.get('CRANE_CONFIG_DIR', 'config')).resolve()
    every = cases(spec)
    out.mkdir(parents=True, exist_ok=True)
    for case in every[:1]:
        case_config(config_dir, case, spec.set)       # a bad --set or key before any run
    kept = out / SPEC_COPY
    if kept.exists() and kept.read_text() != spec.model_dump_json(indent=2) + '\n':
        raise ConfigError(str(out), SPEC_COPY, f'holds the results of another spec than '
                          f'{spec_path}: give another --out, or remove it to start again')
    table = ResultTable(out, spec)
    kept.write_text(spec.model_dump_json(indent=2) + '\n')
    todo = [case for case in every if case.case_id not in table.done]
    failed = 0
    runner = (_dask(todo, config_dir, spec.set, scheduler) if scheduler
              else _local(todo, config_dir, spec.set, workers or os.cpu_count() or 1))
    advance = progress(len(every), len(every) - len(todo))
    try:
        for case, future in runner:
            try:
                row = future.result()
            except Exception as error:      # noqa: B902 (a worker died: the case's row says so)
                row = {**inputs(case), 'status': 'failed', 'error': repr(error)}
            failed += row['status'] != 'ok'
            table.add(row)
            advance()
    finally:
        table.close()
    return {'cases': len(every), 'skipped': len(every) - len(todo), 'failed': failed,
            'results': str(table.path), 'spec': json.loads(spec.model_dump_json())}
