"""A node of this process in a context of its own, spun by a thread, that waits on its news.

The base of every rclpy client of the command line: the run's monitor, the service's watch,
the move, status and switch clients, the re-run's driver, the player, the link check.
"""

import math
from pathlib import Path
import sys
import threading
import time as wall

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.experimental import EventsExecutor

from crane_ros.messages import of_crane
from crane_ros.profiled_node import ProfiledNode
from crane_ros.runtime import spin_a_while

CHECK_S = 0.1       # how often a wait looks at the node processes, at the longest


def events_executor(context: rclpy.Context):
    """Return rclpy's C++ events executor for ``context``.

    It costs less CPU per message than the Python executors, and the monitor takes every
    ground-truth sample (at 2 kHz, with a SingleThreadedExecutor, it fell so far behind the
    plant that the plant's writes failed). It enables faulthandler on ``sys.stderr``, which
    must then be a real file: under pytest's capture or in a notebook it is not, so it gets
    the process's own stderr meanwhile.
    """
    stderr, sys.stderr = sys.stderr, sys.__stderr__
    try:
        return EventsExecutor(context=context)
    finally:
        sys.stderr = stderr


class SpunNode:
    """A node of this process in a context of its own, spun by a thread; waits on its news.

    A subclass creates its entities, then calls ``_start``. Callbacks call ``_notify`` when
    something changed; ``wait_until`` waits for a condition on what they stored, checking
    the node processes meanwhile.
    """

    def __init__(self, name: str, namespace: str = '', profile_dir: Path | None = None):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = ProfiledNode(name, namespace=namespace, context=self.context,
                                 profile_dir=profile_dir)
        self.executor = events_executor(self.context)
        self.executor.add_node(self.node)
        self.changed = threading.Condition()
        self.closing = False
        self.destroyed_first: list = []     # entities that hold the node (action clients)
        self.spinner = threading.Thread(target=self._spin, daemon=True)

    def _start(self) -> None:
        self.spinner.start()

    def _spin(self) -> None:
        while not self.closing:
            spin_a_while(self.executor, CHECK_S)      # sees ``closing`` this often

    def crane_statuses(self, message: DiagnosticArray) -> list:
        """Return the statuses of a /diagnostics message that are this node's crane's."""
        return [status for status in message.status
                if of_crane(status, self.node.get_namespace())]

    def _notify(self) -> None:
        with self.changed:
            self.changed.notify_all()

    def wait_until(self, done, timeout: float, check) -> bool:
        """Wait until ``done()``, checking the processes with ``check`` every CHECK_S meanwhile.

        ``done()`` is asked at every change the spin thread reports (a lockstep move's
        period boundaries come a hundred times a second); ``check`` (processes polled, the
        graph's node names listed) only every CHECK_S: called at each change it was half
        the CPU this process spent on a move, which the graph's nodes then lacked.
        """
        deadline = wall.monotonic() + timeout
        checked = -math.inf
        with self.changed:
            while not done():
                now = wall.monotonic()
                if now >= deadline:
                    return False
                if now - checked >= CHECK_S:
                    check()
                    checked = now
                self.changed.wait(min(CHECK_S, deadline - now))
        return True

    def wait_for(self, done, timeout: float) -> bool:
        """Wait until ``done()`` (True) or ``timeout`` seconds of wall time (False)."""
        return self.wait_until(done, timeout, lambda: None)

    def call(self, client, request, timeout: float):
        """Call the service of ``client`` (one of this node's); its response, None at timeout.

        The spin thread takes the response; the calling thread waits for it.
        """
        future = client.call_async(request)
        future.add_done_callback(lambda _: self._notify())
        if not self.wait_for(future.done, timeout):
            client.remove_pending_request(future)
            return None
        return future.result()

    def close(self) -> None:
        self.closing = True                  # the spin ends before the context does
        self.spinner.join()
        self.executor.shutdown()
        for entity in self.destroyed_first:     # else the node lives on, seen by the graph
            entity.destroy()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
