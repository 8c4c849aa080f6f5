"""Where the CPU of a lockstep move goes, per node and per callback: ``./crane bench --profile``.

The demo's move runs through the graph in lockstep, once without the recorder and once with
it, each node a ProfiledNode (crane_ros.profiled_node) writing its figures at exit: the CPU
time of each of its callbacks (rclpy's /clock subscription included), of each publisher's
publish calls, and of its process at the start and the end. So the cost is measured before
it is cut: which node, which callback, how many messages on which topic.
"""

import json
import os
from pathlib import Path
import shutil
import time

from crane_bringup.orchestrate import Graph
from crane_bringup.run_parameters import EXECUTABLES, RunOptions
from crane_bringup.tables import plain
from crane_core.config import CraneConfig

MONITOR = 'crane_run'       # the run's own node, in this process: no process figures


def measure(options_for, config: CraneConfig, nodes_yaml: Path) -> dict:
    """Profile the move unrecorded and recorded; ``options_for(recorded)`` gives the options."""
    result = {}
    for kind in ('unrecorded', 'recorded'):
        options: RunOptions = options_for(kind == 'recorded')
        for stale in (options.profile, options.bag):
            if stale is not None and stale.exists():
                shutil.rmtree(stale)
        with Graph(options, config, nodes_yaml) as graph:
            graph.wait_connected()
            before = move_cpu_s(graph)
            metrics, _ = graph.run_move()
            during = {name: cpu - before[name] for name, cpu in move_cpu_s(graph).items()}
        result[kind] = {'wall_time_s': metrics['wall_time_s'], 'move_cpu_s': during,
                        'nodes': read_profiles(options.profile)}
    return result


def move_cpu_s(graph: Graph) -> dict[str, float]:
    """Return the CPU time [s] so far of each node process, by node name, and of this one.

    From /proc (utime and stime, in clock ticks): read at the goal and at the end of the
    move, it is what the move cost each node, whatever their start and their stop took.
    """
    tick = os.sysconf('SC_CLK_TCK')
    cpu = {MONITOR: time.process_time()}
    for name, process in graph.processes.running.items():
        fields = Path(f'/proc/{process.pid}/stat').read_text().rsplit(')', 1)[1].split()
        cpu[EXECUTABLES[name]] = (int(fields[11]) + int(fields[12])) / tick
    return cpu


def read_profiles(directory: Path) -> dict[str, dict]:
    """Return each node's profile in ``directory``, by node name."""
    return {path.stem: json.loads(path.read_text())
            for path in sorted(directory.glob('*.json'))}


def node_rows(run: dict) -> list[tuple]:
    """Per node: CPU during the move, start-up CPU, CPU after it, of which in callbacks.

    And of those, in publish calls. The monitor's process is this one: its start-up is not
    the node's, and its CPU in the move is all of this process's.
    """
    rows = []
    for name, profile in run['nodes'].items():
        in_callbacks = sum(c['cpu_s'] for c in profile['callbacks'].values())
        in_publishes = sum(p['cpu_s'] for p in profile['publishes'].values())
        if name == MONITOR:
            start, running = '-', '-'
        else:
            start = profile['process_cpu_at_start_s']
            running = profile['process_cpu_s'] - start
        rows.append((name, run['move_cpu_s'][name], start, running, in_callbacks,
                     in_publishes))
    rows.append(('all', sum(row[1] for row in rows), '', '', '', ''))
    return rows


def callback_rows(nodes: dict[str, dict]) -> list[tuple]:
    """Per node and callback: calls, CPU time, CPU time per call; the costliest first."""
    rows = [(name, kind, figures['calls'], figures['cpu_s'],
             1e6 * figures['cpu_s'] / max(1, figures['calls']))
            for name, profile in nodes.items()
            for kind, figures in profile['callbacks'].items()]
    return sorted(rows, key=lambda row: -row[3])


def topic_rows(nodes: dict[str, dict]) -> list[tuple]:
    """Per topic: messages published, by how many nodes, their publish calls' CPU time."""
    topics: dict[str, list] = {}
    for profile in nodes.values():
        for topic, figures in profile['publishes'].items():
            entry = topics.setdefault(topic, [0, 0, 0.0])
            entry[0] += figures['calls']
            entry[1] += 1 if figures['calls'] else 0
            entry[2] += figures['cpu_s']
    deliveries = {}
    for profile in nodes.values():
        for kind, figures in profile['callbacks'].items():
            if kind.startswith('subscription '):
                topic = kind.removeprefix('subscription ')
                deliveries[topic] = deliveries.get(topic, 0) + figures['calls']
    return sorted(((topic, messages, publishers, deliveries.get(topic, 0), cpu,
                    1e6 * cpu / max(1, messages))
                   for topic, (messages, publishers, cpu) in topics.items()),
                  key=lambda row: -row[1])


def format_report(result: dict) -> str:
    lines = []
    for kind, run in result.items():
        nodes = run['nodes']
        lines += [
            f'lockstep demo move, {kind}: {run["wall_time_s"]:.2f} s of wall time from the '
            'goal to the end of the hold',
            "  CPU time per node [s] (crane_run: the run's monitor, in this process):",
            plain(('node', 'in the move', 'start-up', 'after it', 'in callbacks',
                   'of which publishing'), node_rows(run),
                  formats=('', '.2f', '.2f', '.2f', '.3f', '.3f'), indent='    '),
            '  callbacks (CPU of the thread that ran them):',
            plain(('node', 'callback', 'calls', 'CPU [s]', 'per call [us]'),
                  callback_rows(nodes), formats=('', '', 'd', '.3f', '.0f'),
                  align='<<>>>', indent='    '),
            "  messages per topic (received: by the profiled nodes' subscriptions):",
            plain(('topic', 'published', 'publishers', 'received', 'publish CPU [s]',
                   'per message [us]'), topic_rows(nodes),
                  formats=('', 'd', 'd', 'd', '.3f', '.0f'), indent='    '),
            '']
    return '\n'.join(lines).rstrip()
