"""``./crane up`` and its clients, as processes over DDS on a claimed free domain."""

from contextlib import ExitStack
import os
from pathlib import Path
import signal
import subprocess
import sys
import time as wall

import pytest
from rcl_interfaces.srv import GetParameters
import rclpy
from rclpy.parameter import parameter_value_to_python
import yaml

from crane_bringup.clients import side_node, watch_ground_truth
from crane_bringup.monitor import Monitor
from crane_bringup.processes import node_executable, ros_environment
from crane_core.config import load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
UP_WAIT_S = 60.0          # for the node set to come up on a busy machine
STOP_WAIT_S = 60.0


def crane(domain_id: int, *arguments: str, timeout: float = 60.0):
    """Run ``./crane ARGUMENTS`` (its Python part) on ``domain_id``; the finished process."""
    return subprocess.run([sys.executable, '-m', 'crane_bringup.cli', *arguments],
                          env=dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                                   CRANE_CONFIG_DIR=str(CONFIG)),
                          capture_output=True, text=True, timeout=timeout)


def wait_status(domain_id: int, done, timeout: float):
    """Run ``./crane status`` until ``done(its process)``; that process, None at timeout."""
    deadline = wall.monotonic() + timeout
    while wall.monotonic() < deadline:
        found = crane(domain_id, 'status')
        if done(found):
            return found
    return None


def wait_complete(domain_id: int, timeout: float) -> float | None:
    """Run ``./crane status`` until it says complete; the seconds it took, None at timeout."""
    start = wall.monotonic()
    found = wait_status(domain_id, lambda status: status.returncode == 0, timeout)
    return None if found is None else wall.monotonic() - start


class Up:
    """A ``./crane COMMAND`` process (``up``) on ``domain_id``, its output in a log file.

    The fixture ``service`` always stops it.
    """

    def __init__(self, domain_id: int, out: Path, *arguments: str, command: str = 'up'):
        self.domain_id, self.out = domain_id, out
        self.log = out / f'{command}.log'
        out.mkdir(parents=True, exist_ok=True)
        with self.log.open('w') as log:
            self.process = subprocess.Popen(
                [sys.executable, '-m', 'crane_bringup.cli', command, '--out', str(out),
                 *arguments], stdout=log, stderr=subprocess.STDOUT,
                env=dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                         CRANE_CONFIG_DIR=str(CONFIG)))

    def text(self) -> str:
        return self.log.read_text()

    def child(self, executable: str) -> int:
        """Return the pid of up's node process started by ``executable``."""
        for entry in Path('/proc').iterdir():
            try:
                parent = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
                words = (entry / 'cmdline').read_bytes().split(b'\0')
            except (OSError, ValueError, IndexError):
                continue
            if parent == self.process.pid and any(word.endswith(executable.encode())
                                                  for word in words[:2]):
                return int(entry.name)
        raise AssertionError(f'up runs no {executable}')

    def stop(self) -> int:
        """SIGTERM; its exit status, or SIGKILL after STOP_WAIT_S (TimeoutExpired raised)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            return self.process.wait(STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(STOP_WAIT_S)
            raise


def use_domain(monkeypatch, domain_id: int) -> None:
    """Put this process's ROS (and the processes it starts) on ``domain_id``, as up's."""
    for key, value in ros_environment(domain_id).items():
        monkeypatch.setenv(key, value)


@pytest.fixture
def service(domain_id, tmp_path, monkeypatch):
    """Start ``./crane up ARGUMENTS`` (or ``command``) on a free domain, this process's ROS too.

    Each is stopped at the end, the last started first, also when another's stop failed.
    """
    use_domain(monkeypatch, domain_id)
    with ExitStack() as stops:
        def start(*arguments: str, command: str = 'up') -> Up:
            started = Up(domain_id, tmp_path / command, *arguments, command=command)
            stops.callback(started.stop)
            return started
        yield start


@pytest.fixture
def config():
    return load_config(CONFIG / 'crane.yaml', [], [])


def send_goal(config, target: float, duration: float) -> int:
    """Send a goal from a monitor that is gone once it was accepted; the move's first sample.

    A goal on the latched goal topic would otherwise reach a controller started later.
    """
    monitor = Monitor(config)
    try:
        return monitor.send_goal(target, duration, 30.0, lambda: None)
    finally:
        monitor.close()


def finish_move(config, start: int, timeout: float) -> dict:
    """Wait for the plant's metrics of the move that started at ``start``."""
    monitor = Monitor(config)
    try:
        return monitor.wait_metrics(start, timeout, lambda: None)
    finally:
        monitor.close()


def test_a_killed_controller_stops_the_crane_comes_back_and_takes_the_next_move(
        service, domain_id, config):
    up = service()
    assert wait_complete(domain_id, UP_WAIT_S) is not None, up.text()
    send_goal(config, 0.4, 5.0)
    assert watch_ground_truth(domain_id, lambda state: state[0] >= 0.1, 30.0)  # mid-move
    tolerance = config.metrics.velocity_tolerance
    watch = Monitor(config)         # the ground truth's own time: no discovery in the figure
    try:
        assert watch.wait_for(lambda: watch.latest_sample >= 0, 30.0)
        os.kill(up.child('crane_controller'), signal.SIGKILL)
        killed, killed_sample = wall.monotonic(), watch.latest_sample
        assert watch.wait_for(lambda: abs(watch.latest_state()[1]) <= tolerance, 10.0)
        at_rest_s = (watch.latest_sample - killed_sample) * config.timing.t_0
    finally:
        watch.close()
    assert wait_complete(domain_id, 30.0) is not None
    back_s = wall.monotonic() - killed
    # the figure; back at all is the behaviour (a loaded CI machine took 5.17 s once)
    print(f'at rest {at_rest_s:.2f} s and the controller back {back_s:.2f} s after the kill')
    assert at_rest_s <= 2.0                 # the drive's timeout and a_max, on the sim clock
    assert 'crane_controller was killed by SIGKILL; restart 1 in 0.5 s' in up.text()
    # the restarted controller held the crane: still at rest, where the drive stopped it (a
    # new watcher's discovery can take seconds on a loaded machine)
    assert watch_ground_truth(domain_id, lambda state: abs(state[1]) <= tolerance, 15.0)
    start = send_goal(config, 0.0, 6.0)
    metrics = finish_move(config, start, 60.0)
    assert abs(metrics['final_position_m']) <= 0.005, metrics
    assert up.stop() == 0, up.text()


def get_parameter(node_name: str, name: str):
    """Return the value of the parameter ``name`` of a running node (this process's domain)."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node, executor = side_node(context, 'crane_test')
    try:
        client = node.create_client(GetParameters, f'{node_name}/get_parameters')
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(GetParameters.Request(names=[name]))
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        return parameter_value_to_python(future.result().values[0])
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_switch_is_refused_during_a_move_and_taken_when_idle_and_status_sees_a_node_missing(
        service, domain_id, config):
    up = service()
    assert wait_complete(domain_id, UP_WAIT_S) is not None, up.text()
    start = send_goal(config, 0.3, 5.0)
    during = crane(domain_id, 'switch', 'zv')
    assert during.returncode == 1 and 'a move is running' in during.stderr, during
    finish_move(config, start, 60.0)
    idle = crane(domain_id, 'switch', 'zv')
    assert idle.returncode == 0, idle
    assert get_parameter('crane_controller', 'controller_type') == 'zv'
    # with up stopped, the sensor node it kills stays dead
    up.process.send_signal(signal.SIGSTOP)
    try:
        os.kill(up.child('crane_sensors'), signal.SIGKILL)
        found = wait_status(domain_id, lambda status: status.returncode == 1, 30.0)
        assert found is not None and 'crane_sensors MISSING' in found.stdout, found
    finally:
        up.process.send_signal(signal.SIGCONT)
    # restarted; the controller, which held the crane, made a safe stop on the stale estimate
    found = wait_status(domain_id, lambda status: 'MISSING' not in status.stdout, 30.0)
    assert found is not None and 'safe stop: stale estimate' in found.stdout, up.text()
    assert found.returncode == 1                                # an ERROR is reported
    assert up.stop() == 0, up.text()


def test_sigterm_mid_move_rests_the_crane_then_stops_the_nodes_the_recorder_last(
        service, domain_id, config, tmp_path):
    up = service('--record', str(tmp_path / 'bag'))
    assert wait_complete(domain_id, UP_WAIT_S) is not None, up.text()
    send_goal(config, 0.4, 5.0)
    assert watch_ground_truth(domain_id, lambda state: state[0] >= 0.1, 30.0)
    assert up.stop() == 0, up.text()
    said = [line for line in up.text().splitlines() if line.startswith('crane up: ')]
    order = [line.split()[2] for line in said if 'exited with status' in line]
    assert order[0] == 'crane_controller' and order[-1] == 'crane_recorder', said
    rest = next(n for n, line in enumerate(said) if 'the crane was at rest at p =' in line)
    plant = next(n for n, line in enumerate(said) if line.startswith('crane up: crane_plant'))
    assert rest < plant, said
    metadata = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert metadata['rosbag2_bagfile_information']['message_count'] > 0


def test_the_executables_start_with_a_params_file(domain_id, tmp_path, monkeypatch):
    use_domain(monkeypatch, domain_id)
    run = tmp_path / 'run.yaml'
    run.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'config_file': str(CONFIG / 'crane.yaml')}}, '/**/crane_controller': {
            'ros__parameters': {'controller_type': 'lqr', 'mode': 'realtime'}}}))
    controller = subprocess.Popen(
        [str(node_executable('controller_node')), '--ros-args', '--params-file',
         str(CONFIG / 'nodes.yaml'), '--params-file', str(run)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert get_parameter('crane_controller', 'controller_type') == 'lqr'
        assert get_parameter('crane_controller', 'mode') == 'realtime'
    finally:
        controller.send_signal(signal.SIGINT)
        output, _ = controller.communicate(timeout=30.0)
    assert controller.returncode == 0, output


def test_hardware_mode_as_a_user_runs_it_the_drive_emulator_up_and_moves(
        service, domain_id, config):
    """``./crane drive-emulator``, ``./crane up --hardware``, ``./crane move`` as processes.

    The drive first, as on a crane (``up`` must not take it for another up's node); the
    moves judged on the emulator's true state; SIGTERM to ``up`` mid-move rests the crane.
    """
    drive = service(command='drive-emulator')
    assert watch_ground_truth(domain_id, lambda state: True, UP_WAIT_S), drive.text()
    up = service('--hardware')
    assert wait_complete(domain_id, UP_WAIT_S) is not None, up.text()
    tolerance = config.metrics.velocity_tolerance
    for target in (0.3, 0.0):
        move = subprocess.Popen(
            [sys.executable, '-m', 'crane_bringup.cli', 'move', '--to', str(target), '--in',
             '4'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=dict(os.environ, CRANE_CONFIG_DIR=str(CONFIG)))
        try:
            during = crane(domain_id, 'status')
            moved = move.communicate(timeout=60.0)
        finally:
            if move.poll() is None:
                move.kill()
                move.wait(STOP_WAIT_S)
        # the drive's measurements reach the estimator (its node name may be discovered later)
        assert during.returncode == 0 and 'the drive -> crane_estimator: connected' in \
            during.stdout, during
        assert move.returncode == 0 and 'crane: done' in moved[0], moved
        assert watch_ground_truth(domain_id, lambda state: abs(state[0] - target) <= 0.005
                                  and abs(state[1]) <= tolerance, 10.0), moved
    # SIGTERM mid-move: the controller brakes the crane to rest through the drive first
    with subprocess.Popen([sys.executable, '-m', 'crane_bringup.cli', 'move', '--to', '0.4',
                           '--in', '5'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                          env=dict(os.environ, CRANE_CONFIG_DIR=str(CONFIG))) as interrupted:
        try:
            assert watch_ground_truth(domain_id, lambda state: state[0] >= 0.1, 30.0)
            assert up.stop() == 0, up.text()
        finally:
            if interrupted.poll() is None:
                interrupted.kill()
    assert 'crane up: the crane was at rest at p =' in up.text(), up.text()
    assert watch_ground_truth(domain_id, lambda state: abs(state[1]) <= tolerance, 5.0)
    assert drive.stop() == 0, drive.text()
    assert 'crane drive-emulator: crane_drive exited with status 0' in drive.text()
