"""Run a sweep's cases on a local process pool or a Dask cluster; one CSV row per case.

Each case is the batch path of ``./crane simulate``: the configuration built from crane.yaml,
the case's scenario and overrides, the controller started on it, ``simulate``, the metrics.
A case is deterministic, so its row is the same whoever runs it (but the columns in
``TIMING_COLUMNS``, which are measured). Rows are appended and flushed as cases finish, so a
crash loses at most the cases running; a sweep started again on the same directory skips the
cases whose rows are there. A case that fails is a row with its error.
"""

from concurrent.futures import as_completed, ProcessPoolExecutor
import contextlib
import csv
import os
from pathlib import Path
import time as wall
import traceback

from crane_bringup.sweep.spec import Case, cases, load_spec, SweepSpec
from crane_core.config import build_config, ConfigError, read_config_documents
from crane_core.metrics import compute_metrics, METRIC_KEYS, solver_summary
from crane_core.registry import start_controller
from crane_core.simulation import simulate

SOLVER_COLUMNS = ('periods', 'softened_periods', 'max_iterations', 'start_plan_rounds',
                  'start_plan_ms', 'median_solve_ms', 'max_solve_ms')
TIMING_COLUMNS = ('start_plan_ms', 'median_solve_ms', 'max_solve_ms', 'wall_s')
RESULTS = 'results.csv'
LOCAL_CLUSTER = 'local'      # --scheduler local: a Dask LocalCluster on this machine
SPEC_COPY = 'spec.json'


def columns(spec: SweepSpec) -> list[str]:
    """Return the table's columns: the case's inputs, its outcome, metrics, solver figures."""
    keys = [*spec.grid, *(spec.random.values if spec.random else ())]
    return ['case_id', 'controller', 'alpha', 'scenario', *dict.fromkeys(keys), 'status',
            'error', 'stop_reason', 'p_d_m', 'T_s', 'terminal_miss_m', *METRIC_KEYS,
            *SOLVER_COLUMNS, 'wall_s']


def solver_figures(reports) -> dict:
    """Return a run's solver columns (``SOLVER_COLUMNS``); {} for a controller without."""
    if not reports:
        return {}
    summary = solver_summary(reports)
    return {**{key: summary[key] for key in SOLVER_COLUMNS},
            'softened_periods': len(summary['softened_periods'])}


def scenario_documents(config_dir: Path, scenarios: list[str | None]) -> dict:
    """Read crane.yaml and each scenario once: scenario -> its documents, in layering order.

    A case is built from them where it runs, so a worker needs no configuration files.
    """
    return {scenario: read_config_documents(
        config_dir / 'crane.yaml', [config_dir / 'scenarios' / f'{scenario}.yaml']
        if scenario else []) for scenario in scenarios}


def inputs(case: Case) -> dict:
    """Return the cells of a case's inputs."""
    return {'case_id': case.case_id, 'controller': case.controller, 'alpha': case.alpha,
            'scenario': case.scenario or '', **dict(case.values)}


def run_case(documents: list, case: Case, fixed: list[str]) -> dict:
    """Simulate one case; its row (inputs, outcome, metrics, solver figures). Never raises.

    ``documents``: those of the case's scenario (``scenario_documents``).
    """
    row = inputs(case)
    started = wall.perf_counter()
    try:
        config = build_config(documents, case.overrides(fixed))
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

    def _recovered(self) -> dict[str, str]:
        """Return the status of each case done, by id; a row cut short by a crash is dropped."""
        if not self.path.exists():
            return {}
        with self.path.open(newline='') as stream:
            reader = csv.reader(stream)
            header = next(reader, None)
            if header != self.columns:
                raise ConfigError(str(self.path), '<header>', 'is not the table of this spec')
            rows = [row for row in reader if len(row) == len(self.columns)]
        with self.path.open('w', newline='') as stream:
            writer = csv.writer(stream)
            writer.writerows([self.columns, *rows])
        status = self.columns.index('status')
        return {row[0]: row[status] for row in rows}

    def add(self, row: dict) -> None:
        self.writer.writerow({key: cell(value) for key, value in row.items()})
        self.stream.flush()
        os.fsync(self.stream.fileno())

    def close(self) -> None:
        self.stream.close()


class _Finished:
    """The cases run, yielded with their futures as they finish; ``len`` is their number."""

    def __init__(self, todo: list[Case], documents: dict, fixed: list[str],
                 workers: int | None, scheduler: str | None):
        self.todo, self.documents, self.fixed = todo, documents, fixed
        self.workers, self.scheduler = workers or os.cpu_count() or 1, scheduler
        self.ready: float | None = None         # when the workers could take the first case

    def __len__(self) -> int:
        return len(self.todo)

    def __iter__(self):
        return self._dask() if self.scheduler else self._local()

    def _local(self):
        with ProcessPoolExecutor(max_workers=self.workers) as pool:
            self.ready = wall.perf_counter()
            futures = {pool.submit(run_case, self.documents[case.scenario], case, self.fixed):
                       case for case in self.todo}
            for future in as_completed(futures):
                yield futures[future], future

    def _dask(self):
        # imported here: Dask takes a second to import, only --scheduler needs it
        from distributed import as_completed as dask_completed, Client, LocalCluster
        with contextlib.ExitStack() as stack:
            address = self.scheduler
            if address == LOCAL_CLUSTER:
                address = stack.enter_context(LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    dashboard_address=None)).scheduler_address
            client = stack.enter_context(Client(address, timeout='30s'))
            self.ready = wall.perf_counter()
            futures = {client.submit(run_case, self.documents[case.scenario], case, self.fixed,
                                     key=f'case-{case.case_id}'): case for case in self.todo}
            for future in dask_completed(futures):
                yield futures[future], future

    def described(self) -> str:
        processes = f'{self.workers} worker process{"es" if self.workers > 1 else ""}'
        return (f'a Dask LocalCluster of {processes}' if self.scheduler == LOCAL_CLUSTER
                else f'the Dask scheduler {self.scheduler}' if self.scheduler
                else f'{processes} of a local pool')


def run_sweep(spec_path: Path, out: Path, workers: int | None = None,
              scheduler: str | None = None, progress=lambda finished: finished) -> dict:
    """Run the cases of the spec not yet in ``out``; return counts and the throughput.

    ``cases_per_s`` counts from when the workers were ready (``start_s`` after the start).

    ``failed`` counts the table's failed cases, those of an earlier start included.

    ``progress`` wraps the finished cases as they come (a bar; it may take their ``len``).
    """
    spec = load_spec(spec_path)
    config_dir = Path(os.environ.get('CRANE_CONFIG_DIR', 'config'))
    documents = scenario_documents(config_dir, spec.scenarios)
    every = cases(spec)
    out.mkdir(parents=True, exist_ok=True)
    for case in every[:1]:                  # a bad --set or key before any case runs
        build_config(documents[case.scenario], case.overrides(spec.set))
    kept = out / SPEC_COPY
    if kept.exists() and kept.read_text() != spec.model_dump_json(indent=2) + '\n':
        raise ConfigError(str(out), SPEC_COPY, f'holds the results of another spec than '
                          f'{spec_path}: give another --out, or remove it to start again')
    table = ResultTable(out, spec)
    kept.write_text(spec.model_dump_json(indent=2) + '\n')
    finished = _Finished([case for case in every if case.case_id not in table.done],
                         documents, spec.set, workers, scheduler)
    failed = sum(status != 'ok' for status in table.done.values())
    started = wall.perf_counter()
    try:
        for case, future in progress(finished):
            try:
                row = future.result()
            except Exception as error:      # noqa: B902 (a worker died: the case's row says so)
                row = {**inputs(case), 'status': 'failed', 'error': repr(error)}
            failed += row['status'] != 'ok'
            table.add(row)
    finally:
        table.close()
    ended = wall.perf_counter()
    return {'cases': len(every), 'skipped': len(every) - len(finished), 'failed': failed,
            'cases_per_s': len(finished) / (ended - finished.ready) if finished.todo else 0.0,
            'start_s': finished.ready - started if finished.todo else 0.0,
            'executor': finished.described(), 'results': str(table.path)}
