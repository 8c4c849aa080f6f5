"""The controller node's safety: a silent estimator stops the move, a stop signal brakes to rest.

A mixin of ``ControllerNode``: in realtime no estimate for ``estimate_timeout`` stops the
move, braking blind on the sim clock; at SIGINT or SIGTERM the node brakes the crane to rest
before it exits, so that the drive does not hold the last command until its own timeout.
"""

import time as wall

from diagnostic_msgs.msg import DiagnosticStatus

from crane_core.move import Command

BRAKE_SETTLE_S = 2.0       # at a stop signal: the braking may take this long beyond v / a_max


class ControllerSupervision:
    """The stale-estimate watch and the stop at exit of the controller node."""

    def _watch_estimates(self) -> None:
        """Realtime: no estimate for estimate_timeout stops the move (braking, blind).

        A tick that fell due during a long callback (planning a move) can be served before
        the estimates that queued meanwhile: silent at two ticks in a row. While silent,
        the braking commands come from here, at the instants of the sim clock.
        """
        if self.move is None or self.estimate is None:
            return
        sample, state, received = self.estimate
        silent_s = wall.perf_counter() - received
        self.stale_ticks = self.stale_ticks + 1 if silent_s > self.estimate_timeout else 0
        if self.stale_ticks == 2:
            self.move.stop(f'stale estimate: none received for {silent_s:.3f} s',
                           self._commanded_speed(state[1]), blind=True)
            self._publish_health(self.clock.stamp(sample), DiagnosticStatus.ERROR,
                                 f'safe stop: {self.move.stop_reason}',
                                 {'controller_type': self.controller_type})
        if self.stale_ticks >= 2:
            now = self._now()
            if now >= self.next_instant - self._lead():
                instant = max(self.next_instant, self.move.next_instant(now)
                              - self.move.samples_per_command + self._lead())
                self._command(instant, state, instant, wall.perf_counter())

    def before_exit(self, executor) -> None:
        """Bring the crane to rest before the node goes, within a bounded time.

        Without it the drive holds the last command until its own command timeout. The
        move is stopped and the node spins until the braking has the trolley at rest; in
        realtime a last zero command, for the instant the braking ends at, then keeps the
        drive from holding the braking one. A goal still running is aborted, saying so.
        """
        if self.move is not None and self.estimate is not None:
            self._brake_to_rest(executor)
        if self.goal is not None:
            self.waiting = None
            self._end_goal('aborted', 'the controller was stopped (SIGINT or SIGTERM)',
                           self.estimate[0] if self.estimate else 0)
            executor.spin_once(timeout_sec=0.0)         # the execute callback sends it

    def _brake_to_rest(self, executor) -> None:
        speed = self.estimate[1][1]
        self.move.stop('a stop signal (SIGINT or SIGTERM) came', speed)
        deadline = wall.monotonic() + abs(speed) / self.config.limits.a_max + BRAKE_SETTLE_S
        while not self.move.stopping.at_rest and wall.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if self.mode == 'realtime' and self.published:
            # for the instant at which the last braking command has the trolley at rest
            rest = max(self.published) + self.move.samples_per_command
            self._publish_command(self.clock.stamp(rest), Command('acceleration', 0.0, 0.0, 0.0))
        if not self.move.stopping.at_rest:
            self.get_logger().error('exiting before the braking brought the crane to rest')

    def _commanded_speed(self, estimated: float) -> float:
        """Return the speed the move's commands so far asked of the drive (its reference).

        ``estimated`` before the move's first command.
        """
        if self.speed_reference is None or self.speed_reference[0] is not self.move:
            return estimated
        return self.speed_reference[1].speed
