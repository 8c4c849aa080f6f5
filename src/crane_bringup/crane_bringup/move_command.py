"""``./crane move --to P --in T``: one MoveTrolley goal to a running crane, with its progress.

The goal goes to ``move_trolley`` of the crane's controller (in ``--namespace``) on the
shell's ROS_DOMAIN_ID (ROS's default when unset), as any ROS client would find it. A refused
goal prints the controller's reason; an accepted one shows a progress bar from the feedback on
stderr (one line a second of move time, plain text, where stderr is not a terminal), then the
result: its reason and the move's metrics. Ctrl-C cancels the goal and waits for the
crane to be at rest (the cancel's result).
"""

import json
import sys

from rclpy.qos import QoSProfile, ReliabilityPolicy

from crane_bringup.errors import GraphError
from crane_bringup.goal_client import GoalClient
from crane_bringup.spun_node import SpunNode

SERVER_WAIT_S = 5.0         # for the controller's action server to be found
SILENCE_S = 5.0             # a move whose controller sends nothing for this long has failed
BAR_WIDTH = 24
# volatile: only answers published after this client joined are its own
ANSWER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class MoveClient(SpunNode):
    """The client's node: the action client and the latest feedback."""

    def __init__(self, namespace: str = ''):
        super().__init__('crane_move', namespace)
        self.goals = GoalClient(self, ANSWER_QOS)
        self.feedback = None              # MoveTrolley.Feedback, the latest
        self.feedbacks = 0
        self._start()

    def on_feedback(self, message) -> None:
        self.feedback = message.feedback
        self.feedbacks += 1
        self._notify()


def no_processes() -> None:
    """Check nothing: this program starts no processes to watch while it waits."""


def progress_line(feedback, duration: float) -> str:
    """One line of progress: time / T as a bar, estimated position and swing."""
    fraction = min(1.0, max(0.0, feedback.time / duration))
    bar = '#' * round(BAR_WIDTH * fraction)
    softened = ', softened' if feedback.softened else ''
    return (f'[{bar:<{BAR_WIDTH}}] {max(0.0, feedback.time):5.1f} / {duration:g} s  '
            f'p = {feedback.position:+.4f} m  swing {feedback.swing:+.4f} rad  '
            f'({feedback.controller}{softened})')


class Progress:
    """Shows the feedback on ``stream``: redrawn in a terminal, else a line a second."""

    def __init__(self, stream, duration: float):
        self.stream, self.duration = stream, duration
        self.terminal = stream.isatty()
        self.shown_second = None

    def show(self, feedback) -> None:
        line = progress_line(feedback, self.duration)
        if self.terminal:
            self.stream.write(f'\r{line}')
        elif int(feedback.time) != self.shown_second:
            self.shown_second = int(feedback.time)
            self.stream.write(f'{line}\n')
        self.stream.flush()

    def end(self) -> None:
        if self.terminal:
            self.stream.write('\n')


def follow(client: MoveClient, progress: Progress):
    """Show the feedback until the result comes; GraphError if the controller goes silent."""
    goals, shown = client.goals, client.feedbacks
    while not goals.result.done():
        if not client.wait_for(lambda: goals.result.done() or client.feedbacks != shown,
                               SILENCE_S):
            raise GraphError(f'the controller sent neither feedback nor a result for '
                             f'{SILENCE_S:g} s')
        if client.feedbacks != shown:
            shown = client.feedbacks
            progress.show(client.feedback)
    return goals.wait_result(SILENCE_S, no_processes)


def move(target: float, duration: float, namespace: str = '', out=sys.stdout,
         err=sys.stderr) -> int:
    """Move the crane to ``target`` [m] in ``duration`` [s]; the exit status.

    0 on success; 1 refused, failed or no controller found (the reason on stderr); 130 when
    cancelled by Ctrl-C, once the crane is at rest.
    """
    client = MoveClient(namespace)
    progress = Progress(err, duration)
    try:
        try:
            client.goals.wait_server(SERVER_WAIT_S, no_processes)
            client.goals.send(target, duration, SERVER_WAIT_S, no_processes, client.on_feedback)
            try:
                result, _ = follow(client, progress)
                cancelled = False
            except KeyboardInterrupt:
                progress.end()
                print('crane: cancelling: the crane brakes to rest', file=err, flush=True)
                client.goals.cancel(SERVER_WAIT_S, no_processes)
                result, _ = follow(client, progress)
                cancelled = True
        except GraphError as error:
            progress.end()
            print(f'crane: {error}', file=err)
            return 1
        progress.end()
        for item in result.metrics:
            print(f'  {item.key:<25} {json.loads(item.value)}', file=out)
        print(f'crane: {"done" if result.success else "the move failed"}: {result.reason}',
              file=out if result.success else err)
        return 130 if cancelled else 0 if result.success else 1
    finally:
        client.close()
