"""The configuration's typed sections: pydantic models, each key's type and range in one place.

Strict types (a bool or a string is no number, 1.5 no whole number), finite numbers, no
unknown key, frozen. The checks between keys are ``config_rules``; layering the files and
naming an error's source is ``config``.
"""

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_serializer, \
    model_validator

from crane_core import config_rules

Positive = Annotated[float, Field(gt=0.0)]
NonNegative = Annotated[float, Field(ge=0.0)]
Fraction = Annotated[float, Field(ge=0.0, lt=1.0)]
Count = Annotated[int, Field(gt=0)]
Seed = Annotated[int, Field(ge=0)]


class Section(BaseModel):
    """A section of crane.yaml: strict, finite, closed to unknown keys, immutable."""

    model_config = ConfigDict(strict=True, extra='forbid', frozen=True, allow_inf_nan=False)


class PlantParams(Section):
    """Masses [kg], rope length [m] and gravity [m/s^2] of eqs. (1)-(2)."""

    M: Positive
    m: Positive
    l: Positive  # noqa: E741 (the paper's symbol for the rope length)
    g: Positive

    @property
    def natural_frequency(self) -> float:
        """w_n = sqrt(g / l) of eq. (9) [rad/s]."""
        return math.sqrt(self.g / self.l)


class FrictionParams(Section):
    """Friction model of eq. (4): F_r = f_r0 tanh(v / xi) + k_p v + k_r |v| v."""

    f_r0: NonNegative
    k_p: NonNegative
    k_r: NonNegative
    xi: Positive


class Limits(Section):
    """Practical constraints (7)-(8): speed [m/s], acceleration [m/s^2], swing [rad]."""

    v_max: Positive
    a_max: Positive
    theta_max: Annotated[float, Field(gt=0.0, lt=math.pi / 2)]
    # the supervisor stops a move whose speed or swing passes trip_factor x v_max or theta_max
    trip_factor: Annotated[float, Field(ge=1.0)]


class Task(Section):
    """Rest-to-rest move from p = 0 to p_d [m] in T [s]."""

    p_d: float
    T: Positive


class Timing(Section):
    """Control period t_c and plant sampling period t_0 [s], and when commands are computed.

    ``prepare_ahead``: each command is computed one controller period before the instant it
    is for, from the state predicted to that instant (the preparation step of real-time MPC),
    so that it is at the drive on time; false is the paper's zero-delay setting.
    """

    t_c: Positive
    t_0: Positive
    prepare_ahead: bool

    @property
    def samples_per_control(self) -> int:
        """Plant samples in one control period."""
        return round(self.t_c / self.t_0)


DISTURBANCE_KINDS = ('none', 'random', 'impulse', 'sine')


class DisturbanceConfig(Section):
    """Force disturbance d(t) of eq. (3), acting on the trolley inside a time window."""

    kind: Literal[DISTURBANCE_KINDS]
    window_start: NonNegative
    window_end: NonNegative
    random_amplitude: NonNegative
    random_hold: Positive
    seed: Seed
    impulse_force: float
    impulse_duration: Positive
    sine_amplitude: float
    sine_frequency: Positive


PARAMETER_STEP_KEYS = ('M', 'm', 'l')


class StepForm(ValueError):
    """A parameter step that is not ``{time: s, <one of M, m, l>: value}``."""


class ParameterStep(Section):
    """A step change of one plant parameter (``M``, ``m`` or ``l``) at ``time`` [s].

    Written ``{time: s, <name>: value}`` in crane.yaml, and serialized the same way.
    """

    time: NonNegative
    name: Literal[PARAMETER_STEP_KEYS]
    value: Positive

    @model_validator(mode='before')
    @classmethod
    def _from_file_form(cls, data: Any) -> Any:
        if isinstance(data, ParameterStep) or isinstance(data, dict) and \
                set(data) == {'time', 'name', 'value'}:
            return data
        names = set(data) - {'time'} if isinstance(data, dict) else set()
        if len(names) != 1 or not names <= set(PARAMETER_STEP_KEYS) or 'time' not in data:
            raise StepForm('not {time: s, <name>: value}')
        (name,) = names
        return {'time': data['time'], 'name': name, 'value': data[name]}

    @model_serializer
    def _to_file_form(self) -> dict:
        return {'time': self.time, self.name: self.value}


class MetricsConfig(Section):
    """Tolerances of the terminal constraints, the windows of the swing metrics, a goal's."""

    position_tolerance: Positive
    velocity_tolerance: Positive
    swing_tolerance: Positive
    residual_window: Positive
    hold_window: NonNegative
    goal_position_tolerance: Positive
    goal_swing_tolerance: Positive
    settle_time: NonNegative


PARAMETER_KNOWLEDGE = ('measured', 'unknown')


class SensingConfig(Section):
    """What the drive and the controllers learn of the plant while it runs (``sensing``)."""

    parameter_changes: Literal[PARAMETER_KNOWLEDGE]
    ideal: bool
    period: Positive
    delay: NonNegative
    encoder_resolution: Positive
    swing_noise: Positive
    dropout: Fraction
    outage_start: NonNegative
    outage_duration: NonNegative
    seed: Seed


class EstimatorConfig(Section):
    """The Kalman filter's model of what it does not know (``estimator``)."""

    accel_noise: Positive
    initial_std: Positive


MPC_SOLVERS = ('osqp', 'daqp')


class MpcConfig(Section):
    """Weights and solver settings of the MPC (Sec. 4) and of the open-loop plan."""

    alpha: Annotated[float, Field(ge=0.0, le=1.0)]
    solver: Literal[MPC_SOLVERS]
    smoothing_weight: NonNegative
    terminal_penalty: Positive
    constraint_penalty: Positive
    tolerance: Positive
    max_iterations: Count
    period_iterations: Count
    plan_iterations: Count
    plan_tolerance: Positive


class BaselinesConfig(Section):
    """Rates [s] and gains of the baseline controllers: (33)-(35), the LQR, input shaping.

    Gains of (33)-(35) in SI units of the force law (N per m, N s per m, ...); the LQR's
    weights on [p - p_d, v, theta, omega, integral of p - p_d] and on the acceleration.
    """

    energy_period: Positive
    e2_kp: Positive
    e2_kd: Positive
    e2_ke: NonNegative
    e2_kv: Positive
    tke_kp: Positive
    tke_kd: Positive
    tke_ke: Positive
    tke_kv: NonNegative
    eem_kp: Positive
    eem_kd: Positive
    eem_ka: NonNegative
    lqr_period: Positive
    lqr_position_weight: Positive
    lqr_speed_weight: NonNegative
    lqr_swing_weight: NonNegative
    lqr_swing_rate_weight: NonNegative
    lqr_integral_weight: Positive
    lqr_integral_zone: Positive
    lqr_input_weight: Positive
    shaping_period: Positive
    shaping_accel: Positive
    shaping_feedback_bandwidth: NonNegative


class CraneConfig(Section):
    """Everything a run needs: the plant, its limits, the task, timing and the disturbance.

    ``changes`` in time order. Keys that must agree, and a crane the model cannot compute
    with, are rejected after the sections (``config_rules``).
    """

    plant: PlantParams
    friction: FrictionParams
    limits: Limits
    task: Task
    timing: Timing
    disturbance: DisturbanceConfig
    changes: tuple[ParameterStep, ...] = Field(default=(), strict=False)
    metrics: MetricsConfig
    sensing: SensingConfig
    estimator: EstimatorConfig
    mpc: MpcConfig
    baselines: BaselinesConfig

    @field_validator('changes', mode='before')
    @classmethod
    def _none_is_no_change(cls, value: Any) -> Any:
        return () if value is None else value

    @field_validator('changes')
    @classmethod
    def _in_time_order(cls, steps: tuple) -> tuple:
        return tuple(sorted(steps, key=lambda step: step.time))

    @model_validator(mode='after')
    def _consistent(self) -> 'CraneConfig':
        config_rules.check_pairs(self)
        config_rules.check_model(self)
        return self

    @property
    def control_moves(self) -> int:
        """K = T / t_c, the number of control moves of the task."""
        return round(self.task.T / self.timing.t_c)


SECTIONS: dict[str, type[Section]] = {
    name: info.annotation for name, info in CraneConfig.model_fields.items()
    if isinstance(info.annotation, type) and issubclass(info.annotation, Section)}
