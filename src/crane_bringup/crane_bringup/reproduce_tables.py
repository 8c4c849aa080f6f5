"""The Markdown of ``./crane reproduce``: its tables, and tables.md and optimum.md from templates.

The prose around the tables is in templates/ (reproduce_tables.md, reproduce_optimum.md).
"""

import math
from pathlib import Path
from string import Template

from crane_bringup.reproduce_checks import (baseline_checks, optimum_checks, optimum_gap,
                                            relative, smoothing_checks, smoothing_cost,
                                            target_checks)
from crane_bringup.reproduce_paper import PAPER, TABLE3
from crane_bringup.tables import markdown
from crane_core.metrics import BASELINE_HOLD_S

TEMPLATES = Path(__file__).parent / 'templates'


def shown_time(value: float | None, digits: int = 2) -> str:
    return 'never' if value is None else f'{value:.{digits}f}'


def percent(fraction: float, digits: int = 2) -> str:
    return f'{100.0 * fraction:+.{digits}f} %'


def checklist(checks: list[tuple[str, bool]]) -> str:
    """Markdown: each target as a ticked or open box."""
    return '\n'.join(f'- [{"x" if ok else " "}] {text}' for text, ok in checks)


def smoothing_table(records: list[dict]) -> str:
    """J and the move changes without and with the smoothing penalty, per alpha."""
    return markdown(
        ('alpha', 'J without', 'J with', 'cost', 'max swing without / with [rad]',
         'sum of move changes without / with [m/s^2]',
         'largest move change without / with [m/s^2]'),
        [(r['alpha'], r['off']['objective'], r['on']['objective'], percent(smoothing_cost(r)),
          f'{r["off"]["max_swing_rad"]:.5f} / {r["on"]["max_swing_rad"]:.5f}',
          f'{r["off"]["change_sum"]:.3f} / {r["on"]["change_sum"]:.3f}',
          f'{r["off"]["change_max"]:.3f} / {r["on"]["change_max"]:.3f}') for r in records],
        ('g', '.6f', '.6f', '', '', '', ''))


def optimum_table(records: list[dict]) -> str:
    """J of the closed-loop MPC beside J of the nonlinear optimum, per set-up."""
    return markdown(
        ('set-up', 'alpha', 'J MPC', 'J optimum', 'MPC above optimum',
         'terminal met MPC / optimum', 'SLSQP'),
        [(r['setup'], r['alpha'], r['mpc_objective'], r['optimum_objective'],
          percent(optimum_gap(r)), f'{r["mpc_terminal_met"]} / {r["optimum_terminal_met"]}',
          r['solver']) for r in records], ('', 'g', '.6f', '.6f', '', '', ''))


def paper_table(records: list[dict]) -> str:
    """Each number of the paper beside ours, with the relative difference."""
    return markdown(
        ('alpha', 'scenario', 'controller', 'quantity', 'paper', 'ours', 'difference'),
        [(r['alpha'], r['scenario'], r['controller'], quantity, theirs, r[quantity],
          percent(relative(r[quantity], theirs), 1))
         for r in records
         for quantity, theirs in PAPER.get((r['controller'], r['alpha'], r['scenario']),
                                           {}).items()],
        ('g', '', '', '', '.4f', '.4f', ''))


def outcome_table(records: list[dict]) -> str:
    """Return the terminal conditions, and the energy the MPC planned against what it spent."""
    return markdown(
        ('alpha', 'scenario', 'controller', 'terminal met', 'p(T) - p_d [mm]', 'v(T) [mm/s]',
         'theta(T) [mrad]', 'softened periods', 'planned E [J]', 'spent E [J]'),
        [(r['alpha'], r['scenario'], r['controller'], r['terminal_met'],
          1e3 * (r['final_position_m'] - r['p_d_m']), 1e3 * r['final_velocity_mps'],
          1e3 * r['final_swing_rad'], r['softened_steps'], r['planned_energy_J'],
          r['energy_J']) for r in records],
        ('g', '', '', '', '+.3f', '+.3f', '+.3f', 'd', '.4f', '.4f'))


def table3(records: list[dict]) -> str:
    """Table 3's columns on the nominal task, the paper's rows beside."""
    def paper_row(controller: str) -> str:
        return ', '.join(f'{x:g}' for x in TABLE3[controller]) if controller in TABLE3 else '-'
    return markdown(
        ('controller', 'p_f [m]', 'theta_s [deg]', 'theta_res [deg]', 'theta after T [deg]',
         't_s [s]', 'F_a max [N]', 'inertial F_a max [N]', 'E [0, T] [J]', 'E whole run [J]',
         'v min / max [m/s]', 'paper: p_f, theta_s, theta_res, t_s, F_a max'),
        [(r['controller'], r['end_position_m'], math.degrees(r['run_max_swing_rad']),
          math.degrees(r['residual_swing_rad']), math.degrees(r['residual_swing_after_rad']),
          shown_time(r['arrival_time_s']), r['max_force_N'], r['max_inertial_force_N'],
          r['energy_J'], r['run_energy_J'],
          f'{r["min_speed_mps"]:+.3f} / {r["max_speed_mps"]:.3f}', paper_row(r['controller']))
         for r in records if r['scenario'] == 'nominal'],
        ('', '.4f', '.3f', '.3f', '.3f', '', '.3f', '.3f', '.4f', '.4f', '', ''))


def disturbance_table(records: list[dict]) -> str:
    """Each controller under each scenario, the figures of the targets."""
    return markdown(
        ('scenario', 'controller', 'p(end) - p_d [mm]', 'max swing [rad]', 'arrival [s]',
         'F_a max [N]', 'E [0, T] [J]'),
        [(r['scenario'], r['controller'], 1e3 * (r['end_position_m'] - r['p_d_m']),
          r['run_max_swing_rad'], shown_time(r['arrival_time_s']), r['max_force_N'],
          r['energy_J']) for r in records],
        ('', '', '+.3f', '.4f', '', '.3f', '.4f'))


def against_mpc(records: list[dict]) -> str:
    """Where each baseline beats (+) or loses to (-) the MPC, by scenario (= within 1 %)."""
    quantities = (('run_energy_J', 'energy'), ('run_max_swing_rad', 'max swing'),
                  ('arrival_time_s', 'arrival'), ('max_force_N', 'peak force'))

    def mark(ours: float | None, theirs: float | None) -> str:
        ours, theirs = (math.inf if x is None else x for x in (ours, theirs))
        return '=' if math.isclose(ours, theirs, rel_tol=0.01) else '+' if ours < theirs else '-'
    mpc = {r['scenario']: r for r in records if r['controller'] == 'mpc'}
    return markdown(('scenario', 'controller', *(name for _, name in quantities)),
                    [(r['scenario'], r['controller'],
                      *(mark(r[key], mpc[r['scenario']][key]) for key, _ in quantities))
                     for r in records if r['controller'] != 'mpc'])


def noise_table(records: list[dict]) -> str:
    """Return the MPC given the true state beside the MPC given the estimator's state."""
    return markdown(
        ('scenario', 'sensing', 'J', 'E [J]', 'max swing [rad]', 'p(T) - p_d [mm]',
         'terminal met'),
        [(r['scenario'], r['sensing'], r['objective'], r['energy_J'], r['max_swing_rad'],
          1e3 * (r['final_position_m'] - r['p_d_m']), r['terminal_met']) for r in records],
        ('', '', '.5f', '.4f', '.5f', '+.3f', ''))


def preparation_table(records: list[dict]) -> str:
    """Return the MPC's J in the zero-delay setting beside commands prepared a period ahead."""
    def miss(metrics: dict) -> str:
        return f'{1e3 * (metrics["final_position_m"] - metrics["p_d_m"]):+.3f}'
    return markdown(
        ('scenario', 'alpha', 'J zero delay', 'J prepared', 'cost',
         'p(T) - p_d [mm] zero delay / prepared', 'terminal met'),
        [(r['scenario'], r['alpha'], r['zero_delay']['objective'], r['prepared']['objective'],
          percent(relative(r['prepared']['objective'], r['zero_delay']['objective'])),
          f'{miss(r["zero_delay"])} / {miss(r["prepared"])}',
          f'{r["zero_delay"]["terminal_met"]} / {r["prepared"]["terminal_met"]}')
         for r in records], ('', 'g', '.5f', '.5f', '', '', ''))


def fill(template: str, **parts: str) -> str:
    return Template((TEMPLATES / template).read_text()).substitute(parts)


def write_tables(path: Path, records: list[dict], smoothing: list[dict],
                 baseline_records: list[dict], noise: list[dict],
                 preparation: list[dict]) -> None:
    """Write tables.md: the targets, the paper beside us, and our additions."""
    path.write_text(fill(
        'reproduce_tables.md', targets=checklist(target_checks(records)),
        paper=paper_table(records), outcome=outcome_table(records),
        smoothing=smoothing_table(smoothing), smoothing_targets=checklist(
            smoothing_checks(smoothing)), noise=noise_table(noise),
        preparation=preparation_table(preparation), hold=f'{BASELINE_HOLD_S:g}',
        table3=table3(baseline_records), baseline_targets=checklist(
            baseline_checks(baseline_records)), disturbances=disturbance_table(baseline_records),
        against_mpc=against_mpc(baseline_records)))


def write_optimum(path: Path, records: list[dict]) -> None:
    path.write_text(fill('reproduce_optimum.md', table=optimum_table(records),
                         targets=checklist(optimum_checks(records))))
