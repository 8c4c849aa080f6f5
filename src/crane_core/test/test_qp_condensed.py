
import numpy as np
import pytest

from crane_core.config import load_config, replace
from crane_core.daqp_solver import DaqpSolver
from crane_core.mpc import EnergySwingMpc
from crane_core.mpc_qp import SOLVED
from crane_core.qp_condensed import REGULARIZATION
from crane_core.simulation import simulate


@pytest.fixture(scope='module')
def recorded(base_config):
    """Run a nominal move with OSQP; return the MPC (its QPs as OSQP was given them)."""
    config = load_config(base_config, overrides=['sensing.ideal=true', 'mpc.solver=osqp'])
    mpc = EnergySwingMpc(config)
    mpc.record_qps = True
    simulate(config, mpc)
    return mpc


def period_of(mpc, qp):
    """Return k of a recorded QP: the number of moves it pins."""
    rows = mpc.qp.rows.move
    return int(np.sum(qp.low[rows] == qp.high[rows]))


def sparse_objective(qp, z):
    upper = qp.p_upper @ z
    return 0.5 * (z @ upper + z @ (qp.p_upper.T @ z) - z @ (qp.p_upper.diagonal() * z)) \
        + qp.q @ z


def violation(qp, z):
    rows = qp.a @ z
    return float(np.max(np.maximum(qp.low - rows, 0.0) + np.maximum(rows - qp.high, 0.0)))


def solve_with_osqp_point(qp):
    """Solve a recorded QP again with OSQP, tightly, and return its solution."""
    import osqp
    solver = osqp.OSQP()
    solver.setup(qp.p_upper, qp.q, qp.a, qp.low, qp.high, eps_abs=1e-9, eps_rel=1e-9,
                 max_iter=100000, verbose=False, polishing=True)
    result = solver.solve()
    assert result.info.status == 'solved'
    return result.x


@pytest.mark.parametrize('index', [10, 40])
def test_the_condensed_form_reproduces_the_sparse_qp(recorded, index):
    qp = recorded.qp.qp_log[index]                 # a period of the move, solved by OSQP
    horizon = recorded.qp.condensed_horizon()
    condensed = horizon.condense(period_of(recorded, qp), qp.p_upper.data, qp.q, qp.low,
                                 qp.high)
    osqp_z = solve_with_osqp_point(qp)
    y, *_ = np.linalg.lstsq(condensed.basis, osqp_z - condensed.offset, rcond=None)
    # the states (and the past) follow from the free variables as OSQP's do
    np.testing.assert_allclose(condensed.expand(y), osqp_z, atol=1e-4)
    other = y + 0.01 * np.sin(np.arange(len(y)))

    def condensed_objective(v):       # without DAQP's regularization
        return 0.5 * v @ condensed.h @ v - 0.5 * REGULARIZATION * v @ v + condensed.f @ v
    # up to a constant, with the per-period values of P (the speeds) in
    assert condensed_objective(other) - condensed_objective(y) == pytest.approx(
        sparse_objective(qp, condensed.expand(other)) - sparse_objective(qp, osqp_z),
        rel=1e-5)


def test_daqp_and_osqp_agree_on_every_qp_of_a_move(recorded):
    solver = DaqpSolver(recorded.qp.condensed_horizon(), 1e-6)
    compared = 0
    for qp in recorded.qp.qp_log:
        result = solver.solve(period_of(recorded, qp), qp.p_upper.data, qp.q, qp.low, qp.high,
                              1000)
        if result.status != 'solved':
            assert result.z is None
            continue
        assert violation(qp, result.z) <= 1e-5          # rows in tolerance units
        if qp.status in SOLVED:
            assert sparse_objective(qp, result.z) == pytest.approx(qp.objective, rel=1e-3)
            compared += 1
    assert compared >= 60          # DAQP, exact, finds a few end-game hard tries infeasible


def test_a_warm_start_from_the_optimal_active_set_shortens_the_search(recorded):
    qp = recorded.qp.qp_log[20]
    solver = DaqpSolver(recorded.qp.condensed_horizon(), 1e-6)
    k = period_of(recorded, qp)
    cold = solver.solve(k, qp.p_upper.data, qp.q, qp.low, qp.high, 1000)
    warm = solver.solve(k, qp.p_upper.data, qp.q, qp.low, qp.high, 1000)
    assert warm.iterations < cold.iterations / 2
    np.testing.assert_allclose(warm.z, cold.z, atol=1e-9)


def test_an_unreachable_hard_qp_is_reported_infeasible(recorded):
    qp = recorded.qp.qp_log[0]
    low, high = qp.low.copy(), qp.high.copy()
    row = recorded.qp.rows.state[0, 1]          # v(0): 10 m/s cannot be stopped in T at a_max
    low[row] = high[row] = 10.0 * recorded.qp.row_scale[row]
    result = DaqpSolver(recorded.qp.condensed_horizon(), 1e-6).solve(
        0, qp.p_upper.data, qp.q, low, high, 1000)
    assert result.status == 'primal infeasible' and result.z is None


def test_after_a_parameter_step_the_kept_patterns_condense_as_new_ones(base_config):
    # the patterns of the old plant with the new plant's values, against patterns built anew
    config = load_config(base_config, overrides=['sensing.ideal=true'])
    mpc = EnergySwingMpc(config)
    mpc.start((0.0, 0.0, 0.0, 0.0))
    qp = mpc.qp
    periods = (0, 20, config.control_moves - 2)
    applied = np.full(config.control_moves, 0.01)
    before = qp.condensed_horizon()                 # the hard tries' patterns
    for k in periods:                               # and a few soft ones, as a move needs them
        low, high = qp.bounds(k, np.zeros(4), applied, True)
        before.prepare(k, low * qp.row_scale, high * qp.row_scale)
    qp.set_plant(replace(config.plant, l=1.0, m=1.5))
    kept, fresh = qp.condensed_horizon(before=before), qp.condensed_horizon()
    assert len(kept._patterns) == config.control_moves + len(periods)
    state = np.array([-0.3, 0.05, 0.01, -0.02])
    speeds = np.full(config.control_moves + 1, 0.05)
    for k in periods:
        for soft in (False, True):
            p_data, q = qp.energy_terms(k, speeds, mpc._friction)
            low, high = qp.bounds(k, state, applied, soft)
            low, high = low * qp.row_scale, high * qp.row_scale
            p_data, q = p_data * qp._p_scale, q * qp.variable_scale
            ours, theirs = (h.condense(k, p_data, q, low, high) for h in (kept, fresh))
            for field in ('h', 'f', 'c', 'upper', 'lower', 'sense', 'keys', 'offset'):
                np.testing.assert_array_equal(getattr(ours, field), getattr(theirs, field))
