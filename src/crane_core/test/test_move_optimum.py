import numpy as np
import pytest

from crane_core.metrics import compute_metrics
from crane_core.move_optimum import optimize_moves, Playback, rollout
from crane_core.mpc import EnergySwingMpc
from crane_core.simulation import simulate


def played(config, moves, alpha):
    return compute_metrics(simulate(config, Playback(config, moves)), config, alpha)


def test_the_rollout_is_the_simulated_crane(load):
    config = load('task.p_d=0.3', 'task.T=3')
    plan = EnergySwingMpc(config, 0.01)
    plan.start((0.0, 0.0, 0.0, 0.0))
    run = rollout(config, plan.plan[1][None, :])
    trajectory = simulate(config, Playback(config, plan.plan[1]))
    metrics = compute_metrics(trajectory, config, 1.0)
    assert run['energy'][0] == pytest.approx(metrics['energy_J'], rel=1e-3)
    assert np.max(np.abs(run['swing'])) == pytest.approx(metrics['max_swing_rad'], rel=1e-3)
    at_t = trajectory.state[round(config.task.T / config.timing.t_0)]
    # the drive's friction compensation at each t_0 step's mid-point speed and its force held
    # over the step: a difference of a few micrometres, well within the terminal tolerances
    assert run['terminal'][0] == pytest.approx(at_t, abs=1e-4)


@pytest.mark.parametrize('alpha', [0.0, 1.0])
def test_the_optimum_is_no_worse_than_the_plan_it_starts_from(load, alpha):
    config = load('task.p_d=0.3', 'task.T=3')
    plan = EnergySwingMpc(config, alpha)
    plan.start((0.0, 0.0, 0.0, 0.0))
    optimum = optimize_moves(config, alpha, plan.plan[1])
    assert optimum.success, optimum.message
    assert optimum.objective <= optimum.start_objective
    assert np.max(np.abs(optimum.moves)) <= config.limits.a_max
    metrics = played(config, optimum.moves, alpha)
    assert metrics['terminal_met']
    assert metrics['objective'] <= played(config, plan.plan[1], alpha)['objective'] + 1e-6
