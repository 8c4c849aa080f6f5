"""How much recording every topic slows a lockstep run: ``./crane bench --recording``.

The same move (the demo's: the paper's nominal task, MPC, alpha = 0.01) runs through the
graph in lockstep, alternately without and with the recorder, ``runs`` times each; the wall
time from the goal to the end of the hold is compared by its median, and beside it the
batch simulation of the same move in this process (``simulate``, no ROS: the same
computation, and the floor the graph's time is measured against). So is the CPU time that
the graph's processes spent, from their start to their exit: steadier than the wall time on
a shared machine, and what the recorder costs in all (its own work, and the publishers' for
one more reader).
"""

from pathlib import Path
import resource
import shutil
import time

import numpy as np

from crane_bag.reader import Bag
from crane_bringup.orchestrate import Graph
from crane_bringup.progress import bar
from crane_bringup.run_parameters import RunOptions
from crane_bringup.tables import plain
from crane_core.config import CraneConfig
from crane_core.registry import start_controller
from crane_core.simulation import simulate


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
    return {'runs': runs, 'batch_s': batch_time_s(config), 'wall_time_s': walls,
            'median_wall_time_s': medians,
            'slowdown': medians['recorded'] / medians['unrecorded'] - 1.0,
            'cpu_s': cpu, 'median_cpu_s': {k: float(np.median(t)) for k, t in cpu.items()},
            'messages_per_bag': messages}


def batch_time_s(config: CraneConfig, repeats: int = 3) -> float:
    """Return the median wall time [s] of the move's batch simulation, MPC included."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        simulate(config, start_controller('mpc', config, None, (0.0, 0.0, 0.0, 0.0)))
        times.append(time.perf_counter() - started)
    return float(np.median(times))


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
        'the end of the hold; target <= 1.0 s unrecorded):', table,
        f'  the same move in batch, in one process: {result["batch_s"]:.2f} s',
        f'  recording every topic slows the run by {100 * result["slowdown"]:.0f} % '
        f'(target <= 10 %); {int(np.median(result["messages_per_bag"]))} messages per bag',
        '  CPU time of the nodes per run, start to exit: median '
        f'{cpu["unrecorded"]:.2f} s unrecorded, {cpu["recorded"]:.2f} s recorded '
        f'(+{cpu["recorded"] - cpu["unrecorded"]:.2f} s)'])
