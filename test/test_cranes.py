"""Two cranes in one ROS domain, each ``./crane up`` in its namespace, moving at once."""

from pathlib import Path

from crane_bringup import cranes_bench
from crane_core.config import load_config

CONFIG = Path(__file__).resolve().parents[1] / 'config'
SHORT_MOVE = ['task.T=3', 'task.p_d=0.2', 'metrics.hold_window=0.5']


def test_two_cranes_in_one_domain_each_keep_their_own_time_and_move(tmp_path, monkeypatch):
    monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    config = load_config(CONFIG / 'crane.yaml', [], SHORT_MOVE)
    result = cranes_bench.measure(2, config, tmp_path)
    assert [crane['namespace'] for crane in result['cranes']] == ['/crane1', '/crane2']
    for crane in result['cranes']:
        assert crane['success'], crane['reason']
        assert crane['deadline_misses'] is not None      # its own controller's, heard
        # its sim time is its own plant's: no other node publishes its clock
        assert crane['clock_publishers'] == ['crane_plant']
    assert result['root_clock_publishers'] == []
