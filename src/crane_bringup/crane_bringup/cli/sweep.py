"""``./crane sweep SPEC`` and ``./crane sweep-report DIR``: many batch moves, and their figures."""

import argparse
from pathlib import Path

from crane_bringup.cli.options import out_destination
from crane_bringup.progress import bar
from crane_bringup.sweep.report import sweep_report
from crane_bringup.sweep.runner import run_sweep


def workers(text: str) -> int:
    """Return a number of worker processes: a whole number of at least 1."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f'must be a whole number >= 1, got {text!r}')
    return int(text)


def handle(args: argparse.Namespace) -> int:
    result = run_sweep(Path(args.spec), Path(args.out), args.workers, args.scheduler,
                       lambda cases: bar(cases, 'sweep', total=len(cases), unit='case'))
    print(f'{result["cases"]} cases: {result["skipped"]} done before, '
          f'{result["cases"] - result["skipped"]} run now, {result["failed"]} failed; '
          f'{result["cases_per_s"]:.3g} cases/s on {result["executor"]} (ready in '
          f'{result["start_s"]:.1f} s)')
    print(f'wrote {result["results"]}')
    return 1 if result['failed'] else 0


def handle_report(args: argparse.Namespace) -> int:
    sweep_report(Path(args.directory))
    print(f'wrote {Path(args.directory) / "sweep-report.md"}')
    return 0


def register(commands) -> None:
    parser = commands.add_parser('sweep', help='batch moves over controllers, alphas, '
                                 'scenarios and configuration values (a spec in '
                                 'config/sweeps/), on a process pool or a Dask cluster')
    parser.add_argument('spec', help='the sweep spec (YAML)')
    parser.add_argument('--workers', type=workers, default=None, metavar='N',
                        help='worker processes (default: the number of cores)')
    parser.add_argument('--scheduler', metavar='ADDRESS', help='run the cases on this Dask '
                        'scheduler (tcp://host:8786) instead of a local pool; local: on a Dask '
                        'LocalCluster of --workers processes here')
    parser.add_argument('--out', default='out/sweep', help='results directory; a sweep '
                        'started again on it skips the cases done (default out/sweep)')
    parser.set_defaults(handler=handle, destinations=out_destination)
    report = commands.add_parser('sweep-report', help="a sweep's figures (energy against "
                                 'swing over alpha, terminal miss per controller) and worst '
                                 'cases, with the commands that re-run them')
    report.add_argument('directory', help='the --out of a sweep')
    report.set_defaults(handler=handle_report)
