"""The client side of the controller's ``move_trolley`` action, for a node spun by a thread.

An action's rejection carries no reason, so the controller also answers every goal on
``goal/status``: the client takes the answer to its goal there (``messages.answers``: the
goal's UUID, or, refused before it had one, its target and duration), among the statuses
that came after it sent the goal. Used by the run's monitor and by ``./crane move``.
"""

from collections import deque

from builtin_interfaces.msg import Time
from crane_interfaces.action import MoveTrolley
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile

from crane_bringup.errors import GraphError
from crane_ros.messages import accepted_move, AcceptedMove, answers
from crane_ros.move_goal import goal_id

STATUSES_KEPT = 32      # the latest goal/status answers looked through for one's own


class GoalClient:
    """Sends MoveTrolley goals through ``spun`` (a SpunNode, made before its spin starts)."""

    def __init__(self, spun, status_qos: QoSProfile):
        self.spun = spun
        self.action = ActionClient(spun.node, MoveTrolley, 'move_trolley')
        spun.destroyed_first.append(self.action)
        self.statuses: deque[tuple[int, DiagnosticStatus]] = deque(maxlen=STATUSES_KEPT)
        self.received = 0                   # goal/status messages so far
        self.handle = None                  # of the latest accepted goal
        self.result = None                  # its result future
        spun.node.create_subscription(DiagnosticStatus, 'goal/status', self._on_status,
                                      status_qos)

    def _on_status(self, message: DiagnosticStatus) -> None:
        self.statuses.append((self.received, message))
        self.received += 1
        self.spun._notify()

    def _wait(self, future, timeout: float, check, what: str):
        future.add_done_callback(lambda _: self.spun._notify())
        if not self.spun.wait_until(future.done, timeout, check):
            raise GraphError(f'the controller did not answer {what} within {timeout:.0f} s')
        return future.result()

    def wait_server(self, timeout: float, check) -> None:
        """Wait for the controller's action server (GraphError naming it if none comes)."""
        if not self.spun.wait_until(self.action.server_is_ready, timeout, check):
            raise GraphError(f'no move_trolley action server (crane_controller) within '
                             f'{timeout:.0f} s in namespace {self.spun.node.get_namespace()!r}')

    def request(self, target: float, duration: float, timeout: float, check, feedback=None,
                start: Time | None = None):
        """Send the goal; return its handle once the controller accepted or refused it.

        ``start``: the instant the move is to start (realtime), else as soon as it is ready.
        An accepted goal's handle and result future are kept (``handle``, ``result``).
        """
        self.wait_server(timeout, check)
        handle = self._wait(self.action.send_goal_async(
            MoveTrolley.Goal(target_position=float(target), duration=float(duration),
                             start=start or Time()),
            feedback_callback=feedback), timeout, check, 'the goal')
        if handle.accepted:
            self.handle, self.result = handle, handle.get_result_async()
            self.result.add_done_callback(lambda _: self.spun._notify())
        return handle

    def answer(self, target: float, duration: float, timeout: float, check,
               feedback=None, start: Time | None = None) -> DiagnosticStatus:
        """Send the goal; return the controller's answer to it on goal/status.

        OK: accepted, the move announced (``accepted_move``); ERROR: refused with the reason.
        """
        sent = self.received
        handle = self.request(target, duration, timeout, check, feedback, start)
        uuid = goal_id(handle) if handle.accepted else ''

        def status():
            return next((message for index, message in reversed(self.statuses)
                         if index >= sent and answers(message, uuid, target, duration)), None)
        if not self.spun.wait_until(lambda: status() is not None, timeout, check):
            raise GraphError('the controller did not say on goal/status why it '
                             f'{"accepted" if handle.accepted else "refused"} the goal')
        return status()

    def accepted_since(self, sent: int, target: float, duration: float) -> AcceptedMove | None:
        """Return the move to ``target`` in ``duration`` accepted on goal/status, if any.

        Among the statuses from the ``sent``-th on (``received`` before the goal went out):
        a goal another client sent (``./crane move``), whose answer this client only sees.
        """
        for index, message in reversed(self.statuses):
            move = accepted_move(message) if index >= sent else None
            if move is not None and (move.target, move.duration) == (target, duration):
                return move
        return None

    def send(self, target: float, duration: float, timeout: float, check,
             feedback=None, start: Time | None = None) -> AcceptedMove:
        """Send the goal; return its move (GraphError with the reason if it was refused)."""
        status = self.answer(target, duration, timeout, check, feedback, start)
        move = accepted_move(status)
        if move is None:
            raise GraphError(status.message)
        return move

    def wait_result(self, timeout: float, check):
        """Return the latest accepted goal's result (MoveTrolley.Result) and its status."""
        response = self._wait(self.result, timeout, check, 'with the result of the goal')
        return response.result, response.status

    def cancel(self, timeout: float, check) -> None:
        """Ask the controller to cancel the latest accepted goal (its result follows)."""
        self._wait(self.handle.cancel_goal_async(), timeout, check, 'the cancel')
