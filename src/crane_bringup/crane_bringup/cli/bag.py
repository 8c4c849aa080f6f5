"""``./crane bag info`` and ``./crane bag recover``: what a bag holds; what is intact of one."""

import argparse
from pathlib import Path

from crane_bag.reader import Bag, describe
from crane_bag.recovery import recover
from crane_bringup.destinations import Destination


def handle_info(args: argparse.Namespace) -> int:
    print(describe(Bag(Path(args.bag))))
    return 0


def handle_recover(args: argparse.Namespace) -> int:
    recovery = recover(Path(args.directory))
    for entry in recovery.files:
        print(entry.describe())
    for reason in recovery.not_carried:
        print(f'not carried over: {reason}')
    carried = ''.join(f', {name}' for name in recovery.carried)
    kept = sum(entry.kept for entry in recovery.files)
    print(f'wrote the bag {recovery.directory}: {kept} messages, metadata.yaml{carried} '
          f'(./crane bag info {recovery.directory}); {recovery.source} is as it was')
    return 0


def recover_destinations(args: argparse.Namespace) -> list[Destination]:
    return [Destination('DIRECTORY', Path(args.directory))]


def register(commands) -> None:
    bag = commands.add_parser('bag', help='bag tools: info, recover')
    bag_commands = bag.add_subparsers(dest='bag_command', metavar='BAG_COMMAND', required=True)
    info = bag_commands.add_parser('info', help='topics, types, counts, duration')
    info.add_argument('bag', help='a bag directory or an .mcap file')
    info.set_defaults(handler=handle_info)
    recover_parser = bag_commands.add_parser('recover', help='write what is intact in a '
                                             'damaged or cut-off bag DIR into a new bag '
                                             'DIR-recovered')
    recover_parser.add_argument('directory')
    recover_parser.set_defaults(handler=handle_recover, destinations=recover_destinations)
