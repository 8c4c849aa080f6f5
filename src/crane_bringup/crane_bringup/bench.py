"""Solve-time benchmark of the MPC: OSQP and DAQP each in the loop; Clarabel on the same QPs.

Each of the MPC's solvers (``mpc.solver``) runs every case in the loop; DAQP's time counts
its condensing. Clarabel solves the QPs of the configured solver's run. The bound on a
period's iterations (``mpc.period_iterations``) is measured by how many periods reach it
and by J against a run with a generous bound.
"""

from itertools import product
import time as clock
from typing import Callable

import clarabel
import numpy as np
from scipy import sparse

from crane_bringup.progress import bar
from crane_bringup.tables import plain
from crane_core.config import CraneConfig, MPC_SOLVERS, replace
from crane_core.metrics import compute_metrics
from crane_core.mpc import EnergySwingMpc
from crane_core.mpc_qp import RecordedQp, solve_passing_interrupts, SOLVED
from crane_core.simulation import simulate

SCENARIOS = ('nominal', 'random', 'impulse', 'sine', 'rope_change', 'mass_change')
ALPHAS = (1.0, 0.0, 0.01)
SOLVERS = (*MPC_SOLVERS, 'clarabel')
GENEROUS_BOUND = 100          # times mpc.period_iterations: a bound that never binds


def clarabel_solve(qp: RecordedQp) -> tuple[float, str, float]:
    """Solve an OSQP-form QP (low <= A z <= high) with Clarabel: objective, status, seconds."""
    equal = qp.low == qp.high
    upper = ~equal & np.isfinite(qp.high)
    lower = ~equal & np.isfinite(qp.low)
    a = sparse.vstack([qp.a[equal], qp.a[upper], -qp.a[lower]]).tocsc()
    b = np.concatenate([qp.high[equal], qp.high[upper], -qp.low[lower]])
    cones = [clarabel.ZeroConeT(int(equal.sum())),
             clarabel.NonnegativeConeT(int(upper.sum() + lower.sum()))]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    started = clock.perf_counter()
    solution = clarabel.DefaultSolver(qp.p_upper, qp.q, a, b, cones, settings).solve()
    return solution.obj_val, str(solution.status), clock.perf_counter() - started


def distribution(seconds: list[float]) -> dict:
    milliseconds = 1e3 * np.asarray(seconds)
    return {'median_ms': float(np.median(milliseconds)),
            'p99_ms': float(np.percentile(milliseconds, 99)),
            'max_ms': float(np.max(milliseconds))}


def closed_loop(config: CraneConfig, alpha: float, record: bool):
    """Run the MPC; return it (QPs kept when ``record``), its periods after the start and J."""
    mpc = EnergySwingMpc(config, alpha)
    mpc.record_qps = record
    trajectory = simulate(config, mpc)
    periods = [r for r in mpc.reports if r.status != 'hold'][1:]  # [0]: start of move
    return mpc, periods, compute_metrics(trajectory, config, alpha)['objective']


def bound_cost(config: CraneConfig, alpha: float, bounded_j: float) -> dict:
    """J of the same run with a generous bound, and what the configured bound costs."""
    generous = replace(config, mpc=replace(
        config.mpc, period_iterations=GENEROUS_BOUND * config.mpc.period_iterations))
    _, periods, j = closed_loop(generous, alpha, record=False)
    return {'J': bounded_j, 'J_generous': j, 'J_cost': bounded_j - j,
            'generous_iterations_max': max(r.iterations for r in periods)}


def run(load: Callable[[str], CraneConfig], scenarios=SCENARIOS, alphas=ALPHAS) -> dict:
    """Run the MPC on every scenario and alpha with each solver; Clarabel on the QPs."""
    times = {name: [] for name in SOLVERS}
    iterations, not_solved, softened, bound_reached = [], 0, 0, 0
    gaps, failures = [], [0, 0]    # Clarabel: not solved, of which the MPC's solver solved
    per_case = []
    configured = load(scenarios[0]).mpc.solver
    for scenario, alpha in bar(list(product(scenarios, alphas)), 'bench', unit='case'):
        first = {name: len(values) for name, values in times.items()}
        config = load(scenario)
        for solver in MPC_SOLVERS:
            if solver != configured:
                other = replace(config, mpc=replace(config.mpc, solver=solver))
                times[solver] += [r.solve_time_s
                                  for r in closed_loop(other, alpha, record=False)[1]]
        mpc, periods, j = closed_loop(config, alpha, record=True)
        times[configured] += [r.solve_time_s for r in periods]
        iterations += [r.iterations for r in periods]
        not_solved += sum(r.status not in SOLVED for r in periods)
        softened += sum(r.softened for r in periods)
        case_bound = sum(r.bound_reached for r in periods)
        bound_reached += case_bound
        for qp in mpc.qp.qp_log:
            objective, status, seconds = clarabel_solve(qp)
            times['clarabel'].append(seconds)
            compare(gaps, failures, qp, objective, status == 'Solved')
        per_case.append({'scenario': scenario, 'alpha': alpha,
                         **{name: distribution(values[first[name]:])
                            for name, values in times.items()},
                         'iterations_max': int(np.max(iterations[first[configured]:])),
                         'bound_reached': case_bound, **bound_cost(config, alpha, j)})
    return {
        'solver': configured,
        'periods': len(times[configured]),
        'qps': len(times['clarabel']),
        'period_iterations': load(scenarios[0]).mpc.period_iterations,
        **{name: distribution(times[name]) for name in MPC_SOLVERS},
        'loop': {'iterations_median': float(np.median(iterations)),
                 'iterations_max': int(np.max(iterations)), 'periods_not_solved': not_solved,
                 'periods_softened': softened, 'periods_bound_reached': bound_reached},
        'clarabel': {**distribution(times['clarabel']), 'qps_not_solved': failures[0],
                     'qps_not_solved_but_solved': failures[1]},
        'objective_gap': gap_summary(gaps),
        'per_case': per_case,
        'terminal_map_condition': terminal_map_conditioning(load('nominal')),
        'scaling_effect': scaling_effect(load('nominal')),
    }


def compare(gaps: list, failures: list, qp: RecordedQp, objective: float, solved: bool):
    """Add the relative objective gap to the MPC solver's, or count a QP Clarabel did not solve."""
    if not solved:
        failures[0] += 1
        failures[1] += qp.status in SOLVED
    elif qp.status in SOLVED:
        gaps.append(abs(qp.objective - objective) / max(abs(objective), 1e-12))


def gap_summary(gaps: list[float]) -> dict:
    gaps = np.asarray(gaps)
    return {'median': float(np.median(gaps)), 'max': float(np.max(gaps)),
            'qps_over_1e-3': int(np.sum(gaps > 1e-3))}


def format_report(result: dict) -> str:
    osqp, loop, configured = result['osqp'], result['loop'], result['solver']
    keys = ('median_ms', 'p99_ms', 'max_ms')
    solvers = plain(('solver', 'median ms', 'p99 ms', 'max ms', 'ratio to OSQP: median',
                     'p99', 'max'),
                    [(name, *(result[name][key] for key in keys),
                      *(result[name][key] / osqp[key] for key in keys)) for name in SOLVERS],
                    formats=('', *['.3f'] * 3, *['.2f'] * 3))
    cases = plain(('scenario', 'alpha', *(f'{name} median/max ms' for name in SOLVERS),
                   'max iter', 'bound hit', 'J', 'J generous', 'cost'),
                  [(case['scenario'], case['alpha'],
                    *(f'{case[name]["median_ms"]:.3f}/{case[name]["max_ms"]:.2f}'
                      for name in SOLVERS), case['iterations_max'], case['bound_reached'],
                    case['J'], case['J_generous'], case['J_cost'])
                   for case in result['per_case']],
                  formats=('', 'g', '', '', '', 'd', 'd', '.5f', '.5f', '.1e'))
    gap = result['objective_gap']
    return '\n'.join([
        f'{result["periods"]} control periods ({result["qps"]} QPs) over '
        f'{", ".join(SCENARIOS)} x alpha in {ALPHAS}; times per period of each MPC solver '
        f'in the loop (DAQP: with its condensing), Clarabel per QP of the {configured} '
        f'runs (mpc.solver: {configured}):', solvers,
        f'{configured} iterations per period: median {loop["iterations_median"]:.0f}, '
        f'max {loop["iterations_max"]}; periods not solved: {loop["periods_not_solved"]}, '
        f'softened: {loop["periods_softened"]}, reached the bound of '
        f'{result["period_iterations"]} iterations: {loop["periods_bound_reached"]}',
        f'objective, {configured} against clarabel: median relative gap '
        f'{gap["median"]:.1e}, max {gap["max"]:.1e}, QPs over 1e-3: '
        f'{gap["qps_over_1e-3"]}; QPs clarabel did not solve: '
        f'{result["clarabel"]["qps_not_solved"]}, of which {configured} solved '
        f'{result["clarabel"]["qps_not_solved_but_solved"]}',
        'formulation: condition number of the map from the last N moves to x(K): '
        + ', '.join(f'N = {n}: {c:.3g}' for n, c in result['terminal_map_condition'].items()),
        'OSQP iterations, cold, first QP of the nominal move: ' + ', '.join(
            f'{name}: {iterations} ({status})' for name, (iterations, status)
            in result['scaling_effect'].items()),
        f'per case: median / max ms of each solver; {configured} iterations; the bound: '
        'periods that reached it, J with it and with a generous one', cases])


def terminal_map_conditioning(config: CraneConfig, moves_left=(4, 6, 8, 20)) -> dict:
    """Condition number of the map from the last N moves to x(K), in the QP's units."""
    from crane_core.linear_model import prediction
    swing_unit = config.limits.a_max / config.plant.g
    units = np.diag([1.0, 1.0, 1.0 / swing_unit, 1.0 / swing_unit])
    result = {}
    for count in moves_left:
        forced = prediction(config.plant.l, config.plant.g, config.timing.t_c, count).forced[-1]
        singular = np.linalg.svd(units @ forced, compute_uv=False)
        result[count] = float(singular[0] / singular[-1])
    return result


def scaling_effect(config: CraneConfig, tolerances=(1e-5, 1e-7)) -> dict:
    """OSQP iterations, cold, on the first QP of the nominal move: as posed, and unscaled."""
    import osqp
    mpc = EnergySwingMpc(replace(config, mpc=replace(config.mpc, solver='osqp')))
    mpc.record_qps = True
    mpc.start((0.0, 0.0, 0.0, 0.0))
    qp, problem = mpc.qp.qp_log[0], mpc.qp
    variable, row = problem.variable_scale, problem.row_scale
    raw = {'p': sparse.diags(1.0 / variable) @ qp.p_upper @ sparse.diags(1.0 / variable),
           'q': qp.q / variable,
           'a': sparse.diags(1.0 / row) @ qp.a @ sparse.diags(1.0 / variable),
           'l': qp.low / row, 'u': qp.high / row}
    result = {}
    for tolerance in tolerances:
        for name, (p, q, a, low, high) in (
                ('scaled', (qp.p_upper, qp.q, qp.a, qp.low, qp.high)),
                ('unscaled', (sparse.triu(raw['p'], format='csc'), raw['q'],
                              raw['a'].tocsc(), raw['l'], raw['u']))):
            solver = osqp.OSQP()
            solver.setup(p, q, a, low, high, eps_abs=tolerance, eps_rel=tolerance,
                         max_iter=50000, verbose=False)
            info = solve_passing_interrupts(solver).info
            result[f'{name} {tolerance:g}'] = (info.iter, info.status)
    return result
