"""``./crane run``: start the node graph as processes, run one move, stop everything.

The nodes run on a private ROS_DOMAIN_ID with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and get
their parameters the ROS way (``--ros-args --params-file``), ``config/nodes.yaml`` checked
against the nodes' declarations first: a bad value stops the run before a node starts. This
process watches the graph with a node of its own: it waits until every topic is connected,
sends the goal, records the ground truth, and computes the core's metrics from it. Processes
are stopped one at a time, each as ros2 launch stops it: SIGINT, then SIGTERM, then SIGKILL,
each after a timeout, also on Ctrl-C or when a node dies.
"""

import ctypes
from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time as wall

import numpy as np
import yaml

from crane_core.config import config_document, CraneConfig
from crane_core.metrics import compute_metrics
from crane_core.registry import make_controller
from crane_core.simulation import LostSamplesError, sampled_trajectory, Trajectory
from crane_ros.parameters import check_parameters_file

NODES = ('plant_node', 'sensor_node', 'estimator_node', 'controller_node')
RECORDER = 'recorder_node'      # optional: the run goes on without it
STOP_WAIT_S = 5.0
PR_SET_PDEATHSIG = 1            # prctl(2)
GRAPH_TIMEOUT_S = 30.0


class GraphError(RuntimeError):
    """The graph could not run the move; the message says what failed."""


def private_domain_id() -> int:
    """Return a ROS_DOMAIN_ID of this process's own, for the graph it starts."""
    return 10 + os.getpid() % 90


@dataclass
class RunOptions:
    config_file: Path
    scenario_file: Path | None
    overrides: list[str]
    controller: str
    mode: str
    out: Path
    domain_id: int = field(default_factory=private_domain_id)
    bag: Path | None = None         # record the run into this bag directory
    namespace: str = ''             # the crane's namespace, as /crane1 ('': the root)

    @property
    def nodes(self) -> tuple[str, ...]:
        return NODES + ((RECORDER,) if self.bag else ())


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
                             'alpha': config.mpc.alpha},
    }
    if options.bag:
        nodes['crane_recorder'] = {
            'bag': str(options.bag.resolve()), 'mode': options.mode,
            'controller_type': options.controller,
            'config_yaml': yaml.safe_dump(config_document(config), sort_keys=False)}
    document = {'/**': {'ros__parameters': shared},
                **{node_key(name): {'ros__parameters': values} for name, values in nodes.items()}}
    path = options.out / 'params.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def _stop_with_parent() -> None:
    """Have the kernel send SIGTERM to a node process whose orchestrator died (Linux)."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class Processes:
    """The node processes of one run, and their logs in DIR/logs/."""

    def __init__(self, options: RunOptions, params: list[Path], environment: dict,
                 names: tuple[str, ...] | None = None):
        self.logs = options.out / 'logs'
        self.logs.mkdir(parents=True, exist_ok=True)
        self.running: dict[str, subprocess.Popen] = {}
        for name in names or options.nodes:
            arguments = [sys.executable, '-m', f'crane_ros.{name}', '--ros-args']
            for path in params:
                arguments += ['--params-file', str(path)]
            arguments += ['-p', f'use_sim_time:={"false" if name == "plant_node" else "true"}']
            if options.namespace:
                arguments += ['-r', f'__ns:={options.namespace}']
            with (self.logs / f'{name}.log').open('w') as log:
                # A process group of its own: Ctrl-C reaches only this process, which
                # then stops the nodes one at a time
                self.running[name] = subprocess.Popen(
                    arguments, stdout=log, stderr=subprocess.STDOUT, env=environment,
                    preexec_fn=_stop_with_parent, process_group=0)

    def dead(self) -> list[str]:
        return [name for name, process in self.running.items() if process.poll() is not None]

    def check_alive(self, optional: tuple[str, ...] = ()) -> None:
        """Raise GraphError with its log's tail if a node, other than ``optional``, exited."""
        dead = [name for name in self.dead() if name not in optional]
        if dead:
            raise GraphError(f'node {dead[0]} exited:\n{self.log_tail(dead[0])}')

    def log_tail(self, name: str, lines: int = 15) -> str:
        text = (self.logs / f'{name}.log').read_text().splitlines()
        return '\n'.join(text[-lines:])

    def stop(self) -> dict[str, int]:
        """Stop the nodes one at a time, in start order, the recorder last; return exit codes.

        Each gets SIGINT, then SIGTERM, then SIGKILL, STOP_WAIT_S apart. One at a time:
        Fast DDS 2.14 can deadlock a node whose participant is being destroyed while it
        hears another participant's endpoints go away (seen with gdb: the main thread spins
        in DomainParticipant::set_listener, waiting for a discovery callback that waits for
        a lock). The recorder stops last, so that it takes everything the others sent.
        """
        for name in sorted(self.running, key=lambda name: name == RECORDER):
            self._stop(self.running[name])
        return {name: process.returncode for name, process in self.running.items()}

    @staticmethod
    def _stop(process: subprocess.Popen) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if process.poll() is not None:
                return
            process.send_signal(sig)
            try:
                process.wait(STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                pass


def ros_environment(domain_id: int) -> dict:
    environment = dict(os.environ)
    environment['ROS_DOMAIN_ID'] = str(domain_id)
    environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return environment


class Graph:
    """The node processes of one run and the monitor that watches them (a context manager)."""

    def __init__(self, options: RunOptions, config: CraneConfig, nodes_yaml: Path):
        check_parameters_file(nodes_yaml)       # a bad value stops the run before any node
        self.options, self.config = options, config
        os.environ.update(ros_environment(options.domain_id))
        from crane_bringup.monitor import Monitor          # rclpy only for the graph commands
        options.out.mkdir(parents=True, exist_ok=True)
        params = [nodes_yaml, params_file(options, config)]
        self.processes = Processes(options, params, ros_environment(options.domain_id))
        self.recorder_exit = ''
        self.exit_codes: dict[str, int] = {}       # once every node stopped
        self.monitor = Monitor(config, recording=options.bag is not None,
                               namespace=options.namespace)

    def __enter__(self) -> 'Graph':
        return self

    def __exit__(self, *exc_info) -> None:
        self.monitor.close()
        self.exit_codes = self.processes.stop()
        (self.options.out / 'exit_codes.json').write_text(
            json.dumps(self.exit_codes, indent=2) + '\n')

    def unclean_exits(self) -> dict[str, str]:
        """Return, for each node that did not exit 0 when stopped, its exit code and log tail."""
        return {name: f'exit code {code}:\n{self.processes.log_tail(name)}'
                for name, code in self.exit_codes.items() if code != 0}

    def check_alive(self) -> None:
        if RECORDER in self.processes.dead() and self.monitor.recording:   # the run goes on
            self.monitor.recording = False
            self.recorder_exit = self.processes.log_tail(RECORDER)
        self.processes.check_alive(optional=(RECORDER,))

    def recording_problem(self) -> str | None:
        """Say why the bag is incomplete, if it is.

        The recorder failed, exited, or (known once every node stopped) wrote no
        metrics.json, as it does when it missed ground truth of the move.
        """
        if self.recorder_exit:
            return f'the recorder exited:\n{self.recorder_exit}'
        error = self.monitor.last_error('crane_recorder')
        if error is None and self.exit_codes and self.options.bag is not None \
                and not (self.options.bag / 'metrics.json').is_file():
            error = ('the recorder wrote no metrics.json: it lacks ground truth of the move '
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
        config, monitor = self.config, self.monitor
        started = wall.perf_counter()
        start_sample = self.send_goal(config.task.p_d, config.task.T)
        end_sample = start_sample + round((config.task.T + config.metrics.hold_window)
                                          / config.timing.t_0)
        budget = 10.0 * (config.task.T + config.metrics.hold_window) + GRAPH_TIMEOUT_S
        monitor.wait_sample(start_sample + round(config.task.T / config.timing.t_0), budget,
                            self.check_alive)
        move_wall_time = wall.perf_counter() - started
        monitor.wait_sample(end_sample, budget, self.check_alive)
        wall_time = wall.perf_counter() - started
        try:
            trajectory, lost = sampled_trajectory(
                monitor.samples, start_sample, end_sample, config,
                fill_gaps=self.options.mode == 'realtime')
        except LostSamplesError as error:
            raise GraphError(str(error)) from None
        metrics = compute_metrics(trajectory, config, config.mpc.alpha)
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
            'lost_state_samples': lost,
        })
        return metrics, trajectory
