"""``./crane up``: the crane's node set kept up as a service until SIGINT or SIGTERM.

Simulation (plant, sensors, estimator, controller) or hardware (estimator and controller:
the drive publishes ``measurements`` and takes the commands), the recorder too with a bag,
all in realtime, on the shell's ROS_DOMAIN_ID (0 when unset), so that the clients of the
same shell (``./crane move``, ``switch``, ``status``) find it. It refuses to start while
crane nodes of its namespace run on that domain. A node that dies is named with how it
ended and the end of its log, and started again after a backoff (``Backoff``); while the
controller is down the drive's command timeout brakes the crane, and the restarted
controller holds until a new goal. A restarted recorder writes a new bag beside the first
(BAG_1, BAG_2, ...): a recorder refuses a bag that has files. At SIGINT or SIGTERM the
controller stops first (it brakes the crane to rest), then, once the crane is at rest, the
others one at a time, the recorder last (``processes.Processes.stop``).

``./crane drive-emulator`` (``emulate_drive``) is the other end of hardware mode: the drive
emulator in a process of its own on the same shell's domain, until SIGINT or SIGTERM.
"""

from contextlib import contextmanager
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import sys
import threading
import time as wall

from crane_bringup.domain import environment_domain
from crane_bringup.errors import GraphError
from crane_bringup.orchestrate import start_drive_emulator, wait_at_rest
from crane_bringup.processes import (discovery_scope, exit_cause, Processes, ros_environment,
                                     signals_held)
from crane_bringup.run_parameters import (DRIVE_EMULATOR, EXECUTABLES, params_file, RECORDER,
                                          RunOptions)
from crane_bringup.service_clients import CraneWatch, running_nodes, use_shell_domain
from crane_core.config import CraneConfig
from crane_ros.drive_emulator_node import DriveEmulatorNode
from crane_ros.parameters import check_parameters_file

BACKOFF_FIRST_S = 0.5       # the first restart of a node that died
BACKOFF_CAP_S = 8.0         # each death in a row doubles the wait, up to this
STABLE_S = 30.0             # a node that stayed up this long starts from BACKOFF_FIRST_S again
DISCOVERY_S = 2.0           # how long the start looks for crane nodes already on the domain
CHECK_S = 0.1               # how often the service looks at its processes
LOG_TAIL_LINES = 10


@dataclass
class Backoff:
    """When a node that died is started again: BACKOFF_FIRST_S, doubling per death in a row.

    A node that stayed up STABLE_S before it died starts the doubling again.
    """

    started: float                          # monotonic time of its latest start
    restarts: int = 0
    delay: float = BACKOFF_FIRST_S          # before the next restart
    due: float | None = field(default=None)  # monotonic time of the restart, once it died

    def died(self, now: float) -> float:
        """Note a death at ``now``; return the wait before the restart."""
        if now - self.started >= STABLE_S:
            self.delay = BACKOFF_FIRST_S
        wait, self.delay = self.delay, min(2.0 * self.delay, BACKOFF_CAP_S)
        self.due = now + wait
        return wait

    def restarted(self, now: float) -> None:
        self.started, self.due = now, None
        self.restarts += 1


def next_bag(first: Path) -> Path:
    """Return the bag a restarted recorder writes: FIRST_1, FIRST_2, ..., the first not there."""
    number = 1
    while first.with_name(f'{first.name}_{number}').exists():
        number += 1
    return first.with_name(f'{first.name}_{number}')


class Service:
    """The node processes of ``./crane up``, a watch on the crane, and their restarts."""

    def __init__(self, options: RunOptions, config: CraneConfig, nodes_yaml: Path):
        check_parameters_file(nodes_yaml)       # a bad value stops it before any node
        self.options, self.config = options, config
        options.domain_id = environment_domain(default=0)
        os.environ.update(ros_environment(options.domain_id))
        # the crane's motion: the ground truth in simulation, the estimate on a real crane
        hardware = options.hardware
        self.source = 'the estimator' if hardware else 'the simulator'
        self.watch = CraneWatch(config, options.namespace, 'estimate' if hardware else 'state')
        names = options.nodes
        try:
            # another up's nodes, not the drive's: a drive is up before the stack it serves
            running = self.watch.wait_for_nodes(DISCOVERY_S, [EXECUTABLES[n] for n in names])
            if running:
                raise GraphError(
                    f'crane nodes already run in namespace {options.namespace or "/"} on '
                    f'ROS_DOMAIN_ID={options.domain_id}: {", ".join(running)}. Stop them '
                    '(their ./crane up), or use another --namespace or ROS_DOMAIN_ID')
            options.out.mkdir(parents=True, exist_ok=True)
            params = [nodes_yaml, params_file(options, config)]
            self.processes = Processes(options, params, ros_environment(options.domain_id),
                                       names)
        except BaseException:
            self.watch.close()
            raise
        self.backoff = {name: Backoff(wall.monotonic()) for name in names}
        self.bags = [options.bag] if options.bag else []

    def serve(self, stop: threading.Event) -> None:
        """Keep the nodes up until ``stop`` is set."""
        while not stop.wait(CHECK_S):
            self.supervise()

    def supervise(self) -> None:
        """Note the nodes that died, and start again those whose backoff is over."""
        now = wall.monotonic()
        for name, backoff in self.backoff.items():
            process = self.processes.running[name]
            if backoff.due is None and process.poll() is not None:
                self._report_death(name, process.returncode, backoff.died(now),
                                   backoff.restarts + 1)
            elif backoff.due is not None and now >= backoff.due:
                parameters = ()
                if name == RECORDER:
                    self.bags.append(next_bag(self.bags[0]))
                    parameters = (f'bag:={self.bags[-1]}',)
                    print(f'crane up: crane_recorder records into {self.bags[-1]}', flush=True)
                self.processes.start(name, parameters)
                backoff.restarted(now)

    def _report_death(self, name: str, code: int, wait: float, restart: int) -> None:
        log = self.processes.logs / f'{name}.log'
        tail = self.processes.log_tail(name, LOG_TAIL_LINES)
        print(f'crane up: {EXECUTABLES[name]} {exit_cause(code)}; restart {restart} in '
              f'{wait:.1f} s; ' + (f'the end of its log ({log}):\n{tail}' if tail
                                   else f'its log {log} is empty'), file=sys.stderr, flush=True)

    def stop(self) -> int:
        """Bring the crane to rest, stop every node; 0 if each exited 0, else 1.

        Each node's stop is said as it happens, the crane's rest after the controller's.
        """
        with signals_held():
            try:
                codes = self.processes.stop(after_controller=self._wait_at_rest,
                                            stopped=self._say_stopped)
            finally:
                self.watch.close()
        unclean = ', '.join(EXECUTABLES[name] for name, code in codes.items() if code != 0)
        print('crane up: every node stopped'
              + (f', not all cleanly: {unclean}' if unclean else ''), flush=True)
        return 1 if unclean else 0

    def _wait_at_rest(self) -> None:
        rest = wait_at_rest(self.watch, self.config, self.source)
        if rest is not None:
            print(f'crane up: the crane was {rest}', flush=True)

    def _say_stopped(self, name: str) -> None:
        code = self.processes.running[name].returncode
        print(f'crane up: {EXECUTABLES[name]} {exit_cause(code)}' + (
            '' if code == 0 else f' (its log: {self.processes.logs / f"{name}.log"})'),
            flush=True)


@contextmanager
def stop_requested():
    """Yield an event that SIGINT and SIGTERM set (their handlers are restored after)."""
    stop = threading.Event()
    previous = {number: signal.signal(number, lambda *_: stop.set())
                for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def up(options: RunOptions, config: CraneConfig, nodes_yaml: Path) -> int:
    """Run the service until SIGINT or SIGTERM; its exit status (GraphError if it cannot)."""
    with stop_requested() as stop:
        service = Service(options, config, nodes_yaml)
        names = ', '.join(EXECUTABLES[name] for name in service.backoff)
        mode = 'hardware' if options.hardware else 'simulation'
        print(f'crane up: {mode} ({names}) in realtime, '
              f'ROS_DOMAIN_ID={options.domain_id}, namespace {options.namespace or "/"}, '
              f'discovering {discovery_scope(os.environ)}'
              + (f', recording into {options.bag}' if options.bag else '')
              + f'; node logs in {service.processes.logs}; SIGINT or SIGTERM stops it',
              flush=True)
        service.serve(stop)
        return service.stop()


def emulate_drive(options: RunOptions, drive_file: Path) -> int:
    """Run the drive emulator (``drive_file``) until SIGINT or SIGTERM; the exit status.

    Its own process (``crane_drive_emulator``, its log in OUT/logs) on the shell's
    ROS_DOMAIN_ID (0 when unset) in ``options.namespace``, no domain claimed: ``./crane up
    --hardware`` and ``./crane move`` of the same shell find it. Refused (GraphError) while a
    drive already runs there: two drives would mix their measurements. 0 when it exited 0 at
    the stop; 1, with the end of its log, when it died (a drive is not restarted behind the
    controller's back).
    """
    with stop_requested() as stop:
        options.domain_id = use_shell_domain()
        where = (f'namespace {options.namespace or "/"} on '
                 f'ROS_DOMAIN_ID={options.domain_id}')
        if running_nodes(options.namespace, [DriveEmulatorNode.NAME], DISCOVERY_S):
            raise GraphError(f'a drive emulator already runs in {where}: stop it, or use '
                             'another --namespace or ROS_DOMAIN_ID')
        options.out.mkdir(parents=True, exist_ok=True)
        drive = start_drive_emulator(options, drive_file)
        log = drive.logs / f'{DRIVE_EMULATOR}.log'
        print(f'crane drive-emulator: {DriveEmulatorNode.NAME} ({drive_file}) in {where}, '
              f'discovering {discovery_scope(os.environ)}; '
              f'its log {log}; SIGINT or SIGTERM stops it', flush=True)
        while not stop.wait(CHECK_S):
            if drive.dead():
                print(f'crane drive-emulator: {drive.exit_report(DRIVE_EMULATOR)}',
                      file=sys.stderr, flush=True)
                return 1
        code = drive.stop()[DRIVE_EMULATOR]        # a second signal only sets ``stop`` again
        print(f'crane drive-emulator: {DriveEmulatorNode.NAME} {exit_cause(code)}', flush=True)
        return 0 if code == 0 else 1
