"""``./crane run`` and ``./crane demo``: one move through the node graph, recorded."""

import argparse
from pathlib import Path
import shutil
import signal

from crane_bringup import orchestrate
from crane_bringup.cli.options import (add_bag_options, add_run_options, bag_of, config_dir,
                                       load, out_destination, valid_namespace, with_alpha)
from crane_bringup.cli.output import error, format_metrics, report_bag, write_move
from crane_bringup.destinations import Destination
from crane_bringup.errors import GraphError
from crane_bringup.progress import following
from crane_bringup.run_parameters import RunOptions
from crane_core.config import ConfigError
from crane_core.registry import CONTROLLER_NAMES, start_controller


def run_options(args: argparse.Namespace) -> tuple[RunOptions, object]:
    """Check the run's input and clear the last run's bag; its RunOptions and configuration."""
    namespace = valid_namespace(args.namespace)
    config = load(args.scenario, with_alpha(args))
    start_controller(args.controller, config, None, (0.0, 0.0, 0.0, 0.0))  # the goal check
    bag = bag_of(args)
    if bag is not None and bag.exists():
        if args.bag:
            raise ConfigError('--bag', args.bag, 'exists: a bag is never written over')
        shutil.rmtree(bag)                   # the last run's, as everything else in --out
    return RunOptions(
        controller=args.controller, mode=args.mode,
        out=Path(args.out), bag=bag, namespace=namespace), config


def run_move(graph: orchestrate.Graph, label: str) -> int:
    """Run the move through ``graph``; print and write what it measured; the exit status.

    SIGTERM is taken as Ctrl-C: the crane is stopped first, and what was measured is kept.
    """
    options = graph.options
    print(f'{label} through the node graph ({options.mode}, '
          f'ROS_DOMAIN_ID={options.domain_id}):', flush=True)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        with graph:
            graph.wait_connected()
            with following('move', graph.config.task.T + graph.config.metrics.hold_window,
                           's of sim time', lambda: graph.move_time()):
                metrics, trajectory = graph.run_move()
    except (GraphError, KeyboardInterrupt) as failure:
        interrupted = isinstance(failure, KeyboardInterrupt)
        reason = 'interrupted (Ctrl-C or SIGTERM)' if interrupted else str(failure)
        error(f'the run failed: {reason}')
        report_unfinished(graph, reason)
        return 130 if interrupted else 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    for name, exit_text in graph.unclean_exits().items():
        error(f'warning: {name} did not stop cleanly: {exit_text}')
    write_move(options.out, metrics, trajectory)
    print(format_metrics(metrics))
    print(f'wrote {options.out / "metrics.json"} and {options.out / "trajectory.csv"} (the '
          f'ground truth); node logs in {options.out / "logs"}')
    recording = options.bag is None or report_bag(options.bag, graph.recording_problem())
    return 0 if metrics['arrival_time_s'] is not None and recording else 1


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def report_unfinished(graph: orchestrate.Graph, reason: str) -> None:
    """Say how a run that failed left the crane, and write what it measured of the move."""
    out = graph.options.out
    if graph.rest is not None:
        error(f'the crane was {graph.rest}')
    partial = graph.partial_move()
    if partial is not None:
        metrics, trajectory = partial
        metrics['stopped_by'] = reason
        write_move(out, metrics, trajectory)
        error(f'wrote what was measured of the move, {metrics["ended_at_s"]:.4g} s of it: '
              f'{out / "metrics.json"} and {out / "trajectory.csv"}')
    error(f'node logs: {out / "logs"}')
    if graph.options.bag is not None:
        report_bag(graph.options.bag, graph.recording_problem())


def handle(args: argparse.Namespace) -> int:
    options, config = run_options(args)
    try:
        graph = orchestrate.Graph(options, config, config_dir() / 'nodes.yaml')
    except GraphError as failure:
        error(failure)
        return 1
    return run_move(graph, f'{args.controller} on {args.scenario or "crane.yaml"}')


def graph_destinations(args: argparse.Namespace) -> list[Destination]:
    """OUT, and the bag: the recorder writes it, so a bad one would go unnoticed till the end."""
    bag = bag_of(args)
    return [*out_destination(args),
            *([Destination('--bag' if args.bag else '--out', bag)] if bag else [])]


def register_demo(commands) -> None:
    demo = commands.add_parser('demo', help="the main job: the paper's nominal move through "
                               'the node graph (./crane run of the MPC, alpha = 0.01)')
    add_run_options(demo, 'out/demo')
    add_bag_options(demo)
    demo.set_defaults(handler=handle, controller='mpc', scenario='nominal', mode='lockstep',
                      alpha=0.01, namespace='', destinations=graph_destinations)


def register(commands) -> None:
    graph = commands.add_parser('run', help='one move through the ROS 2 node graph')
    graph.add_argument('--controller', choices=CONTROLLER_NAMES, default='mpc')
    graph.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    graph.add_argument('--namespace', default='',
                       help="the crane's namespace, as /crane1 (its topics are relative)")
    add_run_options(graph, 'out/run')
    add_bag_options(graph)
    graph.set_defaults(handler=handle, destinations=graph_destinations)
