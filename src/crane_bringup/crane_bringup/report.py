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
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402 (the backend must be chosen first)
import numpy as np  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from crane_bag.metadata import BagError  # noqa: E402
from crane_bag.reader import Bag  # noqa: E402
from crane_core.config import ConfigError, parse_config  # noqa: E402

STATE_TYPE = 'sensor_msgs/msg/JointState'
ACCEL_TYPE = 'geometry_msgs/msg/AccelStamped'
STATUS_TYPE = 'diagnostic_msgs/msg/DiagnosticStatus'
METRIC_COLUMNS = ('final_position_m', 'max_swing_rad', 'residual_swing_rad', 'arrival_time_s',
                  'energy_J', 'max_force_N', 'terminal_met')
COLUMNS = ('bag', 'controller', 'mode') + METRIC_COLUMNS
# figure file stem -> (series key, y axis label, scale of the values)
FIGURES = {
    'acceleration': ('acceleration', 'commanded acceleration [m/s$^2$]', 1.0),
    'position': ('position', 'trolley position [m]', 1.0),
    'velocity': ('velocity', 'trolley velocity [m/s]', 1.0),
    'swing': ('swing', 'swing angle [deg]', 180.0 / math.pi),
    'force': ('force', 'actuating force $F_a$ [N]', 1.0),
}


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


def start_sample(bag: Bag, namespace: str) -> int | None:
    """Return the ``start_sample`` of the last accepted (OK) goal, None if no goal was."""
    topic = _topic(bag, namespace, 'goal/status', STATUS_TYPE)
    start = None
    if topic is not None:
        for status in _decode(bag, topic, DiagnosticStatus):
            values = {value.key: value.value for value in status.values}
            if status.level == DiagnosticStatus.OK and 'start_sample' in values:
                try:
                    start = int(values['start_sample'])
                except ValueError:
                    raise BagError(f'{bag.path}: {topic} has start_sample = '
                                   f'{values["start_sample"]!r}, not an integer') from None
    return start


def _joint(values, names: list[str], joint: str, index: int) -> float:
    if names and joint in names:
        index = names.index(joint)
    return float(values[index]) if index < len(values) else math.nan


def series(bag: Bag) -> dict[str, np.ndarray]:
    """Extract a bag's time series, times [s] since the move's start sample.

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
    start = start_sample(bag, namespace) or 0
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
    return str(value).replace('|', '\\|')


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


def markdown_table(rows: list[list[str]]) -> str:
    """Format rows (cells in the order of ``COLUMNS``) as a Markdown table."""
    lines = ['| ' + ' | '.join(COLUMNS) + ' |', '|' + '|'.join('---' for _ in COLUMNS) + '|']
    lines += ['| ' + ' | '.join(row) + ' |' for row in rows]
    return '\n'.join(lines)


def plot(path: Path, quantity: str, runs: dict[str, dict[str, np.ndarray]]) -> None:
    """Write one figure of ``quantity`` (a key of FIGURES), every run overlaid."""
    key, ylabel, scale = FIGURES[quantity]
    figure, axis = plt.subplots(figsize=(7.0, 3.6))
    try:
        for label, data in runs.items():
            if key == 'acceleration':
                time, values = data['accel_time'], data['acceleration']
                if time.size and data['time'].size and data['time'][-1] > time[-1]:
                    # hold the last command to the end of the recording
                    time = np.append(time, data['time'][-1])
                    values = np.append(values, values[-1])
                axis.plot(time, values, drawstyle='steps-post', label=label, linewidth=1.0)
            else:
                axis.plot(data['time'], data[key] * scale, label=label, linewidth=1.0)
        axis.set_xlabel('time since the move started [s]')
        axis.set_ylabel(ylabel)
        axis.grid(True, linewidth=0.3)
        if axis.get_legend_handles_labels()[0]:
            axis.legend(loc='best')
        figure.tight_layout()
        figure.savefig(path, dpi=110)
    finally:
        plt.close(figure)


def report(bags: list[Path], out: Path) -> str:
    """Write out/report.md (metrics table) and out/<quantity>.png figures; return the table."""
    if not bags:
        raise BagError('no bag to report on')
    opened = [Bag(Path(path)) for path in bags]
    labels = unique_labels([bag.path for bag in opened])
    runs = {label: series(bag) for label, bag in zip(labels, opened)}
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise BagError(f'cannot create {out}: {error.strerror or error}') from None
    figures = []
    for quantity in FIGURES:
        path = out / f'{quantity}.png'
        plot(path, quantity, runs)
        figures.append(path.name)
    table = markdown_table([table_row(label, bag) for label, bag in zip(labels, opened)])
    document = ['# Crane report', '', table, '',
                'Figures: ' + ', '.join(f'[{name}]({name})' for name in figures), '']
    (out / 'report.md').write_text('\n'.join(document))
    return table
