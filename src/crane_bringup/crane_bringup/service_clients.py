"""Clients of a running node set (``./crane up``): ``switch``, ``status``, and up's own watch.

Small rclpy programs on the shell's ROS_DOMAIN_ID (0 when unset), as ``ros2 param set`` and
``ros2 node list`` would be; there is no ros2cli here.
"""

from dataclasses import dataclass
import os
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

from crane_bringup.clients import set_parameter
from crane_bringup.domain import environment_domain
from crane_bringup.processes import ros_environment
from crane_bringup.run_parameters import EXECUTABLES, HARDWARE_NODES, NODES
from crane_bringup.spun_node import SpunNode
from crane_core.config import CraneConfig
from crane_ros.messages import ground_truth, RELIABLE_QOS, SampleClock
from crane_ros.parameters import NODE_PARAMETERS

SWITCH_WAIT_S = 5.0         # for the controller's parameter service
STATUS_WAIT_S = 4.0         # for the nodes, their connections and a first diagnostics each
LEVELS = {DiagnosticStatus.OK: 'OK', DiagnosticStatus.WARN: 'WARN',
          DiagnosticStatus.ERROR: 'ERROR', DiagnosticStatus.STALE: 'STALE'}


@dataclass(frozen=True)
class Link:
    """A topic of the node set: who must publish it (None: anyone, the drive) and take it."""

    topic: str
    publisher: str | None
    subscribers: tuple[str, ...]


SIMULATION_LINKS = (
    Link('state', 'crane_plant', ('crane_sensors',)),
    Link('measurements', 'crane_sensors', ('crane_estimator',)),
    Link('estimate', 'crane_estimator', ('crane_controller',)),
    Link('cmd/accel', 'crane_controller', ('crane_estimator',)),
    Link('clock', 'crane_plant', ()),          # /clock, or NAMESPACE/clock (processes.py)
)
HARDWARE_LINKS = (
    Link('measurements', None, ('crane_estimator',)),
    Link('estimate', 'crane_estimator', ('crane_controller',)),
    Link('cmd/accel', 'crane_controller', ('crane_estimator',)),
)


def use_shell_domain() -> int:
    """Put this process on the shell's ROS_DOMAIN_ID (0 when unset), this host only."""
    domain_id = environment_domain(default=0)
    os.environ.update(ros_environment(domain_id))
    return domain_id


class GraphClient(SpunNode):
    """A node that looks at the crane nodes of one namespace on the graph."""

    def __init__(self, name: str, namespace: str):
        super().__init__(name, namespace)
        self.namespace = namespace or '/'

    def crane_nodes(self) -> list[str]:
        """Name the crane nodes in the namespace (each as often as it is seen)."""
        return sorted(name for name, namespace in self.node.get_node_names_and_namespaces()
                      if namespace == self.namespace and name in NODE_PARAMETERS)

    def wait_for_nodes(self, timeout: float, names: list[str]) -> list[str]:
        """Wait ``timeout`` at most for the crane nodes ``names`` in the namespace; those seen."""
        def seen():
            return [name for name in self.crane_nodes() if name in names]
        self.wait_for(seen, timeout)
        return seen()

    def endpoints(self, topic: str) -> tuple[list[str], list[str]]:
        """Return the names of the nodes that publish and that take ``topic``."""
        name = self.node.resolve_topic_name(topic)
        return ([info.node_name for info in self.node.get_publishers_info_by_topic(name)],
                [info.node_name for info in self.node.get_subscriptions_info_by_topic(name)])


def running_nodes(namespace: str, names: list[str], timeout: float) -> list[str]:
    """Look ``timeout`` at most for the crane nodes ``names`` in ``namespace``; those seen."""
    client = GraphClient('crane_look', namespace)
    client._start()
    try:
        return client.wait_for_nodes(timeout, names)
    finally:
        client.close()


class CraneWatch(GraphClient):
    """``./crane up``'s own node: the latest state of the crane from ``topic``.

    ``state`` (the ground truth) in simulation, ``estimate`` on a real crane; best effort, so
    that it never holds a publisher back.
    """

    def __init__(self, config: CraneConfig, namespace: str, topic: str):
        super().__init__('crane_up', namespace)
        self.clock = SampleClock(config.timing.t_0)
        self.latest_sample = -1
        self.state: tuple | None = None
        self.node.create_subscription(JointState, topic, self._on_state,
                                      qos_profile_sensor_data, raw=True)
        self._start()

    def _on_state(self, data: bytes) -> None:
        truth = ground_truth(data, self.clock)
        if truth is not None:
            self.latest_sample, self.state, _ = truth
            self._notify()

    def latest_state(self) -> tuple:
        """[p, v, theta, omega] of the latest sample received."""
        return self.state


class StatusClient(GraphClient):
    """The client of ``switch`` and ``status``: the controller's parameters, /diagnostics."""

    def __init__(self, namespace: str):
        super().__init__('crane_status', namespace)
        self.diagnostics: dict[str, DiagnosticStatus] = {}     # node -> its latest status
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      RELIABLE_QOS)
        self.parameter_clients = {'crane_controller': self.node.create_client(
            SetParameters, 'crane_controller/set_parameters')}
        self._start()

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        for status in self.crane_statuses(message):
            if status.name in NODE_PARAMETERS:
                self.diagnostics[status.name] = status
        self._notify()


def switch(controller: str, namespace: str) -> int:
    """Set the controller's ``controller_type``; 0 if it took it, 1 (and why) if not."""
    domain_id = use_shell_domain()
    client = StatusClient(namespace)
    try:
        service = client.parameter_clients['crane_controller']
        if not service.wait_for_service(timeout_sec=SWITCH_WAIT_S):
            print(f'crane: no controller found within {SWITCH_WAIT_S:g} s: no '
                  f'{service.service_name} service on ROS_DOMAIN_ID={domain_id} (is ./crane up '
                  'running in this namespace and domain?)', file=sys.stderr)
            return 1
        result = set_parameter(client, 'crane_controller', 'controller_type', controller)
    finally:
        client.close()
    if not result.successful:
        print(f'crane: the controller refused {controller}: {result.reason}',
              file=sys.stderr)
        return 1
    print(f'crane_controller: controller_type = {controller}')
    return 0


@dataclass
class Status:
    """What ``status`` found: the mode, the nodes, the connections, the latest diagnostics."""

    hardware: bool
    nodes: list[str]                    # the crane nodes up, each as often as it is seen
    missing: list[str]                  # expected nodes not up
    links: list[tuple[Link, str]]       # each expected topic, and what it lacks ('' if none)
    diagnostics: dict[str, DiagnosticStatus]

    @property
    def complete(self) -> bool:
        """Every expected node up and reporting, every topic connected."""
        return (not self.missing and not any(lack for _, lack in self.links)
                and all(name in self.diagnostics for name in self.nodes))

    @property
    def errors(self) -> list[str]:
        return [name for name, status in self.diagnostics.items()
                if status.level == DiagnosticStatus.ERROR]


def look(client: StatusClient) -> Status:
    """Return the node set as ``client`` sees it now.

    Simulation when the plant or the sensor node is up, else hardware (the drive's own
    node publishes ``measurements``).
    """
    nodes = client.crane_nodes()
    hardware = not {'crane_plant', 'crane_sensors'} & set(nodes)
    expected = [EXECUTABLES[name] for name in (HARDWARE_NODES if hardware else NODES)]
    links = []
    for link in HARDWARE_LINKS if hardware else SIMULATION_LINKS:
        publishers, subscribers = client.endpoints(link.topic)
        lacks = ([] if (link.publisher in publishers if link.publisher else publishers)
                 else [f'a publisher ({link.publisher or "the drive"})'])
        lacks += [f'subscriber {name}' for name in link.subscribers if name not in subscribers]
        links.append((link, ', '.join(lacks)))
    return Status(hardware, nodes, [name for name in expected if name not in nodes], links,
                  {name: status for name, status in client.diagnostics.items()
                   if name in nodes})


def format_status(status: Status, domain_id: int, namespace: str) -> str:
    lines = [f'crane status ({"hardware" if status.hardware else "simulation"}, '
             f'ROS_DOMAIN_ID={domain_id}, namespace {namespace or "/"}):',
             'nodes: ' + ', '.join([*(f'{name} up' for name in status.nodes),
                                    *(f'{name} MISSING' for name in status.missing)])
             + ('' if status.nodes else ' (no crane node: is ./crane up running in this '
                'namespace and domain?)')]
    for link, lacks in status.links:
        lines.append(f'  {link.topic:<14} {link.publisher or "the drive"} -> '
                     f'{", ".join(link.subscribers) or "-"}: '
                     + (f'MISSING {lacks}' if lacks else 'connected'))
    for name in status.nodes:
        diagnostic = status.diagnostics.get(name)
        if diagnostic is None:
            lines.append(f'  {name}: no diagnostics received')
            continue
        values = ' '.join(f'{value.key}={value.value}' for value in diagnostic.values)
        lines.append(f'  {name}: {LEVELS.get(diagnostic.level, diagnostic.level)} '
                     f'{diagnostic.message}' + (f' ({values})' if values else ''))
    lines.append('complete' if status.complete and not status.errors else
                 'incomplete' if not status.complete else
                 f'ERROR reported by {", ".join(status.errors)}')
    return '\n'.join(lines)


def status(namespace: str) -> int:
    """Print the node set's state; 0 when it is complete and no node reports ERROR."""
    domain_id = use_shell_domain()
    client = StatusClient(namespace)
    try:
        client.wait_for(lambda: look(client).complete, STATUS_WAIT_S)
        found = look(client)
    finally:
        client.close()
    print(format_status(found, domain_id, namespace))
    return 0 if found.complete and not found.errors else 1
