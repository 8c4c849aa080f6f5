"""``./crane run``: start the node graph as processes, run one move, stop everything.

The nodes run on a ROS domain the graph holds (``domain.claim_domain``) with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and get their parameters the ROS way (``--ros-args
--params-file``), ``config/nodes.yaml`` checked against the nodes' declarations first: a bad
value stops the run before a node starts. This process watches the graph with a node of its
own: it waits until every topic is connected, sends the goal, takes the plant's metrics of
the move and keeps the ground truth it received. Processes are stopped one at a time, each
as ros2 launch stops it (SIGINT, then SIGTERM, then SIGKILL, each after a timeout), the
controller first so that it brings the crane to rest, also on Ctrl-C or when a node dies.
"""

from contextlib import contextmanager
import ctypes
from dataclasses import dataclass
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time as wall

from ament_index_python.packages import get_package_prefix, PackageNotFoundError
import numpy as np
import yaml

from crane_bringup.domain import claim_domain
from crane_bringup.errors import GraphError
from crane_core.config import config_document, CraneConfig
from crane_core.metrics import partial_metrics
from crane_core.registry import make_controller
from crane_core.simulation import LostSamplesError, sampled_trajectory, Trajectory
from crane_ros.parameters import check_parameters_file
from crane_ros.topics import RECORDED_IN_HARDWARE_MODE

NODES = ('plant_node', 'sensor_node', 'estimator_node', 'controller_node')
# hardware mode: the drive (a real one, or the emulator) publishes measurements and takes
# the commands, on the host clock
HARDWARE_NODES = ('estimator_node', 'controller_node')
DRIVE_EMULATOR = 'drive_emulator_node'
CONTROLLER = 'controller_node'  # stopped first: at SIGINT it brings the crane to rest
RECORDER = 'recorder_node'      # optional: the run goes on without it; stopped last
# each process's console_script of crane_ros (setup.py), which is also its node's name
EXECUTABLES = {'plant_node': 'crane_plant', 'sensor_node': 'crane_sensors',
               'estimator_node': 'crane_estimator', 'controller_node': 'crane_controller',
               RECORDER: 'crane_recorder', DRIVE_EMULATOR: 'crane_drive_emulator'}
STOP_WAIT_S = 5.0
CONTROLLER_STOP_WAIT_S = 10.0   # its braking takes v / a_max (2 s from v_max) and a settling
PR_SET_PDEATHSIG = 1            # prctl(2)
GRAPH_TIMEOUT_S = 30.0
# after the controller stopped: the drive's own quick stop (lockstep: 5 s without a command,
# then the braking) brings a crane to rest that the controller could not
REST_WAIT_S = 10.0


@dataclass
class RunOptions:
    config_file: Path
    scenario_file: Path | None
    overrides: list[str]
    controller: str
    mode: str
    out: Path
    domain_id: int | None = None    # None: the environment's ROS_DOMAIN_ID, or a free one
    bag: Path | None = None         # record the run into this bag directory
    namespace: str = ''             # the crane's namespace, as /crane1 ('': the root)
    hardware: bool = False          # against a drive's topics: no plant, no sensor node

    @property
    def nodes(self) -> tuple[str, ...]:
        return (HARDWARE_NODES if self.hardware else NODES) + ((RECORDER,) if self.bag else ())


def node_key(name: str) -> str:
    """Key a node's section of a parameters file so that it matches in any namespace."""
    return f'/**/{name}'


def params_file(options: RunOptions, config: CraneConfig) -> Path:
    """Write the run's parameters in the ros__parameters layout; return the file."""
    controller = make_controller(options.controller, config)
    period, kind = controller.period, controller.command_kind
    sensed = period / config.sensing.period
    if abs(sensed - round(sensed)) > 1e-9:
        raise GraphError(f'{options.controller} runs every {period} s, which is not a whole '
                         f'number of sensing.period = {config.sensing.period} s: the graph '
                         f'steps on the sensor samples')
    shared = {'config_file': str(options.config_file.resolve()),
              'scenario_file': str(options.scenario_file.resolve()) if options.scenario_file
              else '',
              'overrides': options.overrides or ['']}
    nodes = {
        'crane_plant': {'mode': options.mode, 'command_period': period, 'command_input': kind},
        'crane_estimator': {'command_period': period,
                            'wait_for_commands': options.mode == 'lockstep'},
        'crane_controller': {'mode': options.mode, 'controller_type': options.controller,
                             'alpha': config.mpc.alpha, 'command_period': period},
    }
    if options.bag:
        nodes['crane_recorder'] = {
            'bag': str(options.bag.resolve()), 'mode': options.mode,
            'controller_type': options.controller,
            'config_yaml': yaml.safe_dump(config_document(config), sort_keys=False)}
        if options.hardware:
            nodes['crane_recorder']['topics'] = RECORDED_IN_HARDWARE_MODE
    document = {'/**': {'ros__parameters': shared},
                **{node_key(name): {'ros__parameters': values} for name, values in nodes.items()}}
    path = options.out / 'params.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def _stop_with_parent() -> None:
    """Have the kernel send SIGTERM to a node process whose orchestrator died (Linux)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def node_executable(name: str) -> Path:
    """Return the console_script of the process ``name`` where ``ros2 run crane_ros`` finds it.

    That is PREFIX/lib/crane_ros/EXECUTABLE of the workspace sourced (install/setup.bash).
    """
    try:
        prefix = Path(get_package_prefix('crane_ros'))
    except PackageNotFoundError:
        raise GraphError('crane_ros is not on AMENT_PREFIX_PATH: source install/setup.bash '
                         '(./crane does it)') from None
    executable = prefix / 'lib' / 'crane_ros' / EXECUTABLES[name]
    if not executable.is_file():
        raise GraphError(f'{executable} is missing: build the workspace (./crane help does)')
    return executable


class Processes:
    """The node processes of a graph, and their logs in DIR/logs/.

    Each is started by its executable, as ``ros2 run crane_ros EXECUTABLE --ros-args ...``
    would; ``start`` starts one again after it died (its log goes on).
    """

    def __init__(self, options: RunOptions, params: list[Path], environment: dict,
                 names: tuple[str, ...] | None = None,
                 remaps: dict[str, dict[str, str]] | None = None):
        """Start the nodes ``names`` (default: the options'), each remapped by ``remaps[name]``."""
        self.options, self.params, self.environment = options, params, environment
        self.remaps = remaps or {}
        self.logs = options.out / 'logs'
        self.logs.mkdir(parents=True, exist_ok=True)
        self.running: dict[str, subprocess.Popen] = {}
        for name in names or options.nodes:
            self.start(name)

    def start(self, name: str, parameters: tuple[str, ...] = ()) -> None:
        """Start the node ``name``, with ``NAME:=VALUE`` parameters over the files' values."""
        options = self.options
        arguments = [str(node_executable(name)), '--ros-args']
        for path in self.params:
            arguments += ['--params-file', str(path)]
        on_host_clock = options.hardware or name in ('plant_node', DRIVE_EMULATOR)
        for parameter in (f'use_sim_time:={"false" if on_host_clock else "true"}',
                          *parameters):
            arguments += ['-p', parameter]
        if options.namespace:
            arguments += ['-r', f'__ns:={options.namespace}']
        for source, target in self.remaps.get(name, {}).items():
            arguments += ['-r', f'{source}:={target}']
        mode = 'a' if name in self.running else 'w'         # a restart: its log goes on
        with (self.logs / f'{name}.log').open(mode) as log:
            # A process group of its own: Ctrl-C reaches only this process, which
            # then stops the nodes one at a time
            self.running[name] = subprocess.Popen(
                arguments, stdout=log, stderr=subprocess.STDOUT, env=self.environment,
                preexec_fn=_stop_with_parent, process_group=0)

    def dead(self) -> list[str]:
        return [name for name, process in self.running.items() if process.poll() is not None]

    def check_alive(self, optional: tuple[str, ...] = ()) -> None:
        """Raise GraphError naming how a node, other than ``optional``, exited, and its log."""
        dead = [name for name in self.dead() if name not in optional]
        if dead:
            raise GraphError(self.exit_report(dead[0]))

    def exit_report(self, name: str) -> str:
        """Say how the node ``name`` ended (the signal that killed it, or its status), and why."""
        tail = self.log_tail(name)
        return (f'node {name} {exit_cause(self.running[name].returncode)}'
                + (f'; the end of its log ({self.logs / f"{name}.log"}):\n{tail}' if tail
                   else f' (its log {self.logs / f"{name}.log"} is empty)'))

    def log_tail(self, name: str, lines: int = 15) -> str:
        text = (self.logs / f'{name}.log').read_text().splitlines()
        return '\n'.join(text[-lines:])

    def stop(self, after_controller=lambda: None, stopped=lambda name: None) -> dict[str, int]:
        """Stop the nodes one at a time; return their exit codes.

        The controller first: at SIGINT it brings the crane to rest before it exits. Then
        ``after_controller()`` (waiting for the crane to be at rest), then the others in start
        order, the recorder last, so that it takes everything the others sent; ``stopped(name)``
        after each. Each gets
        SIGINT, then SIGTERM, then SIGKILL, STOP_WAIT_S apart. One at a time: Fast DDS 2.14
        can deadlock a node whose participant is being destroyed while it hears another
        participant's endpoints go away (seen with gdb: the main thread spins in
        DomainParticipant::set_listener, waiting for a discovery callback that waits for a
        lock).
        """
        for name in sorted(self.running, key=lambda name: (name != CONTROLLER,
                                                           name == RECORDER)):
            self._stop(self.running[name],
                       CONTROLLER_STOP_WAIT_S if name == CONTROLLER else STOP_WAIT_S)
            stopped(name)
            if name == CONTROLLER:
                after_controller()
        return {name: process.returncode for name, process in self.running.items()}

    @staticmethod
    def _stop(process: subprocess.Popen, first_wait: float) -> None:
        for sig, wait in ((signal.SIGINT, first_wait), (signal.SIGTERM, STOP_WAIT_S),
                          (signal.SIGKILL, STOP_WAIT_S)):
            if process.poll() is not None:
                return
            process.send_signal(sig)
            try:
                process.wait(wait)
            except subprocess.TimeoutExpired:
                pass


@contextmanager
def signals_held():
    """Hold SIGINT and SIGTERM off meanwhile: a second Ctrl-C must not cut a stop short."""
    try:
        previous = {number: signal.signal(number, _say_stopping)
                    for number in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:                                  # not the main thread: nothing to hold
        previous = {}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def _say_stopping(*_) -> None:
    print('crane: stopping the crane first, then the nodes one at a time', file=sys.stderr)


def exit_cause(code: int) -> str:
    """Say how a process ended, from its return code: the signal's name, or the status."""
    if code < 0:
        try:
            return f'was killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'was killed by signal {-code}'
    return f'exited with status {code}'


def ros_environment(domain_id: int) -> dict:
    """Return the environment of a graph's processes.

    Its domain, this host only (LOCALHOST, whatever the shell says: other hosts are named,
    by ROS_STATIC_PEERS, which is kept), and our Fast DDS profile (config/fastdds.xml: a
    dead node is forgotten in 3 s) unless one is set.
    """
    environment = dict(os.environ)
    environment['ROS_DOMAIN_ID'] = str(domain_id)
    environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if 'CRANE_CONFIG_DIR' in environment:
        environment.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                               str(Path(environment['CRANE_CONFIG_DIR']) / 'fastdds.xml'))
    return environment


def discovery_scope(environment: dict) -> str:
    """Say which hosts a process of ``environment`` discovers: its own, and its static peers."""
    peers = [peer for peer in environment.get('ROS_STATIC_PEERS', '').split(';') if peer]
    return 'this host' + (f' and the static peers {", ".join(peers)}' if peers else ' only')


def wait_at_rest(watch, config: CraneConfig, source: str) -> str | None:
    """Wait (REST_WAIT_S at most) until ``watch``'s latest state has the trolley at rest.

    ``watch`` is a SpunNode with ``latest_sample`` (-1: none yet) and ``latest_state()``;
    return how the crane was left (at rest or still moving, where), None without a state.
    """
    if watch.latest_sample < 0:
        return None
    tolerance = config.metrics.velocity_tolerance
    at_rest = watch.wait_for(lambda: abs(watch.latest_state()[1]) <= tolerance, REST_WAIT_S)
    p, v, theta, _ = watch.latest_state()
    return (f'{"at rest" if at_rest else "STILL MOVING"} at p = {p:.4g} m '
            f'(v = {v:.3g} m/s, swing {theta:.3g} rad) when {source} stopped')


def start_drive_emulator(options: RunOptions, drive_file: Path) -> Processes:
    """Start the drive emulator (config ``drive_file``) on the graph's domain and namespace.

    A process of its own, as a real crane's driver is: stop it after the graph, which brings
    the crane to rest through it. The graph (``options.domain_id``) must be up already.
    """
    path = options.out / 'drive_params.yaml'
    path.write_text(yaml.safe_dump({node_key('crane_drive'): {
        'ros__parameters': {'drive_file': str(drive_file.resolve())}}}))
    return Processes(options, [path], ros_environment(options.domain_id), (DRIVE_EMULATOR,))


class Graph:
    """The node processes of one run and the monitor that watches them (a context manager).

    In hardware mode (``options.hardware``, realtime only) the estimator, the controller and
    the recorder run on the host clock against a drive's topics.
    """

    def __init__(self, options: RunOptions, config: CraneConfig, nodes_yaml: Path):
        if options.hardware and options.mode != 'realtime':
            raise GraphError('hardware mode runs in realtime: a real drive cannot wait')
        check_parameters_file(nodes_yaml)       # a bad value stops the run before any node
        self.options, self.config = options, config
        self.domain = claim_domain(options.domain_id)
        options.domain_id = self.domain.domain_id
        os.environ.update(ros_environment(options.domain_id))
        # rclpy only for the graph commands
        from crane_bringup.monitor import EXPECTED, HARDWARE_EXPECTED, Monitor
        options.out.mkdir(parents=True, exist_ok=True)
        params = [nodes_yaml, params_file(options, config)]
        self.processes = Processes(options, params, ros_environment(options.domain_id))
        self.recorder_exit = ''
        self.exit_codes: dict[str, int] = {}       # once every node stopped
        self.start_sample: int | None = None      # of the move, once its goal was accepted
        self.goal_sent = 0.0                      # perf_counter() when the goal went out
        self.move_ended = False                   # the plant published the move's metrics
        self.goal_result = None                   # (MoveTrolley.Result, goal status) of it
        self.rest: str | None = None              # how the crane was left at the stop
        self.monitor = Monitor(config, recording=options.bag is not None,
                               namespace=options.namespace,
                               expected=HARDWARE_EXPECTED if options.hardware else EXPECTED)

    def __enter__(self) -> 'Graph':
        return self

    def __exit__(self, *exc_info) -> None:
        with signals_held():
            try:
                self.exit_codes = self.processes.stop(after_controller=self._wait_at_rest)
            finally:
                self.monitor.close()
                self.domain.release()
        (self.options.out / 'exit_codes.json').write_text(
            json.dumps(self.exit_codes, indent=2) + '\n')

    def _wait_at_rest(self) -> None:
        """Wait (REST_WAIT_S at most) until the ground truth shows the trolley at rest."""
        if 'plant_node' not in self.processes.dead():
            self.rest = wait_at_rest(self.monitor, self.config, 'the simulator')

    def unclean_exits(self) -> dict[str, str]:
        """Return, for each node that did not exit 0 when stopped, how it ended and why."""
        return {name: self.processes.exit_report(name)
                for name, code in self.exit_codes.items() if code != 0}

    def check_alive(self) -> None:
        """Raise GraphError if a node died (but the recorder) or the domain is shared."""
        if RECORDER in self.processes.dead() and self.monitor.recording:   # the run goes on
            self.monitor.recording = False
            self.recorder_exit = self.processes.exit_report(RECORDER)
        self.processes.check_alive(optional=(RECORDER,))
        foreign = self.monitor.foreign_nodes()
        if foreign:
            raise GraphError(f'ROS_DOMAIN_ID={self.options.domain_id} is shared with nodes '
                             f"that are not this run's ({', '.join(foreign)}): their topics "
                             "would mix with the crane's. Set another ROS_DOMAIN_ID, or unset "
                             'it to have a free one picked')

    def recording_problem(self) -> str | None:
        """Say why the bag is incomplete, if it is.

        The recorder failed, exited, or (known once every node stopped) wrote no
        metrics.json of a move that ended.
        """
        bag = self.options.bag
        if self.recorder_exit:
            return (f'{self.recorder_exit}\nwhat it flushed is in {bag}: ./crane bag recover '
                    f'{bag}')
        error = self.monitor.last_error('crane_recorder')
        if error is None and self.move_ended and self.exit_codes and bag is not None \
                and not (bag / 'metrics.json').is_file():
            error = ('the recorder wrote no metrics.json of the move '
                     f'(see {self.processes.logs / "recorder_node.log"})')
        return error

    def wait_connected(self) -> None:
        missing = self.monitor.wait_connected(GRAPH_TIMEOUT_S, self.check_alive)
        if missing:
            raise GraphError('the graph did not connect within '
                             f'{GRAPH_TIMEOUT_S:.0f} s; missing: {", ".join(missing)}')

    def send_goal(self, target: float, duration: float) -> int:
        """Send a goal; return the move's first sample (GraphError with the reason if not)."""
        return self.monitor.send_goal(target, duration, GRAPH_TIMEOUT_S, self.check_alive)

    def run_move(self) -> tuple[dict, Trajectory]:
        """Run the configured task to the end of its hold; return metrics and ground truth."""
        self.start_move()
        return self.finish_move()

    def start_move(self) -> int:
        """Send the configured task's goal; return the move's first sample."""
        self.goal_sent = wall.perf_counter()
        self.start_sample = self.send_goal(self.config.task.p_d, self.config.task.T)
        return self.start_sample

    def finish_move(self) -> tuple[dict, Trajectory]:
        """Wait for the started move's end and hold; return its metrics and ground truth."""
        config, monitor = self.config, self.monitor
        started, start_sample = self.goal_sent, self.start_sample
        end_sample = start_sample + round((config.task.T + config.metrics.hold_window)
                                          / config.timing.t_0)
        budget = 10.0 * (config.task.T + config.metrics.hold_window) + GRAPH_TIMEOUT_S
        monitor.wait_sample(start_sample + round(config.task.T / config.timing.t_0), budget,
                            self.check_alive)
        move_wall_time = wall.perf_counter() - started
        monitor.wait_sample(end_sample, budget, self.check_alive)
        wall_time = wall.perf_counter() - started
        metrics = dict(monitor.wait_metrics(start_sample, GRAPH_TIMEOUT_S, self.check_alive))
        # the controller's result, at the end of the same hold: the next goal comes after it
        self.goal_result = monitor.goals.wait_result(GRAPH_TIMEOUT_S, self.check_alive)
        self.move_ended = True
        try:            # the ground truth as this process received it, for trajectory.csv
            trajectory, lost = sampled_trajectory(monitor.samples, start_sample, end_sample,
                                                  config, True, monitor.state_step())
        except LostSamplesError as error:
            raise GraphError(str(error)) from None
        latencies = monitor.latencies_ms
        metrics.update({
            'wall_time_s': wall_time,
            'move_wall_time_s': move_wall_time,
            'real_time_factor': (end_sample - start_sample) * config.timing.t_0 / wall_time,
            'deadline_misses': monitor.counter('deadline_misses'),
            'command_latency_p99_ms': float(np.percentile(latencies, 99)) if latencies
            else None,
            'dropped_inputs': monitor.dropped_inputs(),
            'softened_periods': monitor.counter('softened_periods'),
            'bound_periods': monitor.counter('bound_periods'),
            'lost_state_samples': lost,
        })
        return metrics, trajectory

    def partial_move(self) -> tuple[dict, Trajectory] | None:
        """Return the metrics and ground truth of a move cut short, over what was received.

        None if no move started. The metrics are ``partial_metrics`` of the samples from the
        move's start to the last one received, with ``lost_state_samples``.
        """
        monitor = self.monitor
        if self.start_sample is None or monitor.latest_sample <= self.start_sample:
            return None
        trajectory, lost = sampled_trajectory(monitor.samples, self.start_sample,
                                              monitor.latest_sample, self.config, True,
                                              monitor.state_step())
        metrics = partial_metrics(trajectory, self.config, self.config.mpc.alpha)
        metrics['lost_state_samples'] = lost
        return metrics, trajectory
