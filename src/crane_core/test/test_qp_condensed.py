import numpy as np
import pytest

from crane_core.config import load_config
from crane_core.mpc import EnergySwingMpc
from crane_core.mpc_qp import SOLVED
from crane_core.qp_condensed import condense, DaqpSolver
from crane_core.simulation import simulate


@pytest.fixture(scope='module')
def recorded(base_config):
    """Run a nominal move; return the MPC (its QPs as OSQP was given them) and the states."""
    config = load_config(base_config, overrides=['sensing.ideal=true'])
    mpc = EnergySwingMpc(config)
    mpc.record_qps = True
    simulate(config, mpc)
    eliminable = np.zeros(mpc.qp.layout.size, dtype=bool)
    eliminable[mpc.qp.layout.x.ravel()] = True
    return mpc, eliminable


def sparse_objective(qp, z):
    upper = qp.p_upper @ z
    return 0.5 * (z @ upper + z @ (qp.p_upper.T @ z) - z @ (qp.p_upper.diagonal() * z)) \
        + qp.q @ z


def violation(qp, z):
    rows = qp.a @ z
    return float(np.max(np.maximum(qp.low - rows, 0.0) + np.maximum(rows - qp.high, 0.0)))


def test_the_condensed_form_reproduces_the_sparse_qp(recorded):
    mpc, eliminable = recorded
    qp = mpc.qp.qp_log[10]                     # a period of the move, solved by OSQP
    condensed = condense(qp.p_upper, qp.q, qp.a, qp.low, qp.high, eliminable)
    free = -1 - condensed.keys[:len(condensed.f)]
    assert not np.any(eliminable[free])        # the states are gone
    osqp_z = solve_with_osqp_point(qp)
    y = osqp_z[free]
    z = condensed.expand(y)
    # the states follow from the free variables through the dynamics rows, as OSQP's do
    np.testing.assert_allclose(z, osqp_z, atol=1e-4)
    condensed_objective = 0.5 * y @ condensed.h @ y + condensed.f @ y + condensed.constant
    assert condensed_objective == pytest.approx(sparse_objective(qp, z), rel=1e-7)


def solve_with_osqp_point(qp):
    """Solve a recorded QP again with OSQP, tightly, and return its solution."""
    import osqp
    solver = osqp.OSQP()
    solver.setup(qp.p_upper, qp.q, qp.a, qp.low, qp.high, eps_abs=1e-9, eps_rel=1e-9,
                 max_iter=100000, verbose=False, polishing=True)
    result = solver.solve()
    assert result.info.status == 'solved'
    return result.x


def test_daqp_and_osqp_agree_on_every_qp_of_a_move(recorded):
    mpc, eliminable = recorded
    solver = DaqpSolver(eliminable, 1e-6)
    compared = 0
    for qp in mpc.qp.qp_log:
        result = solver.solve(qp.p_upper, qp.q, qp.a, qp.low, qp.high, 1000)
        if result.status != 'solved':
            assert result.z is None
            continue
        assert violation(qp, result.z) <= 1e-5          # rows in tolerance units
        assert result.objective == pytest.approx(sparse_objective(qp, result.z), rel=1e-5)
        if qp.status in SOLVED:
            assert result.objective == pytest.approx(qp.objective, rel=1e-3)
            compared += 1
    assert compared >= 60          # DAQP, exact, finds a few end-game hard tries infeasible


def test_a_warm_start_from_the_optimal_active_set_shortens_the_search(recorded):
    mpc, eliminable = recorded
    qp = mpc.qp.qp_log[20]
    solver = DaqpSolver(eliminable, 1e-6)
    cold = solver.solve(qp.p_upper, qp.q, qp.a, qp.low, qp.high, 1000)
    warm = solver.solve(qp.p_upper, qp.q, qp.a, qp.low, qp.high, 1000)
    assert warm.iterations < cold.iterations / 2
    np.testing.assert_allclose(warm.z, cold.z, atol=1e-9)


def test_an_unreachable_hard_qp_is_reported_infeasible(recorded):
    mpc, eliminable = recorded
    qp = mpc.qp.qp_log[0]
    low, high = qp.low.copy(), qp.high.copy()
    row = mpc.qp.state_rows[0, 1]          # v(0): 10 m/s cannot be stopped in T at a_max
    low[row] = high[row] = 10.0 * mpc.qp.row_scale[row]
    result = DaqpSolver(eliminable, 1e-6).solve(qp.p_upper, qp.q, qp.a, low, high, 1000)
    assert result.status == 'primal infeasible' and result.z is None
