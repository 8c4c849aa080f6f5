"""``./crane reproduce``: Sec. 5 of the paper in batch, every case it reports beside ours.

Runs the cases (reproduce_runs), writes results.json, baselines.json, tables.md
(reproduce_tables) and the figures; returns the targets (reproduce_checks) not met.
"""

import json
from pathlib import Path
from typing import Callable, Sequence

from crane_bringup.plots import MoveTask, plot_moves, trajectory_series
from crane_bringup.progress import bar, say
from crane_bringup.reproduce_checks import (baseline_checks, optimum_checks, smoothing_checks,
                                            target_checks)
from crane_bringup.reproduce_paper import PAPER_SENSING
from crane_bringup.reproduce_runs import (baseline_cases, Case, cases,
                                          noise_runs, optimum_runs, PARAMETER_CHANGES,
                                          preparation_runs, run_baseline, run_case,
                                          smoothing_runs)
from crane_bringup.reproduce_tables import (optimum_table, preparation_table, shown_time,
                                            write_optimum, write_tables)
from crane_core.config import CraneConfig, Task
from crane_core.metrics import BASELINE_HOLD_S

# (scenario, overrides) -> the configuration, the command's --set applied
Loader = Callable[[str | None, Sequence[str]], CraneConfig]


def write_results(path: Path, records: list[dict]) -> None:
    path.write_text(json.dumps(records, indent=2) + '\n')


def run_cases(paper_case: Callable[[str], CraneConfig]):
    """Run the cases of Sec. 5 and of Table 3 under one bar, a line each as it ends.

    Return their records, each case's trajectory and the nominal trajectories of Table 3.
    """
    records, baseline_records, runs, nominal_runs = [], [], {}, {}
    work = [*cases(), *baseline_cases()]
    for item in bar(work, 'reproduce', unit='case'):
        if isinstance(item, Case):
            record, runs[item] = run_case(item, paper_case)
            records.append(record)
            say(f'  {item.controller:<9} alpha = {item.alpha:<4g} {item.scenario:<11} '
                f'E = {record["energy_J"]:.4f} J  max swing = {record["max_swing_rad"]:.4f} '
                f'rad  J = {record["objective"]:.4f}  terminal met: {record["terminal_met"]}')
            continue
        controller, scenario = item
        record, trajectory = run_baseline(controller, scenario, paper_case)
        baseline_records.append(record)
        if scenario == 'nominal':
            nominal_runs[controller] = trajectory
        say(f'  {controller:<9} {scenario:<11} p(end) - p_d = '
            f'{1e3 * (record["end_position_m"] - record["p_d_m"]):+.3f} mm  max swing = '
            f'{record["run_max_swing_rad"]:.4f} rad  '
            f'arrival = {shown_time(record["arrival_time_s"])} s')
    return records, baseline_records, runs, nominal_runs


def plot(folder: Path, runs: dict, nominal_runs: dict, nominal: Task) -> None:
    """Plot each MPC case beside its open loop, and the baselines on the nominal task.

    A parameter change's MPC run is shown beside the MPC's nominal run too.
    """
    task = MoveTask(nominal.p_d, nominal.T)

    def draw(name: str, title: str, trajectories: dict, end_time: float) -> None:
        plot_moves(folder / name, title,
                   {label: trajectory_series(run) for label, run in trajectories.items()},
                   dict.fromkeys(trajectories, task), end_time=end_time)
    for case in runs:
        if case.controller == 'mpc':
            pair = {'MPC': runs[case],
                    'open loop': runs[Case('open_loop', case.alpha, case.scenario)]}
            if case.scenario in PARAMETER_CHANGES:
                pair['MPC, constant parameters'] = runs[Case('mpc', case.alpha, 'nominal')]
            draw(f'alpha_{case.alpha:g}_{case.scenario}.png', 'The MPC beside the open-loop '
                 f'optimum: {case.scenario}, alpha = {case.alpha:g}', pair, task.T + 1.0)
    draw('controllers_nominal.png', 'Nominal move: the MPC (alpha = 0.01) and the baselines',
         nominal_runs, task.T + BASELINE_HOLD_S)


def reproduce(out: Path, load: Loader, optimum: bool = False) -> list[str]:
    """Run Sec. 5 into ``out`` (and the optimum's comparison); return the targets not met."""
    (out / 'figures').mkdir(parents=True, exist_ok=True)

    def paper_case(name: str) -> CraneConfig:
        return load(name, [PAPER_SENSING])
    records, baseline_records, runs, nominal_runs = run_cases(paper_case)
    write_results(out / 'results.json', records)
    write_results(out / 'baselines.json', baseline_records)
    smoothing = smoothing_runs(paper_case)
    preparation = preparation_runs(paper_case)
    print('commands prepared a period ahead, against the zero-delay setting:\n'
          + preparation_table(preparation))
    write_tables(out / 'tables.md', records, smoothing, baseline_records,
                 noise_runs(paper_case, lambda name: load(name, [])), preparation)
    plot(out / 'figures', runs, nominal_runs, load(None, []).task)
    checks = [*target_checks(records), *baseline_checks(baseline_records),
              *smoothing_checks(smoothing)]
    if optimum:
        optimum_records = optimum_runs(
            lambda overrides: load('nominal', [PAPER_SENSING, *overrides]))
        write_optimum(out / 'optimum.md', optimum_records)
        print(optimum_table(optimum_records))
        checks += optimum_checks(optimum_records)
    return [text for text, ok in checks if not ok]
