"""How much recording every topic slows a lockstep run: ``./crane bench --recording``.

The same move (the demo's: the paper's nominal task, MPC, alpha = 0.01) runs through the
graph in lockstep, alternately without and with the recorder, ``runs`` times each; the wall
time from the goal to the end of the hold is compared by its median. So is the CPU time
that the graph's processes spent, from their start to their exit: steadier than the wall
time on a shared machine, and what the recorder costs in all (its own work, and the
publishers' for one more reader).
"""

from pathlib import Path
import resource
import shutil

import numpy as np

from crane_bag.reader import Bag
from crane_bringup.orchestrate import Graph
from crane_bringup.progress import bar
from crane_bringup.run_parameters import RunOptions
from crane_bringup.tables import plain
from crane_core.config import CraneConfig


def measure(options_for, config: CraneConfig, nodes_yaml: Path, runs: int) -> dict:
    """Run the move ``runs`` times each way; ``options_for(bag)`` gives a run's options."""
    walls: dict[str, list[float]] = {'unrecorded': [], 'recorded': []}
    cpu: dict[str, list[float]] = {'unrecorded': [], 'recorded': []}
    messages = []
    for _ in bar(range(runs), 'bench --recording', unit='pair'):
        for kind in walls:
            options: RunOptions = options_for(kind == 'recorded')
            if options.bag is not None and options.bag.exists():
                shutil.rmtree(options.bag)
            before = children_cpu_s()
            with Graph(options, config, nodes_yaml) as graph:
                graph.wait_connected()
                metrics, _ = graph.run_move()
            cpu[kind].append(children_cpu_s() - before)     # the nodes have exited here
            walls[kind].append(metrics['wall_time_s'])
        messages.append(Bag(options.bag).information['message_count'])
    medians = {kind: float(np.median(times)) for kind, times in walls.items()}
    return {'runs': runs, 'wall_time_s': walls, 'median_wall_time_s': medians,
            'slowdown': medians['recorded'] / medians['unrecorded'] - 1.0,
            'cpu_s': cpu, 'median_cpu_s': {k: float(np.median(t)) for k, t in cpu.items()},
            'messages_per_bag': messages}


def children_cpu_s() -> float:
    """Return the CPU time [s], user and system, of this process's exited children."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def format_report(result: dict) -> str:
    medians, cpu = result['median_wall_time_s'], result['median_cpu_s']
    table = plain(('', 'median [s]', 'runs [s]'),
                  [(kind, medians[kind], ', '.join(f'{t:.2f}' for t in times))
                   for kind, times in result['wall_time_s'].items()],
                  formats=('', '.2f', ''), align='<><')
    return '\n'.join([
        f'lockstep move, {result["runs"]} runs each way (wall time from the goal to '
        'the end of the hold):', table,
        f'  recording every topic slows the run by {100 * result["slowdown"]:.0f} % '
        f'(target <= 20 %); {int(np.median(result["messages_per_bag"]))} messages per bag',
        '  CPU time of the nodes per run, start to exit: median '
        f'{cpu["unrecorded"]:.2f} s unrecorded, {cpu["recorded"]:.2f} s recorded '
        f'(+{cpu["recorded"] - cpu["unrecorded"]:.2f} s)'])
