import math

import numpy as np
import pytest

from crane_core.controller import CosineProfile
from crane_core.metrics import compute_metrics
from crane_core.registry import make_controller
from crane_core.sensing import (covariance_after, identify_filter_start, measured_state,
                                Measurement, SensorModel, StateEstimator,
                                steady_covariance)
from crane_core.simulation import simulate


def noisy(load, *overrides):
    return load('sensing.ideal=false', *overrides)


def test_sensor_quantizes_adds_noise_and_keeps_its_rate(load):
    config = noisy(load, 'sensing.swing_noise=0.001', 'sensing.period=0.01')
    sensor = SensorModel(config)
    delivered = []
    for n in range(4000):
        delivered += sensor.observe(n, (0.123456789, 0.0, 0.01, 0.0))
    assert [m.sample for m in delivered] == list(range(0, 4000, 20))        # 100 Hz
    positions = {m.position for m in delivered}
    assert len(positions) == 1 and positions.pop() == pytest.approx(0.1235, abs=1e-12)
    swings = np.array([m.swing for m in delivered])
    assert np.mean(swings) == pytest.approx(0.01, abs=3 * 0.001 / math.sqrt(200))
    assert np.std(swings) == pytest.approx(0.001, rel=0.2)


def test_sensor_delay_and_dropout_are_seeded(load):
    config = noisy(load, 'sensing.delay=0.03', 'sensing.dropout=0.3')
    runs = []
    for _ in range(2):
        sensor = SensorModel(config)
        runs.append([(n, m) for n in range(2000) for m in sensor.observe(n, (0, 0, 0, 0))])
    first, second = ([(n, m.sample, m.position, m.swing) for n, m in run] for run in runs)
    np.testing.assert_array_equal(np.array(first), np.array(second))    # NaN == NaN here
    for arrival, measurement in runs[0]:
        assert arrival == measurement.sample + 60                          # 30 ms late
    lost = sum(math.isnan(m.position) for _, m in runs[0])
    assert 0.15 < lost / len(runs[0]) < 0.45


def test_an_outage_loses_every_sample_in_its_window_and_only_those(load):
    config = noisy(load, 'sensing.outage_start=1.0', 'sensing.outage_duration=0.5')
    sensor = SensorModel(config)
    delivered = [m for n in range(4000) for m in sensor.observe(n, (0.1, 0, 0, 0))]
    lost = [m.sample for m in delivered if math.isnan(m.position)]
    assert lost == list(range(2000, 3000, sensor.decimation))        # 1.0 s to 1.5 s: 100


def test_estimator_tracks_a_move_and_counts_lost_samples(load):
    config = noisy(load, 'sensing.dropout=0.2')
    run = simulate(config, CosineProfile(config))            # the true trajectory
    estimator = StateEstimator(config)
    sensor = SensorModel(config)
    errors = []
    for n in range(14000):
        if n % 200 == 0:
            estimator.command(n, run.command[n])
        for measurement in sensor.observe(n, run.state[n]):
            estimator.measure(measurement)
        if n % 200 == 0 and n > 0:
            errors.append(estimator.estimate(n) - run.state[n])
    errors = np.abs(np.array(errors))
    assert estimator.dropped > 50
    # speed to a few mm/s and swing to a fraction of a milliradian, from position and angle
    assert np.max(errors[:, 0]) < 5e-4 and np.max(errors[:, 1]) < 5e-3
    assert np.max(errors[:, 2]) < 5e-4 and np.max(errors[:, 3]) < 5e-3


def test_estimator_compensates_the_delay(load):
    config = noisy(load, 'sensing.delay=0.05')
    estimator = StateEstimator(config)
    estimator.command(0, 0.1)
    for sample in range(0, 2001, 20):                         # measurements of a = 0.1 m/s^2
        t = sample * config.timing.t_0
        estimator.measure(Measurement(sample, 0.05 * t * t, -0.1 * t * t / 15.0))
    later = estimator.estimate(2100)                          # 50 ms after the last sample
    assert later[1] == pytest.approx(0.1 * 2100 * config.timing.t_0, rel=0.05)


def test_non_finite_commands_and_old_measurements_are_dropped(load):
    estimator = StateEstimator(noisy(load))
    estimator.command(0, math.nan)
    estimator.measure(Measurement(100, 0.0, 0.0))
    estimator.measure(Measurement(40, 0.0, 0.0))
    assert estimator.dropped == 2
    assert np.all(np.isfinite(estimator.estimate(200)))


def test_noisy_sensing_keeps_the_mpc_on_target(load):
    config = noisy(load)
    ideal = compute_metrics(simulate(load(), make_controller('mpc', load())), load(), 0.01)
    noisy_run = compute_metrics(simulate(config, make_controller('mpc', config)), config, 0.01)
    assert noisy_run['terminal_met']
    assert noisy_run['objective'] != ideal['objective']
    assert noisy_run['objective'] == pytest.approx(ideal['objective'], rel=0.02)


def test_the_steady_covariance_is_a_fixed_point_a_long_running_filter_reaches(load):
    config = noisy(load)
    steady = steady_covariance(config)
    step = round(config.sensing.period / config.timing.t_0)
    started = StateEstimator(config, (0.1, 0.0, 0.0, 0.0), 1000, steady)
    started.measure(Measurement(1000 + step, 0.1, 0.0))          # one predict and update
    scale = np.max(np.abs(steady))
    assert np.max(np.abs(started.covariance - steady)) < 1e-12 * scale
    fresh = StateEstimator(config)                                # from initial_std
    assert np.max(np.abs(fresh.covariance - steady)) > scale
    for n in range(200 * 30):                                     # 30 s of measurements
        fresh.measure(Measurement(n * step, 0.0, 0.0))
    assert np.max(np.abs(fresh.covariance - steady)) < 1e-8 * scale


def test_the_state_at_a_measurement_is_recovered_from_its_delayed_estimate(load):
    config = noisy(load, 'sensing.delay=0.02')
    estimator = StateEstimator(config, (0.1, 0.02, 0.01, -0.03), 400)
    delay = round(config.sensing.delay / config.timing.t_0)
    at_arrival = estimator.estimate(400 + delay)
    assert np.max(np.abs(at_arrival - (0.1, 0.02, 0.01, -0.03))) > 1e-4      # it moved on
    np.testing.assert_allclose(measured_state(config, at_arrival, delay),
                               (0.1, 0.02, 0.01, -0.03), rtol=0, atol=1e-15)


def test_a_recorded_filters_start_is_identified_from_its_estimates(load):
    # a filter started at sample 0 (initial_std) takes its first measurement at sample 300;
    # a "bag" holds it only from sample 600 on: its state there and its estimates after
    config = noisy(load)
    step = round(config.sensing.period / config.timing.t_0)
    rng = np.random.default_rng(3)
    recorded = StateEstimator(config)
    commands = [(600 + 200 * k, 0.1 * (-1) ** k) for k in range(3)]
    for sample, accel in commands:
        recorded.command(sample, accel)
    measurements = [Measurement(n, *rng.normal(0.0, 1e-3, 2)) for n in range(300, 1000, step)]
    estimates, state = {}, None
    for measurement in measurements:
        recorded.measure(measurement)
        estimates[measurement.sample] = recorded.estimate(measurement.sample)
        if measurement.sample == 600:
            state = estimates[600]
    np.testing.assert_array_equal(covariance_after(config, None, 300, 990),
                                  recorded.covariance)
    later = [m for m in measurements if m.sample > 600][:20]
    assert identify_filter_start(config, state, 600, commands, later, estimates, 0,
                                 100) == ('initial_std', 300, 0.0)
    # a filter taken to be steady there is not the recorded one: its estimates differ
    steady = StateEstimator(config, state, 600, steady_covariance(config))
    for sample, accel in commands:
        steady.command(sample, accel)
    steady.measure(later[0])
    assert np.max(np.abs(steady.estimate(later[0].sample) - estimates[later[0].sample])) > 1e-6
    with pytest.raises(ValueError, match='whole number of sensing periods'):
        covariance_after(config, None, 305, 990)
