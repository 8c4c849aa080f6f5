import json
from pathlib import Path
import re

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from crane_bag.metadata import BagError
from crane_bag.qos import profile
from crane_bag.reader import Bag
from crane_bag.writer import BagWriter
from crane_bringup.plots import move_figure, MoveTask, QUANTITIES
from crane_bringup.report import report, series, task_of, unique_labels
from crane_core.config import dump_config, load_config
from crane_ros.messages import accepted_status, AcceptedMove, rejected_status

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'
TASK = (0.6, 7.0)                            # the goal's p_d [m] and T [s]
WALL_NS = 1_700_000_000_000_000_000          # log times: receive times, far from sim time
CUSTOM = {'crane.controller_type': 'mpc', 'crane.mode': 'lockstep',
          'crane.config_yaml': dump_config(load_config(
              Path(__file__).resolve().parents[3] / 'config' / 'crane.yaml',
              overrides=['timing.t_0=0.001']))}
SECOND_METRICS = {'final_position_m': 0.60012581, 'max_swing_rad': 0.0058825546,
                  'residual_swing_rad': 0.00512940, 'arrival_time_s': None,
                  'energy_J': 2.64003561, 'max_force_N': 4.91724587, 'terminal_met': True}


def stamp(nanoseconds: int) -> Time:
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def accepted(start: int) -> bytes:
    return serialize_message(accepted_status('crane_controller', 'goal accepted',
                                             AcceptedMove(start, *TASK, 0.01)))


def rejected() -> bytes:
    return serialize_message(rejected_status('crane_controller', 'a move is running', *TASK))


def state(t_0_ns: int, n: int, position: float) -> bytes:
    message = JointState(name=['trolley', 'swing'], position=[position, 0.001 * n],
                         velocity=[0.1, 0.0], effort=[2.0 + 0.01 * n])
    message.header.stamp = stamp(n * t_0_ns)
    return serialize_message(message)


def accel(t_0_ns: int, n: int, value: float) -> bytes:
    message = AccelStamped()
    message.header.stamp = stamp(n * t_0_ns)
    message.accel.linear.x = value
    return serialize_message(message)


def write_bag(directory: Path, custom_data: dict, t_0: float, start: int, slope: float,
              duplicates=(), namespace: str = '') -> Path:
    """Record samples 0..400 of p = slope * t; each duplicate is re-sent with a wrong p."""
    t_0_ns = round(t_0 * 1e9)
    writer = BagWriter(directory, custom_data=custom_data)
    for name, type_name in (('goal/status', 'diagnostic_msgs/msg/DiagnosticStatus'),
                            ('state', 'sensor_msgs/msg/JointState'),
                            ('cmd/accel', 'geometry_msgs/msg/AccelStamped')):
        writer.add_topic(f'{namespace}/{name}', type_name, [profile()])
    log_ns = WALL_NS
    for n in range(401):
        if n == start:
            # a refused goal first: its start_sample must not be taken
            writer.write(f'{namespace}/goal/status', log_ns, rejected())
            writer.write(f'{namespace}/goal/status', log_ns + 1, accepted(n))
        if n % 100 == 0:
            writer.write(f'{namespace}/cmd/accel', log_ns + 2, accel(t_0_ns, n, 0.01 * n))
        writer.write(f'{namespace}/state', log_ns + 3, state(t_0_ns, n, slope * n * t_0))
        if n in duplicates:
            writer.write(f'{namespace}/state', log_ns + 4, state(t_0_ns, n, 999.0))
        log_ns += 1_000_000
    writer.close()
    return directory


@pytest.fixture
def bags(tmp_path):
    first = write_bag(tmp_path / 'first' / 'bag', CUSTOM, 0.001, 100, 0.1,
                      duplicates=(0, 100, 250, 400))
    # no configuration kept: t_0 = 2 ms is inferred from the stamps
    second = write_bag(tmp_path / 'second', {'crane.controller_type': 'eem',
                                             'crane.mode': 'realtime'},
                       0.002, 50, 0.2, duplicates=(50,), namespace='/crane1')
    (second / 'metrics.json').write_text(json.dumps(SECOND_METRICS))
    return first, second


def test_the_series_start_at_the_move_and_drop_repeated_samples(bags):
    first, second = bags
    data = series(Bag(first))
    n = np.arange(401)
    assert data['time'].shape == (401,)                     # the 4 repeats are gone
    assert data['time'][100] == 0.0 and data['time'][0] == pytest.approx(-0.1)
    np.testing.assert_allclose(data['time'], (n - 100) * 0.001, atol=1e-12)
    np.testing.assert_array_equal(data['position'], 0.1 * n * 0.001)    # never the 999
    np.testing.assert_allclose(data['swing'], 0.001 * n)
    np.testing.assert_allclose(data['force'], 2.0 + 0.01 * n)
    np.testing.assert_allclose(data['accel_time'], [-0.1, 0.0, 0.1, 0.2, 0.3], atol=1e-12)
    np.testing.assert_allclose(data['acceleration'], [0.0, 1.0, 2.0, 3.0, 4.0])

    other = series(Bag(second))                   # namespaced topics, t_0 from the stamps
    assert other['time'].shape == (401,)
    assert other['time'][50] == 0.0
    np.testing.assert_allclose(other['time'], (n - 50) * 0.002, atol=1e-12)
    np.testing.assert_array_equal(other['position'], 0.2 * n * 0.002)
    np.testing.assert_allclose(other['accel_time'], [-0.1, 0.1, 0.3, 0.5, 0.7], atol=1e-12)


def test_the_report_writes_figures_and_a_table(bags, tmp_path):
    out = tmp_path / 'report'
    table = report(list(bags), out)
    for quantity in ('acceleration', 'position', 'velocity', 'swing', 'force'):
        image = (out / f'{quantity}.png').read_bytes()
        assert image.startswith(PNG_SIGNATURE) and len(image) > 1000, quantity
    document = (out / 'report.md').read_text()
    assert table in document
    embedded = re.findall(r'^!\[[^]]+\]\(([^)]+)\)$', document, re.MULTILINE)
    assert embedded == [f'{quantity}.png' for quantity in QUANTITIES]

    lines = table.splitlines()
    header = [cell.strip() for cell in lines[0].strip('|').split('|')]
    assert header == ['bag', 'controller', 'mode', 'final_position_m', 'max_swing_rad',
                      'residual_swing_rad', 'arrival_time_s', 'energy_J', 'max_force_N',
                      'terminal_met']
    rows = [dict(zip(header, (c.strip() for c in line.strip('|').split('|'))))
            for line in lines[2:]]
    assert [row['bag'] for row in rows] == ['first', 'second']
    assert rows[0]['controller'] == 'mpc' and rows[0]['mode'] == 'lockstep'
    assert 'no metrics.json' in lines[2]
    assert rows[1]['controller'] == 'eem' and rows[1]['mode'] == 'realtime'
    assert rows[1]['final_position_m'] == '0.6001'
    assert rows[1]['max_swing_rad'] == '0.005883'
    assert rows[1]['energy_J'] == '2.64' and rows[1]['max_force_N'] == '4.917'
    assert rows[1]['arrival_time_s'] == '-'
    assert rows[1]['terminal_met'] == 'yes'


def test_a_bag_without_state_is_refused_by_name(bags, tmp_path):
    empty = tmp_path / 'empty'
    writer = BagWriter(empty, custom_data=CUSTOM)
    writer.add_topic('/goal/status', 'diagnostic_msgs/msg/DiagnosticStatus', [profile()])
    writer.write('/goal/status', WALL_NS, accepted(0))
    writer.close()
    with pytest.raises(BagError, match=re.escape(str(empty))):
        report([bags[0], empty], tmp_path / 'report')
    assert not (tmp_path / 'report' / 'report.md').exists()


def test_colliding_labels_are_made_unique(tmp_path):
    assert unique_labels([tmp_path / 'a' / 'run' / 'bag', tmp_path / 'b' / 'run',
                          tmp_path / 'c' / 'other']) == ['run', 'run (2)', 'other']


def test_a_figure_marks_p_d_and_t_and_draws_the_swing_in_radians(bags):
    first, second = bags
    runs = {'first': series(Bag(first)), 'second': series(Bag(second))}
    tasks = {'first': task_of(Bag(first)), 'second': task_of(Bag(second))}
    assert tasks == {'first': MoveTask(*TASK), 'second': MoveTask(*TASK)}
    figure = move_figure('a title', runs, tasks, ('position', 'swing'))
    position, swing = figure.axes
    assert position.get_title() == 'a title'
    assert '[rad]' in swing.get_ylabel()
    drawn = {line.get_label(): line.get_ydata() for line in swing.lines}
    np.testing.assert_array_equal(drawn['first'], runs['first']['swing'])
    horizontal = [line for line in position.lines if set(line.get_ydata()) == {TASK[0]}]
    vertical = [line for axis in figure.axes for line in axis.lines
                if set(line.get_xdata()) == {TASK[1]}]
    assert len(horizontal) == 1 and len(vertical) == 2           # p_d once, T on each panel


def test_an_accepted_goal_without_its_move_is_refused_by_name(tmp_path):
    bag = tmp_path / 'bad'
    writer = BagWriter(bag, custom_data=CUSTOM)
    for name, type_name in (('/goal/status', 'diagnostic_msgs/msg/DiagnosticStatus'),
                            ('/state', 'sensor_msgs/msg/JointState')):
        writer.add_topic(name, type_name, [profile()])
    malformed = accepted_status('crane_controller', 'goal accepted', AcceptedMove(0, *TASK, 0.0))
    malformed.values[0].value = 'zero'                         # start_sample not a number
    writer.write('/goal/status', WALL_NS, serialize_message(malformed))
    writer.write('/state', WALL_NS, state(1_000_000, 0, 0.0))
    writer.close()
    with pytest.raises(BagError, match='/goal/status has an accepted goal without'):
        series(Bag(bag))
