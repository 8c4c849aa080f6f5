"""``./crane bench --profile``: every node's callbacks and publishers, timed in a real graph."""

import json
from pathlib import Path

from crane_bringup.profile_bench import callback_rows, format_report, measure, topic_rows
from crane_bringup.run_parameters import RunOptions
from crane_core.config import load_config

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_a_profiled_move_counts_every_nodes_callbacks_and_messages(tmp_path, short_move):
    config = load_config(CONFIG / 'crane.yaml', [], list(short_move))

    def options_for(recorded: bool) -> RunOptions:
        run = tmp_path / ('recorded' if recorded else 'unrecorded')
        return RunOptions(controller='mpc', mode='lockstep', out=run,
                          bag=run / 'bag' if recorded else None, profile=run / 'profile')
    result = measure(options_for, config, CONFIG / 'nodes.yaml')
    unrecorded, recorded = result['unrecorded']['nodes'], result['recorded']['nodes']
    assert set(unrecorded) == {'crane_plant', 'crane_sensors', 'crane_estimator',
                               'crane_controller', 'crane_run'}
    assert set(recorded) == set(unrecorded) | {'crane_recorder'}
    for nodes in (unrecorded, recorded):
        plant, sensors = nodes['crane_plant'], nodes['crane_sensors']
        published = plant['publishes']['/state']['calls']
        move_states = round((3.0 + 0.5) / config.sensing.period)
        assert published >= move_states             # the move's, and the idle ones before
        # the move's samples reached the sensor node and the run's monitor (a heartbeat
        # published before a reader matched is not delivered to it)
        for reader in (sensors, nodes['crane_run']):
            assert move_states <= reader['callbacks']['subscription /state']['calls'] \
                <= published
        # rclpy's own /clock subscription (sim time) is profiled too, where it exists
        assert 'subscription /clock' in nodes['crane_controller']['callbacks']
        assert 'subscription /clock' not in plant['callbacks']     # the plant makes the clock
        for profile in nodes.values():
            assert profile['process_cpu_s'] >= profile['process_cpu_at_start_s'] > 0.0
    published = recorded['crane_plant']['publishes']['/state']['calls']
    received = {name: recorded[name]['callbacks']['subscription /state']['calls']
                for name in ('crane_sensors', 'crane_run', 'crane_recorder')}
    assert move_states <= received['crane_recorder'] <= published
    state = next(row for row in topic_rows(recorded) if row[0] == '/state')
    assert state[1:4] == (published, 1, sum(received.values()))   # messages, publishers, in
    costliest = callback_rows(unrecorded)
    assert costliest == sorted(costliest, key=lambda row: -row[3])
    report = format_report(json.loads(json.dumps(result)))
    assert 'crane_recorder' in report and 'subscription /cmd/accel' in report
