"""The orchestrator's own node: graph readiness, the goals, and the ground-truth record.

What it keeps is bounded, so that one graph can run moves for as long as it is asked to
(``./crane soak``): the ground truth and the command latencies from the current move's start
on, the plant's metrics of the current move, and each node's latest distinct ERRORs.
"""

from collections import Counter
from functools import reduce
import math
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from crane_bringup.errors import GraphError
from crane_bringup.goal_client import GoalClient
from crane_bringup.spun_node import SpunNode
from crane_core.config import CraneConfig
from crane_ros.messages import (ground_truth, LATCHED_QOS, metrics_of, RELIABLE_QOS,
                                SampleClock, STATE_QOS)
from crane_ros.parameters import NODE_PARAMETERS

# topic -> (publishers, subscribers) a run needs, this monitor's own included
EXPECTED = {
    'state': (1, 2), 'measurements': (1, 1), 'estimate': (1, 2), 'cmd/accel': (1, 1),
    'goal/status': (1, 2), 'move/metrics': (1, 1),
}
# against a drive: its true state (the emulator's) for this monitor, no simulator topics
HARDWARE_EXPECTED = {
    'state': (1, 1), 'measurements': (1, 1), 'estimate': (1, 2), 'cmd/accel': (1, 1),
    'goal/status': (1, 1),
}
IDLE_SAMPLES = 10_000   # ground-truth samples kept before the first move (5 s)
ERRORS_KEPT = 100       # per node, its latest distinct ERRORs on /diagnostics


class Monitor(SpunNode):
    """Watches the graph from this process: readiness, the goal, the ground truth."""

    def __init__(self, config: CraneConfig, recording: bool = False, namespace: str = '',
                 expected: dict = EXPECTED, profile_dir: Path | None = None):
        super().__init__('crane_run', namespace, profile_dir)   # the crane's topics: relative
        self.recording = recording      # wait for the recorder to take every topic
        self.expected = expected        # topic -> (publishers, subscribers) to wait for
        self.clock = SampleClock(config.timing.t_0)
        self.samples_per_period = round(config.timing.t_c / config.timing.t_0)
        self.samples: dict[int, tuple] = {}        # sample -> (state, effort), see _forget
        self.oldest_kept = 0                        # no sample before this one is kept
        self.move_start: int | None = None          # the current move's first sample
        self.latest_sample = -1
        self.estimates = 0
        self.move_metrics: dict[int, dict] = {}        # start sample -> the plant's metrics
        self.health: dict[str, dict[str, str]] = {}
        self.errors: dict[str, tuple[str, ...]] = {}   # node -> its latest distinct ERRORs
        self.latencies_ms: list[float] = []            # of the current move's commands
        self.node.create_subscription(JointState, 'state', self._on_state, STATE_QOS,
                                      raw=True)
        self.node.create_subscription(JointState, 'estimate', self._on_estimate, RELIABLE_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      RELIABLE_QOS)
        self.node.create_subscription(DiagnosticStatus, 'move/metrics', self._on_metrics,
                                      LATCHED_QOS)
        self.goals = GoalClient(self, LATCHED_QOS)      # the move_trolley action's client
        # made here, before the spin thread runs: a node made per call (and destroyed) in this
        # context cost the process 110 kB each time, a leak over a soak's thousand switches
        self.parameter_clients = {
            name: self.node.create_client(SetParameters, f'{name}/set_parameters')
            for name in NODE_PARAMETERS}
        self._start()

    def _on_state(self, data: bytes) -> None:
        truth = ground_truth(data, self.clock)
        if truth is None:
            return
        sample, state, effort = truth
        self.samples[sample] = (state, effort)
        if sample > self.latest_sample:
            self.latest_sample = sample
            if sample % self.samples_per_period == 0:
                self._forget_samples()
                self._notify()

    def _forget_samples(self) -> None:
        """Drop the ground truth before the current move's start.

        Before the first move, keep the latest IDLE_SAMPLES to IDLE_SAMPLES twice over (the
        dictionary is rebuilt once per IDLE_SAMPLES, not at every period). Run in the spin
        thread, the only writer: readers see one dictionary or the next, never a half-built.
        """
        if self.move_start is not None:
            keep_from, slack = self.move_start, 0
        else:
            keep_from, slack = self.latest_sample - IDLE_SAMPLES, IDLE_SAMPLES
        if keep_from - self.oldest_kept > slack:
            self.samples = {n: x for n, x in self.samples.items() if n >= keep_from}
            self.oldest_kept = keep_from

    def _on_estimate(self, message: JointState) -> None:
        self.estimates += 1
        self._notify()

    def _on_metrics(self, message: DiagnosticStatus) -> None:
        move = metrics_of(message)
        if move is not None:
            current = self.move_start if self.move_start is not None else move[0]
            self.move_metrics = {start: metrics for start, metrics in self.move_metrics.items()
                                 if start >= current} | {move[0]: move[1]}
            self._notify()

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        self._notify()
        for status in self.crane_statuses(message):
            values = {value.key: value.value for value in status.values}
            self.health[status.name] = values
            errors = self.errors.get(status.name, ())
            if status.level == DiagnosticStatus.ERROR and errors[-1:] != (status.message,):
                self.errors[status.name] = (*errors[1 - ERRORS_KEPT:], status.message)
            if 'latency_ms' in values and status.message != 'idle':
                self.latencies_ms.append(float(values['latency_ms']))

    def errors_of(self, node_name: str) -> tuple[str, ...]:
        """Return the ERRORs ``node_name`` reported on /diagnostics, oldest first.

        The latest ERRORS_KEPT, each repeat in a row once (a stopped controller says its
        reason every period).
        """
        return self.errors.get(node_name, ())

    def last_error(self, node_name: str) -> str | None:
        """Return the last ERROR that ``node_name`` reported on /diagnostics, if any."""
        errors = self.errors_of(node_name)
        return errors[-1] if errors else None

    def foreign_nodes(self) -> list[str]:
        """Name the nodes on the domain that are not this graph's.

        Another program's, or a second crane's (a crane node name seen twice in one
        namespace).
        """
        seen = Counter(self.node.get_node_names_and_namespaces())
        return sorted(f'{namespace.rstrip("/")}/{name}' for (name, namespace), count
                      in seen.items() if not name.startswith('crane_') or count > 1)

    def missing_connections(self) -> list[str]:
        missing = []
        for topic, (publishers, subscribers) in self.expected.items():
            if self.node.count_publishers(topic) < publishers:
                missing.append(f'a publisher of {topic}')
            if self.node.count_subscribers(topic) < subscribers:
                missing.append(f'subscribers of {topic}')
        if not self.goals.action.server_is_ready():
            missing.append('the move_trolley action server')
        if self.estimates == 0:
            missing.append('a first state estimate')
        if self.latest_sample < 0:
            missing.append('a first ground-truth sample')
        recorder = self.health.get('crane_recorder')
        if self.recording and (recorder is None or recorder.get('waiting_for')):
            waiting = (recorder or {}).get('waiting_for', 'every topic')
            missing.append(f'the recorder, on {waiting}')
        return missing

    def wait_connected(self, timeout: float, check) -> list[str]:
        """Spin until every topic is connected; return what is still missing (empty if all)."""
        self.wait_until(lambda: not self.missing_connections(), timeout, check)
        return self.missing_connections()

    def send_goal(self, target: float, duration: float, timeout: float, check) -> int:
        """Send the goal (move_trolley); return the move's first sample, GraphError if refused."""
        self.latencies_ms = []
        self.move_start = self.goals.send(target, duration, timeout, check).start_sample
        return self.move_start

    def keep_from(self, sample: int) -> None:
        """Keep the ground truth from ``sample`` on, for a move another client sends next."""
        self.move_start = sample

    def answer_to(self, target: float, duration: float, timeout: float,
                  check) -> DiagnosticStatus:
        """Send the goal and return the controller's answer to it on goal/status."""
        return self.goals.answer(target, duration, timeout, check)

    def wait_sample(self, sample: int, timeout: float, check) -> None:
        if not self.wait_until(lambda: self.latest_sample >= sample, timeout, check):
            raise GraphError(f'the move did not finish within {timeout:.0f} s of wall time '
                             f'(reached sample {self.latest_sample} of {sample})')

    def wait_metrics(self, start_sample: int, timeout: float, check) -> dict:
        """Return the plant's metrics of the move that started at ``start_sample``."""
        if not self.wait_until(lambda: start_sample in self.move_metrics, timeout, check):
            raise GraphError(f'the plant published no metrics of the move within {timeout:.0f} '
                             's of its end')
        return self.move_metrics[start_sample]

    def state_step(self) -> int:
        """Plant samples between ground-truth samples (the plant's ground_truth_period)."""
        received = sorted(self.samples)
        return reduce(math.gcd, (b - a for a, b in zip(received, received[1:])), 0) or 1

    def latest_state(self) -> tuple:
        """[p, v, theta, omega] of the latest ground-truth sample received."""
        return self.samples[self.latest_sample][0]

    def counter(self, key: str) -> int:
        return sum(int(values[key]) for values in self.health.values() if key in values)

    def dropped_inputs(self) -> int:
        """Count the inputs the nodes dropped: malformed, non-finite, lost measurements."""
        return self.counter('dropped_inputs') + self.counter('lost_measurements')
