import math

import numpy as np
import pytest

from crane_core.config import replace
from crane_core.gain_tuning import cost, TUNED_GAINS
from crane_core.input_shaping import ShapedMove, shaper_impulses, trapezoid_for
from crane_core.linear_model import discretize
from crane_core.lqr import IntegralLqr
from crane_core.registry import BASELINE_NAMES, CONTROLLER_NAMES, make_controller
from crane_core.simulation import simulate

FEEDBACK = ('e2', 'tke', 'eem', 'lqr')
PERIOD_KEYS = {'e2': 'energy_period', 'tke': 'energy_period', 'eem': 'energy_period',
               'lqr': 'lqr_period', 'zv': 'shaping_period', 'zvd': 'shaping_period'}


def ideal(load, *overrides):
    """Load the paper's setting: the controller is given the true state."""
    return load('sensing.ideal=true', 'disturbance.kind=none', *overrides)


def run_from(config, name, initial_state, duration):
    """Run ``name`` in closed loop from ``initial_state`` on the plant of ``simulate``."""
    from crane_core.plant import actuating_force_for, rk4_step
    controller = make_controller(name, config)
    t_0 = config.timing.t_0
    hold = round(controller.period / t_0)
    state, commands, states = tuple(initial_state), [], []
    for n in range(round(duration / t_0)):
        if n % hold == 0:
            command = controller.command(n * t_0, state)
            commands.append(command)
        force = (command if controller.command_kind == 'force' else
                 actuating_force_for(state, command, config.plant, config.friction))
        state = rk4_step(state, force, 0.0, t_0, config.plant, config.friction)
        states.append(state)
    return np.array(states), np.array(commands)


def test_every_baseline_has_a_name():
    assert set(BASELINE_NAMES) <= set(CONTROLLER_NAMES)
    assert {'mpc', 'open_loop'} <= set(CONTROLLER_NAMES)


@pytest.mark.parametrize('name', FEEDBACK)
@pytest.mark.parametrize('initial', [(0.0, 0.0, 0.0, 0.0), (0.3, 0.0, 0.05, 0.0),
                                     (0.9, -0.1, -0.05, 0.1), (0.6, 0.0, 0.08, 0.0)])
def test_feedback_laws_settle_the_crane(load, name, initial):
    config = ideal(load)
    states, commands = run_from(config, name, initial, 25.0)
    assert np.all(np.isfinite(commands))
    assert abs(states[-1, 0] - config.task.p_d) < 5e-3
    assert abs(states[-1, 1]) < 5e-3
    swing = np.abs(states[:, 2])
    assert np.max(swing) <= config.limits.theta_max
    if name in ('eem', 'lqr'):
        # these damp the swing; E^2 and TKE hardly do once the trolley is at p_d (as in the
        # paper's Table 3, theta_res 1.59 and 1.40 deg)
        assert np.max(swing[-4000:]) < 0.5 * np.max(swing[:4000])
    if name == 'lqr':
        assert np.max(np.abs(commands)) <= config.limits.a_max + 1e-12


@pytest.mark.parametrize('name', BASELINE_NAMES)
@pytest.mark.parametrize('scenario', ['none', 'random', 'impulse', 'sine'])
def test_baselines_reach_p_d_within_the_swing_limit(load, name, scenario):
    config = load('sensing.ideal=true', f'disturbance.kind={scenario}', 'metrics.hold_window=13')
    trajectory = simulate(config, make_controller(name, config))
    assert abs(trajectory.state[-1, 0] - config.task.p_d) <= 5e-3
    assert np.max(np.abs(trajectory.state[:, 2])) <= config.limits.theta_max
    assert np.all(np.isfinite(trajectory.command))
    if trajectory.command_kind == 'acceleration':
        assert np.max(np.abs(trajectory.command)) <= config.limits.a_max + 1e-12
    else:
        assert np.max(np.abs(trajectory.command)) < 50.0


@pytest.mark.parametrize('name', BASELINE_NAMES)
def test_the_rate_parameter_is_honoured(load, name):
    key = PERIOD_KEYS[name]
    config = ideal(load, f'baselines.{key}=0.04')
    controller = make_controller(name, config)
    assert controller.period == pytest.approx(0.04)
    trajectory = simulate(config, controller)
    held = round(0.04 / config.timing.t_0)
    blocks = trajectory.command[:len(trajectory.command) // held * held].reshape(-1, held)
    assert np.all(blocks == blocks[:, :1])            # held for the whole period
    assert np.any(np.diff(blocks[:, 0]) != 0.0)      # and changed between periods


def test_a_period_off_the_plant_grid_is_rejected(load):
    config = ideal(load, 'baselines.lqr_period=0.0123')
    with pytest.raises(ValueError, match='not a whole multiple of timing.t_0'):
        simulate(config, make_controller('lqr', config))


def swing_after_move(accel: np.ndarray, period: float, rope: float, gravity: float) -> float:
    """Amplitude of the residual swing of the linear model (9) after the held moves."""
    g, h = discretize(rope, gravity, period)
    x = np.zeros(4)
    for a in accel:
        x = g @ x + h * a
    wn = math.sqrt(gravity / rope)
    return math.hypot(x[2], x[3] / wn)


def shaped_accel(config, kind, frequency=None):
    """Held accelerations of the shaped move, without feedback, at its own period."""
    config = replace(config, baselines=replace(config.baselines, shaping_feedback_bandwidth=0.0))
    move = ShapedMove(config, kind)
    if frequency is not None:
        move.amplitudes, move.delays = shaper_impulses(kind, frequency)
    times = np.arange(0.0, config.task.T + 2.0, move.period)
    accel = []
    for t in times:
        position, speed = (move.reference(t) if move.trapezoid else (0.0, 0.0))
        accel.append(move.command(t, (position, speed, 0.0, 0.0)))
    return np.array(accel), move.period


@pytest.mark.parametrize('kind', ['zv', 'zvd'])
def test_shapers_cancel_the_swing_of_a_rigid_trapezoid(config, kind):
    plant = config.plant
    accel, period = shaped_accel(config, kind)
    assert np.max(np.abs(accel)) <= config.baselines.shaping_accel + 1e-12
    shaped = swing_after_move(accel, period, plant.l, plant.g)
    move = ShapedMove(config, kind)
    trapezoid = trapezoid_for(config.task.p_d, config.task.T - move.delays[-1],
                              config.baselines.shaping_accel, config.limits.v_max)
    speeds = [trapezoid.at(t)[1] for t in np.arange(0.0, config.task.T + 2.0, period)]
    unshaped = swing_after_move(np.diff(speeds, append=0.0) / period, period, plant.l, plant.g)
    assert unshaped > 1e-2
    assert shaped < 1e-3 * unshaped
    assert sum(move.amplitudes) == pytest.approx(1.0)


def residual_vibration(kind: str, design: float, actual: float) -> float:
    """|sum A_i exp(j w t_i)|: the swing a shaper leaves, relative to one impulse's."""
    amplitudes, times = shaper_impulses(kind, design)
    return abs(sum(a * np.exp(1j * actual * t) for a, t in zip(amplitudes, times)))


def test_zvd_tolerates_a_wrong_frequency_better_than_zv(config):
    wn = config.plant.natural_frequency
    for kind in ('zv', 'zvd'):
        assert residual_vibration(kind, wn, wn) < 1e-12
    for error in (0.85, 1.15):                    # the rope about 35 % longer or 25 % shorter
        zv = residual_vibration('zv', wn, error * wn)
        zvd = residual_vibration('zvd', wn, error * wn)
        assert zv > 0.2 and zvd < 0.3 * zv


def test_shaped_move_cannot_be_done_in_too_short_a_time(load):
    from crane_core.controller import InfeasibleTaskError
    config = ideal(load, 'task.T=3', 'metrics.residual_window=1')
    with pytest.raises(InfeasibleTaskError, match='shaping_accel'):
        ShapedMove(config, 'zvd').command(0.0, (0.0, 0.0, 0.0, 0.0))


def test_lqr_integral_does_not_wind_up_while_saturated(load):
    config = ideal(load, 'baselines.lqr_integral_zone=100')
    lqr = IntegralLqr(config)
    far = (-50.0, 0.0, 0.0, 0.0)                      # far short of p_d: the command saturates
    for k in range(200):
        assert lqr.command(k * lqr.period, far) == pytest.approx(config.limits.a_max)
    assert lqr.integral == 0.0
    # without the clamp the integral of the error would be 200 periods of 50.6 m
    near = (config.task.p_d - 1e-3, 0.0, 0.0, 0.0)   # unsaturated: it integrates
    command = lqr.command(0.0, near)
    assert abs(command) < config.limits.a_max
    assert lqr.integral == pytest.approx(-1e-3 * lqr.period)


def test_lqr_keeps_the_speed_within_v_max(load):
    config = ideal(load)
    lqr = IntegralLqr(config)
    fast = (0.0, config.limits.v_max, 0.0, 0.0)
    command = lqr.command(0.0, fast)
    assert config.limits.v_max + command * lqr.period <= config.limits.v_max + 1e-12


def test_energy_laws_cancel_friction(load):
    from crane_core.plant import friction_force
    config = ideal(load)
    state = (0.2, 0.05, 0.01, -0.02)
    for name in ('e2', 'tke', 'eem'):
        law = make_controller(name, config)
        assert law.command(0.0, state) == pytest.approx(
            law.net_force(state) + friction_force(0.05, config.friction))


@pytest.mark.parametrize('law', sorted(TUNED_GAINS))
def test_tuned_gains_beat_detuned_ones(load, law):
    config = ideal(load)
    tuned = {key: getattr(config.baselines, key) for key in TUNED_GAINS[law]}
    detuned = {key: value * (0.3 if 'kp' in key else 1.0) for key, value in tuned.items()}
    assert cost(config, law, tuned) < cost(config, law, detuned)
