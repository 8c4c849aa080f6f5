"""``./crane report BAG...``: a metrics table and PNG figures of recorded moves, overlaid.

Each bag's ground truth is its ``state`` topic (sensor_msgs/JointState: trolley position and
speed, swing angle and rate, the actuating force), read from the CDR in the bag and plotted
against the time since the move started (the ``start_sample`` of the accepted ``goal/status``);
the commanded acceleration (``cmd/accel``) is drawn as the step it is. The table comes from the
``metrics.json`` the recorder writes beside the bag's files.
"""

import json
import math
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import AccelStamped
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from crane_bag.metadata import BagError
from crane_bag.reader import Bag
from crane_bringup.plots import MoveTask, plot_moves, QUANTITIES
from crane_bringup.tables import markdown
from crane_core.config import ConfigError, parse_config
from crane_ros.messages import accepted_move, AcceptedMove

STATE_TYPE = 'sensor_msgs/msg/JointState'
ACCEL_TYPE = 'geometry_msgs/msg/AccelStamped'
STATUS_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
METRIC_COLUMNS = ('final_position_m', 'max_swing_rad', 'residual_swing_rad', 'arrival_time_s',
                  'energy_J', 'max_force_N', 'terminal_met')
COLUMNS = ('bag', 'controller', 'mode') + METRIC_COLUMNS


def bag_label(path: Path) -> str:
    """Name a bag by its directory (``out/run/bag`` -> ``run``) or its file's stem."""
    path = Path(path).resolve()
    if path.is_file() or path.suffix == '.mcap':
        return path.stem
    if path.name == 'bag' and path.parent.name:
        return path.parent.name
    return path.name or str(path)


def unique_labels(paths: list[Path]) -> list[str]:
    """Label every bag, numbering those whose labels collide (``run``, ``run (2)``, ...)."""
    labels, seen = [], set()
    for path in paths:
        label = candidate = bag_label(path)
        number = 1
        while candidate in seen:
            number += 1
            candidate = f'{label} ({number})'
        seen.add(candidate)
        labels.append(candidate)
    return labels


def _topic(bag: Bag, namespace: str, name: str, type_name: str) -> str | None:
    full = f'{namespace}{name}'
    return next((t.name for t in bag.topics if t.name == full and t.type == type_name), None)


def state_topic(bag: Bag) -> str:
    """Find the one ``.../state`` topic of the bag (BagError if there is none or several)."""
    names = sorted(t.name for t in bag.topics
                   if t.type == STATE_TYPE and (t.name == '/state' or t.name.endswith('/state')))
    if not names:
        raise BagError(f'{bag.path}: no state messages (no .../state topic of {STATE_TYPE})')
    if len(names) > 1:
        raise BagError(f'{bag.path}: several state topics ({", ".join(names)}): '
                       'a report takes one crane per bag')
    return names[0]


def _decode(bag: Bag, topic: str, message_type):
    for message in bag.messages(topics=[topic]):
        try:
            yield deserialize_message(message.data, message_type)
        except RuntimeError as error:
            raise BagError(f'{bag.path}: cannot decode a message of {topic}: {error}') from None


def _stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def configured_period(bag: Bag) -> float | None:
    """Return t_0 [s] from the configuration kept in the bag, None if it is not kept there."""
    text = bag.custom_data.get('crane.config_yaml')
    if not text:
        return None
    try:
        return parse_config(text, f'{bag.path}: crane.config_yaml').timing.t_0
    except ConfigError as error:
        raise BagError(str(error)) from None


def inferred_period_ns(stamps_ns: list[int]) -> int | None:
    """Return the smallest positive step between consecutive stamps, None if there is none."""
    steps = [b - a for a, b in zip(stamps_ns, stamps_ns[1:]) if b > a]
    return min(steps) if steps else None


def accepted(bag: Bag, namespace: str) -> AcceptedMove | None:
    """Return the last accepted move (an OK ``goal/status``), None if no goal was accepted."""
    topic = _topic(bag, namespace, 'goal/status', STATUS_TYPE)
    move = None
    if topic is not None:
        for status in _decode(bag, topic, DiagnosticStatus):
            if status.level == DiagnosticStatus.OK:
                move = accepted_move(status)
                if move is None:
                    raise BagError(f'{bag.path}: {topic} has an accepted goal without a '
                                   'whole start_sample and finite target, duration, alpha')
    return move


def _joint(values, names: list[str], joint: str, index: int) -> float:
    if names and joint in names:
        index = names.index(joint)
    return float(values[index]) if index < len(values) else math.nan


def series(bag: Bag) -> dict[str, np.ndarray]:
    """Extract a bag's run for ``crane_bringup.plots``, times [s] since the move's start.

    Keys: ``time``, ``position`` [m], ``velocity`` [m/s], ``swing`` [rad], ``swing_rate``
    [rad/s], ``force`` [N] (one per state sample, a repeated stamp kept only the first time,
    in stamp order); ``accel_time`` and ``acceleration`` [m/s^2] (the commands, as sent).
    Without an accepted goal the times are the simulation's. BagError if there is no state.
    """
    topic = state_topic(bag)
    namespace = topic[:-len('state')]
    samples: dict[int, JointState] = {}
    for message in _decode(bag, topic, JointState):
        samples.setdefault(_stamp_ns(message), message)
    if not samples:
        raise BagError(f'{bag.path}: no state messages on {topic}')
    stamps = sorted(samples)
    move = accepted(bag, namespace)
    start = move.start_sample if move is not None else 0
    t_0 = configured_period(bag)
    t_0_ns = round(t_0 * 1e9) if t_0 is not None else inferred_period_ns(stamps)
    if t_0_ns is None:
        if start:
            raise BagError(f'{bag.path}: the plant period t_0 is neither in crane.config_yaml '
                           'nor to be inferred from a single state sample')
        t_0_ns = 0
    origin_ns = start * t_0_ns
    rows = []
    for stamp in stamps:
        message = samples[stamp]
        names = list(message.name)
        rows.append(((stamp - origin_ns) / 1e9,
                     _joint(message.position, names, 'trolley', 0),
                     _joint(message.velocity, names, 'trolley', 0),
                     _joint(message.position, names, 'swing', 1),
                     _joint(message.velocity, names, 'swing', 1),
                     float(message.effort[0]) if message.effort else math.nan))
    columns = np.array(rows, dtype=float).T
    result = dict(zip(('time', 'position', 'velocity', 'swing', 'swing_rate', 'force'),
                      columns))
    accel_topic = _topic(bag, namespace, 'cmd/accel', ACCEL_TYPE)
    commands = [] if accel_topic is None else [
        ((_stamp_ns(m) - origin_ns) / 1e9, m.accel.linear.x)
        for m in _decode(bag, accel_topic, AccelStamped)]
    commands = np.array(commands, dtype=float).reshape(-1, 2)
    result['accel_time'], result['acceleration'] = commands[:, 0], commands[:, 1]
    return result


def task_of(bag: Bag) -> MoveTask | None:
    """Return the p_d and T of the bag's accepted move, None if no goal was accepted."""
    move = accepted(bag, state_topic(bag)[:-len('state')])
    return None if move is None else MoveTask(move.target, move.duration)


def metrics_path(bag: Bag) -> Path:
    """Return where the recorder writes the bag's ``metrics.json``: beside its files."""
    return bag.path / 'metrics.json' if bag.path.is_dir() else bag.path.parent / 'metrics.json'


def _cell(value) -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, (int, float)):
        return f'{value:.4g}'
    return str(value)


def table_row(label: str, bag: Bag) -> list[str]:
    """Return one bag's cells of the metrics table, in the order of ``COLUMNS``."""
    custom = bag.custom_data
    cells = [_cell(label), _cell(custom.get('crane.controller_type') or '-'),
             _cell(custom.get('crane.mode') or '-')]
    path = metrics_path(bag)
    if not path.is_file():
        return cells + ['no metrics.json'] + ['-'] * (len(METRIC_COLUMNS) - 1)
    try:
        metrics = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        return cells + [_cell(f'unreadable metrics.json: {error}')] + \
            ['-'] * (len(METRIC_COLUMNS) - 1)
    if not isinstance(metrics, dict):
        return cells + ['metrics.json is not an object'] + ['-'] * (len(METRIC_COLUMNS) - 1)
    return cells + [_cell(metrics.get(key)) for key in METRIC_COLUMNS]


def report(bags: list[Path], out: Path) -> str:
    """Write out/report.md (the metrics table, the figures embedded) and a PNG per quantity.

    Each figure overlays every bag, its p_d and T marked from the accepted goal; return the
    table.
    """
    if not bags:
        raise BagError('no bag to report on')
    opened = [Bag(Path(path)) for path in bags]
    labels = unique_labels([bag.path for bag in opened])
    runs = {label: series(bag) for label, bag in zip(labels, opened)}
    tasks = {label: task_of(bag) for label, bag in zip(labels, opened)}
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BagError(f'cannot create {out}: {error.strerror or error}') from None
    table = markdown(COLUMNS, [table_row(label, bag) for label, bag in zip(labels, opened)])
    document = ['# Crane report', '', table, '']
    for quantity, axis_label in QUANTITIES.items():
        title = f'{axis_label.split(" $")[0].capitalize()}: {", ".join(labels)}'
        plot_moves(out / f'{quantity}.png', title, runs, tasks, (quantity,))
        document += [f'![{title}]({quantity}.png)', '']
    (out / 'report.md').write_text('\n'.join(document))
    return table
