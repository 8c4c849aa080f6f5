"""``./crane up`` and ``./crane drive-emulator``: the node set as a service, and its drive.

Both run on the shell's ROS_DOMAIN_ID (0 when unset), in the foreground until SIGINT or
SIGTERM (crane_bringup/service.py).
"""

import argparse
from pathlib import Path

from crane_bringup import service
from crane_bringup.cli.options import (add_set_option, config_dir, load, out_destination,
                                       valid_namespace)
from crane_bringup.cli.output import error
from crane_bringup.destinations import Destination
from crane_bringup.errors import GraphError
from crane_bringup.run_parameters import RunOptions
from crane_core.config import ConfigError
from crane_core.drive_emulator import load_drive_config
from crane_core.registry import CONTROLLER_NAMES

NAMESPACE_HELP = "the crane's namespace, as /crane1 (default: the root)"


def up_options(args: argparse.Namespace) -> tuple[RunOptions, str | None]:
    """Check ``up``'s input; its RunOptions and the overlay of crane.yaml (a file or None)."""
    bag = Path(args.record) if args.record else None
    if bag is not None and bag.is_dir() and any(bag.iterdir()):
        raise ConfigError('--record', args.record, 'has files: a bag is never written over')
    if args.hardware and args.scenario:
        raise ConfigError('--scenario', args.scenario, "is the simulator's: hardware mode "
                          'lays config/hardware.yaml over crane.yaml (use --set)')
    scenario = str(config_dir() / 'hardware.yaml') if args.hardware else args.scenario
    return RunOptions(
        controller=args.controller, mode='realtime', out=Path(args.out),
        bag=bag, namespace=valid_namespace(args.namespace), hardware=args.hardware), scenario


def handle_up(args: argparse.Namespace) -> int:
    options, scenario = up_options(args)
    return until_stopped(lambda: service.up(options, load(scenario, args.set),
                                            config_dir() / 'nodes.yaml'))


def handle_drive_emulator(args: argparse.Namespace) -> int:
    drive_file = Path(args.file) if args.file else config_dir() / 'drive_emulator.yaml'
    load_drive_config(drive_file)           # a bad file is named here, before anything starts
    options = RunOptions(       # the drive's process: its out, domain, namespace
        controller='mpc', mode='realtime', out=Path(args.out),
        namespace=valid_namespace(args.namespace), hardware=True)
    return until_stopped(lambda: service.emulate_drive(options, drive_file))


def until_stopped(serve) -> int:
    """Return ``serve()``'s exit status; 1 saying why when its processes cannot start."""
    try:
        return serve()
    except GraphError as failure:
        error(failure)
        return 1


def up_destinations(args: argparse.Namespace) -> list[Destination]:
    return [*out_destination(args),
            *([Destination('--record', Path(args.record))] if args.record else [])]


def register(commands) -> None:
    up = commands.add_parser('up', help='start the node set and keep it up, restarting a node '
                             'that dies, until SIGINT or SIGTERM (realtime)')
    up.add_argument('--hardware', action='store_true', help='a real drive publishes '
                    'measurements and takes the commands: no plant, no sensor node')
    up.add_argument('--controller', choices=CONTROLLER_NAMES, default='mpc')
    up.add_argument('--namespace', default='', help=NAMESPACE_HELP)
    up.add_argument('--record', metavar='DIR', help='record into this bag directory (a '
                    'restarted recorder into DIR_1, DIR_2, ...)')
    up.add_argument('--scenario', help='a name in config/scenarios/ or a YAML file')
    add_set_option(up)
    up.add_argument('--out', default='out/up', help='output directory: the node logs, the '
                    'parameters (default out/up)')
    up.set_defaults(handler=handle_up, destinations=up_destinations)
    drive = commands.add_parser('drive-emulator', help='the emulated velocity-mode drive '
                                'for ./crane up --hardware, until SIGINT or SIGTERM')
    drive.add_argument('--namespace', default='', help=NAMESPACE_HELP)
    drive.add_argument('--file', help='its configuration (default config/drive_emulator.yaml)')
    drive.add_argument('--out', default='out/drive', help='output directory: its log, its '
                       'parameters (default out/drive)')
    drive.set_defaults(handler=handle_drive_emulator, destinations=out_destination)
