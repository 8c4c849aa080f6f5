import signal
import types

import numpy as np
import osqp
import pytest

from crane_core.config import ConfigError, load_config
from crane_core.controller import InfeasibleTaskError
from crane_core.linear_model import prediction
from crane_core.metrics import compute_metrics
from crane_core.mpc import EnergySwingMpc, OpenLoopPlan
from crane_core.mpc_qp import solve_passing_interrupts, SOLVED, TERMINAL_CONDITIONS
from crane_core.simulation import simulate


def run(config, controller_class=EnergySwingMpc, **kwargs):
    controller = controller_class(config, **kwargs)
    trajectory = simulate(config, controller)
    return controller, trajectory, compute_metrics(trajectory, config, controller_alpha(
        controller, config))


def controller_alpha(controller, config):
    return getattr(controller, 'alpha', config.mpc.alpha)


@pytest.fixture(scope='module')
def nominal_runs(base_config):
    """Run the nominal MPC for each alpha of Sec. 5 (shared: each takes a fraction of a s)."""
    runs = {}
    for alpha in (1.0, 0.0, 0.01):
        config = load_config(base_config, overrides=[f'mpc.alpha={alpha}', 'sensing.ideal=true'])
        runs[alpha] = (config, *run(config))
    return runs


def test_nominal_numbers_of_the_paper(nominal_runs):
    # Regression values: a wrong model, friction or objective moves them out of these bands.
    _, _, _, energy_run = nominal_runs[1.0]
    assert energy_run['energy_J'] == pytest.approx(2.6378, rel=0.005)     # paper, alpha = 1
    _, _, _, swing_run = nominal_runs[0.0]
    # Travelling 0.6 m in 7 s at |a| <= g theta needs theta >= 2.4 / (49 g) = 0.0050 rad.
    assert 0.0050 <= swing_run['max_swing_rad'] <= 0.0062               # paper: 0.0062
    _, _, _, both = nominal_runs[0.01]
    assert 0.030 <= both['objective'] <= 0.0324                          # paper: 0.0324
    for alpha, (_, _, _, metrics) in nominal_runs.items():
        assert metrics['terminal_met'], alpha
        assert metrics['residual_swing_after_rad'] < 1e-3, alpha


def test_a_command_exists_at_every_period_finite_and_within_limits(nominal_runs):
    for config, mpc, trajectory, _ in nominal_runs.values():
        periods = round((config.task.T + config.metrics.hold_window) / config.timing.t_c)
        assert len(mpc.reports) == periods
        commands = np.array([r.command for r in mpc.reports])
        assert np.all(np.isfinite(commands))
        assert np.max(np.abs(commands)) <= config.limits.a_max
        moving = [r for r in mpc.reports if r.status != 'hold']
        assert len(moving) == config.control_moves          # including the last move
        assert all(r.status in SOLVED for r in moving)


@pytest.mark.parametrize('alpha', [0.0, 0.01, 1.0])
def test_the_smoothing_penalty_stops_the_chatter_for_little_j(load, alpha):
    # Without the penalty the optimum of (27) jumps between moves that cost the same.
    outcome = {}
    for weight in ('0', None):
        config = load(*([] if weight is None else [f'mpc.smoothing_weight={weight}']))
        controller, _, metrics = run(config, alpha=alpha)
        moves = [r.command for r in controller.reports[:config.control_moves]]
        outcome[weight] = metrics['objective'], np.sum(np.abs(np.diff([0.0, *moves])))
    (j_off, changes_off), (j_on, changes_on) = outcome['0'], outcome[None]
    assert changes_on < 0.5 * changes_off
    assert j_on <= 1.01 * j_off


def test_the_plan_satisfies_the_constraints(load):
    config = load()
    mpc = EnergySwingMpc(config)
    mpc.start((0.0, 0.0, 0.0, 0.0))
    states, moves = mpc.plan
    limits, tolerance = config.limits, 1e-6
    assert states.shape == (config.control_moves + 1, 4) and len(moves) == config.control_moves
    assert np.max(np.abs(moves)) <= limits.a_max + tolerance                      # (28)
    assert np.min(states[:, 1]) >= -tolerance                                     # (29) v >= 0
    assert np.max(states[:, 1]) <= limits.v_max + tolerance
    assert np.max(np.abs(states[:, 2])) <= limits.theta_max
    # the terminal box of mpc_qp: a thousandth of each terminal tolerance (and the solver's)
    tol = config.metrics
    band = 2e-3 * np.array([tol.position_tolerance, tol.velocity_tolerance,
                            tol.swing_tolerance,
                            tol.swing_tolerance * config.plant.natural_frequency])
    assert np.all(np.abs(states[-1] - [config.task.p_d, 0.0, 0.0, 0.0]) <= band)
    # ... and the plan's states are those of the model (14) driven by its moves
    model = prediction(config.plant.l, config.plant.g, config.timing.t_c, config.control_moves)
    predicted = model.states(states[0] - [config.task.p_d, 0, 0, 0], moves)
    np.testing.assert_allclose(predicted + [config.task.p_d, 0, 0, 0], states[1:], atol=1e-6)


@pytest.mark.parametrize('overrides, limit', [
    (['task.p_d=3.0'], 'limits.v_max'),                      # 9.5 s needed at 0.4 m/s
    (['limits.a_max=0.02'], 'limits.a_max'),                 # 10.95 s needed at 0.02 m/s^2
    (['limits.theta_max=0.001'], 'limits.theta_max'),        # a_max / g = 0.02 rad needed
])
def test_an_infeasible_task_is_a_clear_error(load, overrides, limit):
    config = load(*overrides)
    with pytest.raises(InfeasibleTaskError, match=limit.replace('.', r'\.')):
        simulate(config, EnergySwingMpc(config))


def test_softening_happens_only_when_needed(load, nominal_runs):
    for alpha, (config, mpc, _, metrics) in nominal_runs.items():
        softened = [round(r.time / config.timing.t_c) for r in mpc.reports if r.softened]
        # only with fewer moves left than the four terminal conditions, where the plant's
        # sub-micrometre difference from the model can make them unmeetable
        assert all(k > config.control_moves - 4 for k in softened), alpha
        assert metrics['terminal_met'], alpha
    # A push too late and too strong to absorb: 10 N for 0.2 s at 6.5 s (a 40 N one takes the
    # trolley past the supervisor's speed trip, which stops the move instead).
    config = load('disturbance.kind=impulse', 'disturbance.window_start=6.5',
                  'disturbance.window_end=6.7', 'disturbance.impulse_force=10')
    mpc, trajectory, metrics = run(config)
    softened = [r.time for r in mpc.reports if r.softened]
    assert softened and min(softened) >= 6.5
    assert not metrics['terminal_met']
    commands = np.array([r.command for r in mpc.reports])
    assert np.all(np.isfinite(commands)) and np.max(np.abs(commands)) <= config.limits.a_max


def test_a_noisy_end_game_is_solved_in_every_period(load):
    # With the sensors' noise the hard terminal box fails with four moves left; there the
    # soft form is least squares on the misses, which OSQP solves (its l1 form crawled past
    # max_iter, and that period's command was the previous plan's).
    config = load('disturbance.kind=random', 'mpc.alpha=1', 'sensing.ideal=false')
    mpc, _, metrics = run(config)
    moving = [r for r in mpc.reports if r.status != 'hold']
    assert any(r.softened for r in moving[-TERMINAL_CONDITIONS:])
    assert all(r.status in SOLVED for r in moving)
    assert metrics['terminal_met']


@pytest.mark.parametrize('overrides', [
    ['plant.M=20', 'task.p_d=1.5', 'task.T=10'],
    ['plant.l=2.0', 'plant.m=5', 'limits.a_max=0.5', 'limits.v_max=1.0', 'task.p_d=3',
     'task.T=8'],
    ['task.p_d=-0.6'],
    ['friction.f_r0=0', 'friction.k_p=0', 'friction.k_r=0'],
])
def test_other_cranes_and_tasks(load, overrides):
    config = load(*overrides)
    _, _, metrics = run(config)
    assert metrics['terminal_met']
    assert metrics['max_swing_rad'] <= config.limits.theta_max


def test_disturbances_are_corrected_where_open_loop_misses(load):
    for kind in ('random', 'impulse', 'sine'):
        config = load(f'disturbance.kind={kind}')
        _, _, closed = run(config)
        _, _, opened = run(config, OpenLoopPlan)
        assert closed['terminal_met'] and not opened['terminal_met'], kind
        assert closed['energy_J'] < opened['energy_J'], kind
        assert closed['max_swing_rad'] < opened['max_swing_rad'] or kind == 'random', kind


def test_open_loop_plays_the_start_plan_back(load):
    config = load()
    plan = OpenLoopPlan(config)
    trajectory = simulate(config, plan)
    samples = config.timing.samples_per_control
    played = trajectory.command[:config.control_moves * samples:samples]
    np.testing.assert_array_equal(played, plan.plan[1])
    assert np.all(trajectory.command[config.control_moves * samples:] == 0.0)


def test_planned_energy_is_close_to_the_energy_spent(nominal_runs):
    for alpha, (_, mpc, _, metrics) in nominal_runs.items():
        # the convex friction model over-predicts near rest only: within 1 %
        assert mpc.planned_energy_J == pytest.approx(metrics['energy_J'], rel=0.01), alpha
        assert mpc.planned_energy_J >= metrics['energy_J'] - 1e-4, alpha


def test_alpha_outside_its_range_is_rejected(config):
    with pytest.raises(ValueError, match='alpha'):
        EnergySwingMpc(config, alpha=1.5)


@pytest.mark.parametrize('prepare_ahead', [False, True])
def test_measured_rope_change_reaches_the_model(load, prepare_ahead):
    config = load('changes=[{time: 1.0, l: 1.0}]', 'mpc.alpha=1',
                  f'timing.prepare_ahead={str(prepare_ahead).lower()}')
    mpc, _, metrics = run(config)
    assert mpc.config.plant.l == 1.0 and mpc.qp.config.plant.l == 1.0
    assert metrics['terminal_met']
    assert all(round(r.time / config.timing.t_c) > config.control_moves - 4
               for r in mpc.reports if r.softened)
    # the hold after T uses the gain of the new rope: the payload stays at rest
    assert metrics['residual_swing_after_rad'] < 1e-3


def test_unknown_rope_change_is_survived_by_softening(load):
    config = load('changes=[{time: 1.0, l: 1.0}]', 'mpc.alpha=1',
                  'sensing.parameter_changes=unknown')
    mpc, _, metrics = run(config)
    assert mpc.config.plant.l == 0.75
    softened = [r.time for r in mpc.reports if r.softened]
    assert softened and min(softened) > 5.0          # the model is wrong: the end gives way
    commands = np.array([r.command for r in mpc.reports])
    assert np.all(np.isfinite(commands)) and np.max(np.abs(commands)) <= config.limits.a_max
    # the moves before the end were planned with the wrong rope: the end gives way by mm
    assert abs(metrics['final_position_m'] - 0.6) < 3e-3


@pytest.mark.parametrize('status, raised', [('OSQP_SIGINT', True), ('OSQP_SOLVED', False)])
def test_a_sigint_that_osqp_caught_reaches_the_process_handler(status, raised):
    # OSQP swallows SIGINT while it iterates: a node would never see its stop signal
    class Solver:
        def solve(self, raise_error):
            info = types.SimpleNamespace(status_val=osqp.SolverStatus[status])
            return types.SimpleNamespace(info=info)

    received = []
    previous = signal.signal(signal.SIGINT, lambda number, _: received.append(number))
    try:
        solve_passing_interrupts(Solver())
    finally:
        signal.signal(signal.SIGINT, previous)
    assert received == ([signal.SIGINT] if raised else [])


class PlanKeeping(EnergySwingMpc):
    """The MPC, keeping the moves it planned before each period."""

    def __init__(self, config):
        super().__init__(config)
        self.moves_before: list = []

    def command(self, time, state):
        self.moves_before.append(None if self.plan is None else self.plan[1].copy())
        return super().command(time, state)


@pytest.mark.parametrize('solver, bound', [('osqp', 40), ('daqp', 2)])
def test_a_period_that_reaches_the_bound_applies_the_last_plan(load, solver, bound):
    # 40 OSQP (2 DAQP) iterations a period: fewer than many periods of a disturbed move need
    config = load('disturbance.kind=impulse', f'mpc.period_iterations={bound}',
                  f'mpc.solver={solver}')
    runs = []
    for _ in range(2):
        mpc = PlanKeeping(config)
        simulate(config, mpc)
        runs.append(mpc)
    reached = [n for n, r in enumerate(runs[0].reports) if r.bound_reached]
    assert reached and reached[0] >= 1               # never the start plan
    for n in reached:
        report = runs[0].reports[n]
        assert report.status not in SOLVED and report.iterations <= bound
        assert report.command == runs[0].moves_before[n][1]   # the move planned for it
    commands = np.array([r.command for r in runs[0].reports])
    assert np.all(np.isfinite(commands)) and np.max(np.abs(commands)) <= config.limits.a_max
    # bounded in iterations, not time: the same run twice
    assert [r.command for r in runs[1].reports] == list(commands)
    reached_twice = [n for n, r in enumerate(runs[1].reports) if r.bound_reached]
    assert reached_twice == reached


def test_daqp_and_osqp_agree_on_the_nominal_move(load):
    for alpha in (1.0, 0.01):
        results = {}
        for solver in ('osqp', 'daqp'):
            config = load(f'mpc.solver={solver}', f'mpc.alpha={alpha}', 'sensing.ideal=true')
            mpc, _, metrics = run(config)
            assert metrics['terminal_met'], solver
            results[solver] = metrics['objective']
        assert results['daqp'] == pytest.approx(results['osqp'], rel=1e-3), alpha


def test_an_unknown_solver_is_named_in_the_error(load):
    with pytest.raises(ConfigError, match='mpc.solver'):
        load('mpc.solver=qpoases')
