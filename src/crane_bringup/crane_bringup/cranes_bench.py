"""Several cranes in one ROS domain, in realtime: ``./crane bench --cranes N``.

N simulated cranes, each ``./crane up --namespace /craneK`` (its own node set, its own sim time
on /craneK/clock, its statuses on /diagnostics marked with its namespace), run in one domain;
once every one is up, each is sent the task's move at the same time. Per crane: whether its
move succeeded (the goal's tolerances), its error at the end and its controller's deadline
misses (instants whose command was not sent in time). The CPU time the cranes took, against
the wall time, says what limits N on a machine: its cores.
"""

import io
import os
from pathlib import Path
import resource
import signal
import subprocess
import sys
import threading
import time as wall

from crane_bringup.domain import claim_domain
from crane_bringup.errors import GraphError
from crane_bringup.move_command import follow, MoveClient, no_processes, Progress
from crane_bringup.processes import ros_environment
from crane_bringup.service_clients import look, StatusClient
from crane_bringup.tables import plain
from crane_core.config import CraneConfig
from crane_ros.topics import CLOCK_TOPIC

UP_WAIT_S = 120.0           # for every crane's node set to be up, connected, reporting
MOVE_WAIT_S = 30.0          # for a crane's controller to take its goal
STOP_WAIT_S = 60.0          # for the services to bring their cranes to rest and stop


def namespaces(count: int) -> list[str]:
    return [f'/crane{number}' for number in range(1, count + 1)]


def start_services(count: int, out: Path, environment: dict) -> list[subprocess.Popen]:
    """Start ``./crane up`` of each crane, its output in OUT/craneK/up.log."""
    services = []
    for namespace in namespaces(count):
        folder = out / namespace.strip('/')
        folder.mkdir(parents=True, exist_ok=True)
        with (folder / 'up.log').open('w') as log:
            services.append(subprocess.Popen(
                [sys.executable, '-m', 'crane_bringup.cli', 'up', '--namespace', namespace,
                 '--out', str(folder)], env=environment, stdout=log,
                stderr=subprocess.STDOUT))
    return services


class CraneCounters(StatusClient):
    """A crane's status client that keeps its controller's latest deadline-miss count.

    The controller says it each period of a move (an idle one's status does not carry it).
    """

    def __init__(self, namespace: str):
        self.deadline_misses: int | None = None
        super().__init__(namespace)

    def _on_diagnostics(self, message) -> None:
        for status in self.crane_statuses(message):
            values = {item.key: item.value for item in status.values}
            if status.name == 'crane_controller' and 'deadline_misses' in values:
                self.deadline_misses = int(values['deadline_misses'])
        super()._on_diagnostics(message)


def wait_up(namespace: str, services: list[subprocess.Popen]) -> CraneCounters:
    """Wait until the crane's nodes are up and connected; its status client (to close)."""
    client = CraneCounters(namespace)
    deadline = wall.monotonic() + UP_WAIT_S
    while not look(client).complete:
        if wall.monotonic() > deadline or any(s.poll() is not None for s in services):
            client.close()
            raise GraphError(f'the crane {namespace} was not up within {UP_WAIT_S:g} s '
                             '(or a service stopped): see its up.log')
        client.wait_for(lambda: False, 1.0)
    return client


def move(namespace: str, config: CraneConfig, results: dict) -> None:
    """Send the task's move to the crane; put its result (or the error) in ``results``."""
    client = MoveClient(namespace)
    try:
        client.goals.wait_server(MOVE_WAIT_S, no_processes)
        client.goals.send(config.task.p_d, config.task.T, MOVE_WAIT_S, no_processes,
                          client.on_feedback)
        results[namespace], _ = follow(client, Progress(io.StringIO(), config.task.T))
    except GraphError as error:
        results[namespace] = error
    finally:
        client.close()


def stop_services(services: list[subprocess.Popen]) -> None:
    for service in services:
        if service.poll() is None:
            service.send_signal(signal.SIGINT)
    deadline = wall.monotonic() + STOP_WAIT_S
    for service in services:
        try:
            service.wait(max(0.0, deadline - wall.monotonic()))
        except subprocess.TimeoutExpired:
            service.kill()
            service.wait()


def measure(count: int, config: CraneConfig, out: Path) -> dict:
    """Run the move on ``count`` cranes at once in one domain; what each measured."""
    claim = claim_domain()
    environment = ros_environment(claim.domain_id)
    os.environ.update(environment)                  # this process's clients: the same domain
    cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
    began = wall.perf_counter()
    services = start_services(count, out, environment)
    clients, results = [], {}
    try:
        clients = [wait_up(namespace, services) for namespace in namespaces(count)]
        started = wall.perf_counter()
        moves = [threading.Thread(target=move, args=(namespace, config, results))
                 for namespace in namespaces(count)]
        for thread in moves:
            thread.start()
        for thread in moves:
            thread.join()
        moved_s = wall.perf_counter() - started
        misses = [client.deadline_misses for client in clients]
        # who publishes each crane's clock (relative: in its namespace), and /clock
        clocks = [sorted(client.endpoints('clock')[0]) for client in clients]
        root_clock = sorted(clients[0].endpoints(CLOCK_TOPIC)[0])
    finally:
        for client in clients:
            client.close()
        stop_services(services)
        claim.release()
    wall_s = wall.perf_counter() - began
    cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = sum(getattr(cpu_after, field) - getattr(cpu_before, field)
                for field in ('ru_utime', 'ru_stime'))
    cranes = []
    for namespace, missed, clock in zip(namespaces(count), misses, clocks):
        result = results.get(namespace)
        failed = isinstance(result, Exception) or result is None
        cranes.append({
            'namespace': namespace,
            'success': not failed and bool(result.success),
            'reason': str(result) if failed else result.reason,
            'deadline_misses': missed,          # None: the controller never said
            'clock_publishers': clock,          # of NAMESPACE/clock: its own plant only
        })
    known = [crane['deadline_misses'] for crane in cranes]
    return {'cranes': cranes, 'count': count, 'moves_wall_s': moved_s, 'wall_s': wall_s,
            'cpu_s': cpu_s, 'cores': os.cpu_count(), 'domain_id': claim.domain_id,
            'deadline_misses': None if None in known else sum(known),
            'root_clock_publishers': root_clock,
            'all_succeeded': all(crane['success'] for crane in cranes)}


def format_report(result: dict) -> str:
    rows = [(crane['namespace'], 'yes' if crane['success'] else 'no',
             '?' if crane['deadline_misses'] is None else crane['deadline_misses'],
             crane['reason']) for crane in result['cranes']]
    return '\n'.join([
        f'{result["count"]} cranes in ROS_DOMAIN_ID={result["domain_id"]}, realtime, the '
        f'moves at once ({result["moves_wall_s"]:.1f} s):',
        plain(('crane', 'success', 'deadline misses', 'result'), rows, align='<>><'),
        f'deadline misses {result["deadline_misses"]}; from their start to their stop the '
        f'cranes took {result["cpu_s"]:.1f} CPU s in {result["wall_s"]:.1f} s, '
        f'{result["cpu_s"] / result["wall_s"]:.2f} of the {result["cores"]} cores'])
