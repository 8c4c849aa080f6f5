"""``./crane report``: a metrics table and figures of bags, overlaid."""

import argparse
from pathlib import Path

from crane_bringup.cli.options import add_out_option, out_destination


def handle(args: argparse.Namespace) -> int:
    # imported here: matplotlib adds 0.4 s to the start of every other verb
    from crane_bringup.report import report
    out = Path(args.out)
    print(report([Path(bag) for bag in args.bags], out))
    print(f'wrote {out / "report.md"} and the figures in {out}')
    return 0


def register(commands) -> None:
    parser = commands.add_parser('report', help='metrics table and figures of bags, overlaid')
    parser.add_argument('bags', nargs='+', metavar='BAG')
    add_out_option(parser, 'out/report')
    parser.set_defaults(handler=handle, destinations=out_destination)
