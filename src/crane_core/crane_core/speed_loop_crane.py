"""The drive emulator's crane: a trolley under a first-order speed loop and the payload of (2).

Integrated by its own RK4, apart from the simulator's (``plant``), so that hardware mode is
checked against other equations than the ones the controllers were built on.
"""

import math

from crane_core.plant import actuating_force_for

NS = 1_000_000_000

State = tuple[float, float, float, float]


class SpeedLoopCrane:
    """The trolley under the speed loop and the payload of eq. (2), from ``time_ns`` on.

    The speed reference runs on a ramp: ``reference`` now, changing at ``slope`` [m/s^2]
    until ``ramp_end_ns``, where it is ``ramp_target`` and stays. ``config`` is the
    emulator's ``DriveConfig`` (its plant, friction and drive).
    """

    def __init__(self, config, time_ns: int, position: float = 0.0):
        self._plant, self._friction, self._drive = config.plant, config.friction, config.drive
        self._step_ns = round(config.drive.step * NS)
        self.time_ns = time_ns
        self.state: State = (position, 0.0, 0.0, 0.0)
        self.reference = 0.0
        self.slope = 0.0
        self.ramp_end_ns: int | None = None
        self.ramp_target = 0.0

    def ramp(self, target: float, duration_s: float | None) -> None:
        """Ramp the reference to ``target`` within ``duration_s`` (None: at a_max), from now.

        The rate is within a_max, the target within v_max; a shorter ramp than asked for
        when a_max binds, a longer one never.
        """
        limit = self._drive.v_max
        target = min(max(target, -limit), limit)
        change = target - self.reference
        a_max = self._drive.a_max
        rate = a_max if duration_s is None else min(abs(change) / duration_s, a_max)
        if change == 0.0 or rate == 0.0:
            self.slope, self.ramp_end_ns = 0.0, None
            return
        if duration_s is not None and rate < abs(change) / duration_s:
            target = self.reference + math.copysign(rate * duration_s, change)
        self.slope = math.copysign(rate, change)
        self.ramp_target = target
        self.ramp_end_ns = self.time_ns + max(1, round(abs(target - self.reference) / rate * NS))

    def accelerate(self, accel: float) -> None:
        """Ramp the reference at ``accel`` [m/s^2] (within a_max) until it reaches v_max."""
        accel = min(max(accel, -self._drive.a_max), self._drive.a_max)
        if accel == 0.0:
            self.slope, self.ramp_end_ns = 0.0, None
            return
        self.ramp(math.copysign(self._drive.v_max, accel),
                  abs(math.copysign(self._drive.v_max, accel) - self.reference) / abs(accel))

    def brake(self) -> None:
        """Ramp the reference to 0 at a_max (the drive's own stop), then hold."""
        self.ramp(0.0, None)

    def _derivative(self, s: State, reference: float) -> State:
        _, v, theta, omega = s
        accel = (reference - v) / self._drive.tau                         # the speed loop
        swing = -(math.cos(theta) * accel + self._plant.g * math.sin(theta)) / self._plant.l  # (2)
        return v, accel, omega, swing

    def _rk4(self, dt: float) -> None:
        s, r = self.state, self.reference
        half = 0.5 * dt
        k1 = self._derivative(s, r)
        k2 = self._derivative(tuple(x + half * k for x, k in zip(s, k1)), r + half * self.slope)
        k3 = self._derivative(tuple(x + half * k for x, k in zip(s, k2)), r + half * self.slope)
        k4 = self._derivative(tuple(x + dt * k for x, k in zip(s, k3)), r + dt * self.slope)
        self.state = tuple(x + dt / 6.0 * (a + 2.0 * (b + c) + d)
                           for x, a, b, c, d in zip(s, k1, k2, k3, k4))

    def advance_to(self, time_ns: int) -> None:
        """Integrate to ``time_ns``, steps cut at the ramp's end."""
        while self.time_ns < time_ns:
            end = min(time_ns, self.time_ns + self._step_ns)
            if self.ramp_end_ns is not None:
                end = min(end, self.ramp_end_ns)
            dt = (end - self.time_ns) / NS
            self._rk4(dt)
            self.reference += self.slope * dt
            self.time_ns = end
            if end == self.ramp_end_ns:
                self.reference, self.slope, self.ramp_end_ns = self.ramp_target, 0.0, None

    def force(self) -> float:
        """Return the force the speed loop exerts now, friction included [N], (10)-(12)."""
        accel = (self.reference - self.state[1]) / self._drive.tau
        return actuating_force_for(self.state, accel, self._plant, self._friction)
