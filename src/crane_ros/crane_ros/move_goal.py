"""A MoveTrolley goal as the controller runs it: feedback, its own metrics, its one result.

The action's rejection carries no text, so every answer is also a ``goal/status``
(``messages.rejected_status``, ``accepted_status``): a client matches its own by the goal's
UUID (``hardware_id``), or, for a goal refused before it had one, by its target and duration.
"""

import json
import math

from crane_interfaces.action import MoveTrolley
from diagnostic_msgs.msg import KeyValue
from rclpy.action import ActionServer

from crane_core.metrics import EstimatedMoveMetrics
from crane_core.move import Move


def goal_id(handle) -> str:
    """Return the UUID of a goal handle (server's or client's) as 32 hex digits."""
    return bytes(handle.goal_id.uuid).hex()


class EndedGoalServer(ActionServer):
    """An action server whose goals' execute callback runs once each goal has ended.

    A goal is EXECUTING from its acceptance (``handle.execute()``), as with any server; only
    rclpy's task that sends the result is made at the goal's end (``finish``), when the result
    is known. A task awaiting a Future is resumed by polling in rclpy 7.1 (Jazzy): with one
    pending, the events executor's spin_once returns at once, and the node spun a core at
    100 % for as long as a goal ran (rclpy issue 1405; test_move_action counts the spins),
    which on a 2-core machine was half the CPU the graph had.
    """

    def __init__(self, node, action_type, action_name: str, **callbacks):
        super().__init__(node, action_type, action_name, execute_callback=self._result_of,
                         **callbacks)
        self._results: dict[str, object] = {}     # goal -> its result, until it is sent

    def notify_execute(self, goal_handle, execute_callback) -> None:
        """Make no task at ``goal_handle.execute()``: ``finish`` makes it."""

    def finish(self, goal_handle, result) -> None:
        """Send the ended goal's ``result`` (its terminal state is set already)."""
        self._results[goal_id(goal_handle)] = result
        super().notify_execute(goal_handle, None)

    def _result_of(self, goal_handle):
        return self._results.pop(goal_id(goal_handle))


class GoalRun:
    """One accepted goal: its handle, the move's metrics as estimated, its feedback."""

    def __init__(self, handle, requested_start: int | None = None):
        self.handle = handle
        self.requested_start = requested_start  # the sample the goal asks to start at
        self.id = goal_id(handle)
        self.metrics: EstimatedMoveMetrics | None = None     # from the move's start
        self.start_sample = -1
        self.finish_sample = math.inf       # the end of the hold after T
        self.rest_sample: int | None = None     # a stopped move is at rest from there
        self.fed_sample = -1                # the estimate the latest feedback was of

    def started(self, move: Move, alpha: float) -> None:
        """Take the move that runs the goal: metrics from its start to the end of its hold."""
        config = move.config
        self.start_sample = move.start_sample
        self.finish_sample = move.start_sample + round(
            (config.task.T + config.metrics.hold_window) / config.timing.t_0)
        # on the estimator's grid (in lockstep it estimates at the command instants only,
        # and the estimates between are interpolated): a realtime move's start is off it
        self.metrics = EstimatedMoveMetrics(config, alpha, move.start_sample, round(
            config.sensing.period / config.timing.t_0))

    def feedback(self, sample: int, time: float, state, controller: str,
                 softened: bool) -> None:
        """Publish a period's feedback: time since the start [s], estimated p, v, theta.

        Once per estimate: the move's first two commands (prepared ahead) come from one.
        """
        if sample <= self.fed_sample:
            return
        self.fed_sample = sample
        self.handle.publish_feedback(MoveTrolley.Feedback(
            time=time, position=float(state[0]), velocity=float(state[1]),
            swing=float(state[2]), controller=controller, softened=softened))

    def end(self, outcome: str, reason: str, metrics: dict) -> MoveTrolley.Result:
        """Set the goal's terminal state (``succeeded``, ``aborted``, ``canceled``); its result."""
        {'succeeded': self.handle.succeed, 'aborted': self.handle.abort,
         'canceled': self.handle.canceled}[outcome]()
        return MoveTrolley.Result(
            success=outcome == 'succeeded', reason=reason, start_sample=self.start_sample,
            metrics=[KeyValue(key=key, value=json.dumps(value))
                     for key, value in metrics.items()])
