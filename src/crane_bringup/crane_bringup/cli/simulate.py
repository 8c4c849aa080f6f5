"""``./crane simulate``: one batch closed-loop run in this process, no ROS."""

import argparse
from pathlib import Path

from crane_bringup.cli.options import add_run_options, load, out_destination, with_alpha
from crane_bringup.cli.output import error, format_metrics, write_json, write_move
from crane_core.config import CraneConfig
from crane_core.metrics import compute_metrics, solver_summary
from crane_core.registry import CONTROLLER_NAMES, start_controller
from crane_core.simulation import simulate


def run_batch(controller_name: str, config: CraneConfig, out: Path):
    """Simulate one move; write metrics.json, trajectory.csv (and the MPC's solver.json).

    Return the metrics, the solver summary (None without solver reports), the files written
    and why the move was stopped (None: it was not).
    """
    controller = start_controller(controller_name, config, None, (0.0, 0.0, 0.0, 0.0))
    trajectory = simulate(config, controller)
    metrics = compute_metrics(trajectory, config, config.mpc.alpha)
    out.mkdir(parents=True, exist_ok=True)
    written = write_move(out, metrics, trajectory)
    summary = solver_summary(controller.reports) if controller.reports else None
    if summary is not None:
        write_json(out / 'solver.json', summary)
        written.append(out / 'solver.json')
    return metrics, summary, written, trajectory.stop_reason


def handle(args: argparse.Namespace) -> int:
    config = load(args.scenario, with_alpha(args))
    metrics, summary, written, stopped = run_batch(args.controller, config, Path(args.out))
    print(f'{args.controller} on {args.scenario or "crane.yaml"} (alpha = '
          f'{config.mpc.alpha:g}), batch closed loop over [0, T = {config.task.T:g} s] and a '
          f'{config.metrics.hold_window:g} s hold:')
    print(format_metrics(metrics))
    if summary is not None:
        print(f'{config.mpc.solver.upper()} per period: median '
              f'{summary["median_solve_ms"]:.3f} ms, max {summary["max_solve_ms"]:.3f} ms, '
              f'{len(summary["softened_periods"])} softened')
    print('wrote ' + ', '.join(str(path) for path in written))
    if stopped is not None:
        error(f'the move was stopped: {stopped}')
        return 1
    return 0


def register(commands) -> None:
    parser = commands.add_parser('simulate', help='one batch closed-loop run, no ROS')
    parser.add_argument('--controller', choices=CONTROLLER_NAMES, default='mpc')
    add_run_options(parser, 'out/simulate')
    parser.set_defaults(handler=handle, destinations=out_destination)
