"""``./crane reproduce``: Sec. 5 of the paper in batch, our numbers beside its numbers."""

import argparse
from pathlib import Path

from crane_bringup.cli.options import add_set_option, load, out_destination


def handle(args: argparse.Namespace) -> int:
    # imported here: its figures' matplotlib adds 0.4 s to the start of every other verb
    from crane_bringup.reproduce import reproduce
    out = Path(args.out)
    missed = reproduce(out, lambda scenario, extra=(): load(scenario, [*extra, *args.set]),
                       args.optimum)
    print(f'wrote {out / "results.json"}, {out / "baselines.json"}, {out / "tables.md"} and '
          f'{len(list((out / "figures").glob("*.png")))} figures in {out / "figures"}')
    for text in missed:
        print(f'target not met: {text}')
    return 0


def register(commands) -> None:
    parser = commands.add_parser('reproduce', help='Sec. 5 of the paper, ours beside theirs')
    add_set_option(parser)
    parser.add_argument('--out', default='out/reproduce', help='output directory')
    parser.add_argument('--optimum', action='store_true',
                        help='also compare the MPC with the nonlinear optimum of the task on '
                             'three set-ups (optimum.md; adds about 3 min)')
    parser.set_defaults(handler=handle, destinations=out_destination)
