"""Every node's parameters in one table, and a parameters file checked against it.

The nodes declare their parameters from ``NODE_PARAMETERS`` (type, range, choices,
description), and the same table checks a file in the ros__parameters layout before rcl
reads it: ``./crane run`` checks ``config/nodes.yaml`` before it starts a node, and each node
checks the files it is given before ``rclpy.init``. rcl and rclpy would reject the same bad
value, but with a traceback and without the file; a misspelt parameter they would ignore.
An error names the file, the node's section, the parameter and the reason::

    config/nodes.yaml: /**/crane_controller: estimate_timeout: must be in [0.001, 10.0], got 20.0

This module imports no ROS package: ``./crane`` checks the file before ROS is loaded.
"""

from dataclasses import dataclass
import math
from pathlib import Path
import re
from typing import Any, Iterator, Mapping

import yaml

from crane_bag.writer import COMPRESSIONS
from crane_core.config import ConfigError, key_problem, key_rule, read_yaml
from crane_core.registry import CONTROLLER_NAMES

MODES = ('lockstep', 'realtime')
LAYOUT = 'NODE: {ros__parameters: {NAME: VALUE}}'
INT64_MAX = 2 ** 63 - 1
KIND_NAMES = {float: 'a floating-point number (with a point: 1.0, not 1)', int: 'a whole number',
              bool: 'true or false', str: 'a string'}
LIST_NAMES = {str: 'a list of strings', float: 'a list of floating-point numbers (1.0, not 1)'}


@dataclass(frozen=True)
class Spec:
    """One parameter: its description, type (``list``: of ``items``), range or choices.

    ``key``: the crane.yaml key whose rule checks the value (``config_spec``); a parameter
    named as its key is that key of the node's configuration (``config_backed``).
    """

    description: str
    kind: type
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False
    key: str = ''
    items: type = str              # a list's: str or float

    def problem(self, value: Any) -> str | None:
        """Say why a node would reject ``value`` (rclpy for its type and range), or None."""
        if not self.takes(value):
            kind = LIST_NAMES[self.items] if self.kind is list else KIND_NAMES[self.kind]
            return f'must be {kind}, got {value!r}'
        if self.key:
            return key_problem(self.key, value)
        if self.low is not None and not self.low <= value <= self.high:
            return f'must be in [{self.low}, {self.high}], got {value!r}'
        if self.choices and value not in self.choices:
            return f'must be one of {", ".join(self.choices)}, got {value!r}'
        return None

    def takes(self, value: Any) -> bool:
        """Say whether ``value`` has the parameter's type, as rclpy sees it (1 is no double)."""
        if self.kind is list:
            return isinstance(value, list) and all(
                isinstance(x, self.items) and not isinstance(x, bool) for x in value)
        return isinstance(value, self.kind) and isinstance(value, bool) == (self.kind is bool)


def config_spec(key: str, description: str) -> Spec:
    """Return a parameter checked as the crane.yaml key ``key``, by the key's rule.

    Its type, range and choices are those of crane_core.config. The descriptor's range is
    closed: a value at an open end passes rclpy and is then rejected by the rule, which the
    description states.
    """
    rule = key_rule(key)
    low = high = None
    if not rule.options and (rule.low > -math.inf or rule.high < math.inf):
        low, high = rule.low, rule.high
        if rule.kind is int:
            low, high = int(low) + rule.low_open, min(high, INT64_MAX)
        description = f'{description}; must be {rule.said()}'
    return Spec(description, rule.kind, low, high, rule.options, key=key)


def config_backed(node: str) -> tuple[str, ...]:
    """Return the parameters of ``node`` that are keys of its configuration."""
    return tuple(name for name, spec in NODE_PARAMETERS[node].items() if spec.key == name)


# The controller's tunables that are crane.yaml keys, and why an engineer tunes them. Not
# here, fixed for the run: the crane itself (plant, friction: the estimator and the drive
# model it too, so it changes for every node at once, through the config or a measured
# step), the periods (the plant and the estimator step at the controller's), the task (each
# goal brings its own), sensing and the estimator's noise (other nodes).
CONTROLLER_TUNABLES = {
    'limits.v_max': 'trolley speed limit, eq. (7) [m/s]',
    'limits.a_max': 'trolley acceleration limit, eq. (8) [m/s^2]',
    'limits.theta_max': 'swing limit, eq. (8) [rad]',
    'limits.trip_factor': 'a move whose speed or swing passes this x v_max or theta_max is '
                          'stopped [-]',
    'mpc.solver': 'the QP solver of the MPC (daqp or osqp)',
    'mpc.smoothing_weight': 'penalty on acceleration changes, relative to J [-]: smoother '
                            'commands for the drive',
    'mpc.terminal_penalty': 'soft terminal constraints: penalty per unit of miss',
    'mpc.constraint_penalty': 'soft speed and swing limits: penalty per unit of overrun',
    'mpc.period_iterations': "bound on a period's solver iterations: the computer's speed",
    **{f'baselines.{law}_{gain}': f'({number}) {label} law: {gain} gain [{unit}]'
       for law, label, number, gains in (
           ('e2', 'E^2', 33, (('kp', 'N/m'), ('kd', 'N s/m'), ('ke', '1/(kg J)'), ('kv', 'kg'))),
           ('tke', 'TKE', 34, (('kp', 'N/m'), ('kd', 'N s/m'), ('ke', '-'), ('kv', '-'))),
           ('eem', 'EEM', 35, (('kp', 'N/m'), ('kd', 'N s/m'), ('ka', 'm'))))
       for gain, unit in gains},
    **{f'baselines.lqr_{name}_weight': f'LQR weight on {what} [{unit}]'
       for name, what, unit in (('position', 'p - p_d', '1/m^2'), ('speed', 'v', 's^2/m^2'),
                                ('swing', 'theta', '1/rad^2'),
                                ('swing_rate', 'omega', 's^2/rad^2'),
                                ('integral', 'the integral of p - p_d', '1/(m s)^2'),
                                ('input', 'the acceleration', 's^4/m^2'))},
    'baselines.lqr_integral_zone': "the LQR's integral runs only within this of p_d [m]",
    'baselines.shaping_accel': "ZV/ZVD trapezoid's acceleration [m/s^2]; above a_max, a_max",
    'baselines.shaping_feedback_bandwidth': 'ZV/ZVD position feedback bandwidth [rad/s]',
}

# declared by every crane node (runtime.ConfigParameters), and by rclpy on every node
SHARED = {
    'config_file': Spec("path of the run's resolved configuration (config.json, written by "
                        './crane run and up), or of a file in the layout of config/crane.yaml',
                        str, read_only=True),
    'use_sim_time': Spec('take time from /clock', bool),
    'start_type_description_service': Spec("rclpy's type description service", bool,
                                           read_only=True),
}
NODE_PARAMETERS: dict[str, dict[str, Spec]] = {
    'crane_plant': {
        'mode': Spec('lockstep or realtime', str, choices=MODES, read_only=True),
        'command_input': Spec('acceleration (cmd/accel, through the drive) or force '
                              '(cmd/force)', str, choices=('acceleration', 'force'),
                              read_only=True),
        'command_period': Spec('period of the commands [s], a whole multiple of t_0', float,
                               1e-4, 10.0, read_only=True),
        'command_timeout': Spec('realtime: no command for this long [s] and the drive brakes '
                                'to rest within a_max', float, 0.001, 60.0),
        'ground_truth_period': Spec('period of the state topic [s], a whole multiple of t_0 '
                                    'that divides sensing.period; 0: sensing.period, the rate '
                                    'the sensor node takes', float, 0.0, 1.0, read_only=True),
        'lockstep_command_timeout': Spec('lockstep: no command at an instant for this long [s '
                                         'of wall time] and the drive brakes to rest', float,
                                         0.1, 600.0),
    },
    'crane_sensors': {},
    'crane_estimator': {
        'measurement_delay': Spec('time from acquisition to arrival of a measurement [s]',
                                  float, 0.0, 1.0, read_only=True),
        'command_period': Spec('period of the commands [s]', float, 1e-4, 10.0,
                               read_only=True),
        'wait_for_commands': Spec("hold a measurement until its interval's command has "
                                  'arrived', bool, read_only=True),
        # a filter that ran before this node did (a re-run of a recording, replay.py)
        'initial_state': Spec("the filter's state [p, v, theta, omega] at initial_sample",
                              list, read_only=True, items=float),
        'initial_sample': Spec('the plant sample the filter starts at; measurements before '
                               'it are dropped', int, 0, 2**62, read_only=True),
        'initial_covariance': Spec("the filter's covariance at the start: initial_std (of "
                                   'the configuration, a filter just started) or steady (the '
                                   "one a long-running filter's has converged to)", str,
                                   choices=('initial_std', 'steady'), read_only=True),
        'initial_measured_from': Spec('-1: initial_covariance is the one at initial_sample; '
                                      'else the filter started at sample 0 with it and '
                                      'measured every sensing.period from this sample to '
                                      'initial_sample (a recorded filter of that age)', int,
                                      -1, 2**62, read_only=True),
    },
    'crane_controller': {
        'controller_type': Spec(f'the controller: one of {", ".join(CONTROLLER_NAMES)}', str,
                                choices=CONTROLLER_NAMES),
        # the weight of the next goal (mpc.alpha is its default)
        'alpha': config_spec('mpc.alpha', 'weight of energy against max swing in J, eq. (27)'),
        'estimate_timeout': Spec('realtime: no estimate received for this long stops the '
                                 'crane [s]', float, 0.001, 10.0),
        'mode': Spec('lockstep or realtime', str, choices=MODES, read_only=True),
        'command_period': Spec("the plant's period of the commands [s]: lockstep, a "
                               'controller_type of another period is refused', float, 1e-4,
                               10.0, read_only=True),
        **{key: config_spec(key, text) for key, text in CONTROLLER_TUNABLES.items()},
    },
    'crane_drive': {
        'drive_file': Spec('path of config/drive_emulator.yaml: the emulated drive, crane and '
                           'sensors', str, read_only=True),
    },
    'crane_recorder': {
        'topics': Spec('topics to record (relative or absolute)', list, read_only=True),
        'bag': Spec('the bag directory to write (must not exist, or be empty)', str,
                    read_only=True),
        'compression': Spec(f'chunk compression: {", ".join(COMPRESSIONS)}', str,
                            choices=tuple(COMPRESSIONS), read_only=True),
        'max_bag_size': Spec('split to a new file at this size [bytes]; 0: never', int,
                             read_only=True),
        'max_bag_duration': Spec('split to a new file after this long [s]; 0: never', float,
                                 0.0, 1e6, read_only=True),
        'flush_period': Spec('write what was received to the file this often [s]', float,
                             0.01, 1.0, read_only=True),
        'niceness': Spec('niceness of the thread that writes the bag: the control loop comes '
                         'first', int, 0, 19, read_only=True),
        **{key: Spec(f'{key} of the recorded run, kept in the bag', str, read_only=True)
           for key in ('controller_type', 'mode')},
        # the name of bags recorded before the configuration was JSON (which is YAML too)
        'config_yaml': Spec("the run's configuration (crane_core.config.dump_config), kept in "
                            'the bag', str, read_only=True),
    },
}


class RclLoader(yaml.SafeLoader):
    """YAML as rcl reads a parameters file: 1e-3 is a number there (PyYAML 1.1 needs 1.0e-3)."""


RclLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float', re.compile(r'^[-+]?[0-9]+(\.[0-9]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'))


def _sections(document: Any, path: Path, prefix: str = '') -> Iterator[tuple[str, dict]]:
    """Yield (node key, {parameter: value}) of the file, walking namespaces as rcl does."""
    if not isinstance(document, Mapping):
        raise ConfigError(str(path), prefix or '<top level>', f'must be a mapping: {LAYOUT}')
    for key, body in document.items():
        if key == 'ros__parameters' and prefix:
            if not isinstance(body, Mapping):
                raise ConfigError(f'{path}: {prefix}', key, 'must be a mapping of parameters')
            yield prefix, dict(_flattened(body))
        elif isinstance(body, Mapping) and key != 'ros__parameters':
            yield from _sections(body, path, f'{prefix}/{str(key).lstrip("/")}' if prefix
                                 else str(key))
        else:
            raise ConfigError(f'{path}: {prefix}' if prefix else str(path), str(key),
                              f'is outside the ros__parameters layout ({LAYOUT})')


def _flattened(body: Mapping, prefix: str = '') -> Iterator[tuple[str, Any]]:
    """Yield the parameters of a ros__parameters mapping, nested names joined by dots."""
    for key, value in body.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            yield from _flattened(value, f'{name}.')
        else:
            yield name, value


def nodes_of(node_key: str) -> list[str]:
    """Return the crane nodes a section key matches (``/**/crane_plant``, ``/**``, ...)."""
    name = node_key.rstrip('/').rsplit('/', 1)[-1]
    return list(NODE_PARAMETERS) if name in ('*', '**') else \
        [name] if name in NODE_PARAMETERS else []


def check_parameters_file(path: Path, node: str | None = None) -> None:
    """Raise ConfigError for the first value of ``path`` that ``node`` would reject.

    With ``node`` None the file is checked for every crane node: a section that matches
    none of them, or a parameter that none of them declares, is an error too. With a node,
    only what it reads is checked (and the layout, which rcl reads for every node).
    """
    document = read_yaml(path, RclLoader)
    if document is None:
        return
    for node_key, values in _sections(document, path):
        targets = nodes_of(node_key)
        if node is None and not targets:
            raise ConfigError(str(path), node_key,
                              f'matches no crane node (known: {", ".join(NODE_PARAMETERS)})')
        readers = [name for name in targets if node in (None, name)]
        known = {*SHARED, *(name for reader in readers for name in NODE_PARAMETERS[reader])}
        for name, value in values.items():
            # a parameter of a section for all nodes may be another node's
            if name not in known and readers and (node is None or len(targets) == 1):
                raise ConfigError(f'{path}: {node_key}', name,
                                  f'no such parameter (known: {", ".join(sorted(known))})')
            for reader in readers:
                spec = NODE_PARAMETERS[reader].get(name) or SHARED.get(name)
                reason = spec.problem(value) if spec else None
                if reason:
                    raise ConfigError(f'{path}: {node_key}', name, reason)
