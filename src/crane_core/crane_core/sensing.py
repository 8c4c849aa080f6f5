"""The sensor model and the state estimator: what a controller knows of the crane.

The sensors are a trolley-position encoder (quantized) and a swing-angle sensor (noisy),
sampled every ``sensing.period``, delivered ``sensing.delay`` later, each sample lost with
probability ``sensing.dropout`` and every one lost in the outage ``[outage_start,
outage_start + outage_duration)`` of plant time (a sensor fault's burst). A lost sample is
delivered with NaN values, as a sensor driver reports a failed reading: the estimator drops
it, counts it and predicts on.

The estimator is a Kalman filter on the linear model (9), discretized exactly for each
interval, with the commanded trolley acceleration as its input and a random acceleration
(friction-compensation error, disturbances) as process noise. It knows nothing of the
simulator: on a real crane it runs on the encoder and swing-sensor topics.
"""

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

from crane_core.config import CraneConfig, PlantParams
from crane_core.prediction import CommandedAccelerations


@dataclass(frozen=True)
class Measurement:
    """One sample of the sensors: acquired at plant sample ``sample``; NaN when lost."""

    sample: int
    position: float        # trolley position [m], quantized by the encoder
    swing: float           # swing angle [rad]


class SensorModel:
    """Encoder and swing sensor with quantization, noise, delay and dropout (seeded)."""

    def __init__(self, config: CraneConfig):
        sensing, t_0 = config.sensing, config.timing.t_0
        self.decimation = round(sensing.period / t_0)
        self.delay_samples = round(sensing.delay / t_0)
        self._resolution = sensing.encoder_resolution
        self._noise = sensing.swing_noise
        self._dropout = sensing.dropout
        self._outage = range(round(sensing.outage_start / t_0),
                             round((sensing.outage_start + sensing.outage_duration) / t_0))
        self._random = np.random.default_rng(sensing.seed)
        self._pending: deque[Measurement] = deque()

    def observe(self, sample: int, state) -> list[Measurement]:
        """Take plant sample ``sample``; return the measurements delivered at that sample."""
        if sample % self.decimation == 0:
            noise, lost = self._random.normal(0.0, 1.0), self._random.random()
            if lost < self._dropout or sample in self._outage:
                self._pending.append(Measurement(sample, math.nan, math.nan))
            else:
                position = self._resolution * round(state[0] / self._resolution)
                self._pending.append(Measurement(sample, position,
                                                 state[2] + self._noise * noise))
        delivered = []
        while self._pending and self._pending[0].sample + self.delay_samples <= sample:
            delivered.append(self._pending.popleft())
        return delivered


OBSERVED = slice(0, 4, 2)    # the state's entries the sensors measure: p and theta (a view)


class StateEstimator:
    """Kalman filter for [p, v, theta, omega] from position and swing measurements.

    ``command(sample, accel)`` gives the acceleration commanded from a plant sample on;
    ``measure(m)`` predicts to the measurement's sample and updates with it; ``estimate(at)``
    predicts, without changing the filter, to a later sample (compensating the delay). It
    starts at ``start_sample`` in ``start_state``, known to ``estimator.initial_std``.
    """

    def __init__(self, config: CraneConfig, start_state=(0.0, 0.0, 0.0, 0.0),
                 start_sample: int = 0, start_covariance=None):
        self._t_0 = config.timing.t_0
        sensing = config.sensing
        self._accel_noise = config.estimator.accel_noise
        self._measurement_noise = np.diag([sensing.encoder_resolution**2 / 12.0,
                                           sensing.swing_noise**2])
        self._x = np.array(start_state, dtype=float)
        self._covariance = (np.eye(4) * config.estimator.initial_std**2
                            if start_covariance is None
                            else np.array(start_covariance, dtype=float))
        self._sample = start_sample
        self._commands = CommandedAccelerations(self._t_0, config.plant, (start_sample, 0.0))
        self.dropped = 0

    def update_plant(self, plant: PlantParams) -> None:
        """Predict with new plant parameters (a measured rope length) from now on."""
        self._commands.update_plant(plant)

    def command(self, sample: int, accel: float) -> None:
        """Record the acceleration commanded from plant sample ``sample`` on [m/s^2]."""
        if not math.isfinite(accel):
            self.dropped += 1
            return
        self._commands.command(sample, accel)

    def _predict(self, x: np.ndarray, covariance, start: int, end: int):
        for samples, accel in self._commands.segments(start, end):
            g, h = self._commands.model(samples)
            x = g @ x + h * accel                                    # (14)
            covariance = g @ covariance @ g.T + self._accel_noise**2 * np.outer(h, h)
        return x, covariance

    def measure(self, measurement: Measurement) -> None:
        """Predict to the measurement's sample and, if it is finite, update with it."""
        if measurement.sample < self._sample:
            self.dropped += 1              # out of order: older than what the filter holds
            return
        self._x, self._covariance = self._predict(self._x, self._covariance, self._sample,
                                                  measurement.sample)
        self._sample = measurement.sample
        self._commands.forget_before(measurement.sample)
        if not (math.isfinite(measurement.position) and math.isfinite(measurement.swing)):
            self.dropped += 1
            return
        # C = [[1, 0, 0, 0], [0, 0, 1, 0]] takes p and theta: C x, C P and P C^T are those
        # entries, rows and columns of x and P, and S = C P C^T + R is inverted in closed
        # form (2 x 2), which costs a fraction of np.linalg.inv on so small a matrix
        x, covariance = self._x, self._covariance
        rows, columns = covariance[OBSERVED], covariance[:, OBSERVED]
        (a, b), (c, d) = rows[:, OBSERVED] + self._measurement_noise
        inverse = np.array([[d, -b], [-c, a]]) / (a * d - b * c)
        gain = columns @ inverse
        innovation = np.array([measurement.position - x[0], measurement.swing - x[2]])
        self._x = x + gain @ innovation
        self._covariance = covariance - gain @ rows                 # (I - K C) P

    def estimate(self, at: int) -> np.ndarray:
        """Return [p, v, theta, omega] predicted to plant sample ``at`` (>= the last measured)."""
        return self._commands.predict(self._x, self._sample, max(at, self._sample))

    @property
    def covariance(self) -> np.ndarray:
        """The covariance of the filter's state at its last measurement (a copy)."""
        return self._covariance.copy()


def steady_covariance(config: CraneConfig, max_measurements: int = 1_000_000) -> np.ndarray:
    """Return the covariance the filter converges to, measuring every ``sensing.period``.

    The fixed point of the filter's own predict/update (the discrete Riccati equation's
    solution, after the update): a long-running estimator's covariance, whatever it started
    from, so a filter started elsewhere from a recorded state takes its measurements alike.
    Iterated until a step changes it no more than rounding does.
    """
    covariance = None
    for following in _covariances(config, max_measurements):
        if covariance is not None and (np.max(np.abs(following - covariance))
                                       <= 1e-14 * np.max(np.abs(following))):
            return following
        covariance = following
    raise ValueError(f'the estimator covariance did not converge in {max_measurements} '
                     'measurements (estimator.accel_noise, sensing.period)')


def _covariances(config: CraneConfig, measurements: int, initial=None, first: int = 0):
    """Yield the covariance of a filter after each measurement, every sensing.period.

    The filter starts at sample 0 with ``initial`` (None: initial_std) and measures from
    sample ``first`` on; the covariance depends on when it measured, not on the values.
    """
    estimator = StateEstimator(config, start_covariance=initial)
    step = round(config.sensing.period / config.timing.t_0)
    for n in range(measurements):
        estimator.measure(Measurement(first + n * step, 0.0, 0.0))   # values do not matter
        yield estimator.covariance


def covariance_after(config: CraneConfig, initial, first: int, at: int) -> np.ndarray:
    """Return the covariance at sample ``at`` of a filter started at sample 0 with ``initial``.

    It measured every sensing.period from sample ``first`` to ``at`` (a whole number of
    periods after it), none lost: what a recorded estimator's covariance was where its bag
    began, if it started ``first`` before its first measurement.
    """
    step = round(config.sensing.period / config.timing.t_0)
    if not 0 <= first <= at or (at - first) % step:
        raise ValueError(f'the first measurement (sample {first}) must be a whole number of '
                         f'sensing periods ({step} samples) at or before sample {at}')
    *_, covariance = _covariances(config, (at - first) // step + 1, initial, first)
    return covariance


def identify_filter_start(config: CraneConfig, state, start: int, commands, measurements,
                          estimates, delay_samples: int, max_age: int):
    """Return (initial covariance, first measurement, difference) of a recorded filter.

    The filter's state at ``start`` is known (its estimate there), its covariance is not: it
    depends on the covariance it started with at sample 0 (``initial_std`` or ``steady``)
    and its first measurement. Each candidate, the first measurement up to ``max_age``
    measurements before ``start``, runs a filter from ``state`` through ``commands``
    ((sample, accel)) and ``measurements``; the one whose estimates (at each arrival) come
    closest to the recorded ``estimates`` (sample -> [p, v, theta, omega]) is returned, with
    its largest difference (0: the recorded filter reproduced to the last bit).
    """
    step = round(config.sensing.period / config.timing.t_0)
    bases = {'initial_std': None, 'steady': steady_covariance(config)}
    best = None
    for name, initial in bases.items():
        for first in range(start, max(start - max_age * step, start % step) - 1, -step):
            estimator = StateEstimator(config, state, start,
                                       covariance_after(config, initial, first, start))
            for sample, accel in commands:
                estimator.command(sample, accel)
            difference = 0.0
            for measurement in measurements:
                estimator.measure(measurement)
                arrival = measurement.sample + delay_samples
                difference = max(difference, float(np.max(np.abs(
                    estimator.estimate(arrival) - np.asarray(estimates[arrival])))))
            if best is None or difference < best[2]:
                best = (name, first, difference)
    return best


def measured_state(config: CraneConfig, estimate, delay_samples: int) -> np.ndarray:
    """Return the filter's state at a measurement's sample from its estimate at the arrival.

    An estimate is the filter's state predicted ``delay_samples`` on, by (14); this inverts
    that prediction with the crane at rest in between (no acceleration commanded), as it is
    before a move. Exact for no delay, to rounding otherwise.
    """
    g, _ = CommandedAccelerations(config.timing.t_0, config.plant).model(delay_samples)
    return np.linalg.solve(g, np.asarray(estimate, dtype=float))
