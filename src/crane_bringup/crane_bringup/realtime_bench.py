"""Whether commands arrive on time in real time: ``./crane bench --realtime``.

The demo's move (the paper's nominal task, MPC, alpha = 0.01, the default sensors) runs
through the graph in realtime mode ``runs`` times, each in a graph of its own, optionally
with ``load`` processes that keep cores busy. Per run: whether the terminal constraints were
met, the final errors, the controller's deadline misses (instants whose command was not sent
before the instant: computed late, or skipped), and the command lateness the plant measured
(the time from an instant to its command's arrival at the drive; negative: that early).
"""

from contextlib import contextmanager
import subprocess
import sys

import numpy as np

from crane_bringup.orchestrate import Graph
from crane_bringup.progress import bar
from crane_bringup.run_parameters import RunOptions
from crane_bringup.tables import plain
from crane_core.config import CraneConfig

BUSY_LOOP = 'while True: pass'


@contextmanager
def busy_cores(count: int):
    """Keep ``count`` processes spinning on the CPU while the block runs; yield them."""
    loops = [subprocess.Popen([sys.executable, '-c', BUSY_LOOP]) for _ in range(count)]
    try:
        yield loops
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def run_metrics(metrics: dict, config: CraneConfig) -> dict:
    """Return what the bench reports of one realtime run's metrics."""
    return {'terminal_met': metrics['terminal_met'],
            'position_error_m': metrics['final_position_m'] - config.task.p_d,
            'velocity_error_mps': metrics['final_velocity_mps'],
            'swing_error_rad': metrics['final_swing_rad'],
            'deadline_misses': metrics['deadline_misses'],
            'late_commands': metrics['late_commands'],
            'lateness_ms': {'p50': metrics['command_lateness_p50_ms'],
                            'p99': metrics['command_lateness_p99_ms'],
                            'max': metrics['command_lateness_max_ms']}}


def measure(options_for, config: CraneConfig, nodes_yaml, runs: int, load: int) -> dict:
    """Run the move ``runs`` times in realtime; ``options_for(run)`` gives a run's options.

    The totals: ``terminal_met_runs``, ``deadline_misses`` and ``late_commands`` summed,
    ``lateness_ms`` the median of the runs' p50 and the worst of their p99 and max.
    """
    results = []
    with busy_cores(load):
        for run in bar(range(runs), 'bench --realtime', unit='run'):
            options: RunOptions = options_for(run)
            with Graph(options, config, nodes_yaml) as graph:
                graph.wait_connected()
                metrics, _ = graph.run_move()
            results.append(run_metrics(metrics, config))
    lateness = {key: [r['lateness_ms'][key] for r in results] for key in ('p50', 'p99', 'max')}
    return {'runs': results, 'load': load,
            'terminal_met_runs': sum(r['terminal_met'] for r in results),
            'deadline_misses': sum(r['deadline_misses'] for r in results),
            'late_commands': sum(r['late_commands'] for r in results),
            'lateness_ms': {'p50': float(np.median(lateness['p50'])),
                            'p99': float(np.max(lateness['p99'])),
                            'max': float(np.max(lateness['max']))}}


def format_report(result: dict) -> str:
    runs = result['runs']
    table = plain(('run', 'terminal', 'p - p_d [mm]', 'v [mm/s]', 'theta [mrad]', 'misses',
                   'late', 'lateness p50 / p99 / max [ms]'),
                  [(index, str(run['terminal_met']), 1e3 * run['position_error_m'],
                    1e3 * run['velocity_error_mps'], 1e3 * run['swing_error_rad'],
                    run['deadline_misses'], run['late_commands'],
                    ' / '.join(f'{run["lateness_ms"][key]:.2f}' for key in ('p50', 'p99', 'max')))
                   for index, run in enumerate(runs, 1)],
                  formats=('d', '', '.3f', '.3f', '.3f', 'd', 'd', ''), align='><>>>>><')
    total = result['lateness_ms']
    return '\n'.join([
        f'{len(runs)} realtime runs of the demo move, {result["load"]} busy processes '
        '(lateness: from an instant to its command at the drive; negative = early):', table,
        f'  terminal constraints met in {result["terminal_met_runs"]} of {len(runs)} '
        f'runs; deadline misses {result["deadline_misses"]}, late commands '
        f'{result["late_commands"]}; lateness p50 {total["p50"]:.2f} ms (median of '
        f'the runs), p99 {total["p99"]:.2f} ms, max {total["max"]:.2f} ms (the worst run)'])
