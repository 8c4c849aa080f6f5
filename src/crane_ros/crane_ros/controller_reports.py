"""What the controller node reports: the plan, each period's health, and the idle report.

A mixin of ``ControllerNode`` (its counters, ``move``, ``estimate``), apart from the
commands' loop: the ``plan`` topic and ``/diagnostics``, whose ``instant`` and
``estimate_sample`` say which estimate each command came from (a realtime re-run feeds it).
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from crane_ros.controller_goals import CANCELLED
from crane_ros.messages import JOINTS, node_status


class ControllerReports:
    """The controller node's ``plan`` and ``/diagnostics`` messages."""

    def _publish_plan(self, stamp) -> None:
        plan = self.move.controller.plan
        if plan is None or self.plan_publisher.get_subscription_count() == 0:
            return                                   # nobody listens: spare the period
        states, moves = plan
        message = JointTrajectory()
        message.header.stamp = stamp
        message.joint_names = JOINTS
        t_c = self.config.timing.t_c
        for index, (p, v, theta, omega) in enumerate(states):
            point = JointTrajectoryPoint(positions=[p, theta], velocities=[v, omega])
            if index < len(moves):
                point.accelerations = [float(moves[index]), 0.0]
            seconds = index * t_c
            point.time_from_start.sec = int(seconds)
            point.time_from_start.nanosec = round((seconds - int(seconds)) * 1e9)
            message.points.append(point)
        self.plan_publisher.publish(message)

    def _publish_step_health(self, stamp, instant: int) -> bool:
        """Publish the period's health on /diagnostics; return whether it was softened.

        With the command's instant and the sample of the estimate it came from (the latest:
        every command is computed from it), which a realtime re-run feeds again.
        """
        reports = self.move.controller.reports
        report = reports[-1] if reports and self.move.stopping is None else None
        if report is not None and report.softened:
            self.softened_periods += 1
        if report is not None and report.bound_reached:
            self.bound_periods += 1
        level = DiagnosticStatus.ERROR if self.move.stop_reason else (
            DiagnosticStatus.WARN if report is not None and report.softened
            else DiagnosticStatus.OK)
        message = (f'safe stop: {self.move.stop_reason}' if self.move.stop_reason
                   else f'{self.controller_type} running')
        values = {'controller_type': self.controller_type,
                  'softened_periods': self.softened_periods,
                  'bound_periods': self.bound_periods,
                  'deadline_misses': self.deadline_misses,
                  'dropped_inputs': self.dropped_inputs,
                  'rejected_goals': self.rejected_goals,
                  'latency_ms': f'{self.latency_ms:.4f}',
                  'instant': instant, 'estimate_sample': self.estimate[0],
                  'sent_ns': self.sent_ns}
        if report is not None:
            values.update(solver_status=report.status, iterations=report.iterations,
                          solve_time_ms=f'{1e3 * report.solve_time_s:.4f}')
        self._publish_health(stamp, level, message, values)
        return report is not None and report.softened

    def _report_health(self) -> None:
        """Say, while no move runs, the counters and the latest estimate's sample (if any).

        A goal is decided on that estimate: a re-run sends its goal once it is the one due.
        A move that was stopped (but by a cancel) stays an ERROR, with its reason, until the
        next goal.
        """
        if not self._moving():
            # every counter, as in a period's report: a reader keeps a node's latest values,
            # and the move's counts must not vanish once the move is over
            values = {'softened_periods': self.softened_periods,
                      'bound_periods': self.bound_periods,
                      'deadline_misses': self.deadline_misses,
                      'dropped_inputs': self.dropped_inputs, 'rejected_goals': self.rejected_goals}
            if self.estimate is not None:
                values['estimate_sample'] = self.estimate[0]
            stopped = self.move.stop_reason if self.move is not None else None
            stopped = None if stopped == CANCELLED else stopped
            self._publish_health(
                self.clock.stamp(0), DiagnosticStatus.ERROR if stopped else DiagnosticStatus.OK,
                f'safe stop: {stopped} (at rest; the next goal clears it)' if stopped else 'idle',
                values)

    def _publish_health(self, stamp, level: bytes, message: str, values: dict) -> None:
        array = DiagnosticArray()
        array.header.stamp = stamp
        array.status.append(node_status(self, level, message, values))
        self.diagnostics.publish(array)
