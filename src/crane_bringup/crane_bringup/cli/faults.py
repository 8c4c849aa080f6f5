"""``./crane faults``: the fault matrix, each fault against a live node graph."""

import argparse
from pathlib import Path

from crane_bringup.cli.options import add_out_option, config_dir, json_and_out
from crane_bringup.cli.output import write_json
from crane_bringup.faults import as_json, Bench, FAULT_NAMES, run_faults, table


def handle(args: argparse.Namespace) -> int:
    results = run_faults(Bench(config_dir(), Path(args.out)), args.only)
    print(table(results))
    if args.json:
        write_json(Path(args.json), as_json(results))
        print(f'wrote {args.json}')
    failed = [fault.name for fault, outcome in results if not outcome.passed]
    print(f'{len(results) - len(failed)} of {len(results)} faults survived'
          + (f'; failed: {", ".join(failed)}' if failed else ''))
    return 1 if failed else 0


def register(commands) -> None:
    parser = commands.add_parser('faults', help='the fault matrix: each fault against a live '
                                 'node graph, what must happen and what did')
    parser.add_argument('--only', nargs='+', metavar='NAME', choices=FAULT_NAMES,
                        help=f'only these rows: {", ".join(FAULT_NAMES)}')
    parser.add_argument('--json', help='also write the results to this JSON file')
    add_out_option(parser, 'out/faults', ' (a folder a row)')
    parser.set_defaults(handler=handle, destinations=json_and_out)
