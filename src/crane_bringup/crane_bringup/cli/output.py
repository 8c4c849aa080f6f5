"""What the verbs write and print of a move: metrics.json, trajectory.csv, the metrics list."""

import csv
import json
from pathlib import Path
import sys

from crane_bag.metadata import BagError
from crane_bag.reader import Bag
from crane_bringup.tables import plain
from crane_core.simulation import Trajectory


def write_json(path: Path, value) -> None:
    path.write_text(json.dumps(value, indent=2) + '\n')


def format_metrics(metrics: dict) -> str:
    """Return the metrics a line each, the key then its value (floats to 6 digits)."""
    rows = [(key, value if isinstance(value, float) else str(value))
            for key, value in metrics.items()]
    return plain(None, rows, formats=('', '.6g'), align='<<')


def write_trajectory_csv(path: Path, trajectory: Trajectory) -> None:
    """One row a plant sample: time, state, and what acts over the interval that follows."""
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['time_s', 'position_m', 'velocity_mps', 'swing_rad', 'swing_rate_radps',
                         'actuating_force_N', 'friction_N', 'disturbance_N',
                         f'command_{trajectory.command_kind}'])
        intervals = len(trajectory.actuating_force)
        for n, (time, state) in enumerate(zip(trajectory.time, trajectory.state)):
            acting = ((trajectory.actuating_force[n], trajectory.friction[n],
                       trajectory.disturbance[n], trajectory.command[n])
                      if n < intervals else ('', '', '', ''))
            writer.writerow([f'{time:.6f}', *(f'{x:.9g}' for x in state),
                             *(x if x == '' else f'{x:.9g}' for x in acting)])


def write_move(out: Path, metrics: dict, trajectory: Trajectory) -> list[Path]:
    """Write OUT/metrics.json and OUT/trajectory.csv; return them."""
    write_json(out / 'metrics.json', metrics)
    write_trajectory_csv(out / 'trajectory.csv', trajectory)
    return [out / 'metrics.json', out / 'trajectory.csv']


def report_bag(bag: Path, problem: str | None) -> bool:
    """Print where the bag is, or why it is incomplete; return whether it is whole."""
    try:
        information = Bag(bag).information
    except BagError as error:
        problem = problem or str(error)
    if problem:
        print(f'crane: the recording failed: {problem}', file=sys.stderr)
        return False
    print(f'recorded {bag}: {information["message_count"]} messages on '
          f'{len(information["topics_with_message_count"])} topics (./crane bag info {bag})')
    return True


def error(text) -> None:
    """Print one line on stderr, as every verb reports a failure: ``crane: TEXT``."""
    print(f'crane: {text}', file=sys.stderr)
