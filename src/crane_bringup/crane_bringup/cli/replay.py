"""``./crane replay``: play a bag as recorded, or ``--rerun`` its move through fresh nodes."""

import argparse
from pathlib import Path

from crane_bag.reader import Bag
from crane_bringup import replay, rerun
from crane_bringup.cli.options import add_set_option, out_destination
from crane_bringup.cli.output import error
from crane_bringup.errors import GraphError
from crane_core.registry import CONTROLLER_NAMES


def handle_rerun(args: argparse.Namespace, bag: Bag) -> int:
    out = Path(args.out)
    try:
        result = rerun.rerun(bag, args.controller, args.set, out)
    except GraphError as failure:
        error(f'the re-run failed: {failure}')
        return 1
    tolerance = rerun.TOLERANCE if args.tolerance is None else args.tolerance
    print(f'{bag.path} ({result.mode}) re-run through a fresh estimator and controller '
          f'(ROS_DOMAIN_ID={result.domain_id}; logs in {out / "logs"}):')
    print(rerun.format_rerun(result, tolerance))
    return 0 if result.within(tolerance) else 1


def handle(args: argparse.Namespace) -> int:
    bag = Bag(Path(args.bag))
    if args.rerun:
        return handle_rerun(args, bag)
    options = replay.PlayOptions(
        rate=args.rate, loop=args.loop, start_offset_s=args.start_offset, topics=args.topics,
        remaps=dict(replay.parse_remap(text) for text in args.remap), clock_hz=args.clock,
        wait_for=args.wait_for)
    try:
        count = replay.play(bag, options)
    except KeyboardInterrupt:
        return 130
    except GraphError as failure:
        error(failure)
        return 1
    print(f'played {count} messages from {bag.path}')
    return 0


def register(commands) -> None:
    play = commands.add_parser('replay', help='publish a bag as recorded (like ros2 bag play),'
                               ' or --rerun its move through fresh nodes')
    play.add_argument('bag', help='a bag directory or an .mcap file')
    play.add_argument('--rate', type=float, default=1.0, help='speed factor (default 1)')
    play.add_argument('--loop', action='store_true', help='play again and again')
    play.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                      help='start S seconds into the bag')
    play.add_argument('--topics', nargs='+', help='only these topics')
    play.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                      help='publish topic FROM as TO (repeatable)')
    play.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0, metavar='HZ',
                      help='publish the bag time on /clock at HZ (default 40) instead of the '
                      'recorded /clock')
    play.add_argument('--wait-for', action='append', metavar='TOPIC',
                      help='start once TOPIC has a subscriber (repeatable)')
    play.add_argument('--rerun', action='store_true',
                      help="feed the bag's measurements and goal to a fresh estimator and "
                      'controller and compare their commands with the recorded ones')
    play.add_argument('--controller', choices=CONTROLLER_NAMES,
                      help='--rerun with this controller (default: the recorded one)')
    add_set_option(play)
    play.add_argument('--tolerance', type=float, default=None,
                      help='--rerun: largest acceleration difference that passes [m/s^2] '
                      '(the force x (M + m), the speed x t_c; default 1e-9, rerun.TOLERANCE)')
    play.add_argument('--out', default='out/rerun', help='--rerun: output directory')
    play.set_defaults(handler=handle,
                      destinations=lambda args: out_destination(args) if args.rerun else [])
