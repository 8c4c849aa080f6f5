"""Hardware mode against the drive emulator: moves in a row, ``./crane bench --hardware``.

The estimator and the controller run in hardware mode (host clock, realtime, no plant, no
sensor node) against ``crane_drive``, the emulated velocity-mode drive in a process of its
own (config/drive_emulator.yaml: 100 Hz best-effort measurements with jitter and dropouts,
a speed loop of time constant tau). Moves go there and back, each from where the last one
left the crane, each sent by ``./crane move``'s client (``move_command.move``), as a user
sends them; each is judged on the emulator's true state at T + 1 s: the position error and
the swing (target: within 5 mm and 2 mrad), beside the move's exit status.
"""

from contextlib import contextmanager
import io
from pathlib import Path

from crane_bringup.errors import GraphError
from crane_bringup.move_command import move
from crane_bringup.orchestrate import Graph, GRAPH_TIMEOUT_S, start_drive_emulator
from crane_bringup.progress import bar
from crane_bringup.run_parameters import RunOptions
from crane_bringup.tables import plain
from crane_core.config import CraneConfig

SETTLE_S = 1.0              # a move is judged this long after its T
POSITION_TARGET_M = 5e-3
SWING_TARGET_RAD = 2e-3


@contextmanager
def hardware_graph(options: RunOptions, config: CraneConfig, nodes_yaml: Path,
                   drive_file: Path):
    """Start the hardware-mode graph and the emulated drive; yield the connected graph.

    The graph stops first (its controller brings the crane to rest through the drive),
    then the drive.
    """
    drive = None
    try:
        with Graph(options, config, nodes_yaml) as graph:
            drive = start_drive_emulator(options, drive_file)
            graph.wait_connected()
            yield graph
    finally:
        if drive is not None:
            drive.stop()


def judged_state(graph: Graph, start: int, duration: float, settle: float = SETTLE_S):
    """Wait for the true state ``settle`` after T of the move from ``start``; return it."""
    monitor, t_0 = graph.monitor, graph.config.timing.t_0
    judged = start + round((duration + settle) / t_0)
    monitor.wait_sample(judged, 3.0 * (duration + settle) + 30.0, graph.check_alive)
    sample = min(n for n in monitor.samples if n >= judged)
    return monitor.samples[sample][0]


def run_moves(graph: Graph, targets: list[float], duration: float) -> list[dict]:
    """Send each target in turn (``move_command.move``); return each move's status and errors.

    Its exit status and the line that says why; the errors of the true state at T + 1 s of
    the move that the controller announced on goal/status (GraphError with the move's output
    if it was not accepted).
    """
    monitor, results = graph.monitor, []
    for target in bar(targets, 'bench --hardware', unit='move'):
        sent = monitor.goals.received
        monitor.keep_from(monitor.latest_sample)         # the move starts after this sample
        said = io.StringIO()
        status = move(target, duration, graph.options.namespace, out=said, err=said)
        if not monitor.wait_until(
                lambda: monitor.goals.accepted_since(sent, target, duration) is not None,
                GRAPH_TIMEOUT_S, graph.check_alive):
            raise GraphError(f'the move to {target:g} m in {duration:g} s was not accepted '
                             f'(./crane move exit status {status}):\n{said.getvalue()}')
        start = monitor.goals.accepted_since(sent, target, duration).start_sample
        p, v, theta, _ = judged_state(graph, start, duration)
        results.append({'target_m': target, 'exit_status': status,
                        'said': said.getvalue().splitlines()[-1],   # its result's reason
                        'position_error_m': p - target, 'speed_mps': v, 'swing_rad': theta})
    return results


def there_and_back(options: RunOptions, config: CraneConfig, config_dir: Path,
                   moves: int) -> list[dict]:
    """Run ``moves`` moves of the configured task, to p_d and back in turn (``run_moves``)."""
    targets = [config.task.p_d if move % 2 == 0 else 0.0 for move in range(moves)]
    with hardware_graph(options, config, config_dir / 'nodes.yaml',
                        config_dir / 'drive_emulator.yaml') as graph:
        return run_moves(graph, targets, config.task.T)


def format_report(results: list[dict], duration: float) -> str:
    table = plain(('move', 'p_d [m]', 'exit', 'p - p_d [mm]', 'v [mm/s]', 'swing [mrad]'),
                  [(index, result['target_m'], result['exit_status'],
                    1e3 * result['position_error_m'], 1e3 * result['speed_mps'],
                    1e3 * result['swing_rad']) for index, result in enumerate(results, 1)],
                  formats=('d', '.3f', 'd', '.3f', '.3f', '.3f'), align='>>>>>>', indent='')
    totals = summary(results)
    return '\n'.join([
        f"(./crane move's exit status; the true state at T + {SETTLE_S:g} s, "
        f'T = {duration:g} s)', table,
        f'largest |p - p_d| {1e3 * totals["max_position_error_m"]:.3f} mm, largest '
        f'|swing| {1e3 * totals["max_swing_rad"]:.3f} mrad; '
        f'{totals["moves_within_target"]} of {len(results)} moves within '
        f'{1e3 * POSITION_TARGET_M:g} mm and {1e3 * SWING_TARGET_RAD:g} mrad; '
        f'{totals["moves_succeeded"]} of {len(results)} ./crane move exit 0'])


def summary(results: list[dict]) -> dict:
    """Return the bench's JSON: the moves, the worst errors, the moves within target and exit 0."""
    return {'moves': results,
            'moves_succeeded': sum(r['exit_status'] == 0 for r in results),
            'max_position_error_m': max(abs(r['position_error_m']) for r in results),
            'max_swing_rad': max(abs(r['swing_rad']) for r in results),
            'moves_within_target': sum(abs(r['position_error_m']) <= POSITION_TARGET_M
                                       and abs(r['swing_rad']) <= SWING_TARGET_RAD
                                       for r in results)}
