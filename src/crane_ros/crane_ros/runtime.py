"""What every crane node shares: the configuration parameters, their declaration, main()."""

from contextlib import contextmanager
import faulthandler
from pathlib import Path
import re
import signal
import sys
import threading
import time as wall

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from crane_core.config import (build_config, config_document, config_value, ConfigError,
                               CraneConfig, read_config)
from crane_core.plant import ParameterSchedule
from crane_ros.messages import node_status, SampleClock
from crane_ros.parameters import (check_parameters_file, config_backed, NODE_PARAMETERS,
                                  SHARED)
from crane_ros.profiled_node import ProfiledNode

SPIN_TIMEOUT_S = 0.1       # how soon a stop signal is seen
MAX_AHEAD_S = 1.0          # a message stamped further ahead of the node's clock is dropped
DELIVERY_WAIT_S = 3.0      # at a stop: how long the readers may take to acknowledge the last data
_STOP = threading.Event()  # set by SIGINT and SIGTERM once stop_on_signals has run
RCLError = rclpy_implementation.RCLError


class CraneNode(ProfiledNode):
    """A node of the crane's graph: what it must do at a stop signal, before it goes."""

    def before_exit(self, executor) -> None:
        """Finish what must not be cut off (spinning ``executor`` if it needs callbacks)."""

    def stamp_impossible(self, sample: int, clock: SampleClock) -> bool:
        """Say whether a stamp cannot be a real message's.

        Before time 0, or further ahead of this node's clock than MAX_AHEAD_S: one message
        stamped far ahead would otherwise make every real one after it look old (the
        estimator takes samples in order). The nodes' clocks are sim time from /clock, or on
        a real crane the host's clock, which must then be synchronized with the drive's
        (chrony, PTP).
        """
        now = clock.sample_at(self.get_clock().now().nanoseconds)     # no message built
        return sample < 0 or sample > now + round(MAX_AHEAD_S / clock.t_0)


def steady_clock() -> Clock:
    """Return a steady wall clock, for timers that pace or watch whatever the node's clock."""
    return Clock(clock_type=ClockType.STEADY_TIME)


class Health:
    """A node's counters on /diagnostics: every second and whenever one of them changes."""

    def __init__(self, node: Node, counters: dict):
        self._node = node
        self.counters = counters
        self._published: dict = {}
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        node.create_timer(1.0, self.publish, clock=steady_clock())

    def count(self, name: str) -> None:
        self.counters[name] += 1
        self.publish()

    def publish(self) -> None:
        level = DiagnosticStatus.WARN if any(self.counters.values()) else DiagnosticStatus.OK
        array = DiagnosticArray(status=[node_status(self._node, level, 'running',
                                                    self.counters)])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(array)


class MeasuredParameters:
    """The plant parameter steps a node learns, as ``sensing.parameter_changes: measured`` has it.

    In simulation they are the scenario's ``changes``, learnt at the sample they happen, as
    the batch run hands them to the estimator and the controller; on a real crane they would
    come from the hoist's rope-length encoder and a load cell.
    """

    def __init__(self, config: CraneConfig):
        self._schedule = ParameterSchedule(config.plant, config.changes)
        self._measured = config.sensing.parameter_changes == 'measured'
        self._t_0 = config.timing.t_0
        self._current = config.plant

    def step_at(self, sample: int):
        """Return the new parameters if a measured step has happened by ``sample``, else None."""
        plant = self._schedule.at(sample * self._t_0)
        if not self._measured or plant is self._current:
            return None
        self._current = plant
        return plant


def declare(node: Node, name: str, default):
    """Declare the node's parameter ``name`` as NODE_PARAMETERS has it; return its value.

    rclpy enforces the type and the range (InvalidParameter*Exception); the choices are
    checked here, a ConfigError naming the parameter and the ROS arguments that gave it.
    """
    spec = NODE_PARAMETERS[node.NAME].get(name) or SHARED[name]
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.kind is list:
        descriptor.type = (ParameterType.PARAMETER_STRING_ARRAY if spec.items is str
                           else ParameterType.PARAMETER_DOUBLE_ARRAY)
    if spec.low is not None and spec.kind is float:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=spec.low, to_value=spec.high, step=0.0)]
    elif spec.low is not None:
        descriptor.integer_range = [IntegerRange(from_value=spec.low, to_value=spec.high,
                                                 step=1)]
    value = node.declare_parameter(name, default, descriptor).value
    if spec.kind is list:
        value = list(value)                   # rclpy gives a double array as array.array
    reason = spec.problem(value)
    if reason:
        raise ConfigError('--ros-args', name, reason)
    return value


class ConfigParameters:
    """A node's configuration, with its tunable keys (``limits.a_max``, ...) as parameters.

    The configuration is the file of ``config_file``, read once: the resolved one that
    ``./crane run`` and ``up`` write (validated by the model as it is), or a file in the
    crane.yaml layout given by hand. Every parameter of the node's table named as a key is
    declared with its value as default. A value from a params file, or set while the node
    runs, is checked by validating the configuration with it (every rule, every key together):
    ``changed`` returns the new configuration, or raises the ConfigError with the reason.
    """

    def __init__(self, node: Node):
        self._node = node
        config_file = declare(node, 'config_file', '')
        if not config_file:
            raise ConfigError('--ros-args', 'config_file', 'parameter is empty')
        loaded = read_config(config_file)
        self._layer = (config_document(loaded), config_file)
        self.keys = config_backed(node.NAME)
        self.config = self._build({key: declare(node, key, config_value(loaded, key))
                                   for key in self.keys}, '--ros-args')

    def changed(self, parameters) -> CraneConfig | None:
        """Return the configuration that setting ``parameters`` makes; None if it is unchanged.

        Over the file as read at the start (an edit since does not creep in).
        """
        values = {parameter.name: parameter.value for parameter in parameters
                  if parameter.name in self.keys}
        if not values:
            return None
        current = {key: self._node.get_parameter(key).value for key in self.keys}
        return self._build({**current, **values}, 'set_parameters')

    def _build(self, values: dict, source: str) -> CraneConfig:
        return build_config([self._layer], values=values, values_source=source)


def load_crane_config(node: Node) -> CraneConfig:
    """Declare the config-file parameters and load the core's typed config from them once."""
    return ConfigParameters(node).config


def parameter_files(argv: list[str]) -> list[Path]:
    """Return the ``--params-file`` paths among the ROS arguments of ``argv``, in order."""
    files, in_ros_args = [], False
    for word, following in zip(argv, [*argv[1:], None]):
        if word in ('--ros-args', '--'):
            in_ros_args = word == '--ros-args'
        elif in_ros_args and word == '--params-file' and following is not None:
            files.append(Path(following))
    return files


@contextmanager
def bad_input_exits(name: str):
    """Print a bad parameter or configuration as one line, ``name: reason``, and exit 2.

    Before the block, the parameters files of the command line are checked for the node
    ``name`` (rcl would fail on them with a traceback, or ignore a misspelt parameter).
    rclpy's own rejections (a -p value out of range) are caught too.
    """
    try:
        for path in parameter_files(sys.argv):
            check_parameters_file(path, name)
        yield
    except ConfigError as error:
        print(f'{name}: {error}', file=sys.stderr)
        sys.exit(2)
    except ParameterException as error:
        print(f'{name}: --ros-args: {" ".join(str(error).split())}', file=sys.stderr)
        sys.exit(2)


def stop_on_signals() -> threading.Event:
    """Init rclpy without its signal handlers; return a flag that SIGINT and SIGTERM set.

    rclpy's own handlers shut the context down at once, from another thread, while a
    callback may still be publishing: the callback then fails ("publisher's context is
    invalid") and the node exits 1. A flag lets the node finish the callback it is in and
    stop between callbacks.
    """
    try:
        rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as error:         # the ROS arguments: a params file rcl cannot read
        reason = re.sub(r', at \S+:\d+', '', str(error)).removeprefix(
            'failed to initialize rcl: ')
        raise ConfigError('rcl', '--ros-args', ' '.join(reason.split())) from None
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: _STOP.set())
    # A node still running at SIGTERM did not stop at SIGINT (./crane run escalates 5 s
    # apart): its log then shows where every thread of it was.
    faulthandler.register(signal.SIGTERM, all_threads=True, chain=True)
    return _STOP


def spin_a_while(executor, seconds: float = SPIN_TIMEOUT_S) -> None:
    """Run ``executor``'s callbacks for ``seconds``, all of them in C++ without a return.

    spin_once comes back to Python after each event, and a loop around it paid that (and
    its stop check) per message: a fifth of a reader's CPU per message here. Waiting on a
    Future that is never done (a new one each time: each wait adds a done callback to it)
    keeps the events executor's loop in C++ until the timeout, which is as soon as a stop
    signal is seen.
    """
    executor.spin_until_future_complete(Future(), timeout_sec=seconds)


def deliver_published(node: Node) -> None:
    """Wait, DELIVERY_WAIT_S at most, until every reliable reader has what the node published.

    Data a reader has not acknowledged is lost when the node's participant goes away: the
    recorder, niced, can lag a thousand ground-truth samples behind on a busy machine, and
    would then miss the end of the move (and write no metrics.json).
    """
    deadline = wall.monotonic() + DELIVERY_WAIT_S
    unacknowledged = [
        publisher.topic_name for publisher in node.publishers
        if not publisher.wait_for_all_acked(
            Duration(nanoseconds=round(max(0.0, deadline - wall.monotonic()) * 1e9)))]
    if unacknowledged:
        node.get_logger().warning(f'readers of {", ".join(unacknowledged)} did not acknowledge '
                                  f'the last data within {DELIVERY_WAIT_S} s (they may have '
                                  'crashed)')


def main_for(node_class) -> None:
    """Run one node until SIGINT or SIGTERM, then clean up (destroy the node, shut rclpy down).

    A bad parameter or configuration is one line on stderr and exit status 2.
    """
    node = None
    with bad_input_exits(node_class.NAME):
        stop = stop_on_signals()
        executor = EventsExecutor()     # C++: less CPU per message than the Python executors
        try:
            node = node_class()
            executor.add_node(node)
            while not stop.is_set():
                spin_a_while(executor)
            node.before_exit(executor)
            deliver_published(node)
        finally:
            executor.shutdown()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
