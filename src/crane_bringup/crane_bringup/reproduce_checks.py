"""The targets of ``./crane reproduce``: each a sentence with the figure and whether it holds."""

from crane_bringup.reproduce_paper import PAPER
from crane_bringup.reproduce_runs import DISTURBANCES
from crane_core.registry import BASELINE_NAMES

# Issue 11: the smoothing costs at most this fraction of J at each alpha; the nominal
# alpha = 0 max swing with it stays within SMOOTH_SWING_LIMIT [rad].
SMOOTHING_COST_LIMIT = 0.01
SMOOTH_SWING_LIMIT = 0.0057
OPTIMUM_GAP_LIMIT = 0.03    # issue 11: the MPC's J within 3 % of the optimum's


def relative(ours: float, theirs: float) -> float:
    return (ours - theirs) / abs(theirs)


def smoothing_cost(record: dict) -> float:
    return relative(record['on']['objective'], record['off']['objective'])


def smoothing_checks(records: list[dict]) -> list[tuple[str, bool]]:
    """List the smoothing targets: cost within SMOOTHING_COST_LIMIT, the alpha = 0 swing."""
    checks = [(f'nominal, alpha = {r["alpha"]:g}: the smoothing costs '
               f'{100.0 * smoothing_cost(r):+.2f} % of J <= {100.0 * SMOOTHING_COST_LIMIT:g} %',
               smoothing_cost(r) <= SMOOTHING_COST_LIMIT) for r in records]
    swing = next(r for r in records if r['alpha'] == 0.0)['on']['max_swing_rad']
    checks.append((f'nominal, alpha = 0, smoothed: max swing {swing:.5f} rad <= '
                   f'{SMOOTH_SWING_LIMIT} rad', swing <= SMOOTH_SWING_LIMIT))
    return checks


def optimum_gap(record: dict) -> float:
    return relative(record['mpc_objective'], record['optimum_objective'])


def optimum_checks(records: list[dict]) -> list[tuple[str, bool]]:
    """List the targets: the MPC's J within OPTIMUM_GAP_LIMIT of the optimum, both arrive."""
    return [(f'{r["setup"]}, alpha = {r["alpha"]:g}: MPC J {100.0 * optimum_gap(r):+.2f} % '
             f'from the optimum, within {100.0 * OPTIMUM_GAP_LIMIT:g} %, terminal met',
             optimum_gap(r) <= OPTIMUM_GAP_LIMIT and r['mpc_terminal_met']
             and r['optimum_terminal_met']) for r in records]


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
