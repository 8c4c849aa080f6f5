"""The node processes of a graph: started as ``ros2 run`` starts them, stopped one at a time.

Each node is a process of its own group, with its log in DIR/logs/, on the graph's domain
and this host only; it is stopped as ros2 launch stops it (SIGINT, then SIGTERM, then
SIGKILL, each after a timeout), the controller first so that it brings the crane to rest.
"""

from contextlib import contextmanager
import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys

from ament_index_python.packages import get_package_prefix, PackageNotFoundError

from crane_bringup.errors import GraphError
from crane_bringup.run_parameters import CONTROLLER, DRIVE_EMULATOR, EXECUTABLES, RECORDER, \
    RunOptions
from crane_ros.profiled_node import PROFILE_ENV
from crane_ros.topics import CLOCK_TOPIC

STOP_WAIT_S = 5.0
CONTROLLER_STOP_WAIT_S = 10.0   # its braking takes v / a_max (2 s from v_max) and a settling
PR_SET_PDEATHSIG = 1            # prctl(2)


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
        if options.profile is not None:
            environment = {**environment, PROFILE_ENV: str(options.profile.resolve())}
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
            # the crane's own sim time: cranes in one domain would otherwise share /clock
            arguments += ['-r', f'__ns:={options.namespace}',
                          '-r', f'{CLOCK_TOPIC}:={options.namespace}{CLOCK_TOPIC}']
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
