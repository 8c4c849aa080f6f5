"""The trolley accelerations commanded from plant samples on, and the state they lead to.

Both the estimator (predicting to a measurement, and on to the time an estimate is used) and
the move (predicting the state at the next command instant, the preparation step of a
real-time MPC) run the linear model (14) over the commanded accelerations, discretized
exactly for each piece of constant acceleration.
"""

import numpy as np

from crane_core.config import PlantParams
from crane_core.linear_model import discretize


class CommandedAccelerations:
    """Piecewise-constant acceleration commands [m/s^2], each held from its plant sample on."""

    def __init__(self, t_0: float, plant: PlantParams, first: tuple[int, float] = (0, 0.0)):
        self._t_0 = t_0
        self._plant = plant
        self._commands: list[tuple[int, float]] = [first]      # (from sample, accel)
        self._models: dict[tuple[int, float], tuple[np.ndarray, np.ndarray]] = {}

    def update_plant(self, plant: PlantParams) -> None:
        """Predict with new plant parameters (a measured rope length) from now on."""
        self._plant = plant
        self._models.clear()

    def command(self, sample: int, accel: float) -> None:
        """Hold ``accel`` from plant sample ``sample`` on; it replaces any command from there.

        A repeat of a command held (the same sample and value, sent again in case it was
        lost), or a command from before the oldest one held (forgotten: no prediction starts
        there), changes nothing: the commands after it stay.
        """
        if (sample, accel) in self._commands or sample < self._commands[0][0]:
            return
        while self._commands and self._commands[-1][0] >= sample:
            self._commands.pop()
        self._commands.append((sample, accel))

    def forget_before(self, sample: int) -> None:
        """Drop the commands that ended before ``sample``: no prediction starts earlier."""
        while len(self._commands) > 1 and self._commands[1][0] <= sample:
            self._commands.pop(0)

    def model(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Return G, H of (14) over ``samples`` plant samples."""
        key = (samples, self._plant.l)
        if key not in self._models:
            self._models[key] = discretize(self._plant.l, self._plant.g, samples * self._t_0)
        return self._models[key]

    def segments(self, start: int, end: int) -> list[tuple[int, float]]:
        """Split [start, end) into (samples, accel) pieces of constant commanded acceleration."""
        pieces = []
        for index, (begin, accel) in enumerate(self._commands):
            finish = self._commands[index + 1][0] if index + 1 < len(self._commands) else end
            lo, hi = max(begin, start), min(finish, end)
            if hi > lo:
                pieces.append((hi - lo, accel))
        return pieces

    def predict(self, state, start: int, end: int) -> np.ndarray:
        """Return [p, v, theta, omega] at sample ``end`` from ``state`` at ``start``, by (14)."""
        x = np.asarray(state, dtype=float)
        for samples, accel in self.segments(start, end):
            g, h = self.model(samples)
            x = g @ x + h * accel
        return x
