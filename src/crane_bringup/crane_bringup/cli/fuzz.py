"""``./crane fuzz``: generated messages on every topic a node subscribes while moves run."""

import argparse
from pathlib import Path

from crane_bringup.cli.options import add_out_option, config_dir, out_destination
from crane_bringup.fault_bench import Bench


def handle(args: argparse.Namespace) -> int:
    # imported here: hypothesis adds 0.2 s to the start of every other verb
    from crane_bringup import fuzz
    result = fuzz.fuzz(Bench(config_dir(), Path(args.out)), args.messages)
    print(fuzz.format_result(result))
    return 0 if result.passed else 1


def register(commands) -> None:
    parser = commands.add_parser('fuzz', help='generated messages on every topic a node '
                                 'subscribes while moves run: no crash, no bad command')
    parser.add_argument('--messages', type=int, default=10_000,
                        help='generated messages per topic (default 10000)')
    add_out_option(parser, 'out/fuzz', ' (the node logs)')
    parser.set_defaults(handler=handle, destinations=out_destination)
