"""Recording, recovery, replay and re-run, through the real node processes."""

from collections import Counter
import json
import os
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped
from mcap.reader import make_reader
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
import yaml

from crane_bag.metadata import load_metadata
from crane_bag.qos import profile
from crane_bag.reader import Bag
from crane_bag.writer import BagWriter
from crane_bringup import cli
from crane_bringup.processes import ros_environment
from crane_bringup.replay import Player, PlayOptions
from crane_bringup.report import report
from crane_bringup.rerun import rerun, TOLERANCE
from crane_bringup.spun_node import SpunNode
from crane_core.metrics import METRIC_KEYS
from crane_ros.messages import RELIABLE_QOS, SampleClock

CONFIG = Path(__file__).resolve().parents[1] / 'config'
STORE = get_typestore(Stores.ROS2_JAZZY)
GRAPH_TOPICS = {'/state', '/actuating_force', '/disturbance', '/measurements', '/estimate',
                '/cmd/accel', '/cmd/force', '/plan', '/goal/status', '/clock',
                '/diagnostics'}


def test_a_recorded_run_opens_with_rosbags_and_reruns_to_the_same_commands(
        graph, short_move, tmp_path):
    bag = tmp_path / 'bag'
    config, running = graph(*short_move, bag=bag, out=tmp_path / 'run')
    clock = SampleClock(config.timing.t_0)
    with running:
        running.wait_connected()
        metrics, _ = running.run_move()
    assert running.unclean_exits() == {}
    assert running.recording_problem() is None
    counts: Counter = Counter()
    with AnyReader([bag], default_typestore=STORE) as reader:        # a reader we did not write
        for connection, _, data in reader.messages():
            reader.deserialize(data, connection.msgtype)
            counts[connection.topic] += 1
    information = load_metadata(bag)
    listed = {t['topic_metadata']['name']: t['message_count']
              for t in information['topics_with_message_count']}
    assert counts == {topic: count for topic, count in listed.items() if count}
    assert GRAPH_TOPICS <= set(counts)
    assert information['message_count'] == sum(counts.values())
    # the recorder's live metrics are the run's: the same ground truth, all of it
    recorded = json.loads((bag / 'metrics.json').read_text())
    for key in METRIC_KEYS:
        assert recorded[key] == pytest.approx(metrics[key], abs=1e-12), key
    same = rerun(Bag(bag), None, [], tmp_path / 'rerun')
    instants = {clock.sample(deserialize_message(m.data, AccelStamped).header.stamp)
                for m in Bag(bag).messages(['/cmd/accel'])}          # some said twice
    assert not same.missing and same.beyond_the_bag <= 1          # the sensor stopped first
    assert same.compared + same.beyond_the_bag + same.after_the_move == len(instants)
    assert same.within(1e-9) and same.lost_from is None
    changed = rerun(Bag(bag), None, ['mpc.alpha=1'], tmp_path / 'rerun_alpha')
    assert changed.compared == same.compared
    assert changed.max_accel_difference > 1e-3 and not changed.within(1e-9)
    # a recording that lost a measurement re-runs up to it, and says so
    lossy, lost = lossy_copy(Bag(bag), tmp_path / 'lossy', '/measurements')
    short = rerun(Bag(lossy), None, [], tmp_path / 'rerun_lossy')
    assert short.lost_from == clock.sample(deserialize_message(lost, JointState).header.stamp)
    assert 0 < short.compared < same.compared and short.within(1e-9)


def test_a_crane_in_a_namespace_runs_records_reports_and_reruns(graph, short_move, tmp_path):
    bag = tmp_path / 'bag'
    _, running = graph(*short_move, bag=bag, out=tmp_path / 'run', namespace='/crane1')
    with running:
        running.wait_connected()
        metrics, _ = running.run_move()
    assert metrics['terminal_met'] and running.unclean_exits() == {}
    assert running.recording_problem() is None
    topics = recorded_topics(bag)
    # its sim time too: the crane's own clock (cranes in one domain keep their own)
    assert {'/crane1/state', '/crane1/cmd/accel', '/crane1/goal/status', '/crane1/clock',
            '/diagnostics'} <= topics
    assert not {'/state', '/cmd/accel', '/goal/status', '/clock'} & topics
    table = report([bag], tmp_path / 'report')
    assert f'| {tmp_path.name} | mpc | lockstep | {metrics["final_position_m"]:.4g} |' in table
    # the re-run's fresh nodes take the bag's crane topics, whatever their namespace
    same = rerun(Bag(bag), None, [], tmp_path / 'rerun')
    assert same.compared > 0 and same.within(1e-9)


def test_a_realtime_bag_reruns_to_the_same_commands_and_an_altered_one_is_reported(
        graph, short_move, tmp_path, capsys):
    # the recorded estimator as a long-running one's: its covariance converged (steady)
    nodes_yaml = with_recorder_parameters(tmp_path, 'crane_estimator',
                                          initial_covariance='steady')
    bag = tmp_path / 'bag'
    config, running = graph(*short_move, mode='realtime', scenario='impulse', bag=bag,
                            out=tmp_path / 'run', nodes_yaml=nodes_yaml)
    with running:
        running.wait_connected()
        running.run_move()
    assert running.recording_problem() is None
    same = rerun(Bag(bag), None, [], tmp_path / 'rerun')
    assert same.mode == 'realtime' and not same.missing and same.compared >= 30
    # the fresh estimator, fed the recorded commands from the recorded filter's state and
    # covariance (its age fitted), reproduces the recorded estimates, and the fresh
    # controller, fed the estimate each recorded command came from, the commands
    assert same.filter_start[0] == 'steady' and same.estimate_difference <= 1e-12
    assert same.within(TOLERANCE), same.outside(TOLERANCE)
    # a copy with one command's estimate said to be the next one, and a later command
    # changed by 0.1 m/s^2: both instants are reported beyond the tolerance, exit 1
    clock = SampleClock(config.timing.t_0)
    recorded = {p.sample: p.recorded for p in same.pairs if p.topic == 'cmd/accel'}
    moving = sorted(recorded)
    later = next(s for s in moving[len(moving) // 3:]       # not saturated: it can differ
                 if abs(recorded[s]) < 0.9 * config.limits.a_max)
    changed = moving[-len(moving) // 4]
    assert later < changed          # whose estimates then differ: later ones all would
    computed_from = {}
    for message in Bag(bag).messages(['/diagnostics']):
        for status in deserialize_message(message.data, DiagnosticArray).status:
            values = {value.key: value.value for value in status.values}
            if 'instant' in values:
                computed_from[int(values['instant'])] = int(values['estimate_sample'])
    next_estimate = computed_from[later] + round(config.sensing.period / config.timing.t_0)

    def altered(message):
        if message.topic.endswith('cmd/accel'):
            command = deserialize_message(message.data, AccelStamped)
            if clock.sample(command.header.stamp) == changed:
                command.accel.linear.x += 0.1
            return serialize_message(command)
        if message.topic == '/diagnostics':
            array = deserialize_message(message.data, DiagnosticArray)
            for status in array.status:
                values = {value.key: value for value in status.values}
                if 'instant' in values and values['instant'].value == str(later):
                    values['estimate_sample'].value = str(next_estimate)
            return serialize_message(array)
        return message.data
    copy = edited_copy(Bag(bag), tmp_path / 'altered', altered)
    assert cli.main(['replay', str(copy), '--rerun', '--out', str(tmp_path / 'rerun2')]) == 1
    rows = {(r[0], r[1]): r for r in (line.split() for line in capsys.readouterr().out
                                      .splitlines()) if r and r[0] == 'cmd/accel'}
    row = rows['cmd/accel', f'{changed * clock.t_0:.4f}']
    assert float(row[2]) == pytest.approx(recorded[changed] + 0.1, abs=1e-5) and row[-1] == '*'
    assert float(row[4]) > TOLERANCE
    # from the estimate it was fed, not the first of its instant: beyond the tolerance
    assert rows['cmd/accel', f'{later * clock.t_0:.4f}'][-1] == '*'


def recorded_topics(bag: Path) -> set[str]:
    """Return the names of the topics that a bag's metadata.yaml lists."""
    return {t['topic_metadata']['name'] for t in load_metadata(bag)['topics_with_message_count']}


def lossy_copy(original: Bag, directory, topic: str):
    """Copy a bag without the middle message of ``topic``; return the copy and its data."""
    of_topic = [m for m in original.messages([topic])]
    lost = of_topic[len(of_topic) // 2]
    return edited_copy(original, directory, lambda message: None if (
        message.topic == topic and message.data == lost.data) else message.data), lost.data


def edited_copy(original: Bag, directory, edit) -> Path:
    """Copy a bag, each message's data as ``edit(message)`` gives it (None: left out)."""
    writer = BagWriter(directory, custom_data=original.custom_data)
    for info in original.topics:
        writer.add_topic(info.name, info.type, info.qos_profiles)
    for message in original.messages([t.name for t in original.topics]):
        data = edit(message)
        if data is not None:
            writer.write(message.topic, message.log_time_ns, data, message.publish_time_ns)
    writer.close()
    return directory


def with_recorder_parameters(tmp_path: Path, node: str = 'crane_recorder', **values) -> Path:
    """Write a nodes.yaml with these parameters of ``node`` changed; return its path."""
    nodes = yaml.safe_load((CONFIG / 'nodes.yaml').read_text())
    nodes.setdefault(f'/**/{node}', {'ros__parameters': {}})['ros__parameters'].update(values)
    nodes_yaml = tmp_path / 'nodes.yaml'
    nodes_yaml.write_text(yaml.safe_dump(nodes))
    return nodes_yaml


def test_the_recorder_splits_and_compresses_as_its_parameters_say(graph, short_move, tmp_path):
    nodes_yaml = with_recorder_parameters(tmp_path, compression='lz4', max_bag_duration=0.5)
    bag = tmp_path / 'bag'
    _, running = graph(*short_move, bag=bag, out=tmp_path / 'run', nodes_yaml=nodes_yaml)
    with running:
        running.wait_connected()
        running.run_move()
    files = load_metadata(bag)['relative_file_paths']
    assert len(files) >= 3 and files[:2] == ['bag_0.mcap', 'bag_1.mcap']
    for name in files:
        with (bag / name).open('rb') as stream:
            chunks = make_reader(stream).get_summary().chunk_indexes
        assert chunks and {chunk.compression for chunk in chunks} == {'lz4'}
    with AnyReader([bag], default_typestore=STORE) as reader:
        assert sum(1 for _ in reader.messages()) == load_metadata(bag)['message_count']


def test_a_bag_without_the_moves_ground_truth_is_reported_incomplete(
        graph, short_move, tmp_path):
    nodes_yaml = with_recorder_parameters(tmp_path, topics=['goal/status', 'cmd/accel'])
    _, running = graph(*short_move, bag=tmp_path / 'bag', out=tmp_path / 'run',
                       nodes_yaml=nodes_yaml)
    with running:
        running.wait_connected()
        metrics, _ = running.run_move()
    assert metrics['terminal_met'] and running.unclean_exits() == {}
    assert recorded_topics(tmp_path / 'bag') == {'/goal/status', '/cmd/accel'}
    problem = running.recording_problem()
    assert 'no metrics.json' in problem and 'recorder_node.log' in problem


def test_an_unwritable_bag_directory_stops_only_the_recording(graph, short_move, tmp_path):
    (tmp_path / 'file').write_text('')
    _, running = graph(*short_move, bag=tmp_path / 'file' / 'bag', out=tmp_path / 'run')
    with running:
        running.wait_connected()
        metrics, _ = running.run_move()
        problem = running.recording_problem()
    assert metrics['terminal_met']
    assert 'cannot create the bag directory' in problem and 'file/bag' in problem


class Listener(SpunNode):
    def __init__(self):
        super().__init__('crane_listener')
        self.accels: list[float] = []
        self.clocks: list[int] = []
        self.node.create_subscription(AccelStamped, '/replayed/accel', self._on_accel,
                                      RELIABLE_QOS)
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        self._start()

    def _on_accel(self, message: AccelStamped) -> None:
        self.accels.append(message.accel.linear.x)
        self._notify()

    def _on_clock(self, message: Clock) -> None:
        self.clocks.append(message.clock.sec * 1_000_000_000 + message.clock.nanosec)
        self._notify()


def test_replay_publishes_in_order_remapped_with_the_bag_clock(tmp_path, domain_id):
    first_ns = 1_800_000_000_000_000_000
    writer = BagWriter(tmp_path / 'bag')
    writer.add_topic('/cmd/accel', 'geometry_msgs/msg/AccelStamped', [profile(depth=50)])
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock',
                     [profile(depth=1, durability='transient_local')])
    for index in range(40):
        command = AccelStamped()
        command.accel.linear.x = 0.005 * index
        writer.write('/cmd/accel', first_ns + index * 10_000_000, serialize_message(command))
        recorded_clock = Clock()
        recorded_clock.clock.sec = 7                     # never the bag's time
        writer.write('/clock', first_ns + index * 10_000_000 + 1,
                     serialize_message(recorded_clock))
    writer.close()
    os.environ.update(ros_environment(domain_id))
    listener = Listener()
    player = Player(Bag(tmp_path / 'bag'), PlayOptions(
        rate=2.0, remaps={'/cmd/accel': '/replayed/accel'}, clock_hz=50.0,
        wait_for=['/cmd/accel']))
    try:
        assert player.play() == 40                       # the recorded /clock stays out
        assert listener.wait_for(lambda: len(listener.accels) == 40, 10.0)
    finally:
        player.close()
        listener.close()
    assert listener.accels == pytest.approx([0.005 * i for i in range(40)])
    assert listener.clocks and all(first_ns <= t <= first_ns + 400_000_000
                                   for t in listener.clocks)
    assert listener.clocks == sorted(listener.clocks)
