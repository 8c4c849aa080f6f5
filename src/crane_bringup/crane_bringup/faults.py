"""``./crane faults``: each fault against a live node graph, and what must happen then.

A row starts the real node processes (or ``./crane run`` itself), injects its fault in the
middle of a move, and checks what a crane engineer needs to be true afterwards: the crane's
speed at the end, the largest speed and deceleration reached, what is on ``/diagnostics``,
the exit status, what the bag holds. Realtime where that is what a crane sees (a dead node,
a stale estimate), lockstep where determinism is the point. The graph tests
(test/test_faults.py) run every row, so CI runs the matrix.
"""

import signal
import subprocess

from crane_bag.metadata import BagError
from crane_bringup.errors import GraphError
from crane_bringup.fault_bench import Bench, Fault, Outcome
from crane_bringup.fault_inputs import bad_inputs, parameters_and_goals
from crane_bringup.fault_rows import (disk_full, intruder, kill_mid_move, recorder_killed,
                                      sensor_dropout, stale_estimate, stalled_reader)
from crane_bringup.fault_runs import interrupted, two_graphs
from crane_bringup.progress import bar, say
from crane_bringup.tables import markdown

FAULTS = [
    Fault('stalled_reader', 'lockstep', 'a ground-truth reader that never takes a sample',
          stalled_reader),
    Fault('intruder', 'lockstep', "another program's node on the run's ROS domain", intruder),
    Fault('sensor_dropout', 'lockstep', '0.5 s of lost samples (sensing.outage_*)',
          sensor_dropout),
    Fault('bad_inputs', 'lockstep', 'NaN, inf, 1e308, empty arrays, wrong joints on every '
          'subscribed topic', bad_inputs),
    Fault('stale_estimate', 'realtime', 'the estimator stopped (SIGSTOP) 1.5 s into the move',
          stale_estimate),
    *(Fault(f'{node.removesuffix("_node")}_killed_{mode}', mode,
            f'SIGKILL of {node} 1.5 s into the move',
            lambda bench, node=node, mode=mode: kill_mid_move(bench, node, mode))
      for node, mode in (('estimator_node', 'realtime'), ('sensor_node', 'realtime'),
                         ('controller_node', 'realtime'), ('controller_node', 'lockstep'),
                         ('plant_node', 'realtime'))),
    Fault('recorder_killed', 'realtime', 'SIGKILL of the recorder 2 s into the move',
          recorder_killed),
    Fault('disk_full', 'lockstep', "the recorder's files limited to 4 kB more than it has "
          'written at the move (RLIMIT_FSIZE)',
          disk_full),
    Fault('parameters_and_goals', 'lockstep', 'invalid parameters, an infeasible goal, a '
          'switch and a second goal during the move', parameters_and_goals),
    Fault('ctrl_c', 'realtime', 'SIGINT to ./crane run mid-move',
          lambda bench: interrupted(bench, signal.SIGINT)),
    Fault('sigterm', 'realtime', 'SIGTERM to ./crane run mid-move',
          lambda bench: interrupted(bench, signal.SIGTERM)),
    Fault('two_graphs', 'lockstep', 'two ./crane run at once; a third on a taken domain',
          two_graphs),
]
FAULT_NAMES = tuple(fault.name for fault in FAULTS)


def run_row(fault: Fault, bench: Bench) -> Outcome:
    """Run one row; a row that breaks (an error the row did not expect) fails, saying why."""
    try:
        return fault.run(bench)
    except (GraphError, BagError, OSError, ValueError, KeyError, IndexError, AttributeError,
            subprocess.SubprocessError) as error:
        outcome = Outcome()
        outcome.check('the row runs to its end', f'{type(error).__name__}: {error}', False)
        return outcome


def format_outcome(fault: Fault, outcome: Outcome) -> str:
    """Return the row's checks, a line each: what must happen, and what was seen."""
    lines = [f'{fault.name} ({fault.mode}): {fault.injected}']
    lines += [f'  {"ok  " if check.ok else "FAIL"} {check.must}: {check.seen}'
              for check in outcome.checks]
    return '\n'.join(lines)


def table(results: list[tuple[Fault, Outcome]]) -> str:
    """Return the matrix as a Markdown table: fault, must, happened, lost, result."""
    return markdown(('fault', 'mode', 'what must happen', 'what happened', 'data lost',
                     'result'),
                    [(f'{fault.name}: {fault.injected}', fault.mode,
                      '; '.join(check.must for check in outcome.checks),
                      '; '.join(check.seen for check in outcome.checks), outcome.lost,
                      'pass' if outcome.passed else 'FAIL') for fault, outcome in results])


def run_faults(bench: Bench, names: list[str] | None) -> list[tuple[Fault, Outcome]]:
    """Run the rows named (every row: None), a bar over them; each printed as it ends."""
    results = []
    for fault in bar([f for f in FAULTS if not names or f.name in names], 'faults',
                     unit='fault'):
        outcome = run_row(fault, bench)
        say(format_outcome(fault, outcome))
        results.append((fault, outcome))
    return results


def as_json(results: list[tuple[Fault, Outcome]]) -> list[dict]:
    return [{'fault': fault.name, 'mode': fault.mode, 'injected': fault.injected,
             'passed': outcome.passed, 'lost': outcome.lost,
             'checks': [vars(check) for check in outcome.checks]}
            for fault, outcome in results]
