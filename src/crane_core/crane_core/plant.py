"""The nonlinear overhead crane of Sec. 2: dynamics (1)-(4), inverse dynamics, integrator.

State ``[p, v, theta, omega]``: trolley position [m] and velocity [m/s], swing angle [rad] and
rate [rad/s]. The swing angle is measured from the vertical, positive when the payload is
ahead of the trolley (payload at ``p + l sin(theta)``), so accelerating forwards swings the
payload to negative angles. Forces are along +p [N].
"""

import math
from typing import Sequence

from crane_core.config import FrictionParams, ParameterStep, PlantParams, replace

State = tuple[float, float, float, float]

# Bounds no crane's state reaches: a value beyond one is a broken sensor or message
MAX_TRAVEL = 1e3           # [m]
MAX_SPEED = 1e2            # [m/s]
MAX_SWING_RATE = 1e2       # [rad/s]


def physical(state: Sequence[float]) -> bool:
    """Say whether [p, v, theta, omega] can be a crane's state.

    Finite, the payload below the trolley (|theta| < pi / 2, where (1)-(2) hold), and within
    MAX_TRAVEL, MAX_SPEED and MAX_SWING_RATE.
    """
    p, v, theta, omega = state
    return (math.isfinite(p) and math.isfinite(v) and math.isfinite(theta)
            and math.isfinite(omega) and abs(p) <= MAX_TRAVEL and abs(v) <= MAX_SPEED
            and abs(theta) < 0.5 * math.pi and abs(omega) <= MAX_SWING_RATE)


def friction_force(velocity: float, friction: FrictionParams) -> float:
    """F_r of eq. (4) [N]: Coulomb (smoothed by tanh), viscous and quadratic terms."""
    return (friction.f_r0 * math.tanh(velocity / friction.xi) + friction.k_p * velocity
            + friction.k_r * abs(velocity) * velocity)


def accelerations(state: Sequence[float], total_force: float,
                  plant: PlantParams) -> tuple[float, float]:
    """Return the trolley and swing accelerations from eqs. (1)-(2) for the total force F."""
    _, _, theta, omega = state
    sin_t, cos_t = math.sin(theta), math.cos(theta)
    # (2) gives theta'' = -(cos(theta) p'' + g sin(theta)) / l; put into (1) and solve for p''.
    trolley = ((total_force + plant.m * sin_t * (plant.g * cos_t + plant.l * omega * omega))
               / (plant.M + plant.m * sin_t * sin_t))
    swing = -(cos_t * trolley + plant.g * sin_t) / plant.l
    return trolley, swing


def actuating_force_for(state: Sequence[float], acceleration: float, plant: PlantParams,
                        friction: FrictionParams | None) -> float:
    """Inverse dynamics from (10)-(12): the F_a that gives trolley acceleration a [N].

    With ``friction`` given, the force also cancels the friction F_r(v) of (13) (friction
    compensation); with ``None`` it is only the force that the masses need. The disturbance
    is unknown to the drive and taken as zero.
    """
    _, velocity, theta, omega = state
    sin_t, cos_t = math.sin(theta), math.cos(theta)
    # (10) with theta'' from (11): (M + m sin^2) a - m sin (g cos + l omega^2) = F.
    force = ((plant.M + plant.m * sin_t * sin_t) * acceleration
             - plant.m * sin_t * (plant.g * cos_t + plant.l * omega * omega))
    if friction is not None:
        force += friction_force(velocity, friction)  # (12): F_a = F + F_r - d, d = 0
    return force


def mechanical_energy(state: Sequence[float], plant: PlantParams) -> float:
    """Kinetic plus potential energy of trolley and payload [J] (zero potential at the pivot)."""
    _, v, theta, omega = state
    kinetic = (0.5 * (plant.M + plant.m) * v * v + plant.m * plant.l * math.cos(theta) * v * omega
               + 0.5 * plant.m * plant.l * plant.l * omega * omega)
    return kinetic - plant.m * plant.g * plant.l * math.cos(theta)


def rk4_step(state: State, actuating_force: float, disturbance: float, dt: float,
             plant: PlantParams, friction: FrictionParams | None) -> State:
    """Advance the state by dt [s] with F_a and d held, friction evaluated at each stage.

    The classical fourth-order Runge-Kutta method is adequate at t_0 = 0.5 ms: the fastest
    dynamics are the tanh friction's slope f_r0 / xi over the trolley mass (about 60 1/s, so
    lambda t_0 ~ 0.03, far inside RK4's stability bound of 2.8) and the pendulum at w_n ~ 3.6
    rad/s (w_n t_0 ~ 2e-3); the local error is O(t_0^5), which keeps the energy of the
    frictionless pendulum to well below 1e-9 of its swing energy over 100 s (tested).
    """
    applied = actuating_force + disturbance

    def slopes(v: float, theta: float, omega: float) -> tuple[float, float]:
        force = applied if friction is None else applied - friction_force(v, friction)  # (3)
        return accelerations((0.0, v, theta, omega), force, plant)

    # the stages' p' and theta' are their v and omega: only v and omega need slopes()
    p, v, th, om = state
    h = 0.5 * dt
    a1, b1 = slopes(v, th, om)
    v2, th2, om2 = v + h * a1, th + h * om, om + h * b1
    a2, b2 = slopes(v2, th2, om2)
    v3, th3, om3 = v + h * a2, th + h * om2, om + h * b2
    a3, b3 = slopes(v3, th3, om3)
    v4, th4, om4 = v + dt * a3, th + dt * om3, om + dt * b3
    a4, b4 = slopes(v4, th4, om4)
    w = dt / 6.0
    return (p + w * (v + 2.0 * (v2 + v3) + v4), v + w * (a1 + 2.0 * (a2 + a3) + a4),
            th + w * (om + 2.0 * (om2 + om3) + om4), om + w * (b1 + 2.0 * (b2 + b3) + b4))


class ParameterSchedule:
    """The plant's parameters over time: the nominal ones changed by steps at given times."""

    def __init__(self, nominal: PlantParams, steps: Sequence[ParameterStep]):
        self._times = [step.time for step in steps]
        self._params = [nominal]
        for step in steps:
            self._params.append(replace(self._params[-1], **{step.name: step.value}))

    def at(self, time: float) -> PlantParams:
        """Parameters in force at ``time`` [s] (a step at t applies from t on)."""
        index = 0
        while index < len(self._times) and self._times[index] <= time:
            index += 1
        return self._params[index]
