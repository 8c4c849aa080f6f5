"""The energy-based feedback laws the paper compares with in Sec. 5.4: E^2, TKE and EEM.

Each is a force law, eqs. (33)-(35), with the state [p, v, theta, omega] measured every
``baselines.energy_period`` and the force held in between. The laws are written for the
frictionless crane: their force F is the net force of (3), F = F_a - F_r. The paper is silent
on friction, and the trolley must overcome f_r0 = 4.4 N of Coulomb friction (4) before it
moves, so a PD-like law on its own stalls short of p_d. Here the law adds the friction
compensation a drive does: F_a = F + F_r(v), with F_r of (4) at the measured speed and the
configured friction model. With the model exact the crane then sees the law's F, which is
what the laws' Lyapunov arguments assume; a friction model error or the disturbance d is left
to the law's own feedback.

Limits: none of the three laws enforces v_max, a_max or theta_max. They are regulators from
the start; their gains (``./crane tune``, ``gain_tuning``) are chosen so that the swing stays
well within theta_max, and ``./crane reproduce`` reports the speed and acceleration they
reach. The paper notes the same of them: they "cannot strictly follow" the constraints.
There is no integral state, so nothing winds up.
"""

import math
from typing import Sequence

from crane_core.config import CraneConfig, PlantParams
from crane_core.controller import Controller
from crane_core.plant import friction_force, mechanical_energy


class _EnergyLaw(Controller):
    """Shared plumbing: period, plant, friction compensation; subclasses give F of (33)-(35)."""

    command_kind = 'force'

    def __init__(self, config: CraneConfig):
        self.period = config.baselines.energy_period
        self.plant = config.plant
        self._friction = config.friction
        self._target = config.task.p_d

    def update_plant(self, plant: PlantParams) -> None:
        """Use measured plant parameters (rope length, masses) from now on."""
        self.plant = plant

    def command(self, time: float, state: Sequence[float]) -> float:
        """Return F_a [N]: the law's net force plus the friction it must overcome (4)."""
        return self.net_force(state) + friction_force(state[1], self._friction)

    def net_force(self, state: Sequence[float]) -> float:
        raise NotImplementedError


def _swing_coupling(state: Sequence[float], plant: PlantParams) -> float:
    """Return zeta(theta, omega) = -m sin(theta) (l omega^2 + g cos(theta)) of (34) [N]."""
    theta, omega = state[2], state[3]
    return -plant.m * math.sin(theta) * (plant.l * omega * omega + plant.g * math.cos(theta))


class E2Law(_EnergyLaw):
    """E^2 control (33), Fang et al. 2003: the squared energy in the Lyapunov function.

    E(t) is the mechanical energy with its zero at rest (payload hanging), so that it is never
    negative and the denominator k_E m(theta) E + k_v stays positive.
    """

    def __init__(self, config: CraneConfig):
        super().__init__(config)
        gains = config.baselines
        self.k_p, self.k_d = gains.e2_kp, gains.e2_kd
        self.k_e, self.k_v = gains.e2_ke, gains.e2_kv

    def net_force(self, state: Sequence[float]) -> float:
        plant = self.plant
        error, speed, theta = state[0] - self._target, state[1], state[2]
        inertia = plant.M + plant.m * math.sin(theta) ** 2                   # m(theta)
        energy = mechanical_energy(state, plant) + plant.m * plant.g * plant.l
        return ((-(self.k_p * error + self.k_d * speed) * inertia              # (33)
                 + self.k_v * _swing_coupling(state, plant))
                / (self.k_e * inertia * energy + self.k_v))


class TkeLaw(_EnergyLaw):
    """Trolley-kinetic-energy control (34), Fang et al. 2001."""

    def __init__(self, config: CraneConfig):
        super().__init__(config)
        gains = config.baselines
        self.k_p, self.k_d = gains.tke_kp, gains.tke_kd
        self.k_e, self.k_v = gains.tke_ke, gains.tke_kv

    def net_force(self, state: Sequence[float]) -> float:
        error, speed, theta, omega = state[0] - self._target, state[1], state[2], state[3]
        coupling = (_swing_coupling(state, self.plant)
                    - self.plant.m * math.sin(theta) * math.cos(theta) * omega * speed)
        return ((-self.k_p * error - self.k_d * speed + self.k_v * coupling)      # (34)
                / (self.k_e + self.k_v))


class EemLaw(_EnergyLaw):
    """End-effector-motion control (35), Sun & Fang 2012: PD on p - k_a sin(theta)."""

    def __init__(self, config: CraneConfig):
        super().__init__(config)
        gains = config.baselines
        self.k_p, self.k_d, self.k_a = gains.eem_kp, gains.eem_kd, gains.eem_ka

    def net_force(self, state: Sequence[float]) -> float:
        error, speed, theta, omega = state[0] - self._target, state[1], state[2], state[3]
        return (-self.k_p * (error - self.k_a * math.sin(theta))                    # (35)
                - self.k_d * (speed - self.k_a * omega * math.cos(theta)))
