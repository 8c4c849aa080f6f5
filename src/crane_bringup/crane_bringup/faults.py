"""``./crane faults``: each fault against a live node graph, and what must happen then.

A row starts the real node processes (or ``./crane run`` itself), injects its fault in the
middle of a move, and checks what a crane engineer needs to be true afterwards: the crane's
speed at the end, the largest speed and deceleration reached, what is on ``/diagnostics``,
the exit status, what the bag holds. Realtime where that is what a crane sees (a dead node,
a stale estimate), lockstep where determinism is the point. The graph tests
(test/test_faults.py) run every row, so CI runs the matrix.
"""

from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import re
import resource
import shutil
import signal
import subprocess
import sys
import time as wall
from typing import Callable

import numpy as np

from crane_bag.metadata import BagError
from crane_bringup.errors import GraphError
from crane_bringup.orchestrate import Graph, RunOptions
from crane_core.config import CraneConfig, load_config

SHORT_MOVE = ('task.T=3', 'task.p_d=0.2', 'metrics.residual_window=1', 'metrics.hold_window=0.5')
LONGER_MOVE = ('task.T=5', 'task.p_d=0.4', 'metrics.residual_window=1',
               'metrics.hold_window=0.5')
DECELERATION_MARGIN = 1.05      # the drive tracks a_max to a few percent on the nonlinear crane
WATCH_S = 60.0                  # the longest a row waits for something it expects


@dataclass
class Check:
    """One thing that must be true after a fault, and what was seen."""

    must: str
    seen: str
    ok: bool


@dataclass
class Outcome:
    """A row's checks, and what data the fault cost."""

    checks: list[Check] = field(default_factory=list)
    lost: str = 'nothing'

    def check(self, must: str, seen, ok: bool) -> None:
        self.checks.append(Check(must, str(seen), bool(ok)))

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(check.ok for check in self.checks)


@dataclass(frozen=True)
class Fault:
    name: str
    mode: str
    injected: str
    run: Callable[['Bench'], Outcome]


class Bench:
    """Builds graphs (and ``./crane run`` processes) for the rows, each in a folder of its own."""

    def __init__(self, config_dir: Path, out: Path):
        self.config_dir, self.out = config_dir, out

    def folder(self, name: str) -> Path:
        """Return the row's folder, emptied: a row starts from nothing, as a run does."""
        folder = self.out / name
        shutil.rmtree(folder, ignore_errors=True)
        return folder

    def config(self, *overrides: str) -> CraneConfig:
        return load_config(self.config_dir / 'crane.yaml', [], list(overrides))

    def graph(self, name: str, *overrides: str, mode: str = 'lockstep',
              controller: str = 'mpc', bag: bool = False) -> Graph:
        out = self.folder(name)
        options = RunOptions(controller=controller, mode=mode, out=out,
                             bag=out / 'bag' if bag else None)
        return Graph(options, self.config(*overrides), self.config_dir / 'nodes.yaml')

    def crane_run(self, name: str, *arguments: str,
                  domain_id: int | None = None) -> subprocess.Popen:
        """Start ``./crane run`` as a user does (SIGINT at its default, a foreground job)."""
        environment = dict(os.environ, CRANE_CONFIG_DIR=str(self.config_dir))
        environment.pop('ROS_DOMAIN_ID', None)
        if domain_id is not None:
            environment['ROS_DOMAIN_ID'] = str(domain_id)
        return subprocess.Popen(
            [sys.executable, '-m', 'crane_bringup.cli', 'run', *arguments,
             '--out', str(self.folder(name))], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, env=environment,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


# -- what the rows share ---------------------------------------------------------------------
def into_the_move(graph: Graph, seconds: float) -> int:
    """Connect, send the configured goal, wait ``seconds`` into the move; return its start."""
    graph.wait_connected()
    start = graph.start_move()
    graph.monitor.wait_sample(start + round(seconds / graph.config.timing.t_0), WATCH_S,
                              graph.check_alive)
    return start


def largest_deceleration(time: np.ndarray, speed: np.ndarray) -> float:
    """Largest |dv/dt| [m/s^2] of the trolley over samples of time [s] and speed [m/s]."""
    return float(np.max(np.abs(np.diff(speed) / np.diff(time)))) if len(time) > 1 else 0.0


def check_rest(outcome: Outcome, graph: Graph, trajectory) -> None:
    """Check the crane at rest when it was stopped, braked within a_max, within v_max."""
    config, states = graph.config, trajectory.state
    outcome.check('the trolley at rest (|v| <= 1 mm/s) when the run ends', graph.rest,
                  graph.rest is not None and graph.rest.startswith('at rest'))
    deceleration = largest_deceleration(trajectory.time, states[:, 1])
    outcome.check(f'|dv/dt| <= a_max = {config.limits.a_max} m/s^2',
                  f'{deceleration:.3g} m/s^2',
                  deceleration <= DECELERATION_MARGIN * config.limits.a_max)
    speed = float(np.max(np.abs(states[:, 1])))
    outcome.check(f'|v| <= v_max = {config.limits.v_max} m/s', f'{speed:.3g} m/s',
                  speed <= config.limits.v_max)


def kill_mid_move(bench: Bench, node: str, mode: str) -> Outcome:
    """SIGKILL ``node`` 1.5 s into a move: a watchdog acts, the run names it, the crane rests.

    The graph's own watchdog acts first, as on a crane with no ./crane run around it: the
    controller's estimate timeout (a dead estimator, sensor or plant), or the drive's command
    timeout (a dead controller). Only then is the run stopped.
    """
    outcome = Outcome()
    graph = bench.graph(f'{node}_killed_{mode}', *LONGER_MOVE, mode=mode)
    config, monitor = graph.config, graph.monitor
    failure = ''
    with graph:
        into_the_move(graph, 1.5)
        graph.processes.running[node].send_signal(signal.SIGKILL)
        if node == 'controller_node':
            waited = config.timing.t_c + (5.0 if mode == 'lockstep' else 0.5) + 1.0
            acted = monitor.wait_for(lambda: monitor.counter('command_timeouts') > 0, waited)
            outcome.check("the drive's command timeout brakes",
                          f'{monitor.counter("command_timeouts")} timeouts', acted)
        else:
            acted = monitor.wait_for(lambda: any(
                'stale' in text for text in graph.monitor.errors_of('crane_controller')), 2.0)
            outcome.check("the controller's estimate timeout stops the move (ERROR)",
                          next((text for text in graph.monitor.errors_of('crane_controller')
                                if 'stale' in text), 'no such ERROR'), acted)
        try:
            graph.finish_move()
        except GraphError as error:
            failure = str(error)
    outcome.check(f'the run fails naming {node} and SIGKILL', failure.splitlines()[0]
                  if failure else 'the run did not fail',
                  f'node {node} was killed by SIGKILL' in failure)
    partial = graph.partial_move()
    if node == 'plant_node' or partial is None:    # the simulated crane is gone with the plant
        return outcome
    metrics, trajectory = partial
    check_rest(outcome, graph, trajectory)
    outcome.check('the partial move is kept (metrics, complete: false)',
                  f'{metrics["ended_at_s"]:.3g} s of it', not metrics['complete'])
    outcome.lost = f'{metrics["lost_state_samples"]} ground-truth samples of the record'
    return outcome


def completes(outcome: Outcome, metrics: dict) -> None:
    outcome.check('the move meets its terminal constraints',
                  f'p(T) = {metrics["final_position_m"]:.4f} m, v(T) = '
                  f'{metrics["final_velocity_mps"]:.2g} m/s', metrics['terminal_met'])


# -- the rows -----------------------------------------------------------------------------------
def stalled_reader(bench: Bench) -> Outcome:
    """Stall a ground-truth reader (a stuck recorder): it never takes a sample."""
    from crane_bringup.clients import side_node
    from crane_core.metrics import compute_metrics, METRIC_KEYS
    from crane_core.registry import make_controller
    from crane_core.simulation import simulate
    from crane_ros.messages import STATE_QOS
    from sensor_msgs.msg import JointState
    outcome = Outcome()
    graph = bench.graph('stalled_reader', *SHORT_MOVE)
    with graph:
        graph.wait_connected()
        node, executor = side_node(graph.monitor.context, 'crane_stalled_reader')
        stalled = node.create_subscription(JointState, 'state', lambda _: None, STATE_QOS)
        graph.monitor.wait_for(lambda: stalled.get_publisher_count() >= 1, WATCH_S)
        metrics, _ = graph.run_move()
        executor.shutdown()
        node.destroy_node()
    config = graph.config
    batch = compute_metrics(simulate(config, make_controller('mpc', config)), config,
                            config.mpc.alpha)
    differences = [abs(metrics[key] - batch[key]) for key in METRIC_KEYS
                   if isinstance(batch[key], float)]
    outcome.check('the plant is not held back: the run is the batch run (1e-6)',
                  f'largest difference {max(differences):.2g}', max(differences) <= 1e-6)
    return outcome


def intruder(bench: Bench) -> Outcome:
    """Join the run's domain with a node of another program: the run stops, naming it."""
    from crane_bringup.clients import side_node
    outcome = Outcome()
    graph = bench.graph('intruder', *SHORT_MOVE)
    failure = ''
    with graph:
        graph.wait_connected()
        node, executor = side_node(graph.monitor.context, 'intruder')
        try:
            graph.run_move()
        except GraphError as error:
            failure = str(error)
        executor.shutdown()
        node.destroy_node()
    outcome.check('the run stops naming the intruder', failure or 'it ran on',
                  '/intruder' in failure)
    return outcome


def sensor_dropout(bench: Bench) -> Outcome:
    outcome = Outcome()
    graph = bench.graph('sensor_dropout', *SHORT_MOVE, 'sensing.outage_start=1.0',
                        'sensing.outage_duration=0.5')
    with graph:
        graph.wait_connected()
        metrics, _ = graph.run_move()
        stops = graph.monitor.errors_of('crane_controller')         # before the stop's own
    completes(outcome, metrics)
    lost = graph.monitor.counter('lost_measurements')
    outcome.check('the 100 lost samples are counted', f'{lost} lost_measurements', lost >= 100)
    outcome.check('no stop', stops or 'none', not stops)
    outcome.lost = f'{lost} measurements (the outage)'
    return outcome


def stale_estimate(bench: Bench) -> Outcome:
    outcome = Outcome()
    graph = bench.graph('stale_estimate', *LONGER_MOVE, mode='realtime')
    with graph:
        into_the_move(graph, 1.5)
        estimator = graph.processes.running['estimator_node']
        estimator.send_signal(signal.SIGSTOP)
        stopped_at = wall.monotonic()
        try:
            seen = graph.monitor.wait_for(lambda: any(
                'stale' in text for text in graph.monitor.errors_of('crane_controller')), 10.0)
            waited = wall.monotonic() - stopped_at
        finally:
            estimator.send_signal(signal.SIGCONT)
        metrics, trajectory = graph.finish_move()
    outcome.check('a safe stop with an ERROR on /diagnostics within 1 s',
                  f'after {waited:.2f} s' if seen else 'none', seen and waited < 1.0)
    outcome.check('the move ends stopped, not at p_d',
                  f'p(T) = {metrics["final_position_m"]:.3f} m', not metrics['terminal_met'])
    check_rest(outcome, graph, trajectory)
    return outcome


def recorder_killed(bench: Bench) -> Outcome:
    from crane_bag.reader import Bag
    from crane_bag.recovery import recover
    from crane_ros.messages import SampleClock, stamp_ns
    outcome = Outcome()
    graph = bench.graph('recorder_killed', *LONGER_MOVE, mode='realtime', bag=True)
    config, bag = graph.config, graph.options.bag
    with graph:
        into_the_move(graph, 1.0)
        flushed_by = graph.monitor.latest_sample          # published by now: must survive
        a_second_later = wall.monotonic() + 1.0
        graph.monitor.wait_for(lambda: wall.monotonic() >= a_second_later, 2.0)
        graph.processes.running['recorder_node'].send_signal(signal.SIGKILL)
        metrics, trajectory = graph.finish_move()
        timeouts = graph.monitor.counter('command_timeouts')     # before the stop's own
    outcome.check('the move is unaffected: at p_d within 5 cm, no command timeout',
                  f'p(T) = {metrics["final_position_m"]:.4f} m, {timeouts} timeouts',
                  abs(metrics['final_position_m'] - config.task.p_d) < 0.05
                  and timeouts == 0)
    problem = graph.recording_problem() or ''
    outcome.check('the user is told: SIGKILL, and how to recover', problem.splitlines()[0]
                  if problem else 'nothing', 'SIGKILL' in problem and 'bag recover' in problem)
    recovered = recover(bag).directory
    clock = SampleClock(config.timing.t_0)
    samples = sorted({clock.sample_at(stamp_ns(m.data))
                      for m in Bag(recovered).messages(['/state'])})
    step = round(config.sensing.period / config.timing.t_0)        # the ground truth's
    kept = samples and samples[-1] >= flushed_by and \
        samples == list(range(samples[0], samples[-1] + 1, step))
    outcome.check('bag recover keeps every sample published 1 s before the kill',
                  f'samples {samples[0]}-{samples[-1]}, kill at about {flushed_by + 2000}'
                  if samples else 'none', kept)
    outcome.lost = f'the last {max(0, flushed_by + 2000 - samples[-1])} samples' if samples \
        else 'everything'
    return outcome


def disk_full(bench: Bench) -> Outcome:
    outcome = Outcome()
    graph = bench.graph('disk_full', *SHORT_MOVE, bag=True)
    with graph:
        graph.wait_connected()
        recorder = graph.processes.running['recorder_node'].pid
        written = (graph.options.bag / 'bag_0.mcap').stat().st_size
        room = written + 4096                     # the next flushes outgrow it
        resource.prlimit(recorder, resource.RLIMIT_FSIZE, (room, room))
        metrics, _ = graph.run_move()
        # the recorder writes every flush_period: the move may end before the write that
        # outgrows the limit
        graph.monitor.wait_until(lambda: graph.monitor.last_error('crane_recorder'),
                                 WATCH_S, graph.check_alive)
        problem = graph.recording_problem() or ''
    completes(outcome, metrics)
    outcome.check('an ERROR names the bag file and the reason', problem or 'none',
                  'File too large' in problem and '.mcap' in problem)
    outcome.lost = f'the recording past {room} bytes'
    return outcome


BAD_VALUES = (float('nan'), float('inf'), -float('inf'), 1e308)


def bad_messages(stamp) -> dict[str, list]:
    """Return messages no node may act on, per topic a node subscribes.

    Non-finite values, 1e308, empty arrays and wrong joint names, stamped ``stamp`` so that
    every node examines them.
    """
    from geometry_msgs.msg import AccelStamped
    from sensor_msgs.msg import JointState
    from crane_ros.messages import JOINTS

    def joint_state(names, positions, velocities=()):
        message = JointState(name=names, position=positions, velocity=velocities)
        message.header.stamp = stamp
        return message

    def accel(value):
        message = AccelStamped()
        message.header.stamp = stamp
        message.accel.linear.x = value
        return message
    states = [joint_state(JOINTS, [value, 0.0], [0.0, value]) for value in BAD_VALUES]
    states += [joint_state(JOINTS, [], []), joint_state(['x', 'y'], [0.0, 0.0], [0.0, 0.0])]
    return {'state': states, 'estimate': states,
            'measurements': [joint_state(JOINTS, [value, 0.0]) for value in BAD_VALUES[1:]]
            + [joint_state(JOINTS, [0.0]), joint_state(['x', 'y'], [0.0, 0.0])],
            'cmd/accel': [accel(value) for value in BAD_VALUES]}


def bad_goals() -> list[tuple[float, float]]:
    """Return goals (target [m], duration [s]) no controller may take."""
    return ([(value, 3.0) for value in BAD_VALUES]
            + [(0.1, value) for value in (*BAD_VALUES, 0.0, -3.0)])


def bad_inputs(bench: Bench) -> Outcome:
    from crane_bringup.clients import side_node
    from crane_ros.messages import RELIABLE_QOS
    outcome = Outcome()
    graph = bench.graph('bad_inputs', *SHORT_MOVE)
    with graph:
        graph.wait_connected()
        monitor = graph.monitor
        goals = bad_goals()
        answers = [monitor.answer_to(*goal, WATCH_S, graph.check_alive) for goal in goals]
        outcome.check(f'the {len(goals)} bad goals are rejected with a reason',
                      '; '.join(sorted({answer.message for answer in answers})),
                      all(answer.level == b'\x02' and answer.message for answer in answers))
        node, executor = side_node(monitor.context, 'crane_bad_inputs')
        start = graph.start_move()
        messages = bad_messages(monitor.clock.stamp(start))
        publishers = {topic: node.create_publisher(type(batch[0]), topic, RELIABLE_QOS)
                      for topic, batch in messages.items()}
        monitor.wait_for(lambda: all(p.get_subscription_count() for p in publishers.values()),
                         WATCH_S)
        for topic, batch in messages.items():
            for message in batch:
                publishers[topic].publish(message)
        metrics, _ = graph.finish_move()
        dropped, dead = monitor.dropped_inputs(), graph.processes.dead()
        executor.shutdown()
        node.destroy_node()
    completes(outcome, metrics)
    droppable = sum(len(batch) for batch in messages.values())
    outcome.check(f'the {droppable} bad samples and commands are dropped and counted',
                  f'{dropped} dropped', dropped >= droppable)
    outcome.check('every node is alive, and exits 0 at the stop',
                  f'dead: {dead or "none"}; exit codes {set(graph.exit_codes.values())}',
                  not dead and set(graph.exit_codes.values()) == {0})
    return outcome


def parameters_and_goals(bench: Bench) -> Outcome:
    from crane_bringup.clients import set_parameter
    outcome = Outcome()
    graph = bench.graph('parameters_and_goals', *SHORT_MOVE)
    with graph:
        graph.wait_connected()
        monitor = graph.monitor
        for node, name, value in (('crane_controller', 'estimate_timeout', -1.0),
                                  ('crane_controller', 'controller_type', 'bogus'),
                                  ('crane_plant', 'command_timeout', 1e9),
                                  ('crane_plant', 'mode', 'realtime')):
            result = set_parameter(monitor, node, name, value)
            outcome.check(f'{node} {name} = {value!r} is rejected with a reason',
                          result.reason or 'accepted', not result.successful and result.reason)
        try:
            graph.send_goal(5.0, 7.0)
            refused = ''
        except GraphError as error:
            refused = str(error)
        outcome.check('an infeasible goal is rejected naming the limit; the crane stays',
                      refused or 'accepted', 'limits.v_max' in refused
                      and monitor.latest_state() == (0.0, 0.0, 0.0, 0.0))
        graph.start_move()
        during = set_parameter(monitor, 'crane_controller', 'controller_type', 'open_loop')
        outcome.check('a controller switch during the move is rejected',
                      during.reason or 'accepted', not during.successful
                      and 'a move is running' in during.reason)
        try:
            graph.send_goal(0.1, 3.0)
            second = ''
        except GraphError as error:
            second = str(error)
        outcome.check('a second goal during the move is rejected', second or 'accepted',
                      'a move is running' in second)
        metrics, _ = graph.finish_move()
    completes(outcome, metrics)
    return outcome


def interrupted(bench: Bench, number: signal.Signals) -> Outcome:
    outcome = Outcome()
    name = number.name.lower()
    run = bench.crane_run(name, '--mode', 'realtime', *(f'--set={o}' for o in LONGER_MOVE))
    try:
        domain = int(re.search(r'ROS_DOMAIN_ID=(\d+)', run.stdout.readline()).group(1))
        moving = wait_for_speed(domain, 0.05, WATCH_S)
        run.send_signal(number)
        _, errors = run.communicate(timeout=120)
    finally:
        run.kill()
    outcome.check(f'{number.name} mid-move: exit status 130, no traceback',
                  f'{run.returncode}, {"a traceback" if "Traceback" in errors else "none"}',
                  moving and run.returncode == 130 and 'Traceback' not in errors)
    rest = next((line for line in errors.splitlines() if 'the crane was' in line), 'not said')
    outcome.check('the user is told the crane is at rest', rest, 'was at rest' in rest)
    out = bench.out / name
    metrics = json.loads((out / 'metrics.json').read_text()) \
        if (out / 'metrics.json').is_file() else {}
    outcome.check('partial metrics written, at rest at their end',
                  f'v = {metrics.get("final_velocity_mps")}, complete: '
                  f'{metrics.get("complete")}', metrics.get('complete') is False
                  and abs(metrics['final_velocity_mps']) <= 1e-3)
    if (out / 'trajectory.csv').is_file():
        rows = np.loadtxt(out / 'trajectory.csv', delimiter=',', skiprows=1, usecols=(0, 2),
                          ndmin=2)
        deceleration = largest_deceleration(rows[:, 0], rows[:, 1])
        a_max = bench.config().limits.a_max
        outcome.check(f'|dv/dt| <= a_max = {a_max} m/s^2 over the move and the stop',
                      f'{deceleration:.3g} m/s^2', deceleration <= DECELERATION_MARGIN * a_max)
    outcome.check('the bag is finished', 'metadata.yaml' if (out / 'bag' / 'metadata.yaml')
                  .is_file() else 'no metadata.yaml', (out / 'bag' / 'metadata.yaml').is_file())
    return outcome


def wait_for_speed(domain_id: int, speed: float, timeout: float) -> bool:
    """Watch the ground truth on ``domain_id`` until the trolley is this fast [m/s]."""
    from crane_bringup.clients import watch_ground_truth
    return watch_ground_truth(domain_id, lambda state: abs(state[1]) >= speed, timeout)


def two_graphs(bench: Bench) -> Outcome:
    outcome = Outcome()
    first = bench.crane_run('first', '--no-bag', *(f'--set={o}' for o in SHORT_MOVE),
                            domain_id=57)
    try:
        first.stdout.readline()
        second = bench.crane_run('second', '--no-bag', domain_id=57)
        _, refused = second.communicate(timeout=WATCH_S)
        free = bench.crane_run('free', '--no-bag', *(f'--set={o}' for o in SHORT_MOVE))
        free.communicate(timeout=2 * WATCH_S)
        first.communicate(timeout=2 * WATCH_S)
    finally:
        first.kill()
    outcome.check('a second run asking for the same ROS_DOMAIN_ID is refused',
                  refused.strip().splitlines()[-1] if refused.strip() else 'not refused',
                  second.returncode != 0 and 'ROS_DOMAIN_ID=57 is in use' in refused)
    runs = [json.loads((bench.out / name / 'metrics.json').read_text())
            for name in ('first', 'free') if (bench.out / name / 'metrics.json').is_file()]
    outcome.check('two runs at once, on two domains, give the same move',
                  f'exit {first.returncode} and {free.returncode}', len(runs) == 2
                  and first.returncode == free.returncode == 0
                  and abs(runs[0]['energy_J'] - runs[1]['energy_J']) < 1e-9)
    return outcome


FAULTS = [
    Fault('stalled_reader', 'lockstep', 'a ground-truth reader that never takes a sample',
          stalled_reader),
    Fault('intruder', 'lockstep', "another program's node on the run's ROS domain", intruder),
    Fault('sensor_dropout', 'lockstep', '0.5 s of lost samples (sensing.outage_*)',
          sensor_dropout),
    Fault('bad_inputs', 'lockstep', 'NaN, inf, 1e308, empty arrays, wrong joints on every '
          'subscribed topic', bad_inputs),
    Fault('stale_estimate', 'realtime', 'the estimator stopped (SIGSTOP) 1.5 s into the move',
          stale_estimate),
    *(Fault(f'{node.removesuffix("_node")}_killed_{mode}', mode,
            f'SIGKILL of {node} 1.5 s into the move',
            lambda bench, node=node, mode=mode: kill_mid_move(bench, node, mode))
      for node, mode in (('estimator_node', 'realtime'), ('sensor_node', 'realtime'),
                         ('controller_node', 'realtime'), ('controller_node', 'lockstep'),
                         ('plant_node', 'realtime'))),
    Fault('recorder_killed', 'realtime', 'SIGKILL of the recorder 2 s into the move',
          recorder_killed),
    Fault('disk_full', 'lockstep', "the recorder's files limited to 4 kB more than it has "
          'written at the move (RLIMIT_FSIZE)',
          disk_full),
    Fault('parameters_and_goals', 'lockstep', 'invalid parameters, an infeasible goal, a '
          'switch and a second goal during the move', parameters_and_goals),
    Fault('ctrl_c', 'realtime', 'SIGINT to ./crane run mid-move',
          lambda bench: interrupted(bench, signal.SIGINT)),
    Fault('sigterm', 'realtime', 'SIGTERM to ./crane run mid-move',
          lambda bench: interrupted(bench, signal.SIGTERM)),
    Fault('two_graphs', 'lockstep', 'two ./crane run at once; a third on a taken domain',
          two_graphs),
]
FAULT_NAMES = tuple(fault.name for fault in FAULTS)


def run_row(fault: Fault, bench: Bench) -> Outcome:
    """Run one row; a row that breaks (an error the row did not expect) fails, saying why."""
    try:
        return fault.run(bench)
    except (GraphError, BagError, OSError, ValueError, KeyError, IndexError, AttributeError,
            subprocess.SubprocessError) as error:
        outcome = Outcome()
        outcome.check('the row runs to its end', f'{type(error).__name__}: {error}', False)
        return outcome


def format_outcome(fault: Fault, outcome: Outcome) -> str:
    """Return the row's checks, a line each: what must happen, and what was seen."""
    lines = [f'{fault.name} ({fault.mode}): {fault.injected}']
    lines += [f'  {"ok  " if check.ok else "FAIL"} {check.must}: {check.seen}'
              for check in outcome.checks]
    return '\n'.join(lines)


def table(results: list[tuple[Fault, Outcome]]) -> str:
    """Return the matrix as a Markdown table: fault, must, happened, lost, result."""
    def cell(text: str) -> str:
        return text.replace('|', '\\|').replace('\n', ' ')
    lines = ['| fault | mode | what must happen | what happened | data lost | result |',
             '| --- | --- | --- | --- | --- | --- |']
    for fault, outcome in results:
        lines.append(
            f'| {fault.name}: {cell(fault.injected)} | {fault.mode} | '
            f'{"; ".join(cell(check.must) for check in outcome.checks)} | '
            f'{"; ".join(cell(check.seen) for check in outcome.checks)} | '
            f'{cell(outcome.lost)} | {"pass" if outcome.passed else "FAIL"} |')
    return '\n'.join(lines)


def as_json(results: list[tuple[Fault, Outcome]]) -> list[dict]:
    return [{'fault': fault.name, 'mode': fault.mode, 'injected': fault.injected,
             'passed': outcome.passed, 'lost': outcome.lost,
             'checks': [vars(check) for check in outcome.checks]}
            for fault, outcome in results]
