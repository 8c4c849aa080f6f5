"""``./crane tune``: the gains of the energy-based laws (33)-(35) (crane_core/gain_tuning.py)."""

import argparse
from typing import Iterator

from crane_bringup.cli.options import add_set_option, load
from crane_bringup.progress import bar, say
from crane_bringup.reproduce_runs import PAPER_SENSING
from crane_core import gain_tuning
from crane_core.config import CraneConfig


def tune(config: CraneConfig, laws: list[str]) -> Iterator[tuple[str, float, dict]]:
    """Tune each law in turn, under a bar; yield it, its cost [s] and its gains."""
    for law in bar(laws, 'tune', unit='law'):
        gains = gain_tuning.tune(config, law)
        yield law, gain_tuning.cost(config, law, gains), gains


def energy_law(name: str) -> str:
    if name not in ('e2', 'tke', 'eem'):
        raise argparse.ArgumentTypeError(f'{name!r} is not one of e2, tke, eem')
    return name


def handle(args: argparse.Namespace) -> int:
    print(f'# ./crane tune: fastest arrival on the nominal task with the swing within '
          f'{gain_tuning.SWING_FRACTION:g} theta_max, Nelder-Mead, {gain_tuning.RUNS} runs '
          f'per law (crane_core/gain_tuning.py)')
    config = load(None, [PAPER_SENSING, *args.set])
    for law, cost, gains in tune(config, args.laws or list(gain_tuning.TUNED_GAINS)):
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
