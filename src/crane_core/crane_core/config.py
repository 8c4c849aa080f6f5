"""Typed configuration of the crane, its task and the simulation, loaded from YAML.

The configuration is built in layers: the base file (``config/crane.yaml``), then optional
overlay files (scenarios) that change some of its values, then single ``section.key=value``
overrides. Every value is checked once, here, and an error names the file (or ``--set``) and
the key it came from, so that a node or a command never starts on a bad value.
"""

from dataclasses import asdict, dataclass, field, fields
import math
from pathlib import Path
import re
from typing import Any, Mapping, Sequence

import yaml


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names its source and key."""

    def __init__(self, source: str, key: str, reason: str):
        super().__init__(f'{source}: {key}: {reason}')
        self.source = source
        self.key = key
        self.reason = reason


@dataclass(frozen=True)
class Interval:
    """A key's allowed values, from ``low`` to ``high`` (open ends where said).

    The one place a range is written: the load checks it, and a node's ROS parameter of the
    key takes its descriptor range from it (``crane_ros.parameters``).
    """

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    text: str = ''              # the range in words, where numbers say it badly (pi/2)

    def __call__(self, value: float) -> str | None:
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return None if above and below else f'must be {self.said()}'

    def said(self) -> str:
        if self.text:
            return self.text
        if self.high == math.inf:
            return f'{">" if self.low_open else ">="} {self.low:g}'
        return (f'in {"(" if self.low_open else "["}{self.low:g}, {self.high:g}'
                f'{")" if self.high_open else "]"}')


@dataclass(frozen=True)
class Choice:
    """A key that takes one of a few names."""

    options: tuple[str, ...]

    def __call__(self, value: str) -> str | None:
        return None if value in self.options else f'must be one of {self.options}'


_positive = Interval(0.0, low_open=True)
_non_negative = Interval(0.0)


def _check(rule=None, kind: type = float):
    return field(metadata={'rule': rule, 'kind': kind})


@dataclass(frozen=True)
class PlantParams:
    """Masses [kg], rope length [m] and gravity [m/s^2] of eqs. (1)-(2)."""

    M: float = _check(_positive)
    m: float = _check(_positive)
    l: float = _check(_positive)  # noqa: E741 (the paper's symbol for the rope length)
    g: float = _check(_positive)

    @property
    def natural_frequency(self) -> float:
        """w_n = sqrt(g / l) of eq. (9) [rad/s]."""
        return math.sqrt(self.g / self.l)


@dataclass(frozen=True)
class FrictionParams:
    """Friction model of eq. (4): F_r = f_r0 tanh(v / xi) + k_p v + k_r |v| v."""

    f_r0: float = _check(_non_negative)
    k_p: float = _check(_non_negative)
    k_r: float = _check(_non_negative)
    xi: float = _check(_positive)


@dataclass(frozen=True)
class Limits:
    """Practical constraints (7)-(8): speed [m/s], acceleration [m/s^2], swing [rad]."""

    v_max: float = _check(_positive)
    a_max: float = _check(_positive)
    theta_max: float = _check(Interval(0.0, math.pi / 2, True, True, 'in (0, pi/2)'))
    # the supervisor stops a move whose speed or swing passes trip_factor x v_max or theta_max
    trip_factor: float = _check(Interval(1.0))


@dataclass(frozen=True)
class Task:
    """Rest-to-rest move from p = 0 to p_d [m] in T [s]."""

    p_d: float = _check()
    T: float = _check(_positive)


@dataclass(frozen=True)
class Timing:
    """Control period t_c and plant sampling period t_0 [s], and when commands are computed.

    ``prepare_ahead``: each command is computed one controller period before the instant it
    is for, from the state predicted to that instant (the preparation step of real-time MPC),
    so that it is at the drive on time; false is the paper's zero-delay setting, where the
    command for an instant is computed from the state at that instant.
    """

    t_c: float = _check(_positive)
    t_0: float = _check(_positive)
    prepare_ahead: bool = _check(kind=bool)

    @property
    def samples_per_control(self) -> int:
        """Plant samples in one control period."""
        return round(self.t_c / self.t_0)


DISTURBANCE_KINDS = ('none', 'random', 'impulse', 'sine')


@dataclass(frozen=True)
class DisturbanceConfig:
    """Force disturbance d(t) of eq. (3), acting on the trolley inside a time window."""

    kind: str = _check(Choice(DISTURBANCE_KINDS), str)
    window_start: float = _check(_non_negative)
    window_end: float = _check(_non_negative)
    random_amplitude: float = _check(_non_negative)
    random_hold: float = _check(_positive)
    seed: int = _check(_non_negative, int)
    impulse_force: float = _check()
    impulse_duration: float = _check(_positive)
    sine_amplitude: float = _check()
    sine_frequency: float = _check(_positive)


PARAMETER_STEP_KEYS = ('M', 'm', 'l')


@dataclass(frozen=True)
class ParameterStep:
    """A step change of one plant parameter (``M``, ``m`` or ``l``) at ``time`` [s]."""

    time: float
    name: str
    value: float


@dataclass(frozen=True)
class MetricsConfig:
    """Tolerances of the terminal constraints, the windows of the swing metrics, a goal's."""

    position_tolerance: float = _check(_positive)
    velocity_tolerance: float = _check(_positive)
    swing_tolerance: float = _check(_positive)
    residual_window: float = _check(_positive)
    hold_window: float = _check(_non_negative)
    goal_position_tolerance: float = _check(_positive)
    goal_swing_tolerance: float = _check(_positive)
    settle_time: float = _check(_non_negative)


PARAMETER_KNOWLEDGE = ('measured', 'unknown')


@dataclass(frozen=True)
class SensingConfig:
    """What the drive and the controllers learn of the plant while it runs (``sensing``)."""

    parameter_changes: str = _check(Choice(PARAMETER_KNOWLEDGE), str)
    ideal: bool = _check(kind=bool)
    period: float = _check(_positive)
    delay: float = _check(_non_negative)
    encoder_resolution: float = _check(_positive)
    swing_noise: float = _check(_positive)
    dropout: float = _check(Interval(0.0, 1.0, high_open=True))
    outage_start: float = _check(_non_negative)
    outage_duration: float = _check(_non_negative)
    seed: int = _check(_non_negative, int)


@dataclass(frozen=True)
class EstimatorConfig:
    """The Kalman filter's model of what it does not know (``estimator``)."""

    accel_noise: float = _check(_positive)
    initial_std: float = _check(_positive)


MPC_SOLVERS = ('osqp', 'daqp')


@dataclass(frozen=True)
class MpcConfig:
    """Weights and solver settings of the MPC (Sec. 4) and of the open-loop plan."""

    alpha: float = _check(Interval(0.0, 1.0))
    solver: str = _check(Choice(MPC_SOLVERS), str)
    smoothing_weight: float = _check(_non_negative)
    terminal_penalty: float = _check(_positive)
    constraint_penalty: float = _check(_positive)
    tolerance: float = _check(_positive)
    max_iterations: int = _check(_positive, int)
    period_iterations: int = _check(_positive, int)
    plan_iterations: int = _check(_positive, int)
    plan_tolerance: float = _check(_positive)


@dataclass(frozen=True)
class BaselinesConfig:
    """Rates [s] and gains of the baseline controllers: (33)-(35), the LQR, input shaping.

    Gains of (33)-(35) in SI units of the force law (N per m, N s per m, ...); the LQR's
    weights on [p - p_d, v, theta, omega, integral of p - p_d] and on the acceleration.
    """

    energy_period: float = _check(_positive)
    e2_kp: float = _check(_positive)
    e2_kd: float = _check(_positive)
    e2_ke: float = _check(_non_negative)
    e2_kv: float = _check(_positive)
    tke_kp: float = _check(_positive)
    tke_kd: float = _check(_positive)
    tke_ke: float = _check(_positive)
    tke_kv: float = _check(_non_negative)
    eem_kp: float = _check(_positive)
    eem_kd: float = _check(_positive)
    eem_ka: float = _check(_non_negative)
    lqr_period: float = _check(_positive)
    lqr_position_weight: float = _check(_positive)
    lqr_speed_weight: float = _check(_non_negative)
    lqr_swing_weight: float = _check(_non_negative)
    lqr_swing_rate_weight: float = _check(_non_negative)
    lqr_integral_weight: float = _check(_positive)
    lqr_integral_zone: float = _check(_positive)
    lqr_input_weight: float = _check(_positive)
    shaping_period: float = _check(_positive)
    shaping_accel: float = _check(_positive)
    shaping_feedback_bandwidth: float = _check(_non_negative)


@dataclass(frozen=True)
class CraneConfig:
    """Everything a run needs: the plant, its limits, the task, timing and the disturbance."""

    plant: PlantParams
    friction: FrictionParams
    limits: Limits
    task: Task
    timing: Timing
    disturbance: DisturbanceConfig
    changes: tuple[ParameterStep, ...]
    metrics: MetricsConfig
    sensing: SensingConfig
    estimator: EstimatorConfig
    mpc: MpcConfig
    baselines: BaselinesConfig

    @property
    def control_moves(self) -> int:
        """K = T / t_c, the number of control moves of the task."""
        return round(self.task.T / self.timing.t_c)


_SECTIONS = {
    'plant': PlantParams,
    'friction': FrictionParams,
    'limits': Limits,
    'task': Task,
    'timing': Timing,
    'disturbance': DisturbanceConfig,
    'metrics': MetricsConfig,
    'sensing': SensingConfig,
    'estimator': EstimatorConfig,
    'mpc': MpcConfig,
    'baselines': BaselinesConfig,
}
_LIST_SECTIONS = ('changes',)


def config_document(config: CraneConfig) -> dict:
    """Return the configuration as a crane.yaml document that load_config reads back."""
    def plain(value):
        return [plain(x) for x in value] if isinstance(value, (tuple, list)) else value
    document = {name: {key: plain(value) for key, value in asdict(getattr(config, name)).items()}
                for name in _SECTIONS}
    document['changes'] = [{'time': step.time, step.name: step.value} for step in config.changes]
    return document


def _whole_multiple(numerator: float, denominator: float) -> bool:
    ratio = numerator / denominator
    return abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) and round(ratio) >= 1


class _Layers:
    """Merged raw values, the source (file or ``--set``) each came from, and the sources' order.

    The order says which of two keys the user changed last: ``--set`` comes after a scenario
    file, which comes after the base file. An error between keys names that one first.
    """

    def __init__(self):
        self.values: dict[str, Any] = {}
        self.sources: dict[str, str] = {}
        self._order: dict[str, int] = {}      # source -> its place in the layering

    def source_of(self, key: str) -> str:
        section = re.split(r'[.\[]', key, maxsplit=1)[0]
        return self.sources.get(key, self.sources.get(section, '<config>'))

    def named(self, key: str, value: Any) -> str:
        """Say ``key = value (source)``: a key an error involves besides the one it blames."""
        return f'{key} = {value!r} ({self.source_of(key)})'

    def last_set(self, *keys: str) -> str:
        """Return the key among ``keys`` that the latest layer set (the first one on a tie)."""
        return max(keys, key=lambda key: self._order.get(self.source_of(key), -1))

    def error(self, key: str, value: Any, reason: str) -> 'ConfigError':
        return ConfigError(self.source_of(key), key, f'{reason}, got {value!r}')

    def merge(self, document: Any, source: str) -> None:
        if not isinstance(document, Mapping):
            raise ConfigError(source, '<top level>', 'must be a mapping of sections')
        self._order.setdefault(source, len(self._order))
        for section, body in document.items():
            if section in _LIST_SECTIONS:
                self.set(section, body, source)
                continue
            if section not in _SECTIONS:
                known = ', '.join([*_SECTIONS, *_LIST_SECTIONS])
                raise ConfigError(source, str(section), f'unknown section (known: {known})')
            if not isinstance(body, Mapping):
                raise ConfigError(source, section, 'must be a mapping of keys')
            self.sources.setdefault(section, source)
            for key, value in body.items():
                self.set(f'{section}.{key}', value, source)

    def set(self, dotted: str, value: Any, source: str) -> None:
        section, _, key = dotted.partition('.')
        if key:
            names = [f.name for f in fields(_SECTIONS[section])]
            if key not in names:
                raise ConfigError(source, dotted, f'unknown key (known: {", ".join(names)})')
        self._order.setdefault(source, len(self._order))
        self.values[dotted] = value
        self.sources[dotted] = source


def _typed(value: Any, kind: type, source: str, key: str) -> Any:
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f'must be true or false, got {value!r}')
        return value
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f'must be a string, got {value!r}')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(source, key, f'must be a number, got {value!r}')
    if kind is int:
        if not isinstance(value, int):
            raise ConfigError(source, key, f'must be a whole number, got {value!r}')
        return value
    if not math.isfinite(value):
        raise ConfigError(source, key, f'must be finite, got {value!r}')
    return float(value)


def _checked(spec, raw: Any, source: str, dotted: str) -> Any:
    """Return the value of one field, typed and checked against its rule (ConfigError)."""
    value = _typed(raw, spec.metadata['kind'], source, dotted)
    rule = spec.metadata['rule']
    reason = rule(value) if rule else None
    if reason:
        raise ConfigError(source, dotted, f'{reason}, got {value!r}')
    return value


def _build_section(layers: _Layers, section: str):
    cls = _SECTIONS[section]
    kwargs = {}
    for spec in fields(cls):
        dotted = f'{section}.{spec.name}'
        if dotted not in layers.values:
            raise ConfigError(layers.source_of(section), dotted, 'missing')
        kwargs[spec.name] = _checked(spec, layers.values[dotted], layers.source_of(dotted),
                                     dotted)
    return cls(**kwargs)


def section_from(cls, body: Any, source: str, section: str):
    """Build the section dataclass ``cls`` of another file from its mapping ``body``.

    Every key checked as load_config checks crane.yaml's (type, rule; missing or unknown
    keys named): config/drive_emulator.yaml reuses the plant's and the friction's sections.
    """
    if not isinstance(body, Mapping):
        raise ConfigError(source, section, 'must be a mapping of keys')
    names = [spec.name for spec in fields(cls)]
    for key in body:
        if key not in names:
            raise ConfigError(source, f'{section}.{key}',
                              f'unknown key (known: {", ".join(names)})')
    kwargs = {}
    for spec in fields(cls):
        dotted = f'{section}.{spec.name}'
        if spec.name not in body:
            raise ConfigError(source, dotted, 'missing')
        kwargs[spec.name] = _checked(spec, body[spec.name], source, dotted)
    return cls(**kwargs)


def _build_changes(layers: _Layers) -> list[tuple[str, ParameterStep]]:
    """Return the parameter steps in time order, each with its key (``changes[i]``)."""
    raw = layers.values.get('changes', [])
    source = layers.source_of('changes')
    if raw is None:
        return []
    if not isinstance(raw, Sequence) or isinstance(raw, str):
        raise ConfigError(source, 'changes', 'must be a list of {time: s, <M|m|l>: value}')
    steps = []
    for index, item in enumerate(raw):
        key = f'changes[{index}]'
        if not isinstance(item, Mapping) or set(item) - {'time', *PARAMETER_STEP_KEYS} or \
                'time' not in item or len(item) != 2:
            raise ConfigError(
                source, key, f'must be {{time: s, <one of {PARAMETER_STEP_KEYS}>: value}}, '
                f'got {item!r}')
        time = _typed(item['time'], float, source, f'{key}.time')
        if time < 0.0:
            raise ConfigError(source, f'{key}.time', f'must be >= 0, got {time!r}')
        (name,) = set(item) - {'time'}
        value = _typed(item[name], float, source, f'{key}.{name}')
        if value <= 0.0:
            raise ConfigError(source, f'{key}.{name}', f'must be > 0, got {value!r}')
        steps.append((key, ParameterStep(time, name, value)))
    return sorted(steps, key=lambda keyed: keyed[1].time)


_MULTIPLE = ('must be a whole multiple of {other}', 'must divide {other} a whole number of times')
# Pairs of keys that must agree: (first, second), whether (first value, second value) agree,
# and what each must do, said of it. When both came from the same layer, the first is blamed.
_PAIRED_RULES = (
    (('timing.t_c', 'timing.t_0'), _whole_multiple, _MULTIPLE),
    (('task.T', 'timing.t_c'), _whole_multiple, _MULTIPLE),
    (('sensing.period', 'timing.t_0'), _whole_multiple, _MULTIPLE),
    (('sensing.period', 'timing.t_c'), lambda period, t_c: _whole_multiple(t_c, period),
     _MULTIPLE[::-1]),
    (('sensing.delay', 'sensing.period'),
     lambda delay, period: delay == 0.0 or _whole_multiple(delay, period), _MULTIPLE),
    (('disturbance.window_end', 'disturbance.window_start'), lambda end, start: end > start,
     ('must be after {other}', 'must be before {other}')),
    (('metrics.residual_window', 'task.T'), lambda window, duration: window <= duration,
     ('must not exceed {other}', 'must be at least {other}')),
)


def config_value(config: CraneConfig, dotted: str) -> Any:
    """Return the value of the key ``section.key`` of ``config``."""
    section, _, key = dotted.partition('.')
    return getattr(getattr(config, section), key)


def _check_consistency(config: CraneConfig, layers: _Layers) -> None:
    """Check the pairs of keys that must agree; blame the one the user set last.

    ``--set task.T=0.5`` is then told that task.T must be at least metrics.residual_window,
    and where that came from, rather than the base file's residual_window that it is short.
    """
    for keys, agree, reasons in _PAIRED_RULES:
        values = [config_value(config, key) for key in keys]
        if agree(*values):
            continue
        blamed = keys.index(layers.last_set(*keys))
        other = layers.named(keys[1 - blamed], values[1 - blamed])
        raise layers.error(keys[blamed], values[blamed], reasons[blamed].format(other=other))


# The periods at which a controller samples the crane [s].
CONTROL_PERIODS = ('timing.t_c', 'baselines.energy_period', 'baselines.lqr_period',
                   'baselines.shaping_period')
RK4_STABILITY = 2.0 * math.sqrt(2.0)     # classical RK4 is stable for w t below this
# Physical scales of the model, each finite and above zero for any crane: (what it is, the
# symbols it needs, its value from them). One that overflows (or vanishes) makes every
# computation with it meaningless: --set plant.l=1e300 gives an infinite m l^2.
_SCALES = (
    ("the swing's natural frequency squared g / l", ('g', 'l'),
     lambda q: q['g'] / q['l']),
    ("the payload's moment of inertia m l^2", ('m', 'l'), lambda q: q['m'] * q['l'] * q['l']),
    ("the payload's potential energy m g l", ('m', 'g', 'l'),
     lambda q: q['m'] * q['g'] * q['l']),
    ('the force of full acceleration (M + m) a_max', ('M', 'm', 'a_max'),
     lambda q: (q['M'] + q['m']) * q['a_max']),
    ('the kinetic energy at full speed (M + m) v_max^2 / 2', ('M', 'm', 'v_max'),
     lambda q: 0.5 * (q['M'] + q['m']) * q['v_max'] * q['v_max']),
    ('the swing that full acceleration holds, a_max / g', ('a_max', 'g'),
     lambda q: q['a_max'] / q['g']),
)


def _disagreement(layers: _Layers, values: dict[str, Any], statement: str) -> ConfigError:
    """Return the error for keys that together make ``statement`` true, naming each one.

    It is raised for the key the user set last; the others follow with their sources.
    """
    key = layers.last_set(*values)
    others = ', '.join(layers.named(other, value) for other, value in values.items()
                       if other != key)
    return layers.error(key, values[key], f'{statement} (with {others})')


def _plant_variants(config: CraneConfig, keyed_steps) -> list[dict[str, tuple[str, float]]]:
    """Return the crane as the run meets it: symbol -> (key, value), nominal then each step."""
    symbols = {name: (f'plant.{name}', getattr(config.plant, name)) for name in 'Mmlg'}
    symbols.update({name: (f'limits.{name}', getattr(config.limits, name))
                    for name in ('a_max', 'v_max')})
    variants = [symbols]
    for key, step in keyed_steps:
        variants.append({**variants[-1], step.name: (f'{key}.{step.name}', step.value)})
    return variants


def _check_model(config: CraneConfig, layers: _Layers, keyed_steps) -> None:
    """Reject values that leave the model meaningless, for the crane before and after each step.

    Its scales must be finite; every control period must be under half a swing period (the
    Nyquist limit: slower, a controller sees the swing aliased and cannot damp it); the plant's
    RK4 step t_0 must stay inside the method's stability bound for the swing.
    """
    for symbols in _plant_variants(config, keyed_steps):
        for what, needed, scale in _SCALES:
            value = scale({name: symbols[name][1] for name in needed})
            if not (math.isfinite(value) and value > 0.0):
                raise _disagreement(layers, dict(symbols[name] for name in needed),
                                    f'{what} {"overflows" if value else "vanishes"}')
        (l_key, rope), (g_key, gravity) = symbols['l'], symbols['g']
        frequency = math.sqrt(gravity / rope)
        for period_key in CONTROL_PERIODS:
            period = config_value(config, period_key)
            if frequency * period >= math.pi:
                raise _disagreement(
                    layers, {l_key: rope, g_key: gravity, period_key: period},
                    f'a swing, 2 pi sqrt(l / g) = {2.0 * math.pi / frequency:.3g} s, must last '
                    f'more than two periods of {period_key}, or the controller cannot see it')
        if frequency * config.timing.t_0 >= RK4_STABILITY:
            raise _disagreement(
                layers, {l_key: rope, g_key: gravity, 'timing.t_0': config.timing.t_0},
                f'the plant integrates the swing unstably: sqrt(g / l) t_0 = '
                f'{frequency * config.timing.t_0:.3g} must be below {RK4_STABILITY:.3g} (RK4)')


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``section.key=value`` into the dotted key and the value parsed as YAML."""
    dotted, sep, raw = text.partition('=')
    if not sep or '.' not in dotted and dotted not in _LIST_SECTIONS:
        raise ConfigError('--set', text, 'must have the form section.key=value')
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as error:
        raise ConfigError('--set', dotted, f'value is not valid YAML: {error}') from None
    if isinstance(value, str):
        try:                        # YAML 1.1 reads 1e-5 (no dot) as a string
            value = float(value)
        except ValueError:
            pass
    return dotted.strip(), value


def read_yaml(path: Path, loader: type = yaml.SafeLoader) -> Any:
    """Return the YAML document of ``path``; a ConfigError in one line if it cannot be read."""
    try:
        text = path.read_text()
    except OSError as error:
        raise ConfigError(str(path), '<file>', f'cannot be read: {error.strerror}') from None
    try:
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        what = getattr(error, 'problem', None) or ' '.join(str(error).split())
        raise ConfigError(str(path), '<file>', f'is not valid YAML: {what}{where}') from None


def read_config_documents(base: str | Path, overlays: Sequence[str | Path] = ()) -> list:
    """Read the base file and the overlay files: [(document, source)] in layering order."""
    documents = [(read_yaml(Path(base)), str(base))]
    for overlay in overlays:
        document = read_yaml(Path(overlay))
        if document is not None:
            documents.append((document, str(overlay)))
    return documents


def build_config(documents: Sequence[tuple[Any, str]], overrides: Sequence[str] = (),
                 values: Mapping[str, Any] | None = None, values_source: str = '') -> CraneConfig:
    """Build and check the configuration: the documents in order, the overrides, ``values``.

    ``values`` (dotted key -> value) come last, from ``values_source``: a node's ROS
    parameters, checked by the same rules as a file, an error blaming them first.
    """
    layers = _Layers()
    for document, source in documents:
        layers.merge(document, source)
    for text in overrides:
        dotted, value = parse_override(text)
        section = dotted.partition('.')[0]
        if section not in _SECTIONS and section not in _LIST_SECTIONS:
            raise ConfigError('--set', dotted, 'unknown section')
        layers.set(dotted, value, '--set')
    for dotted, value in (values or {}).items():
        layers.set(dotted, value, values_source)
    sections = {name: _build_section(layers, name) for name in _SECTIONS}
    keyed_steps = _build_changes(layers)
    config = CraneConfig(changes=tuple(step for _, step in keyed_steps), **sections)
    _check_consistency(config, layers)
    _check_model(config, layers, keyed_steps)
    return config


def load_config(base: str | Path, overlays: Sequence[str | Path] = (),
                overrides: Sequence[str] = ()) -> CraneConfig:
    """Load the base file, apply overlay files in order, then ``section.key=value`` overrides."""
    return build_config(read_config_documents(base, overlays), overrides)


def key_rule(dotted: str) -> tuple[type, Any]:
    """Return the type of the key ``section.key`` and its rule (Interval, Choice or None)."""
    section, _, key = dotted.partition('.')
    spec = next(spec for spec in fields(_SECTIONS[section]) if spec.name == key)
    return spec.metadata['kind'], spec.metadata['rule']


def key_problem(dotted: str, value: Any) -> str | None:
    """Say why the key ``section.key`` cannot take ``value`` on its own, or None."""
    kind, rule = key_rule(dotted)
    try:
        value = _typed(value, kind, '', dotted)
    except ConfigError as error:
        return error.reason
    reason = rule(value) if rule else None
    return f'{reason}, got {value!r}' if reason else None
