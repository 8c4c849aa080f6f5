"""Every figure of the project: moves against time, in the manner of the paper's Figs. 4-16.

A run is a dict of arrays (``series``: ``time`` [s] since the move started, ``position`` [m],
``velocity`` [m/s], ``swing`` [rad], ``force`` [N], and the commanded ``acceleration``
[m/s^2] at ``accel_time``), from a simulation (``trajectory_series``) or a bag
(``crane_bringup.report.series``), so a batch run and a recorded one are drawn alike. Units are
those of the metrics (the swing in radians); the target p_d and the move's end T are marked.
"""

from pathlib import Path
from typing import NamedTuple

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402 (the backend must be chosen first)
import numpy as np  # noqa: E402

from crane_core.simulation import Trajectory  # noqa: E402

# quantity -> its axis label; the keys are those of a run's series
QUANTITIES = {
    'acceleration': 'acceleration $a$ [m/s$^2$]',          # commanded (bag) or done (simulation)
    'position': 'trolley position $p$ [m]',
    'velocity': 'trolley velocity $v$ [m/s]',
    'swing': r'swing angle $\theta$ [rad]',
    'force': 'actuating force $F_a$ [N]',
}
PAPER_PANELS = ('acceleration', 'position', 'velocity', 'swing')     # Figs. 4-16


class MoveTask(NamedTuple):
    """What a move was asked to do: reach p_d [m] at T [s] after its start."""

    p_d: float
    T: float


def trajectory_series(trajectory: Trajectory) -> dict[str, np.ndarray]:
    """Return a simulated run as a series; the acceleration is the speed's change per t_0.

    The trolley's acceleration is what the plant did, which a force-commanded controller
    does not command; it is drawn at the start of each plant interval.
    """
    time, state = trajectory.time, trajectory.state
    return {'time': time, 'position': state[:, 0], 'velocity': state[:, 1],
            'swing': state[:, 2], 'force': np.append(trajectory.actuating_force, np.nan),
            'accel_time': time[:-1], 'acceleration': np.diff(state[:, 1]) / np.diff(time)}


def _draw(axis, quantity: str, label: str, run: dict[str, np.ndarray], end_time: float):
    if quantity == 'acceleration':
        time, values = run['accel_time'], run['acceleration']
        if time.size and run['time'].size and run['time'][-1] > time[-1]:
            time = np.append(time, run['time'][-1])     # hold the last command to the end
            values = np.append(values, values[-1])
        shown = time <= end_time
        axis.plot(time[shown], values[shown], drawstyle='steps-post', label=label,
                  linewidth=1.0)
    else:
        shown = run['time'] <= end_time
        axis.plot(run['time'][shown], run[quantity][shown], label=label, linewidth=1.0)


def _mark(axes, quantities: tuple[str, ...], tasks: set[MoveTask]) -> None:
    for task in sorted(tasks):
        for axis in axes:
            axis.axvline(task.T, color='0.4', linestyle=':', linewidth=0.9)
        if 'position' in quantities:
            axis = axes[quantities.index('position')]
            axis.axhline(task.p_d, color='0.4', linestyle='--', linewidth=0.9)
            axis.annotate(f'$p_d$ = {task.p_d:g} m', (0.0, task.p_d), xycoords=(
                'axes fraction', 'data'), xytext=(4, 3), textcoords='offset points', fontsize=8)
        axes[0].annotate(f'T = {task.T:g} s', (task.T, 1.0), xycoords=('data', 'axes fraction'),
                         xytext=(3, -10), textcoords='offset points', fontsize=8)


def move_figure(title: str, runs: dict[str, dict[str, np.ndarray]],
                tasks: dict[str, MoveTask | None], quantities: tuple[str, ...] = PAPER_PANELS,
                end_time: float = np.inf):
    """Return a figure: a panel per quantity, every run (label -> series) overlaid.

    ``tasks`` gives each run's p_d and T (None: not known), marked as dashed (p_d) and
    dotted (T) lines; only what is shown up to ``end_time`` [s] is drawn.
    """
    figure, axes = plt.subplots(len(quantities), 1, figsize=(7.0, 1.2 + 2.0 * len(quantities)),
                                sharex=True, squeeze=False)
    axes = list(axes[:, 0])
    for label, run in runs.items():
        for axis, quantity in zip(axes, quantities):
            _draw(axis, quantity, label, run, end_time)
    for axis, quantity in zip(axes, quantities):
        axis.set_ylabel(QUANTITIES[quantity])
        axis.grid(True, linewidth=0.3)
    _mark(axes, quantities, {task for task in tasks.values() if task is not None})
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(loc='best', fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel('time since the move started [s]')
    figure.tight_layout()
    return figure


def plot_moves(path: Path, *figure_args, **figure_options) -> None:
    """Write ``move_figure(*figure_args, **figure_options)`` to the PNG file ``path``."""
    figure = move_figure(*figure_args, **figure_options)
    try:
        figure.savefig(path, dpi=110)
    finally:
        plt.close(figure)


def plot_trade_off(path: Path, title: str, runs: dict[float, np.ndarray],
                   paper: dict[float, tuple[float | None, float | None]]) -> None:
    """Write the energy / swing plane: each alpha's runs (rows of E [J], max |theta| [rad]).

    Each alpha's mean over its runs (the crane values and disturbances swept) with a bar of
    one standard deviation either way, the means joined in the order of alpha, every run
    faint behind; ``paper`` gives the paper's (E, max swing) of the nominal move per alpha,
    a None where it reports only the other, which is then a line.
    """
    figure, axis = plt.subplots(figsize=(7.0, 4.6))
    try:
        alphas = sorted(runs)
        for alpha in alphas:
            points = runs[alpha]
            shown = axis.scatter(points[:, 0], points[:, 1], s=6, alpha=0.25)
            mean, spread = points.mean(axis=0), points.std(axis=0)
            axis.errorbar(mean[0], mean[1], xerr=spread[0], yerr=spread[1], marker='o',
                          color=shown.get_facecolor()[0][:3], capsize=3,
                          label=f'alpha = {alpha:g}: mean and std')
        means = np.array([runs[alpha].mean(axis=0) for alpha in alphas]).reshape(-1, 2)
        axis.plot(means[:, 0], means[:, 1], color='k', linewidth=0.8)
        for alpha, (energy, swing) in sorted(paper.items()):
            text = f'paper, nominal, alpha = {alpha:g}'
            if energy is not None and swing is not None:
                axis.plot(energy, swing, marker='*', markersize=12, color='k', linestyle='',
                          label=text)
            elif energy is not None:
                axis.axvline(energy, color='k', linestyle='--', linewidth=0.8,
                             label=f'{text} (E only)')
            elif swing is not None:
                axis.axhline(swing, color='k', linestyle=':', linewidth=0.8,
                             label=f'{text} (swing only)')
        axis.set_xlabel('energy $E$ [J]')
        axis.set_ylabel(r'largest swing $\max |\theta|$ [rad]')
        axis.set_title(title)
        axis.grid(True, linewidth=0.3)
        axis.legend(loc='best', fontsize=7)
        figure.tight_layout()
        figure.savefig(path, dpi=110)
    finally:
        plt.close(figure)


def plot_distributions(path: Path, title: str, label: str, values: dict[str, np.ndarray]) -> None:
    """Write a box plot per group (name -> values), the runs drawn over it, on a log axis."""
    figure, axis = plt.subplots(figsize=(7.0, 4.0))
    try:
        names = list(values)
        axis.boxplot([values[name] for name in names], showfliers=False)
        for position, name in enumerate(names, start=1):
            spread = np.linspace(-0.15, 0.15, len(values[name])) if len(values[name]) > 1 else [0]
            axis.scatter(position + np.asarray(spread), values[name], s=6, alpha=0.5)
        axis.set_xticks(range(1, len(names) + 1), names)
        axis.set_yscale('log')
        axis.set_ylabel(label)
        axis.set_title(title)
        axis.grid(True, linewidth=0.3, which='both')
        figure.tight_layout()
        figure.savefig(path, dpi=110)
    finally:
        plt.close(figure)
