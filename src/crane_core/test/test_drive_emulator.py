"""The drive emulator: speed loop, swing, command timeout, bad commands, sensors, its config."""

import math
from pathlib import Path

import numpy as np
import pytest

from crane_core.command_limits import SpeedReference
from crane_core.config import ConfigError, load_config, replace
from crane_core.drive_emulator import DriveEmulator, load_drive_config, NS
from crane_core.sensing import Measurement, StateEstimator

CONFIG = Path(__file__).resolve().parents[3] / 'config'
EPOCH = 1_797_000_000 * NS + 123_456      # host clock times are far from 0, off the grid


@pytest.fixture
def drive_config():
    return load_drive_config(CONFIG / 'drive_emulator.yaml')


def with_drive(config, **changes):
    return replace(config, drive=replace(config.drive, **changes))


def test_the_payload_swings_as_the_pendulum_under_a_constant_acceleration(drive_config):
    # An independent check of eq. (2) and the integrator: with a fast speed loop the trolley
    # accelerates at a, and the small-angle solution is theta = -(a / g)(1 - cos(w t)).
    config = with_drive(drive_config, command_input='acceleration', tau=1e-3, step=1e-4,
                        command_timeout=10.0)
    emulator = DriveEmulator(config, EPOCH)
    accel = 0.02
    emulator.command(EPOCH, accel, EPOCH)
    emulator.advance(EPOCH + 2 * NS)
    plant = config.plant
    w = math.sqrt(plant.g / plant.l)
    lag = config.drive.tau                       # the speed loop starts tau late
    expected = -(accel / plant.g) * (1.0 - math.cos(w * (2.0 - lag)))
    assert emulator.crane.state[2] == pytest.approx(expected, rel=2e-3)
    assert emulator.crane.state[1] == pytest.approx(accel * (2.0 - lag), rel=1e-3)


def test_a_velocity_command_ramps_the_reference_over_its_period_and_the_lag_is_tau_v(
        drive_config):
    config = with_drive(drive_config, command_timeout=10.0)
    emulator = DriveEmulator(config, EPOCH)
    period, tau = config.drive.command_period, config.drive.tau
    speed = config.drive.a_max * period                     # a controller's largest step
    emulator.command(EPOCH + NS, speed, EPOCH)               # queued until its instant
    emulator.advance(EPOCH + NS)
    assert emulator.crane.state[0] == 0.0
    emulator.advance(EPOCH + NS + round(period * NS / 2))
    assert emulator.crane.reference == pytest.approx(speed / 2)
    emulator.advance(EPOCH + 2 * NS)
    p, v, _, _ = emulator.crane.state
    assert emulator.crane.reference == speed and v == pytest.approx(speed, abs=1e-9)
    # a ramp of the period, then the first-order lag: p = v (t - period / 2 - tau)
    assert p == pytest.approx(speed * (1.0 - period / 2 - tau), abs=1e-6)
    assert emulator.command(EPOCH + 3 * NS, 3.0 * speed, EPOCH + 2 * NS) is None
    emulator.advance(EPOCH + 3 * NS + round(period * NS))    # a step beyond a_max period:
    assert emulator.crane.reference == pytest.approx(speed + config.drive.a_max * period)


def test_no_command_for_the_timeout_brakes_within_a_max_and_holds(drive_config):
    config = with_drive(drive_config, command_input='acceleration')
    drive = config.drive
    emulator = DriveEmulator(config, EPOCH)
    emulator.command(EPOCH, drive.a_max, EPOCH)
    speeds, step = [], NS // 100
    for tick in range(1, 600):
        emulator.advance(EPOCH + tick * step)
        speeds.append(emulator.crane.state[1])
    accelerations = np.diff(speeds) / 0.01
    assert emulator.timeouts == 1
    assert np.max(np.abs(accelerations)) <= drive.a_max * (1.0 + 1e-6)
    peak = max(speeds)
    assert peak == pytest.approx(drive.a_max * drive.command_timeout, rel=0.1)
    at_rest = round((drive.command_timeout + peak / drive.a_max + 10 * drive.tau) * 100)
    assert max(abs(v) for v in speeds[at_rest:]) < 1e-6          # and it holds


def test_bad_commands_are_refused_with_the_reason(drive_config):
    emulator = DriveEmulator(drive_config, EPOCH)
    assert 'beyond the velocity limit' in emulator.command(EPOCH, math.nan, EPOCH)
    assert 'beyond the velocity limit' in emulator.command(EPOCH, 0.5, EPOCH)
    assert 'from the host clock' in emulator.command(EPOCH - 2 * NS, 0.1, EPOCH)
    assert 'from the host clock' in emulator.command(EPOCH + 2 * NS, 0.1, EPOCH)
    assert emulator.last_command_ns is None
    assert emulator.command(EPOCH, 0.1, EPOCH) is None


def test_a_command_later_than_the_timeout_is_stale_and_refused(drive_config):
    # after a cut link, a reliable topic delivers what it held back: the drive's own stop
    # has taken over from a command that old
    emulator = DriveEmulator(drive_config, EPOCH)
    timeout_ns = round(drive_config.drive.command_timeout * NS)
    speed = drive_config.drive.a_max * drive_config.drive.command_period   # one period's step
    assert 'stale' in emulator.command(EPOCH - timeout_ns - 1, speed, EPOCH)
    assert (emulator.stale_commands, emulator.last_command_ns) == (1, None)
    assert emulator.command(EPOCH - timeout_ns, speed, EPOCH) is None     # just in time: acts now
    assert emulator.command(EPOCH + NS // 10, speed, EPOCH) is None        # prepared ahead
    assert emulator.latest_applied_late_ns == timeout_ns
    emulator.advance(EPOCH + round(drive_config.drive.command_period * NS))
    assert emulator.crane.reference == pytest.approx(speed)


def test_sensors_are_jittered_lost_quantized_and_seeded(drive_config):
    sensors = drive_config.sensors

    def readings():
        emulator = DriveEmulator(drive_config, EPOCH)
        due, _ = emulator.advance(EPOCH + 100 * NS)
        return emulator, due
    emulator, due = readings()
    assert readings()[1] == due                                   # the same seed, the same run
    period_ns = round(sensors.period * NS)
    slots = 100 * NS // period_ns
    assert emulator.dropouts + len(due) in (slots - 1, slots, slots + 1)
    assert emulator.dropouts == pytest.approx(sensors.dropout * slots, rel=0.3)
    offsets = [(r.stamp_ns + period_ns // 2) % period_ns - period_ns // 2 for r in due]
    assert max(abs(x) for x in offsets) <= sensors.stamp_jitter * NS
    assert np.std(offsets) > 0.3 * sensors.stamp_jitter * NS      # jittered, not on the grid
    delays = [r.send_ns - r.stamp_ns for r in due]
    assert 0 <= min(delays) and max(delays) <= sensors.send_delay * NS
    swings = [r.swing for r in due]
    assert np.std(swings) == pytest.approx(sensors.swing_noise, rel=0.1)
    assert all(r.position == 0.0 for r in due)                    # at rest, quantized


def test_config_errors_name_the_file_and_the_key(tmp_path, drive_config):
    text = (CONFIG / 'drive_emulator.yaml').read_text()
    bad = tmp_path / 'drive.yaml'
    bad.write_text(text.replace('tau: 0.02', 'tau: -1.0'))
    with pytest.raises(ConfigError, match=r'drive\.yaml: drive\.tau: must be > 0'):
        load_drive_config(bad)
    bad.write_text(text.replace('  seed: 11\n', ''))
    with pytest.raises(ConfigError, match=r'sensors\.seed: missing'):
        load_drive_config(bad)
    bad.write_text(text.replace('step: 0.001', 'step: 0.03'))
    with pytest.raises(ConfigError, match=r'drive\.step: must be below drive\.tau'):
        load_drive_config(bad)


def test_the_speed_reference_integrates_the_accelerations_within_v_max():
    limits = load_config(CONFIG / 'crane.yaml').limits
    reference = SpeedReference(0.5, limits)
    assert reference.speed == limits.v_max                 # a move starts within the limits
    assert reference.after(-0.2, 0.1) == pytest.approx(limits.v_max - 0.02)
    assert SpeedReference(0.0, limits).after(0.2, 10.0) == limits.v_max


def test_the_estimator_starts_on_the_host_clock_where_the_crane_is():
    config = load_config(CONFIG / 'crane.yaml', [CONFIG / 'hardware.yaml'])
    start = EPOCH // round(config.timing.t_0 * NS)
    estimator = StateEstimator(config, (0.6, 0.0, 0.0, 0.0), start)
    for n in range(1, 101):                                  # 1 s at 100 Hz, at rest
        estimator.measure(Measurement(start + 20 * n, 0.6, 0.0))
    assert estimator.estimate(start + 2000) == pytest.approx([0.6, 0.0, 0.0, 0.0], abs=1e-9)
