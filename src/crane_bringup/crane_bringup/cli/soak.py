"""``./crane soak``: N moves in one node graph; every move must arrive, nothing may grow."""

import argparse
from pathlib import Path

from crane_bringup import soak
from crane_bringup.cli.options import add_out_option, config_dir, json_and_out
from crane_bringup.cli.output import error, write_json
from crane_bringup.errors import GraphError


def handle(args: argparse.Namespace) -> int:
    try:
        result = soak.soak(config_dir(), Path(args.out), args.moves)
    except GraphError as failure:         # the graph could not start
        error(failure)
        return 1
    except KeyboardInterrupt:                         # the graph was stopped on the way out
        error('the soak was interrupted')
        return 130
    print(soak.format_report(result))
    if args.json:
        write_json(Path(args.json), soak.as_json(result))
        print(f'wrote {args.json}')
    return 0 if result.outcome.passed else 1


def soak_moves(text: str) -> int:
    """Return the number of moves of a soak: more than the move its growth is measured from."""
    if not text.isdigit() or int(text) <= soak.BASELINE_MOVE:
        raise argparse.ArgumentTypeError(f'must be a whole number above {soak.BASELINE_MOVE} '
                                         f'(growth is measured from move {soak.BASELINE_MOVE} '
                                         f'on), got {text!r}')
    return int(text)


def register(commands) -> None:
    parser = commands.add_parser('soak', help='N moves there and back in one node graph, the '
                                 'controller switched between moves: every move must arrive, '
                                 'and no process may die or grow')
    parser.add_argument('--moves', type=soak_moves, default=100, metavar='N',
                        help='moves to run (default 100)')
    parser.add_argument('--json', help='also write the results to this JSON file')
    add_out_option(parser, 'out/soak', ' (the node logs)')
    parser.set_defaults(handler=handle, destinations=json_and_out)
