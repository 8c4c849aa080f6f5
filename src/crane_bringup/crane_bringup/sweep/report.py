"""``./crane sweep-report DIR``: the figures and the worst cases of a sweep's results.csv.

- ``trade_off.png``: the MPC's runs in the energy / swing plane, by alpha, with the front no
  run beats in both and the paper's three points (Sec. 5.1, nominal case);
- ``terminal_miss.png``: the distribution of |p(T) - p_d| for each controller;
- ``sweep-report.md``: the counts, both figures, and the worst cases by terminal miss (and
  every failed one), each with the command that re-runs it alone.
"""

import csv
from pathlib import Path
import shlex

import numpy as np

from crane_bringup.plots import plot_distributions, plot_trade_off
from crane_bringup.reproduce_paper import PAPER
from crane_bringup.sweep.runner import RESULTS, SPEC_COPY
from crane_bringup.sweep.spec import SweepSpec
from crane_bringup.tables import markdown
from crane_core.config import ConfigError

WORST = 10
MISS_FLOOR_M = 1e-9      # a miss drawn on the log axis is at least this [m]


def read_results(out: Path) -> tuple[SweepSpec, list[dict]]:
    """Return the spec kept in ``out`` and the rows of its results.csv."""
    try:
        spec = SweepSpec.model_validate_json((out / SPEC_COPY).read_text())
        with (out / RESULTS).open(newline='') as stream:
            rows = list(csv.DictReader(stream))
    except OSError as error:
        raise ConfigError(str(out), error.filename or '', f'cannot be read: {error.strerror}'
                          ' (is it the --out of a sweep?)') from None
    return spec, rows


def rerun_command(spec: SweepSpec, row: dict) -> str:
    """Return the ``./crane simulate`` command that runs the row's case alone."""
    words = ['./crane', 'simulate', '--controller', row['controller']]
    if row['scenario']:
        words += ['--scenario', row['scenario']]
    keys = dict.fromkeys([*spec.grid, *(spec.random.values if spec.random else ())])
    overrides = [*spec.set, *([f'mpc.alpha={row["alpha"]}'] if row['alpha'] else []),
                 *(f'{key}={row[key]}' for key in keys)]
    for override in overrides:
        words += ['--set', override]
    return shlex.join(words)


def paper_points() -> dict[float, tuple[float | None, float | None]]:
    """Return the paper's (E [J], max swing [rad]) of the MPC's nominal move, per alpha."""
    return {alpha: (figures.get('energy_J'), figures.get('max_swing_rad'))
            for (controller, alpha, scenario), figures in PAPER.items()
            if controller == 'mpc' and scenario == 'nominal'}


def summary(rows: list[dict]) -> str:
    """Return a Markdown table per controller and alpha: runs, constraints met, the figures."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for row in rows:
        groups.setdefault((row['controller'], row['alpha']), []).append(row)
    lines = []
    for (controller, alpha), group in groups.items():
        def values(key: str) -> np.ndarray:
            return np.array([float(row[key]) for row in group])
        misses = values('terminal_miss_m')
        lines.append((controller, alpha or '-', len(group),
                      sum(row['terminal_met'] == 'True' for row in group),
                      float(np.median(misses)), float(misses.max()),
                      float(values('energy_J').mean()), float(values('max_swing_rad').mean())))
    return markdown(('controller', 'alpha', 'runs', 'terminal met', 'median miss [m]',
                     'largest miss [m]', 'mean E [J]', 'mean max swing [rad]'), lines,
                    ('', '', '', '', '.2g', '.2g', '.4f', '.4f'))


def sweep_report(out: Path) -> str:
    """Write the figures and sweep-report.md into ``out``; return the Markdown."""
    spec, rows = read_results(out)
    done = [row for row in rows if row['status'] == 'ok']
    failed = [row for row in rows if row['status'] != 'ok']
    mpc = {}
    for row in done:
        if row['controller'] == 'mpc':
            mpc.setdefault(float(row['alpha']), []).append(
                (float(row['energy_J']), float(row['max_swing_rad'])))
    runs = sum(len(points) for points in mpc.values())
    plot_trade_off(out / 'trade_off.png', f'Energy against swing: the MPC over alpha, {runs} runs',
                   {alpha: np.array(points) for alpha, points in mpc.items()}, paper_points())
    misses = {}
    for row in done:
        misses.setdefault(row['controller'], []).append(
            max(float(row['terminal_miss_m']), MISS_FLOOR_M))
    plot_distributions(out / 'terminal_miss.png', 'Terminal miss by controller',
                       r'$|p(T) - p_d|$ [m]', {name: np.array(v) for name, v in misses.items()})
    worst = sorted(done, key=lambda row: -float(row['terminal_miss_m']))[:WORST]
    lines = [f'# Sweep of {len(rows)} cases', '',
             f'{len(done)} ran, {len(failed)} failed.', '', summary(done), '',
             '![energy against swing](trade_off.png)', '',
             '![terminal miss by controller](terminal_miss.png)', '',
             f'## The {len(worst)} largest terminal misses', '']
    lines += [f'- {row["controller"]}: {1e3 * float(row["terminal_miss_m"]):.3f} mm, max swing '
              f'{float(row["max_swing_rad"]):.4f} rad: `{rerun_command(spec, row)}`'
              for row in worst]
    if failed:
        lines += ['', '## Failed cases', '']
        lines += [f'- {row["controller"]}: {row["error"]}: `{rerun_command(spec, row)}`'
                  for row in failed]
    document = '\n'.join(lines) + '\n'
    (out / 'sweep-report.md').write_text(document)
    return document
