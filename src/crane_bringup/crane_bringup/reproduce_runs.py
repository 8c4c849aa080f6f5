"""The batch runs of ``./crane reproduce``: every case of Sec. 5, Table 3's, and our additions.

Each takes ``load(scenario)``, the configuration of a case, and returns plain records.
"""

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from crane_core.config import CraneConfig, replace
from crane_core.metrics import BASELINE_HOLD_S, compute_metrics
from crane_core.move_optimum import optimize_moves, Playback
from crane_core.mpc import EnergySwingMpc
from crane_core.registry import BASELINE_NAMES, make_controller
from crane_core.simulation import simulate, Trajectory

ALPHAS = (1.0, 0.0, 0.01)
DISTURBANCES = ('nominal', 'random', 'impulse', 'sine')
PARAMETER_CHANGES = ('rope_change', 'mass_change')
CONTROLLERS = ('mpc', 'open_loop')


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


# Set-ups of the comparison with the nonlinear optimum: --set overrides of the nominal task.
OPTIMUM_SETUPS = {
    'nominal': (),
    'heavier crane (M, m x 3)': ('plant.M=21', 'plant.m=3.075'),
    'shorter move (p_d = 0.3 m, T = 3 s)': ('task.p_d=0.3', 'task.T=3'),
}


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


TABLE3_CONTROLLERS = ('mpc', *BASELINE_NAMES)


def run_baseline(controller: str, scenario: str,
                 load: Callable[[str], CraneConfig]) -> tuple[dict, Trajectory]:
    """Simulate one controller over T + BASELINE_HOLD_S; the record adds whole-run figures."""
    config = load(scenario)
    config = replace(config, metrics=replace(config.metrics, hold_window=BASELINE_HOLD_S))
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


def mpc_metrics(config: CraneConfig, alpha: float) -> dict:
    return compute_metrics(simulate(config, make_controller('mpc', config, alpha)), config,
                           alpha)


def noise_runs(load_ideal: Callable[[str], CraneConfig],
               load_sensed: Callable[[str], CraneConfig], alpha: float = 0.01) -> list[dict]:
    """Run the MPC given the true state and given the estimator's, per scenario."""
    records = []
    for scenario in (*DISTURBANCES, *PARAMETER_CHANGES):
        for label, load in (('true state', load_ideal), ('sensors + estimator', load_sensed)):
            config = load(scenario)
            records.append({'scenario': scenario, 'sensing': label, 'p_d_m': config.task.p_d,
                            **mpc_metrics(config, alpha)})
    return records


def preparation_runs(load: Callable[[str], CraneConfig]) -> list[dict]:
    """Run the MPC in the paper's zero-delay setting and with commands prepared a period ahead.

    Zero delay (``timing.prepare_ahead: false``): the command for t_k comes from the state at
    t_k and acts at once, which a real computer cannot do. Prepared: it comes from the state
    at t_(k-1) predicted to t_k by (14), a period early. Nominal at every alpha, and the
    disturbed and changed cases at alpha = 0.01.
    """
    records = []
    for scenario, alpha in [('nominal', alpha) for alpha in ALPHAS] + [
            (scenario, 0.01) for scenario in (*DISTURBANCES[1:], *PARAMETER_CHANGES)]:
        record = {'scenario': scenario, 'alpha': alpha}
        for setting, prepared in (('zero_delay', False), ('prepared', True)):
            config = load(scenario)
            config = replace(config, timing=replace(config.timing, prepare_ahead=prepared))
            record[setting] = {'p_d_m': config.task.p_d, **mpc_metrics(config, alpha)}
        records.append(record)
    return records
