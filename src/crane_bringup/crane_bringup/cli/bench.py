"""``./crane bench``: MPC solve times; or what recording costs, commands on time, hardware mode.

Each mode is a function of its bench module; this verb builds their graphs' options, prints
the report and writes the figures with ``--json``.
"""

import argparse
from pathlib import Path

from crane_bringup import (cranes_bench, hardware_bench, profile_bench, realtime_bench,
                           recording_bench)
from crane_bringup.cli.options import (add_set_option, config_dir, json_and_out,
                                       json_destination, load)
from crane_bringup.cli.output import error, write_json
from crane_bringup.errors import GraphError
from crane_bringup.reproduce_paper import PAPER_SENSING
from crane_bringup.run_parameters import RunOptions
from crane_core.config import ConfigError


def report_bench(args: argparse.Namespace, report: str, result: dict) -> int:
    """Print a bench's report and, with --json, write its figures."""
    print(report)
    if args.json:
        write_json(Path(args.json), result)
        print(f'wrote {args.json}')
    return 0


def demo_move(args: argparse.Namespace, mode: str):
    """Return the demo move's configuration and its RunOptions(out, bag) for a graph bench."""
    overrides = ['mpc.alpha=0.01', *args.set]

    def options_for(out: Path, bag: Path | None = None,
                    profile: Path | None = None) -> RunOptions:
        return RunOptions(controller='mpc', mode=mode, out=out, bag=bag, profile=profile)
    return load('nominal', overrides), options_for


def solver_bench(args: argparse.Namespace) -> int:
    # imported here: Clarabel and the QP recording add 0.2 s to the start of every verb
    from crane_bringup import bench
    result = bench.run(lambda name: load(name, [PAPER_SENSING, *args.set]))
    return report_bench(args, bench.format_report(result), result)


def recording(args: argparse.Namespace) -> int:
    config, options = demo_move(args, 'lockstep')
    out = Path(args.out)
    result = recording_bench.measure(
        lambda recorded: options(out / ('recorded' if recorded else 'unrecorded'),
                                 out / 'recorded' / 'bag' if recorded else None),
        config, config_dir() / 'nodes.yaml', args.runs)
    return report_bench(args, recording_bench.format_report(result), result)


def profile(args: argparse.Namespace) -> int:
    config, options = demo_move(args, 'lockstep')
    out = Path(args.out)

    def options_for(recorded: bool) -> RunOptions:
        run = out / ('recorded' if recorded else 'unrecorded')
        return options(run, run / 'bag' if recorded else None, run / 'profile')
    result = profile_bench.measure(options_for, config, config_dir() / 'nodes.yaml')
    return report_bench(args, profile_bench.format_report(result), result)


def realtime(args: argparse.Namespace) -> int:
    if args.load < 0:
        raise ConfigError('--load', str(args.load), 'must be a number of processes, >= 0')
    config, options = demo_move(args, 'realtime')
    result = realtime_bench.measure(lambda run: options(Path(args.out) / f'run{run + 1}'),
                                    config, config_dir() / 'nodes.yaml', args.runs, args.load)
    return report_bench(args, realtime_bench.format_report(result), result)


def hardware(args: argparse.Namespace) -> int:
    """Hardware mode against the drive emulator: MOVES nominal moves there and back.

    Exit status 1 only when the graph fails or a move is refused: the report says which
    moves met the target.
    """
    if args.moves < 1:
        raise ConfigError('--moves', str(args.moves), 'must be at least 1')
    overlay = config_dir() / 'hardware.yaml'
    config = load(str(overlay), args.set)
    options = RunOptions(
        controller='mpc', mode='realtime', out=Path(args.out), hardware=True)
    try:
        results = hardware_bench.there_and_back(options, config, config_dir(), args.moves)
    except GraphError as failure:
        error(f'the bench failed: {failure}')
        return 1
    return report_bench(args, hardware_bench.format_report(results, config.task.T),
                        hardware_bench.summary(results))


def cranes(args: argparse.Namespace) -> int:
    """N cranes in one domain, the move at once; exit status 1 when one of them failed."""
    if args.cranes < 1:
        raise ConfigError('--cranes', str(args.cranes), 'must be at least 1')
    try:
        result = cranes_bench.measure(args.cranes, load(None, args.set), Path(args.out))
    except GraphError as failure:
        error(f'the bench failed: {failure}')
        return 1
    report_bench(args, cranes_bench.format_report(result), result)
    return 0 if result['all_succeeded'] else 1


def handle(args: argparse.Namespace) -> int:
    mode = (recording if args.recording else profile if args.profile
            else realtime if args.realtime
            else hardware if args.hardware else cranes if args.cranes is not None
            else solver_bench)
    return mode(args)


def destinations(args: argparse.Namespace):
    return (json_and_out(args) if args.recording or args.profile or args.realtime
            or args.hardware or args.cranes is not None else json_destination(args))


def register(commands) -> None:
    parser = commands.add_parser('bench', help='MPC solve times, OSQP beside Clarabel; or '
                                 '--recording: what recording costs; or --realtime: commands '
                                 'on time')
    add_set_option(parser)
    parser.add_argument('--json', help='also write the figures to this JSON file')
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--recording', action='store_true',
                      help='instead: how much recording every topic slows a lockstep run')
    mode.add_argument('--profile', action='store_true',
                      help='instead: the CPU time of a lockstep move per node and callback, '
                      'and the messages per topic, unrecorded and recorded')
    mode.add_argument('--realtime', action='store_true',
                      help='instead: the demo move in realtime, RUNS times: terminal errors, '
                      'deadline misses and how late the commands reach the drive')
    mode.add_argument('--cranes', type=int, metavar='N',
                      help='instead: N simulated cranes (./crane up in namespaces) in one '
                      'domain, in realtime, the move at once: success and deadline misses')
    mode.add_argument('--hardware', action='store_true',
                      help='instead: hardware mode against the drive emulator, MOVES of the '
                      'nominal task there and back: errors at T + 1 s')
    parser.add_argument('--moves', type=int, default=10, help='--hardware: moves in a row')
    parser.add_argument('--runs', type=int, default=5,
                        help='--recording: runs each way; --realtime: runs')
    parser.add_argument('--load', type=int, default=0,
                        help='--realtime: processes that keep cores busy meanwhile')
    parser.add_argument('--out', default='out/bench',
                        help='--recording, --profile, --realtime, --hardware, --cranes: '
                        'output directory')
    parser.set_defaults(handler=handle, destinations=destinations)
