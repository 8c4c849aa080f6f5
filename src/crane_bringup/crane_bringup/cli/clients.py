"""``./crane switch``, ``status`` and ``move``: clients of a running crane (the shell's domain)."""

import argparse

from crane_bringup.cli.options import valid_namespace
from crane_bringup.cli.service import NAMESPACE_HELP
from crane_bringup.move_command import move
from crane_bringup.service_clients import status, switch
from crane_core.registry import CONTROLLER_NAMES


def handle_switch(args: argparse.Namespace) -> int:
    return switch(args.name, valid_namespace(args.namespace))


def handle_status(args: argparse.Namespace) -> int:
    return status(valid_namespace(args.namespace))


def handle_move(args: argparse.Namespace) -> int:
    return move(args.to, getattr(args, 'in'), valid_namespace(args.namespace))


def register(commands) -> None:
    parser = commands.add_parser('move', help='send a move to a running crane (move_trolley '
                                 'action): progress, Ctrl-C cancels')
    parser.add_argument('--to', type=float, required=True, metavar='P', help='target p_d [m]')
    parser.add_argument('--in', type=float, required=True, metavar='T', help='duration T [s]')
    parser.add_argument('--namespace', default='', help="the crane's namespace (e.g. /crane1)")
    parser.set_defaults(handler=handle_move)


def register_service_clients(commands) -> None:
    parser = commands.add_parser('switch', help="set the running controller's "
                                 'controller_type (refused during a move)')
    parser.add_argument('name', choices=CONTROLLER_NAMES, metavar='NAME',
                        help=f'one of {", ".join(CONTROLLER_NAMES)}')
    parser.add_argument('--namespace', default='', help=NAMESPACE_HELP)
    parser.set_defaults(handler=handle_switch)
    parser = commands.add_parser('status', help='the crane nodes up, their topics connected, '
                                 'their last diagnostics; exit 1 if incomplete or in ERROR')
    parser.add_argument('--namespace', default='', help=NAMESPACE_HELP)
    parser.set_defaults(handler=handle_status)
