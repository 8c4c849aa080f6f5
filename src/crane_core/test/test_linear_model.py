import numpy as np
import pytest
from scipy.linalg import expm

from crane_core.config import FrictionParams
from crane_core.controller import CosineProfile
from crane_core.linear_model import continuous_model, discretize, prediction
from crane_core.simulation import simulate


@pytest.mark.parametrize('rope_length, period', [(0.75, 0.0005), (0.75, 0.1), (1.0, 0.1),
                                                 (3.0, 0.25), (0.2, 1.0)])
def test_discretization_is_the_matrix_exponential(rope_length, period):
    a, b = continuous_model(rope_length, 9.8)
    augmented = np.zeros((5, 5))
    augmented[:4, :4], augmented[:4, 4] = a, b
    exact = expm(augmented * period)
    g, h = discretize(rope_length, 9.8, period)
    np.testing.assert_allclose(g, exact[:4, :4], rtol=0, atol=1e-12)
    np.testing.assert_allclose(h, exact[:4, 4], rtol=0, atol=1e-12)


def test_prediction_reproduces_step_by_step_propagation():
    rng = np.random.default_rng(7)
    horizon, period = 70, 0.1
    g, h = discretize(0.75, 9.8, period)
    model = prediction(0.75, 9.8, period, horizon)
    initial = rng.normal(size=4)
    accel_plan = rng.uniform(-0.2, 0.2, horizon)
    state, stepped = initial, []
    for move in accel_plan:
        state = g @ state + h * move
        stepped.append(state)
    np.testing.assert_allclose(model.states(initial, accel_plan), np.array(stepped),
                               rtol=0, atol=1e-12)


def test_prediction_equals_the_papers_closed_forms():
    horizon, period, rope_length, gravity = 30, 0.1, 0.75, 9.8
    wn = np.sqrt(gravity / rope_length)
    model = prediction(rope_length, gravity, period, horizon)
    n = np.arange(1, horizon + 1)
    lag = n[:, None] - n[None, :]
    lower = lag >= 0
    a_p = np.where(lower, lag + 0.5, 0.0)                                  # (21)
    a_v = lower.astype(float)                                              # (22)
    a_theta = np.where(lower, (np.cos((lag + 1) * wn * period) - np.cos(lag * wn * period))
                       / (rope_length * wn**2), 0.0)                        # (24), every row
    np.testing.assert_allclose(model.forced[:, 0, :], a_p * period**2, atol=1e-14)  # (17)
    np.testing.assert_allclose(model.forced[:, 1, :], a_v * period, atol=1e-14)     # (17)
    np.testing.assert_allclose(model.forced[:, 2, :], a_theta, atol=1e-14)          # (23)
    # free response of (17) and (23)
    theta0, omega0, v0 = 0.01, -0.02, 0.1
    free = model.free @ np.array([0.0, v0, theta0, omega0])
    np.testing.assert_allclose(free[:, 0], n * v0 * period, atol=1e-14)              # (20)
    np.testing.assert_allclose(free[:, 2], theta0 * np.cos(n * wn * period)
                               + omega0 / wn * np.sin(n * wn * period), atol=1e-14)  # (23)


def test_linear_and_nonlinear_models_agree_on_a_small_angle_move(config, load):
    frictionless = load('friction.f_r0=0', 'friction.k_p=0', 'friction.k_r=0')
    assert frictionless.friction == FrictionParams(f_r0=0.0, k_p=0.0, k_r=0.0, xi=0.01)
    controller = CosineProfile(frictionless)
    run = simulate(frictionless, controller)
    moves = config.control_moves
    accel_plan = np.array([controller.command(k * 0.1, ()) for k in range(moves)])
    predicted = prediction(config.plant.l, config.plant.g, 0.1, moves).states(
        np.array([-config.task.p_d, 0.0, 0.0, 0.0]), accel_plan)
    sampled = run.state[::200][1:moves + 1].copy()
    sampled[:, 0] -= config.task.p_d
    max_swing = np.max(np.abs(sampled[:, 2]))
    assert 0.005 < max_swing < 0.02               # a real move, well inside small angles
    # The drive makes p'' what was asked up to its force being held over each 0.5 ms step
    # (bound 2e-5 m and m/s); the swing differs by the neglected theta^3 / 6 and cos terms:
    # bound 1 % of the largest swing.
    np.testing.assert_allclose(sampled[:, :2], predicted[:, :2], rtol=0, atol=2e-5)
    assert np.max(np.abs(sampled[:, 2:] - predicted[:, 2:])) < 0.01 * max_swing
