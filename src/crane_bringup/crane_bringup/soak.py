"""``./crane soak``: many moves back to back in one node graph, and nothing may grow.

One lockstep graph with the default sensors runs N short moves (0.2 m in 4 s and a 0.5 s
hold), alternately to 0.2 m and back to 0.0 m, each from where the last one ended. The
controller changes before every move through its ``controller_type`` parameter, in turn
``CONTROLLERS``: an odd number of them, so that each runs both ways.

The controllers are those that arrive on this move, both ways, from where the last move
left the crane: the MPC and the ZV and ZVD shapers, which feed the position back. Measured
(batch, and in the graph): LQR overshoots by 5-10 mm and still moves at the end of the
hold; the energy laws end 2-10 cm short; ZVD's shaper takes 1.7 s, so it needs T = 4 s for
0.2 m. The open-loop ones (profile, open_loop) arrive from rest, but a move starts where
the last one ended, with the estimator's speed up to 1 mm/s off: planned from it, or from
rest on a crane creeping at 0.4 mm/s, they end 1.3-3.2 mm off (two of four profile moves
in a 12-move soak). The lockstep plant steps at one command period, fixed at its start, so
every controller runs every 0.1 s: the shapers too (baselines.shaping_period, 0.01 s in
crane.yaml; they arrive as well at 0.1 s).

What must hold:

* every move arrives: the plant's metrics of the move have an ``arrival_time_s``, that is
  |p - p_d| <= metrics.position_tolerance and |v| <= metrics.velocity_tolerance from some
  time on to the end of the hold (``terminal_met`` at T asks for the swing within 1 mrad
  too, which the shapers, not feeding the swing back, may leave a little above);
* no process dies, and every node exits 0 when the graph stops;
* nothing leaks: per node process and for this process, the resident memory (VmRSS), the
  open file descriptors and the threads, read from /proc after move ``BASELINE_MOVE`` and
  after move N: RSS within RSS_GROWTH of the first reading, the descriptors and the threads
  equal.
"""

from dataclasses import asdict, dataclass, field
import os
from pathlib import Path
import time as wall
from typing import Callable

from crane_bringup.clients import set_parameter
from crane_bringup.errors import GraphError
from crane_bringup.fault_bench import Bench, Outcome
from crane_bringup.orchestrate import Graph
from crane_bringup.progress import bar, say
from crane_bringup.tables import markdown
from crane_core.controller import config_for_goal

TARGETS = (0.2, 0.0)            # [m], in turn: there and back
CONTROLLERS = ('mpc', 'zv', 'zvd')       # in turn, one a move (the module docstring says why)
OVERRIDES = ('task.T=4', 'task.p_d=0.2', 'metrics.residual_window=1',
             'metrics.hold_window=0.5', 'baselines.shaping_period=0.1')
BASELINE_MOVE = 10              # resources are read after this move and after the last
RSS_GROWTH = 0.05               # the largest growth of resident memory that passes
THIS_PROCESS = 'crane soak'     # the orchestrator itself, beside the node processes


@dataclass(frozen=True)
class Resources:
    """What a process holds: resident memory [KiB], open file descriptors, threads."""

    rss_kib: int
    fds: int
    threads: int


def resources_of(pid: int) -> Resources:
    """Read the resident memory, open descriptors and threads of process ``pid`` (/proc)."""
    fields = dict(line.split(':', 1) for line in
                  Path(f'/proc/{pid}/status').read_text().splitlines() if ':' in line)
    return Resources(rss_kib=int(fields['VmRSS'].split()[0]),
                     fds=len(os.listdir(f'/proc/{pid}/fd')), threads=int(fields['Threads']))


@dataclass(frozen=True)
class MoveRecord:
    """One move of the soak, as the plant measured it, and its wall time."""

    number: int
    controller: str
    start_m: float              # the ground truth at the move's first sample
    target_m: float
    arrival_time_s: float | None
    end_position_m: float       # at the end of the hold
    max_swing_rad: float
    wall_time_s: float          # the goal to the end of the hold


@dataclass
class SoakResult:
    """The moves run, the resources read after BASELINE_MOVE and after the last, the checks."""

    moves_asked: int
    moves: list[MoveRecord] = field(default_factory=list)
    resources: dict[str, dict[int, Resources]] = field(default_factory=dict)
    outcome: Outcome = field(default_factory=Outcome)
    wall_time_s: float = 0.0


def soak_graph(config_dir: Path, out: Path) -> Graph:
    """Build the soak's graph (not yet started), its node logs and files in ``out``."""
    return Bench(config_dir, out.parent).graph(out.name, *OVERRIDES, controller=CONTROLLERS[0])


def run(graph: Graph, moves: int, on_move: Callable[[MoveRecord], None]) -> SoakResult:
    """Run ``moves`` moves in ``graph``, ``on_move`` told of each; stop it; check.

    More than BASELINE_MOVE moves, or the growth is not measured (a failed check).
    """
    result = SoakResult(moves)
    started = wall.perf_counter()
    with graph:
        graph.wait_connected()
        pids = {name: process.pid for name, process in graph.processes.running.items()}
        pids[THIS_PROCESS] = os.getpid()
        failure = ''
        try:
            for number in bar(range(1, moves + 1), 'soak', unit='move'):
                record = run_move(graph, number)
                result.moves.append(record)
                on_move(record)
                if number in (BASELINE_MOVE, moves):
                    for name, pid in pids.items():
                        result.resources.setdefault(name, {})[number] = resources_of(pid)
        except GraphError as error:
            failure = str(error)
    result.wall_time_s = wall.perf_counter() - started
    check(result, graph, failure)
    return result


def soak(config_dir: Path, out: Path, moves: int) -> SoakResult:
    """Run the soak of ``moves`` moves in its graph, a line each as it ends, under a bar."""
    return run(soak_graph(config_dir, out), moves,
               lambda move: say(format_move(move, moves)))


def run_move(graph: Graph, number: int) -> MoveRecord:
    """Switch to the move's controller, run the move to the end of its hold; its record."""
    controller = CONTROLLERS[(number - 1) % len(CONTROLLERS)]
    target = TARGETS[(number - 1) % len(TARGETS)]
    switched = set_parameter(graph.monitor, 'crane_controller', 'controller_type', controller)
    if not switched.successful:
        raise GraphError(f'move {number}: the switch to {controller} was refused: '
                         f'{switched.reason}')
    graph.config = config_for_goal(graph.config, target, graph.config.task.T)
    graph.start_move()
    metrics, trajectory = graph.finish_move()
    return MoveRecord(number, controller, float(trajectory.state[0, 0]), target,
                      metrics['arrival_time_s'], float(trajectory.state[-1, 0]),
                      metrics['max_swing_rad'], metrics['wall_time_s'])


def check(result: SoakResult, graph: Graph, failure: str) -> None:
    """Add the soak's checks to ``result.outcome``: arrivals, deaths, exits, growth."""
    outcome, moves = result.outcome, result.moves
    outcome.check(f'the graph runs all {result.moves_asked} moves',
                  failure or f'{len(moves)} moves', not failure)
    missed = [move.number for move in moves if move.arrival_time_s is None]
    outcome.check('every move arrives (at the target within the metrics tolerances by the '
                  'end of its hold)', f'{len(moves) - len(missed)} of {len(moves)}'
                  + (f'; missed: moves {", ".join(map(str, missed[:10]))}' if missed else ''),
                  moves and not missed)
    unclean = graph.unclean_exits()
    outcome.check('every node exits 0 when the graph stops',
                  '; '.join(text.splitlines()[0] for text in unclean.values()) or 'all did',
                  graph.exit_codes and not unclean)
    last = result.moves_asked
    if not result.resources or any(last not in readings
                                   for readings in result.resources.values()):
        outcome.check(f'the resources are read after move {BASELINE_MOVE} and after move '
                      f'{last}', f'the soak ended after move {len(moves)}', False)
        return
    for name, readings in result.resources.items():
        before, after = readings[BASELINE_MOVE], readings[last]
        outcome.check(f'{name}: RSS after move {last} within {RSS_GROWTH:.0%} of after move '
                      f'{BASELINE_MOVE}', f'{before.rss_kib} -> {after.rss_kib} KiB',
                      after.rss_kib <= (1.0 + RSS_GROWTH) * before.rss_kib)
        outcome.check(f'{name}: the same open file descriptors and threads',
                      f'fds {before.fds} -> {after.fds}, threads {before.threads} -> '
                      f'{after.threads}', (after.fds, after.threads)
                      == (before.fds, before.threads))


def format_move(record: MoveRecord, moves: int) -> str:
    """Return the progress line of one move."""
    arrived = ('NOT ARRIVED' if record.arrival_time_s is None
               else f'arrived at {record.arrival_time_s:.3f} s')
    return (f'move {record.number:>{len(str(moves))}}/{moves} {record.controller:<7} '
            f'{record.start_m:+.4f} -> {record.target_m:.1f} m: {arrived}, '
            f'p = {record.end_position_m:+.4f} m at the end, {record.wall_time_s:.2f} s')


def format_report(result: SoakResult) -> str:
    """Return the resources table, the arrivals per controller and the checks.

    The table has a row per process: after BASELINE_MOVE and after the last move.
    """
    last = result.moves_asked
    rows = []
    for name, readings in result.resources.items():
        before, after = readings[BASELINE_MOVE], readings.get(last)
        rows.append((name, before.rss_kib / 1024, '-', '-', f'{before.fds} / -',
                     f'{before.threads} / -') if after is None else (
            name, before.rss_kib / 1024, after.rss_kib / 1024,
            f'{100 * (after.rss_kib / before.rss_kib - 1):+.1f} %',
            f'{before.fds} / {after.fds}', f'{before.threads} / {after.threads}'))
    lines = [f'{len(result.moves)} moves in {result.wall_time_s / 60:.1f} min',
             markdown(('process', f'RSS after {BASELINE_MOVE} [MiB]', f'RSS after {last} [MiB]',
                       'growth', f'fds after {BASELINE_MOVE} / {last}',
                       f'threads after {BASELINE_MOVE} / {last}'), rows,
                      formats=('', '.1f', '.1f', '', '', ''))]
    for controller in CONTROLLERS:
        runs = [move for move in result.moves if move.controller == controller]
        arrivals = [move.arrival_time_s for move in runs if move.arrival_time_s is not None]
        if runs:
            lines.append(f'{controller}: {len(arrivals)} of {len(runs)} moves arrived'
                         + (f', at {min(arrivals):.3f} to {max(arrivals):.3f} s'
                            if arrivals else ''))
    lines += [f'{"ok  " if check.ok else "FAIL"} {check.must}: {check.seen}'
              for check in result.outcome.checks]
    return '\n'.join(lines)


def as_json(result: SoakResult) -> dict:
    """Return the soak as JSON values: the checks, the resources and every move."""
    return {'moves_asked': result.moves_asked, 'passed': result.outcome.passed,
            'wall_time_s': result.wall_time_s,
            'checks': [asdict(check) for check in result.outcome.checks],
            'resources': {name: {str(move): asdict(reading) for move, reading in readings.items()}
                          for name, readings in result.resources.items()},
            'moves': [asdict(move) for move in result.moves]}
