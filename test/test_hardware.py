"""Hardware mode: the estimator and the controller on the host clock against the emulated drive.

The drive emulator (its own process and model: velocity mode, 100 Hz best-effort
measurements with jitter and dropouts) stands in for a real crane; the moves are judged on
its true state.
"""

from pathlib import Path
import signal

import numpy as np
import pytest

from crane_bringup.errors import GraphError
from crane_bringup.hardware_bench import (hardware_graph, POSITION_TARGET_M, run_moves,
                                          SWING_TARGET_RAD)
from crane_bringup.orchestrate import Graph
from crane_bringup.run_parameters import RunOptions
from crane_core.config import load_config

CONFIG = Path(__file__).resolve().parents[1] / 'config'
HARDWARE = CONFIG / 'hardware.yaml'
DRIVE = CONFIG / 'drive_emulator.yaml'


@pytest.fixture
def hardware(tmp_path):
    """Return a function that starts the hardware graph and the emulated drive (a context)."""
    def start(*overrides):
        config = load_config(CONFIG / 'crane.yaml', [HARDWARE], list(overrides))
        options = RunOptions(controller='mpc', mode='realtime', out=tmp_path, hardware=True)
        return config, hardware_graph(options, config, CONFIG / 'nodes.yaml', DRIVE)
    return start


def test_three_moves_in_a_row_land_on_the_emulated_crane(hardware):
    _, started = hardware()
    with started as graph:
        assert graph.monitor.wait_for(
            lambda: graph.monitor.node.count_subscribers('cmd/velocity') >= 1, 10.0)
        results = run_moves(graph, [0.3, 0.0, 0.3], 4.0)
    assert graph.unclean_exits() == {}
    for result in results:                  # each sent by ./crane move's client
        # exit 1 only for the terminal constraints at T, which the drive's lag leaves short
        assert result['exit_status'] == 0 and result['said'].startswith('crane: done') or (
            result['exit_status'] == 1
            and result['said'].startswith('crane: the move failed: missed:')), results
        assert abs(result['position_error_m']) <= POSITION_TARGET_M, results
        assert abs(result['swing_rad']) <= SWING_TARGET_RAD, results


def test_without_commands_the_drive_brakes_within_a_max_and_holds(hardware):
    config, started = hardware()
    a_max = config.limits.a_max
    with started as graph:
        monitor = graph.monitor
        start = graph.send_goal(0.3, 4.0)
        monitor.wait_sample(start + 3000, 30.0, graph.check_alive)      # 1.5 s in: moving
        moving = monitor.latest_sample
        controller = graph.processes.running['controller_node']
        controller.send_signal(signal.SIGSTOP)                         # commands stop
        try:
            assert monitor.wait_for(lambda: monitor.counter('command_timeouts') > 0, 10.0)
            stopped = monitor.latest_sample
            monitor.wait_sample(stopped + 4000, 10.0, graph.check_alive)    # 2 s more
            samples = sorted((n, state) for n, (state, _) in monitor.samples.items()
                             if n >= moving)
        finally:
            controller.send_signal(signal.SIGCONT)
    times = np.array([n for n, _ in samples]) * config.timing.t_0
    speeds = np.array([state[1] for _, state in samples])
    assert np.max(speeds) > 0.05                              # it was moving when cut off
    assert np.max(np.abs(np.diff(speeds) / np.diff(times))) <= a_max * 1.05
    rested = times >= times[-1] - 0.5
    assert np.max(np.abs(speeds[rested])) < 1e-4              # at rest, and it holds


def test_hardware_mode_runs_only_in_realtime(tmp_path):
    config = load_config(CONFIG / 'crane.yaml', [HARDWARE])
    options = RunOptions(controller='mpc', mode='lockstep', out=tmp_path, hardware=True)
    with pytest.raises(GraphError, match='realtime'):
        Graph(options, config, CONFIG / 'nodes.yaml')
