"""``./crane tune``: the gains of the energy-based laws (33)-(35) (crane_core/gain_tuning.py)."""

import argparse

from crane_bringup.cli.options import add_set_option, load
from crane_bringup.progress import say
from crane_bringup.reproduce_paper import PAPER_SENSING


def energy_law(name: str) -> str:
    if name not in ('e2', 'tke', 'eem'):
        raise argparse.ArgumentTypeError(f'{name!r} is not one of e2, tke, eem')
    return name


def handle(args: argparse.Namespace) -> int:
    from crane_bringup import tuning      # imported here: its scipy.optimize takes 0.14 s
    print(tuning.HEADER)
    config = load(None, [PAPER_SENSING, *args.set])
    for law, cost, gains in tuning.tune(config, args.laws or list(tuning.LAWS)):
        lines = [f'  {key}: {value:g}' for key, value in gains.items()]
        say('\n'.join([f'# {law}: cost {cost:.3f} s', *lines]))
    return 0


def register(commands) -> None:
    parser = commands.add_parser('tune', help='tune the gains of the energy-based laws '
                                 '(33)-(35)')
    parser.add_argument('laws', nargs='*', type=energy_law, metavar='LAW',
                        help='e2, tke or eem (default: all three)')
    add_set_option(parser)
    parser.set_defaults(handler=handle)
