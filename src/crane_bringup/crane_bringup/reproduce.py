"""Sec. 5 of the paper in batch: every case it reports, our numbers beside its numbers."""

from dataclasses import dataclass
import json
import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from crane_core.config import CraneConfig, replace
from crane_core.metrics import compute_metrics
from crane_core.move_optimum import optimize_moves, Playback
from crane_core.mpc import EnergySwingMpc
from crane_core.registry import BASELINE_NAMES, make_controller
from crane_core.simulation import simulate, Trajectory

ALPHAS = (1.0, 0.0, 0.01)
DISTURBANCES = ('nominal', 'random', 'impulse', 'sine')
PARAMETER_CHANGES = ('rope_change', 'mass_change')
CONTROLLERS = ('mpc', 'open_loop')

# What the paper reports (Sec. 5.1-5.3, Tables 1 and 2), by (controller, alpha, scenario).
PAPER = {
    ('mpc', 1.0, 'nominal'): {'energy_J': 2.6378},
    ('open_loop', 1.0, 'nominal'): {'energy_J': 2.6381},
    ('mpc', 1.0, 'random'): {'energy_J': 2.6593},
    ('open_loop', 1.0, 'random'): {'energy_J': 5.8463},
    ('mpc', 1.0, 'impulse'): {'energy_J': 2.6584},
    ('open_loop', 1.0, 'impulse'): {'energy_J': 2.8834},
    ('mpc', 1.0, 'sine'): {'energy_J': 2.7394},
    ('open_loop', 1.0, 'sine'): {'energy_J': 3.4252},
    ('mpc', 0.0, 'nominal'): {'max_swing_rad': 0.0062, 'residual_swing_rad': 0.0057},
    ('open_loop', 0.0, 'nominal'): {'max_swing_rad': 0.0062, 'residual_swing_rad': 0.0062},
    ('mpc', 0.0, 'random'): {'max_swing_rad': 0.0097, 'residual_swing_rad': 0.0056},
    ('open_loop', 0.0, 'random'): {'max_swing_rad': 0.0203, 'residual_swing_rad': 0.0084},
    ('mpc', 0.0, 'impulse'): {'max_swing_rad': 0.0141, 'residual_swing_rad': 0.0068},
    ('open_loop', 0.0, 'impulse'): {'max_swing_rad': 0.0413, 'residual_swing_rad': 0.0238},
    ('mpc', 0.0, 'sine'): {'max_swing_rad': 0.0513, 'residual_swing_rad': 0.0148},
    ('open_loop', 0.0, 'sine'): {'max_swing_rad': 0.0610, 'residual_swing_rad': 0.0245},
    ('mpc', 0.01, 'nominal'): {'objective': 0.0324, 'energy_J': 2.6412, 'max_swing_rad': 0.0060},
    ('open_loop', 0.01, 'nominal'): {'objective': 0.0326, 'energy_J': 2.6437,
                                     'max_swing_rad': 0.0063},
    ('mpc', 0.01, 'random'): {'objective': 0.0364, 'energy_J': 2.6839, 'max_swing_rad': 0.0096,
                              'residual_swing_rad': 0.0057},
    ('open_loop', 0.01, 'random'): {'objective': 0.0787, 'energy_J': 5.8530,
                                    'max_swing_rad': 0.0204, 'residual_swing_rad': 0.0085},
    ('mpc', 0.01, 'impulse'): {'objective': 0.0400, 'energy_J': 2.6818,
                               'max_swing_rad': 0.0133, 'residual_swing_rad': 0.0068},
    ('open_loop', 0.01, 'impulse'): {'objective': 0.0698, 'energy_J': 2.8920,
                                     'max_swing_rad': 0.0413, 'residual_swing_rad': 0.0238},
    ('mpc', 0.01, 'sine'): {'objective': 0.0793, 'energy_J': 2.8483, 'max_swing_rad': 0.0513,
                            'residual_swing_rad': 0.0148},
    ('open_loop', 0.01, 'sine'): {'objective': 0.0946, 'energy_J': 3.4267,
                                  'max_swing_rad': 0.0610, 'residual_swing_rad': 0.0245},
    ('mpc', 0.01, 'rope_change'): {'energy_J': 2.6488, 'max_swing_rad': 0.0060},
    ('mpc', 0.01, 'mass_change'): {'energy_J': 2.6494, 'max_swing_rad': 0.0060},
}


@dataclass(frozen=True)
class Case:
    controller: str
    alpha: float
    scenario: str


def cases() -> list[Case]:
    """Every case of Sec. 5, in the order of the paper."""
    runs = [Case(c, a, s) for a in ALPHAS for s in DISTURBANCES for c in CONTROLLERS]
    return runs + [Case(c, 0.01, s) for s in PARAMETER_CHANGES for c in CONTROLLERS]


def run_case(case: Case, load: Callable[[str], CraneConfig]) -> tuple[dict, Trajectory]:
    """Simulate one case; the record holds the case, the metrics and the controller's report."""
    config = load(case.scenario)
    controller = make_controller(case.controller, config, case.alpha)
    trajectory = simulate(config, controller)
    record = {'controller': case.controller, 'alpha': case.alpha, 'scenario': case.scenario,
              'p_d_m': config.task.p_d,
              **compute_metrics(trajectory, config, case.alpha),
              'planned_energy_J': controller.planned_energy_J}
    reports = controller.reports
    record['softened_steps'] = sum(report.softened for report in reports)
    return record, trajectory


# Issue 11: the smoothing costs at most this fraction of J at each alpha; the nominal
# alpha = 0 max swing with it stays within SMOOTH_SWING_LIMIT [rad].
SMOOTHING_COST_LIMIT = 0.01
SMOOTH_SWING_LIMIT = 0.0057


def smoothing_runs(load: Callable[[str], CraneConfig]) -> list[dict]:
    """Run the nominal MPC at each alpha with the smoothing penalty off and as configured.

    Each record: alpha, then per setting ('off', 'on') J, E, max swing and the sum and the
    largest of |a(i) - a(i-1)| over the K moves (a(0) = 0).
    """
    records = []
    for alpha in ALPHAS:
        record = {'alpha': alpha}
        for setting in ('off', 'on'):
            config = load('nominal')
            if setting == 'off':
                config = replace(config, mpc=replace(config.mpc, smoothing_weight=0.0))
            controller = make_controller('mpc', config, alpha)
            metrics = compute_metrics(simulate(config, controller), config, alpha)
            moves = [r.command for r in controller.reports[:config.control_moves]]
            changes = np.abs(np.diff([0.0, *moves]))
            record[setting] = {'objective': metrics['objective'], 'energy_J': metrics['energy_J'],
                               'max_swing_rad': metrics['max_swing_rad'],
                               'change_sum': float(changes.sum()),
                               'change_max': float(changes.max())}
        records.append(record)
    return records


def smoothing_cost(record: dict) -> float:
    return relative(record['on']['objective'], record['off']['objective'])


def smoothing_table(records: list[dict]) -> str:
    """Markdown: J and the move changes without and with the smoothing penalty, per alpha."""
    lines = ['| alpha | J without | J with | cost | max swing without / with [rad] '
             '| sum of move changes without / with [m/s^2] | largest move change without / '
             'with [m/s^2] |', '| --- | --- | --- | --- | --- | --- | --- |']
    for r in records:
        off, on = r['off'], r['on']
        lines.append(f'| {r["alpha"]:g} | {off["objective"]:.6f} | {on["objective"]:.6f} '
                     f'| {100.0 * smoothing_cost(r):+.2f} % '
                     f'| {off["max_swing_rad"]:.5f} / {on["max_swing_rad"]:.5f} '
                     f'| {off["change_sum"]:.3f} / {on["change_sum"]:.3f} '
                     f'| {off["change_max"]:.3f} / {on["change_max"]:.3f} |')
    return '\n'.join(lines)


def smoothing_checks(records: list[dict]) -> list[tuple[str, bool]]:
    """List the smoothing targets: cost within SMOOTHING_COST_LIMIT, the alpha = 0 swing."""
    checks = [(f'nominal, alpha = {r["alpha"]:g}: the smoothing costs '
               f'{100.0 * smoothing_cost(r):+.2f} % of J <= {100.0 * SMOOTHING_COST_LIMIT:g} %',
               smoothing_cost(r) <= SMOOTHING_COST_LIMIT) for r in records]
    swing = next(r for r in records if r['alpha'] == 0.0)['on']['max_swing_rad']
    checks.append((f'nominal, alpha = 0, smoothed: max swing {swing:.5f} rad <= '
                   f'{SMOOTH_SWING_LIMIT} rad', swing <= SMOOTH_SWING_LIMIT))
    return checks


def smoothing_section(records: list[dict]) -> str:
    """Markdown: the smoothing table and its targets."""
    return '\n'.join([smoothing_table(records), '',
                      *(f'- [{"x" if ok else " "}] {text}'
                        for text, ok in smoothing_checks(records))])


# Set-ups of the comparison with the nonlinear optimum: --set overrides of the nominal task.
OPTIMUM_SETUPS = {
    'nominal': (),
    'heavier crane (M, m x 3)': ('plant.M=21', 'plant.m=3.075'),
    'shorter move (p_d = 0.3 m, T = 3 s)': ('task.p_d=0.3', 'task.T=3'),
}
OPTIMUM_GAP_LIMIT = 0.03    # issue 11: the MPC's J within 3 % of the optimum's


def optimum_runs(load: Callable[[Sequence[str]], CraneConfig]) -> list[dict]:
    """Run the MPC in closed loop and the nonlinear optimum (from its plan) on each set-up.

    ``load`` takes --set overrides of the nominal task. Both J are of runs on the simulated
    crane: the optimum's moves are played back.
    """
    records = []
    for setup, overrides in OPTIMUM_SETUPS.items():
        config = load(overrides)
        for alpha in ALPHAS:
            mpc = compute_metrics(simulate(config, make_controller('mpc', config, alpha)),
                                  config, alpha)
            planner = EnergySwingMpc(config, alpha)
            planner.start((0.0, 0.0, 0.0, 0.0))
            optimum = optimize_moves(config, alpha, planner.plan[1])
            played = compute_metrics(simulate(config, Playback(config, optimum.moves)),
                                     config, alpha)
            records.append({'setup': setup, 'alpha': alpha, 'mpc_objective': mpc['objective'],
                            'mpc_terminal_met': mpc['terminal_met'],
                            'optimum_objective': played['objective'],
                            'optimum_terminal_met': played['terminal_met'],
                            'solver': f'{optimum.message} ({optimum.iterations} iterations)'})
    return records


def optimum_gap(record: dict) -> float:
    return relative(record['mpc_objective'], record['optimum_objective'])


def optimum_table(records: list[dict]) -> str:
    """Markdown: J of the closed-loop MPC beside J of the nonlinear optimum, per set-up."""
    lines = ['| set-up | alpha | J MPC | J optimum | MPC above optimum | terminal met MPC / '
             'optimum | SLSQP |', '| --- | --- | --- | --- | --- | --- | --- |']
    for r in records:
        lines.append(f'| {r["setup"]} | {r["alpha"]:g} | {r["mpc_objective"]:.6f} '
                     f'| {r["optimum_objective"]:.6f} | {100.0 * optimum_gap(r):+.2f} % '
                     f'| {r["mpc_terminal_met"]} / {r["optimum_terminal_met"]} '
                     f'| {r["solver"]} |')
    return '\n'.join(lines)


def optimum_checks(records: list[dict]) -> list[tuple[str, bool]]:
    """List the targets: the MPC's J within OPTIMUM_GAP_LIMIT of the optimum, both arrive."""
    return [(f'{r["setup"]}, alpha = {r["alpha"]:g}: MPC J {100.0 * optimum_gap(r):+.2f} % '
             f'from the optimum, within {100.0 * OPTIMUM_GAP_LIMIT:g} %, terminal met',
             optimum_gap(r) <= OPTIMUM_GAP_LIMIT and r['mpc_terminal_met']
             and r['optimum_terminal_met']) for r in records]


def write_optimum(path: Path, records: list[dict]) -> None:
    text = [
        '# The MPC beside the nonlinear optimum of the same task',
        '',
        'Written by `./crane reproduce --optimum`. J (27) of the MPC in closed loop beside J of '
        'the moves a(1..K) optimized directly on the nonlinear crane with friction '
        "(`crane_core/move_optimum.py`: SLSQP from the MPC's plan at t = 0, the same "
        'constraints), both measured on the simulated crane. The optimum is a local one.',
        '',
        optimum_table(records),
        '',
        *(f'- [{"x" if ok else " "}] {text}' for text, ok in optimum_checks(records)),
    ]
    path.write_text('\n'.join(text) + '\n')


def relative(ours: float, theirs: float) -> float:
    return (ours - theirs) / abs(theirs)


def paper_table(records: list[dict]) -> str:
    """Markdown: each number of the paper beside ours, with the relative difference."""
    lines = ['| alpha | scenario | controller | quantity | paper | ours | difference |',
             '| --- | --- | --- | --- | --- | --- | --- |']
    for record in records:
        key = (record['controller'], record['alpha'], record['scenario'])
        for quantity, theirs in PAPER.get(key, {}).items():
            ours = record[quantity]
            lines.append(f'| {record["alpha"]:g} | {record["scenario"]} | {record["controller"]} '
                         f'| {quantity} | {theirs:.4f} | {ours:.4f} | '
                         f'{100.0 * relative(ours, theirs):+.1f} % |')
    return '\n'.join(lines)


def outcome_table(records: list[dict]) -> str:
    """Markdown: the terminal conditions and the energy the MPC planned against what it spent."""
    lines = ['| alpha | scenario | controller | terminal met | p(T) - p_d [mm] | v(T) [mm/s] '
             '| theta(T) [mrad] | softened periods | planned E [J] | spent E [J] |',
             '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for r in records:
        lines.append(
            f'| {r["alpha"]:g} | {r["scenario"]} | {r["controller"]} | {r["terminal_met"]} '
            f'| {1e3 * (r["final_position_m"] - r["p_d_m"]):+.3f} '
            f'| {1e3 * r["final_velocity_mps"]:+.3f} | {1e3 * r["final_swing_rad"]:+.3f} '
            f'| {r["softened_steps"]} | {r["planned_energy_J"]:.4f} | {r["energy_J"]:.4f} |')
    return '\n'.join(lines)


def find(records: list[dict], controller: str, alpha: float, scenario: str) -> dict:
    return next(r for r in records
                if (r['controller'], r['alpha'], r['scenario']) == (controller, alpha, scenario))


def target_checks(records: list[dict]) -> list[tuple[str, bool]]:
    """List the targets of the MPC issue, each with whether this run meets it."""
    nominal = find(records, 'mpc', 0.01, 'nominal')
    energy = find(records, 'mpc', 1.0, 'nominal')['energy_J']
    checks = [
        (f'nominal, alpha = 0.01: J = {nominal["objective"]:.4f} <= 0.0324 with the terminal '
         f'constraints met', nominal['objective'] <= 0.0324 and nominal['terminal_met']),
        (f'nominal, alpha = 1: E = {energy:.4f} J within 0.5 % of 2.6378 J',
         abs(relative(energy, 2.6378)) <= 0.005),
    ]
    swing = find(records, 'mpc', 0.0, 'nominal')['max_swing_rad']
    checks.append((f'nominal, alpha = 0: max swing {swing:.4f} rad <= 0.0062 rad',
                   swing <= 0.0062))
    for r in records:
        if r['scenario'] != 'nominal' and r['controller'] == 'mpc':
            open_loop = find(records, 'open_loop', r['alpha'], r['scenario'])
            checks.append((f'{r["scenario"]}, alpha = {r["alpha"]:g}: MPC meets the terminal '
                           f'constraints', r['terminal_met']))
            if r['scenario'] in DISTURBANCES or r['scenario'] == 'rope_change':
                checks.append((f'{r["scenario"]}, alpha = {r["alpha"]:g}: open loop misses them',
                               not open_loop['terminal_met']))
            # where the paper's tables give both, the MPC is the better one on each metric
            compared = [q for q in PAPER.get(('mpc', r['alpha'], r['scenario']), {})
                        if q in PAPER.get(('open_loop', r['alpha'], r['scenario']), {})]
            for quantity in compared:
                checks.append((f'{r["scenario"]}, alpha = {r["alpha"]:g}: MPC {quantity} '
                               f'{r[quantity]:.4f} <= open loop {open_loop[quantity]:.4f}',
                               r[quantity] <= open_loop[quantity]))
    return checks


# Table 3 of the paper (Sec. 5.4): p_f [m], theta_s and theta_res [deg], t_s [s], F_a max [N].
TABLE3 = {
    'e2': (0.601, 4.86, 1.59, 14.10, 23.10),
    'tke': (0.597, 3.70, 1.40, 11.68, 14.67),
    'eem': (0.599, 3.19, 0.25, 4.18, 11.32),
    'mpc': (0.6, 0.344, 0.0, 7.0, 1.363),
}
TABLE3_CONTROLLERS = ('mpc', *BASELINE_NAMES)
# The baselines settle after T (the paper's t_s reach 14.1 s): their runs hold this long after
# T instead of metrics.hold_window.
BASELINE_HOLD = 13.0


def run_baseline(controller: str, scenario: str,
                 load: Callable[[str], CraneConfig]) -> tuple[dict, Trajectory]:
    """Simulate one controller over T + BASELINE_HOLD; the record adds whole-run figures."""
    config = load(scenario)
    config = replace(config, metrics=replace(config.metrics, hold_window=BASELINE_HOLD))
    alpha = config.mpc.alpha
    trajectory = simulate(config, make_controller(controller, config, alpha))
    state = trajectory.state
    record = {'controller': controller, 'scenario': scenario, 'alpha': alpha,
              'p_d_m': config.task.p_d, 'run_s': float(trajectory.time[-1]),
              **compute_metrics(trajectory, config, alpha),
              'end_position_m': float(state[-1, 0]),
              'run_max_swing_rad': float(np.max(np.abs(state[:, 2]))),
              'run_energy_J': float(np.sum(trajectory.actuating_force * np.diff(state[:, 0]))),
              'min_speed_mps': float(np.min(state[:, 1])),
              'max_speed_mps': float(np.max(state[:, 1])),
              'within_limits': bool(np.max(np.abs(state[:, 2])) <= config.limits.theta_max)}
    return record, trajectory


def baseline_cases() -> list[tuple[str, str]]:
    """Every (controller, scenario) of the Table 3 section: the MPC and each baseline."""
    return [(c, s) for s in DISTURBANCES for c in TABLE3_CONTROLLERS]


def shown_time(value: float | None, digits: int = 2) -> str:
    return 'never' if value is None else f'{value:.{digits}f}'


def table3(records: list[dict]) -> str:
    """Return Markdown: Table 3's columns on the nominal task, the paper's rows beside."""
    lines = ['| controller | p_f [m] | theta_s [deg] | theta_res [deg] | theta after T [deg] '
             '| t_s [s] | F_a max [N] | inertial F_a max [N] | E [0, T] [J] | E whole run [J] '
             '| v min / max [m/s] | paper: p_f, theta_s, theta_res, t_s, F_a max |',
             '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    for r in (r for r in records if r['scenario'] == 'nominal'):
        paper = TABLE3.get(r['controller'])
        lines.append(
            f'| {r["controller"]} | {r["end_position_m"]:.4f} '
            f'| {math.degrees(r["run_max_swing_rad"]):.3f} '
            f'| {math.degrees(r["residual_swing_rad"]):.3f} '
            f'| {math.degrees(r["residual_swing_after_rad"]):.3f} '
            f'| {shown_time(r["arrival_time_s"])} | {r["max_force_N"]:.3f} '
            f'| {r["max_inertial_force_N"]:.3f} | {r["energy_J"]:.4f} | {r["run_energy_J"]:.4f} '
            f'| {r["min_speed_mps"]:+.3f} / {r["max_speed_mps"]:.3f} '
            f'| {", ".join(f"{x:g}" for x in paper) if paper else "-"} |')
    return '\n'.join(lines)


def disturbance_table(records: list[dict]) -> str:
    """Return Markdown: each controller under each scenario, the figures of the targets."""
    lines = ['| scenario | controller | p(end) - p_d [mm] | max swing [rad] | arrival [s] '
             '| F_a max [N] | E [0, T] [J] |', '| --- | --- | --- | --- | --- | --- | --- |']
    for r in records:
        lines.append(f'| {r["scenario"]} | {r["controller"]} '
                     f'| {1e3 * (r["end_position_m"] - r["p_d_m"]):+.3f} '
                     f'| {r["run_max_swing_rad"]:.4f} | {shown_time(r["arrival_time_s"])} '
                     f'| {r["max_force_N"]:.3f} | {r["energy_J"]:.4f} |')
    return '\n'.join(lines)


def against_mpc(records: list[dict]) -> str:
    """Return Markdown: where each baseline beats (+) or loses to (-) the MPC, by scenario."""
    quantities = (('run_energy_J', 'energy'), ('run_max_swing_rad', 'max swing'),
                  ('arrival_time_s', 'arrival'), ('max_force_N', 'peak force'))
    lines = ['| scenario | controller | ' + ' | '.join(name for _, name in quantities) + ' |',
             '| --- | --- |' + ' --- |' * len(quantities)]
    for r in records:
        if r['controller'] == 'mpc':
            continue
        mpc = next(m for m in records
                   if (m['controller'], m['scenario']) == ('mpc', r['scenario']))
        marks = []
        for key, _ in quantities:
            ours = math.inf if r[key] is None else r[key]
            theirs = math.inf if mpc[key] is None else mpc[key]
            close = math.isclose(ours, theirs, rel_tol=0.01)
            marks.append('=' if close else '+' if ours < theirs else '-')
        lines.append(f'| {r["scenario"]} | {r["controller"]} | ' + ' | '.join(marks) + ' |')
    return '\n'.join(lines)


def baseline_checks(records: list[dict]) -> list[tuple[str, bool]]:
    """List the baseline targets: p_d within 5 mm at the end, the swing within theta_max."""
    checks = []
    for r in records:
        if r['controller'] in BASELINE_NAMES:
            miss = abs(r['end_position_m'] - r['p_d_m'])
            checks.append((f'{r["scenario"]}, {r["controller"]}: |p - p_d| = {1e3 * miss:.2f} mm '
                           f'<= 5 mm at {r["run_s"]:g} s, max swing {r["run_max_swing_rad"]:.4f} '
                           f'rad within theta_max', miss <= 0.005 and r['within_limits']))
    return checks


def baseline_section(records: list[dict]) -> list[str]:
    """Return the Markdown lines of the Table 3 section."""
    return [
        '## Table 3: the MPC beside the baselines',
        '',
        f'Every controller runs over [0, T] and a hold of {BASELINE_HOLD:g} s (not '
        "`metrics.hold_window`: the baselines, and the paper's t_s, settle after T). p_f is "
        'the position at the end of that run; theta_s the largest |theta| over the whole run; '
        "theta_res the paper's mean |theta| over [T - 2 s, T]; 'theta after T' the largest "
        '|theta| after T; t_s `arrival_time_s` (1 mm, 1 mm/s, for good); forces over [0, T]. '
        'The MPC is the alpha = 0.01 one. Gains: `config/crane.yaml`, section `baselines` (the '
        'energy laws tuned by `./crane tune`: Sun & Fang 2012 could not be found).',
        '',
        table3(records),
        '',
        "Our E^2, TKE and EEM are not the paper's: their gains are tuned for the fastest "
        'arrival with the swing within half of theta_max, and friction is compensated, so they '
        "swing less and push less than the paper's rows (which exceed theta_max = 5 deg "
        'nearly, for E^2). A t_s of "never" is a run whose residual swing keeps the trolley '
        'moving by more than 1 mm/s to its end.',
        '',
        '### Targets',
        '',
        *(f'- [{"x" if ok else " "}] {text}' for text, ok in baseline_checks(records)),
        '',
        '### Every scenario',
        '',
        disturbance_table(records),
        '',
        '### Where each baseline beats (+) or loses to (-) the MPC',
        '',
        'Energy over the whole run (the baselines are still moving at T), max swing over the '
        'run, arrival time (never = infinite), peak total force over [0, T]; lower is better, '
        '= within 1 %.',
        '',
        against_mpc(records),
        '',
    ]


def sensor_noise_effect(load_ideal: Callable[[str], CraneConfig],
                        load_sensed: Callable[[str], CraneConfig], alpha: float = 0.01) -> str:
    """Markdown: the MPC given the true state beside the MPC given the estimator's state."""
    lines = ['| scenario | sensing | J | E [J] | max swing [rad] | p(T) - p_d [mm] '
             '| terminal met |', '| --- | --- | --- | --- | --- | --- | --- |']
    for scenario in (*DISTURBANCES, *PARAMETER_CHANGES):
        for label, load in (('true state', load_ideal), ('sensors + estimator', load_sensed)):
            config = load(scenario)
            metrics = compute_metrics(simulate(config, make_controller('mpc', config, alpha)),
                                      config, alpha)
            lines.append(f'| {scenario} | {label} | {metrics["objective"]:.5f} '
                         f'| {metrics["energy_J"]:.4f} | {metrics["max_swing_rad"]:.5f} '
                         f'| {1e3 * (metrics["final_position_m"] - config.task.p_d):+.3f} '
                         f'| {metrics["terminal_met"]} |')
    return '\n'.join(lines)


def preparation_cost(load: Callable[[str], CraneConfig]) -> str:
    """Markdown: the MPC in the paper's zero-delay setting beside commands prepared ahead.

    Zero delay (``timing.prepare_ahead: false``): the command for t_k comes from the state at
    t_k and acts at once, which a real computer cannot do. Prepared: it comes from the state
    at t_(k-1) predicted to t_k by (14), a period early. Nominal at every alpha, and the
    disturbed and changed cases at alpha = 0.01.
    """
    lines = ['| scenario | alpha | J zero delay | J prepared | cost | p(T) - p_d [mm] zero '
             'delay / prepared | terminal met |', '| --- | --- | --- | --- | --- | --- | --- |']
    cases = [('nominal', alpha) for alpha in ALPHAS] + [
        (scenario, 0.01) for scenario in (*DISTURBANCES[1:], *PARAMETER_CHANGES)]
    for scenario, alpha in cases:
        runs = []
        for prepared in (False, True):
            config = load(scenario)
            config = replace(config, timing=replace(config.timing, prepare_ahead=prepared))
            runs.append((compute_metrics(simulate(config, make_controller('mpc', config, alpha)),
                                         config, alpha), config))
        (zero, config), (ahead, _) = runs
        misses = ' / '.join(f'{1e3 * (m["final_position_m"] - config.task.p_d):+.3f}'
                            for m, _ in runs)
        lines.append(f'| {scenario} | {alpha:g} | {zero["objective"]:.5f} '
                     f'| {ahead["objective"]:.5f} '
                     f'| {100 * relative(ahead["objective"], zero["objective"]):+.2f} % '
                     f'| {misses} | {zero["terminal_met"]} / {ahead["terminal_met"]} |')
    return '\n'.join(lines)


def write_tables(path: Path, records: list[dict], smoothing: str,
                 baseline_records: list[dict], noise_table: str, preparation: str) -> None:
    checks = target_checks(records)
    text = [
        '# Sec. 5 of the paper reproduced',
        '',
        'Written by `./crane reproduce`. Our batch closed-loop runs (nonlinear plant with '
        'friction, integrated every t_0 = 0.5 ms; the controller is given the true state every '
        't_c = 0.1 s, as in the paper, and prepares each command a period ahead, '
        '`timing.prepare_ahead`) beside the numbers the paper reports. Differences are '
        '(ours - paper) / paper.',
        '',
        '## Targets',
        '',
        *(f'- [{"x" if ok else " "}] {text}' for text, ok in checks),
        '',
        '## The paper beside us',
        '',
        paper_table(records),
        '',
        '## Terminal conditions and energy',
        '',
        'Planned E is the energy of the plan made at t = 0 (what the controller predicts, '
        'with its convex friction model); spent E is what the actuating force did on the '
        'nonlinear plant over [0, T].',
        '',
        outcome_table(records),
        '',
        '## The smoothing penalty',
        '',
        'Nominal move, MPC in closed loop, with the penalty on acceleration changes off and '
        'at its configured weight (`mpc.smoothing_weight`, relative to the scale of J at each '
        'alpha). Cost is (J with - J without) / J without; move changes are over the K moves.',
        '',
        smoothing,
        '',
        '## Sensor noise',
        '',
        'The MPC (alpha = 0.01) given the true state, as above and in the paper, and given the '
        "state estimator's output from the default sensor model (`sensing` in config/crane.yaml: "
        '0.1 mm encoder, 0.2 mrad swing noise, 200 Hz), the default of `./crane simulate` and '
        '`./crane run`.',
        '',
        noise_table,
        '',
        '## Commands prepared a period ahead',
        '',
        "The paper's zero-delay setting, where the command for t_k is computed from the state "
        'at t_k and acts at once, beside ours, where it is computed during the period before '
        'from the state predicted to t_k (so that it is at the drive on time on a real '
        'computer). Cost is (J prepared - J zero delay) / J zero delay; true state.',
        '',
        preparation,
        '',
        *baseline_section(baseline_records),
        '## Where we differ from the paper, and why',
        '',
        DIFFERENCES,
    ]
    path.write_text('\n'.join(text) + '\n')


DIFFERENCES = """\
- Disturbances: the paper gives their sizes only in its Fig. 3, which we do not have; ours are
  in `config/crane.yaml` with the reasons for them. The disturbed cases therefore compare in
  kind (who meets the terminal constraints, who spends more), not number for number. The
  paper's open-loop energies under disturbance (5.85 J random) imply much larger pushes than
  its swing numbers do; no one set of magnitudes reproduces both.
- Terminal swing: (29) asks theta(K - 1) = theta(K) = 0, which stops the payload only if the
  last move is zero; we impose Principle 1 (6) instead, theta(K) = theta'(K) = 0, so the
  payload is at rest at T and stays so (`residual_swing_after_rad` above), where the paper's
  condition can leave it swinging.
- Energy: we count E = integral F_a v dt exactly (work of a force held over each 0.5 ms
  sample), braking negative. The MPC plans with friction whose Coulomb term is f_r0 sign(v)
  (the xi -> 0 limit of tanh, which makes the problem convex); the planned and spent columns
  above measure that approximation.
- Max swing at alpha = 0: our MPC and open loop both hold the swing on a plateau at the
  smallest value that still reaches p_d in time; the paper's 0.0062 rad is slightly above it.
- Parameter changes are measured by default (`sensing.parameter_changes: measured`: a
  rope-length encoder and a load cell), as the paper's MPC "adapts" to them. The drive then
  knows the heavier payload too, so even the open loop plays its plan back accurately in
  `mass_change` (the linear model (9) has no mass in it); the rope change still throws it off.
  `--set sensing.parameter_changes=unknown` keeps the nominal values everywhere.
- Residual swing: the paper's is the mean |theta| over [T - 2 s, T]; `residual_swing_rad` is
  that one, `residual_swing_after_rad` the largest |theta| in the hold after T."""


def write_results(path: Path, records: list[dict]) -> None:
    path.write_text(json.dumps(records, indent=2) + '\n')
