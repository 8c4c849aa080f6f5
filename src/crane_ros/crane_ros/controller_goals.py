"""The controller node's goals: accepted or refused with the reason, started, cancelled, ended.

A mixin of ``ControllerNode`` (its state: ``goal``, ``waiting``, ``starting``, ``move``,
``estimate``): the action server's callbacks and what starts and ends a goal's move, apart
from the commands' loop, so that each concern reads on its own.

A goal the controller cannot do within the limits, or one during a move, is rejected with the
reason on ``goal/status`` (``start_controller`` on the latest estimate) and the crane stays
where it is. In lockstep a later move is decided on the estimate of the next instant the plant
waits at: should it fail there, the goal is aborted with the reason. A cancel stops the move
(braking within a_max) and the result comes once the crane is at rest.
"""

import math
import time as wall

from rclpy.action import CancelResponse, GoalResponse

from crane_core.config import CraneConfig
from crane_core.controller import config_for_goal, InfeasibleTaskError
from crane_core.move import Move
from crane_core.registry import start_controller
from crane_ros.messages import accepted_status, AcceptedMove, rejected_status
from crane_ros.move_goal import GoalRun
from crane_ros.runtime import MeasuredParameters

CANCELLED = 'cancelled by the client'     # a stop a client asked for: no fault


def start_lead(config: CraneConfig, controller) -> int:
    """Return the plant samples by which a realtime move's first command is prepared ahead."""
    return round(controller.period / config.timing.t_0) if config.timing.prepare_ahead else 0


class GoalHandling:
    """Goal requests, acceptance, cancel, start and end of the controller node's moves."""

    def _on_goal_request(self, goal) -> GoalResponse:
        """Accept a goal the crane can do from the latest estimate; else say why, and refuse.

        A goal that cannot start at the latest estimate (lockstep: not an instant the plant
        waits at; or no estimate came yet) is decided again where it starts
        (``_start_waiting``).
        """
        target, duration = goal.target_position, goal.duration
        try:
            if self.goal is not None:
                raise InfeasibleTaskError(
                    'a move is running' if self._moving() else 'the last move is holding: '
                    'its result comes at the end of metrics.hold_window after T')
            config = config_for_goal(self.config, target, duration)
            controller = None               # decided on the first estimate, if none came yet
            if self.estimate is not None:
                sample, state, _ = self.estimate
                controller = start_controller(self.controller_type, config, self.alpha, state)
            requested = self._requested_start(goal, config, controller)
        except (InfeasibleTaskError, ValueError) as error:
            self._reject(str(error), target, duration)
            return GoalResponse.REJECT
        now = controller is not None and self._can_start_at(sample)
        self.starting = (config, controller if now else None, requested)
        return GoalResponse.ACCEPT

    def _requested_start(self, goal, config: CraneConfig, controller) -> int | None:
        """Return the sample the goal asks its move to start at; None: as soon as it is ready.

        Realtime only (a lockstep move starts at the instant the plant waits at), from the
        latest estimate plus the lead to 1 s ahead of the clock (InfeasibleTaskError if not):
        a re-run of a recorded move starts it where it started.
        """
        requested = self.clock.sample(goal.start)
        if requested == 0:
            return None
        if self.mode != 'realtime' or controller is None:
            raise InfeasibleTaskError('a start time is taken in realtime only, once an '
                                      'estimate came')
        t_0 = config.timing.t_0
        earliest = max(self.estimate[0], self.clock_at_estimate) + start_lead(config,
                                                                              controller)
        if requested < earliest or self.stamp_impossible(requested, self.clock):
            raise InfeasibleTaskError(
                f'the goal asks to start at {requested * t_0:.4f} s: it must be from '
                f'{earliest * t_0:.4f} s (the latest estimate plus a period) to 1 s ahead')
        return requested

    def _reject(self, reason: str, target: float, duration: float, goal_id: str = '') -> None:
        self.status_publisher.publish(rejected_status(self.get_name(), reason, target, duration,
                                                      goal_id))
        self.get_logger().error(f'goal rejected: {reason}')
        self.rejected_goals += 1

    def _on_accepted(self, handle) -> None:
        """Start the accepted goal's move now, or (lockstep) at the next instant it can."""
        (config, controller, requested), self.starting = self.starting, None
        self.goal = GoalRun(handle, requested)
        handle.execute()
        if controller is None:
            self.waiting = config
        else:
            self._start(config, controller, *self.estimate)

    def _on_cancel(self, handle) -> CancelResponse:
        """Stop the goal's move (braking within a_max); its result comes once at rest."""
        if self.goal is not None and self.goal.handle is handle and self.waiting is None:
            self.move.stop(CANCELLED, self.estimate[1][1])
        return CancelResponse.ACCEPT

    def _start_waiting(self, sample: int, state, received: float) -> None:
        """Start the waiting goal at ``sample`` (lockstep: an instant the plant waits at)."""
        config, self.waiting = self.waiting, None
        if self.goal.handle.is_cancel_requested:
            self._end_goal('canceled', 'cancelled before the move started', sample)
            return
        try:
            controller = start_controller(self.controller_type, config, self.alpha, state)
        except (InfeasibleTaskError, ValueError) as error:
            self._reject(str(error), config.task.p_d, config.task.T, self.goal.id)
            self._end_goal('aborted', f'goal rejected: {error}', sample)
            return
        self._start(config, controller, sample, state, received)

    def _start(self, config: CraneConfig, controller, sample: int, state,
               received: float) -> None:
        """Start the goal's move from the estimate of ``sample`` and announce it."""
        start = sample                  # lockstep: the plant waits there (_can_start_at)
        if self.mode == 'realtime' and self.goal.requested_start is not None:
            start = self.goal.requested_start
        elif self.mode == 'realtime':
            # the move starts once its plan is ready, a period ahead, so that its first command
            # is at the drive on time too: from the later of the estimate's sample and the sim
            # clock when the estimate came, plus the wall time since (the clock this node has
            # stands still while the plan is made: /clock waits behind it; and the first
            # estimates after discovery can come late)
            waited = math.ceil((wall.perf_counter() - received) / config.timing.t_0)
            start = max(sample, self.clock_at_estimate) + waited + start_lead(config,
                                                                              controller)
        self.move = Move(config, controller, start, commanded=self.commanded)
        self.parameters = MeasuredParameters(self.config)
        self.next_instant = start
        self.reported_stop = None
        self.goal.started(self.move, self.alpha)
        self.status_publisher.publish(accepted_status(
            self.get_name(), f'goal accepted: p_d = {config.task.p_d} m in T = '
            f'{config.task.T} s by {self.controller_type}',
            AcceptedMove(start, config.task.p_d, config.task.T, self.alpha), self.goal.id))
        if self.mode == 'lockstep':
            self._catch_up(sample, state, received)
        else:
            self._command(start, state, start, received)
            self.handled_estimate = sample

    def _catch_up(self, sample: int, state, received: float) -> None:
        """Lockstep: command the instant ``sample`` the plant waits at, and prepare the next.

        The move's first instant, or one left unsent for a goal that was then rejected: its
        command comes from the state at the instant itself, and, prepared ahead, the next
        one from the same state predicted.
        """
        self._command(sample, state, sample, received)
        if self.move.prepare_ahead:
            self._command(self.next_instant, state, sample, received)
        self.handled_estimate = sample

    def _samples_per_instant(self) -> int:
        """Plant samples between two command instants of the lockstep plant."""
        return round(self.command_period / self.config.timing.t_0)

    def _can_start_at(self, sample: int) -> bool:
        """Say whether a move can be decided on the estimate of ``sample``.

        In lockstep it must be an instant the plant waits at: every multiple of its command
        period, until it has the command stamped with it. After a move the last controller
        holds the crane, a command an instant. A goal that comes once the instant of the
        latest estimate was answered (prepared ahead, always: its command was sent an instant
        before) waits for the next instant left unanswered (``_on_estimate`` leaves it so, for
        the goal), so that a later move starts as a first one does. Started at the answered
        instant, its first command came too late for the plant, which had applied the
        holding one instead (an open-loop profile then missed its target by 6 mm); started
        between instants (ideal sensing estimates every sensor period), the plant waited for
        a command that never came.
        """
        if self.mode != 'lockstep':
            return True
        return sample % self._samples_per_instant() == 0 and sample not in self.published

    def _end_goal_if_due(self, instant: int, observed_at: int) -> None:
        """End the goal at the end of its hold, or, stopped, once the crane is at rest.

        Success is the estimate within the goal tolerances of p_d ``settle_time`` after T
        (``EstimatedMoveMetrics.goal_reached``); the terminal constraints (29) at T are in the
        metrics (``terminal_met``).
        """
        move, goal = self.move, self.goal
        if move.stopping is not None:
            if goal.rest_sample is None and move.stopping.at_rest:
                goal.rest_sample = instant + move.samples_per_command
            if goal.rest_sample is not None and observed_at >= goal.rest_sample:
                self._end_goal('canceled' if goal.handle.is_cancel_requested else 'aborted',
                               f'stopped at rest: {move.stop_reason}', observed_at)
        elif observed_at >= goal.finish_sample:
            metrics = goal.metrics.metrics(goal.finish_sample)
            reached, state = goal.metrics.goal_reached()
            tolerances = self.config.metrics
            judged = (f'at T + {min(tolerances.settle_time, tolerances.hold_window):g} s'
                      + (f': p = {state[0]:.6g} m, swing {state[2]:.3g} rad' if state else
                         ': no estimate') + f' (goal tolerances '
                      f'{tolerances.goal_position_tolerance:g} m, '
                      f'{tolerances.goal_swing_tolerance:g} rad); terminal constraints at T '
                      f'{"met" if metrics.get("terminal_met") else "missed"} (estimated)')
            self._end_goal('succeeded' if reached else 'aborted',
                           ('arrived ' if reached else 'missed: ') + judged,
                           goal.finish_sample, metrics)

    def _end_goal(self, outcome: str, reason: str, end_sample: int,
                  metrics: dict | None = None) -> None:
        goal, self.goal = self.goal, None
        if metrics is None:
            metrics = goal.metrics.metrics(end_sample) if goal.metrics is not None else {}
        self.action_server.finish(goal.handle, goal.end(outcome, reason, metrics))
        self.get_logger().info(f'goal {outcome}: {reason}')
