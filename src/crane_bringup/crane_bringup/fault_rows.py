"""The fault rows on a live graph: a stalled reader, an intruder, lost and stale data, kills.

Each takes the ``Bench`` and returns its ``Outcome`` (crane_bringup/faults.py lists them).
"""

import resource
import signal
import time as wall

from sensor_msgs.msg import JointState

from crane_bag.reader import Bag
from crane_bag.recovery import recover
from crane_bringup.clients import side_node
from crane_bringup.errors import GraphError
from crane_bringup.fault_bench import (Bench, check_rest, completes, into_the_move,
                                       LONGER_MOVE, Outcome, SHORT_MOVE, WATCH_S)
from crane_core.metrics import compute_metrics, METRIC_KEYS
from crane_core.registry import make_controller
from crane_core.simulation import simulate
from crane_ros.cdr import stamp_ns
from crane_ros.messages import SampleClock, STATE_QOS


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


def stalled_reader(bench: Bench) -> Outcome:
    """Stall a ground-truth reader (a stuck recorder): it never takes a sample."""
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
