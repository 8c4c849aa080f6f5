"""The run's monitor keeps what the current move needs, however many moves a graph runs."""

from pathlib import Path
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from crane_bringup.clients import set_parameter
from crane_bringup.domain import claim_domain
from crane_bringup.monitor import ERRORS_KEPT, IDLE_SAMPLES, Monitor
from crane_core.config import load_config
from crane_ros.messages import joint_state, metrics_status

CONFIG = Path(__file__).resolve().parents[3] / 'config'


@pytest.fixture
def monitor(monkeypatch):
    """Return a Monitor on a domain of its own, no graph: the tests hand it the messages."""
    claim = claim_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(claim.domain_id))
    watching = Monitor(load_config(CONFIG / 'crane.yaml'))
    yield watching
    watching.close()
    claim.release()


def receive_samples(monitor: Monitor, samples: range) -> None:
    for sample in samples:
        monitor._on_state(joint_state(monitor.clock, sample, (1e-6 * sample, 0.0), (0.0, 0.0),
                                      (0.0, 0.0)))


def test_the_ground_truth_is_kept_from_the_current_move_on(monitor):
    receive_samples(monitor, range(3 * IDLE_SAMPLES))              # before any move
    assert IDLE_SAMPLES <= len(monitor.samples) <= 2 * IDLE_SAMPLES
    assert monitor.latest_state()[0] == pytest.approx(1e-6 * (3 * IDLE_SAMPLES - 1))
    for start in (3 * IDLE_SAMPLES, 5 * IDLE_SAMPLES):              # two moves in a row
        monitor.move_start = start
        receive_samples(monitor, range(start, start + 2 * IDLE_SAMPLES))
        assert min(monitor.samples) == start
        assert len(monitor.samples) == 2 * IDLE_SAMPLES            # none of the move lost


def test_the_plant_metrics_of_earlier_moves_are_dropped(monitor):
    for start in (0, 7000, 14000):
        monitor.move_start = start
        monitor._on_metrics(metrics_status(start, {'arrival_time_s': 2.9}))
    assert monitor.move_metrics == {14000: {'arrival_time_s': 2.9}}


def test_each_node_keeps_its_latest_distinct_errors(monitor):
    def report(node: str, text: str) -> None:
        monitor._on_diagnostics(DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.ERROR, name=node, message=text)]))
    for number in range(3 * ERRORS_KEPT):
        report('crane_controller', f'safe stop {number}')
        report('crane_controller', f'safe stop {number}')      # said again every period
    report('crane_recorder', 'disk full')
    monitor._on_diagnostics(DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.OK, name='crane_recorder', message='running')]))
    errors = monitor.errors_of('crane_controller')
    assert len(errors) == ERRORS_KEPT and errors[-1] == f'safe stop {3 * ERRORS_KEPT - 1}'
    assert len(set(errors)) == ERRORS_KEPT
    assert monitor.last_error('crane_recorder') == 'disk full'
    assert monitor.last_error('crane_sensors') is None


def test_the_statuses_of_another_crane_in_the_domain_are_not_this_ones(monitor):
    def report(crane: str, misses: int) -> None:
        monitor._on_diagnostics(DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.OK, name='crane_controller', hardware_id=crane,
            message='mpc running', values=[KeyValue(key='deadline_misses',
                                                    value=str(misses))])]))
    report('/crane2', 7)                               # a crane in a namespace
    assert monitor.counter('deadline_misses') == 0
    report('/', 2)                                     # this monitor's: the root's
    assert monitor.counter('deadline_misses') == 2
    report('', 3)                                      # a status that names no crane
    assert monitor.counter('deadline_misses') == 3


@pytest.fixture
def controller_parameters(monitor):
    """Run a node named crane_controller, with a controller_type, beside the monitor."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('crane_controller', context=context)
    node.declare_parameter('controller_type', 'mpc')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin)
    spinner.start()
    yield node
    stop.set()
    spinner.join()
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def resident_kib() -> int:
    status = Path('/proc/self/status').read_text()
    return int(next(line for line in status.splitlines() if line.startswith('VmRSS')).split()[1])


def test_parameters_are_set_without_a_leak(monitor, controller_parameters):
    # A node made and destroyed per call, as the client was, cost 110 kB a call here: 11 MB
    # over these 100 switches, and a soak switches before every move
    assert set_parameter(monitor, 'crane_controller', 'controller_type', 'zv').successful
    before = resident_kib()
    for number in range(100):
        switched = set_parameter(monitor, 'crane_controller', 'controller_type',
                                 ('mpc', 'zv')[number % 2])
        assert switched.successful, switched.reason
    assert resident_kib() - before < 2000
    assert controller_parameters.get_parameter('controller_type').value == 'zv'
    unknown = set_parameter(monitor, 'crane_hoist', 'speed', 1.0)
    assert not unknown.successful and 'crane_hoist is no crane node' in unknown.reason
