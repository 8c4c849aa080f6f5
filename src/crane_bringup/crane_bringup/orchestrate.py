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

import json
import os
from pathlib import Path
import time as wall

import numpy as np
import yaml

from crane_bringup.domain import claim_domain
from crane_bringup.errors import GraphError
from crane_bringup.processes import Processes, ros_environment, signals_held
from crane_bringup.run_parameters import (DRIVE_EMULATOR, node_key, params_file, RECORDER,
                                          RunOptions)
from crane_core.config import CraneConfig
from crane_core.metrics import partial_metrics
from crane_core.simulation import LostSamplesError, sampled_trajectory, Trajectory
from crane_ros.parameters import check_parameters_file

GRAPH_TIMEOUT_S = 30.0
# after the controller stopped: the drive's own quick stop (lockstep: 5 s without a command,
# then the braking) brings a crane to rest that the controller could not
REST_WAIT_S = 10.0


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
                               expected=HARDWARE_EXPECTED if options.hardware else EXPECTED,
                               profile_dir=options.profile)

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

    def move_time(self) -> float:
        """Return the sim time [s] the ground truth reached since the move started (0 before)."""
        if self.start_sample is None:
            return 0.0
        return (self.monitor.latest_sample - self.start_sample) * self.config.timing.t_0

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
