"""The controller node: one crane_core controller, chosen by ``controller_type``, run as a Move.

Subscribes ``estimate`` (sensor_msgs/JointState) and serves the action ``move_trolley``
(crane_interfaces/MoveTrolley: target p_d [m], duration T [s]; feedback every period; the
result at the end of the hold after T, with the move's metrics from the estimates).
Publishes ``cmd/accel`` (geometry_msgs/AccelStamped), ``cmd/force``
(geometry_msgs/WrenchStamped) and ``cmd/velocity`` (geometry_msgs/TwistStamped, for
velocity-mode drives: twist.linear.x the speed reference for the END of the command's
interval, ``SpeedReference``) every controller period, ``plan`` (JointTrajectory, the MPC's
predicted states), ``goal/status`` (diagnostic_msgs/DiagnosticStatus: OK accepted with the
move's start, target, duration and alpha; ERROR rejected with the reason; ``hardware_id`` the
goal's UUID) and health on ``/diagnostics``: with each command, its ``instant`` and the
``estimate_sample`` it was computed from (plant samples), so that a bag says which estimate
each command came from (a realtime re-run feeds that one); while no move runs, every second,
the latest estimate's ``estimate_sample``.

A goal the controller cannot do within the limits, or one during a move, is rejected with the
reason on ``goal/status`` (``start_controller`` on the latest estimate) and the crane stays
where it is. In lockstep a later move is decided on the estimate of the next instant the plant
waits at: should it fail there, the goal is aborted with the reason. A cancel stops the move
(braking within a_max) and the result comes once the crane is at rest. The move itself is a
``crane_core.move.Move``: commands limited, the move stopped (braked to rest within a_max)
when the crane leaves the limits or the controller fails. ``controller_type``, ``alpha`` and
the config's tunables (``limits.a_max``, gains, ...), checked by its rules, may change while
no move runs (for the next goal). Commands are stamped with the instant they are for. With
``timing.prepare_ahead`` the command for an instant is computed from the first estimate at or
after the instant before it, predicted to its instant (the Move does it), so that it is at the
drive before its instant; otherwise (the paper's zero-delay setting) from the first estimate
at or after its own instant. In ``lockstep`` mode those are the estimates stamped at command
instants; in ``realtime`` mode an instant whose estimate comes too late is skipped and
counted as a deadline miss, and no estimate received for ``estimate_timeout`` (steady time)
stops the move too: it brakes blind, on the sim clock. A lockstep plant steps one
``command_period`` at a time, fixed at its start, so a switch to a controller of another
period is rejected with the reason. At SIGINT or SIGTERM the node brings the crane to rest
before it exits. The reason of a stop is an ERROR on ``/diagnostics``.
"""

import math
import time as wall

from crane_interfaces.action import MoveTrolley
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, TwistStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from crane_core.command_limits import SpeedReference
from crane_core.config import ConfigError, CraneConfig
from crane_core.controller import config_for_goal, InfeasibleTaskError
from crane_core.move import Command, Move
from crane_core.prediction import CommandedAccelerations
from crane_core.registry import CONTROLLER_NAMES, make_controller, start_controller
from crane_ros.messages import (accepted_status, AcceptedMove, full_state, JOINTS, LATCHED_QOS,
                                NEWEST_QOS, rejected_status, RELIABLE_QOS, SampleClock)
from crane_ros.move_goal import goal_id, GoalRun
from crane_ros.runtime import (ConfigParameters, CraneNode, declare, main_for,
                               MeasuredParameters, steady_clock)

CANCELLED = 'cancelled by the client'     # a stop a client asked for: no fault
BRAKE_SETTLE_S = 2.0       # at a stop signal: the braking may take this long beyond v / a_max


def start_lead(config: CraneConfig, controller) -> int:
    """Return the plant samples by which a realtime move's first command is prepared ahead."""
    return round(controller.period / config.timing.t_0) if config.timing.prepare_ahead else 0


class ControllerNode(CraneNode):
    NAME = 'crane_controller'

    def __init__(self):
        super().__init__(self.NAME)
        self.tunables = ConfigParameters(self)       # limits, gains, MPC settings
        self.config = self.tunables.config
        self.controller_type = declare(self, 'controller_type', 'mpc')
        self.alpha = declare(self, 'alpha', self.config.mpc.alpha)
        self.estimate_timeout = declare(self, 'estimate_timeout', 0.3)
        self.mode = declare(self, 'mode', 'lockstep')
        self.command_period = declare(self, 'command_period',
                                      make_controller(self.controller_type, self.config).period)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.clock = SampleClock(self.config.timing.t_0)
        self.move: Move | None = None
        self.parameters = MeasuredParameters(self.config)
        self.next_instant = 0           # plant sample of the next command to compute
        self.handled_estimate = -1      # sample of the latest estimate a command came from
        self.commanded = CommandedAccelerations(self.config.timing.t_0, self.config.plant)
        self.published: dict[int, tuple] = {}       # the latest commands sent, by instant
        self.estimate: tuple[int, tuple, float] | None = None   # (sample, state, wall s)
        self.clock_at_estimate = 0      # the sim clock's sample when it came
        self.stale_ticks = 0            # realtime: ticks in a row with no recent estimate
        self.goal: GoalRun | None = None        # the accepted goal whose result is due
        self.waiting: CraneConfig | None = None     # lockstep: its task, to start at an instant
        self.starting: tuple | None = None      # (task, controller or None) of a goal accepted
        self.reported_stop: str | None = None
        self.dropped_inputs = 0
        self.rejected_goals = 0
        self.deadline_misses = 0
        self.softened_periods = 0
        self.bound_periods = 0          # periods whose solver work reached its bound
        self.latency_ms = 0.0           # of the latest command: estimate in, command out
        self.sent_ns = 0                # host clock [ns] when the latest command was published
        self.accel_publisher = self.create_publisher(AccelStamped, 'cmd/accel', RELIABLE_QOS)
        self.force_publisher = self.create_publisher(WrenchStamped, 'cmd/force', RELIABLE_QOS)
        self.velocity_publisher = self.create_publisher(TwistStamped, 'cmd/velocity',
                                                        RELIABLE_QOS)
        self.speed_reference: tuple[Move, SpeedReference] | None = None    # of the move
        self.plan_publisher = self.create_publisher(JointTrajectory, 'plan', RELIABLE_QOS)
        self.status_publisher = self.create_publisher(DiagnosticStatus, 'goal/status',
                                                      LATCHED_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE_QOS)
        # realtime commands use the newest estimate only: after a long callback (planning a
        # move) the next delivery is then the newest, not the oldest of a queue
        self.create_subscription(JointState, 'estimate', self._on_estimate,
                                 NEWEST_QOS if self.mode == 'realtime' else RELIABLE_QOS)
        self.results: dict[str, GoalRun] = {}   # goals whose execute callback has yet to run
        self.action_server = ActionServer(
            self, MoveTrolley, 'move_trolley', execute_callback=self._execute,
            goal_callback=self._on_goal_request, handle_accepted_callback=self._on_accepted,
            cancel_callback=self._on_cancel)
        if self.mode == 'realtime':
            # on the steady clock: a dead plant freezes sim time
            self.create_timer(self.config.timing.t_c, self._watch_estimates,
                              clock=steady_clock())
        self.create_timer(1.0, self._report_health, clock=steady_clock())

    # -- parameters and goals --------------------------------------------------------------
    def _moving(self) -> bool:
        """Whether a move runs: waiting to start, before its T, or braking and not yet at rest."""
        move = self.move
        if self.waiting is not None:
            return True
        if move is None:
            return False
        if move.stopping is not None:
            return not move.stopping.at_rest
        return self.next_instant < move.end_sample

    def _check_parameters(self, parameters) -> SetParametersResult:
        try:
            config = self.tunables.changed(parameters)      # the next goal's configuration
        except ConfigError as error:
            return SetParametersResult(successful=False, reason=str(error))
        if config is not None and self._moving():
            return SetParametersResult(successful=False,
                                       reason='a move is running: set it when the move is over')
        for parameter in parameters:
            if parameter.name == 'controller_type':
                if parameter.value not in CONTROLLER_NAMES:
                    return SetParametersResult(
                        successful=False, reason=f'controller_type must be one of '
                        f'{", ".join(CONTROLLER_NAMES)}, got {parameter.value!r}')
                if self._moving():
                    return SetParametersResult(
                        successful=False, reason='a move is running: switch when it is over')
                mismatch = self._period_mismatch(parameter.value)
                if mismatch:
                    return SetParametersResult(successful=False, reason=mismatch)
                self.controller_type = parameter.value
            elif parameter.name == 'alpha':
                if self._moving():
                    return SetParametersResult(successful=False, reason='a move is running')
                self.alpha = parameter.value
            elif parameter.name == 'estimate_timeout':
                self.estimate_timeout = parameter.value
        self.config = config or self.config
        return SetParametersResult(successful=True)

    def _period_mismatch(self, name: str) -> str | None:
        """Say why the lockstep plant cannot run the controller ``name``, or None.

        It waits at every command instant of its ``command_period`` for the command stamped
        with it: a controller of another period leaves it waiting until its command timeout.
        """
        if self.mode != 'lockstep':
            return None
        period = make_controller(name, self.config).period
        if abs(period - self.command_period) <= 1e-9:
            return None
        return (f'{name} runs every {period:g} s, and the lockstep plant steps every '
                f'{self.command_period:g} s (its command_period, fixed at its start): run {name} '
                'in a graph of its own')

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
        self.results[self.goal.id] = self.goal
        handle.execute()
        if controller is None:
            self.waiting = config
        else:
            self._start(config, controller, *self.estimate)

    async def _execute(self, handle):
        """Return the goal's result once the node has ended it (``_end_goal``)."""
        return await self.results.pop(goal_id(handle)).result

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

    def _now(self) -> int:
        return self.clock.sample(self.get_clock().now().to_msg())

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

    # -- commands --------------------------------------------------------------------------
    def _on_estimate(self, message: JointState) -> None:
        received = wall.perf_counter()
        state = full_state(message)
        sample = self.clock.sample(message.header.stamp)
        if state is None or self.stamp_impossible(sample, self.clock):
            self.dropped_inputs += 1
            return
        self.estimate = (sample, state, received)
        self.clock_at_estimate = self._now()
        if self.goal is not None and self.goal.metrics is not None:
            self.goal.metrics.add(sample, state)
        if self.waiting is not None and self._can_start_at(sample):
            self._start_waiting(sample, state, received)
            if self.move is None or sample in self.published:
                return
        if self.move is None:
            return
        if self.waiting is not None and self.mode == 'lockstep':
            return                      # leave the next instant unanswered: the goal starts there
        if self.mode == 'lockstep' and sample == self.next_instant:
            # the plant waits at an instant not yet answered: every one in the zero-delay
            # setting, prepared ahead only the one left for a goal that was then rejected
            self._catch_up(sample, state, received)
            return
        instant = self._instant_due(sample)
        if instant is not None:
            self._command(instant, state, sample, received)
            self.handled_estimate = sample
        elif self.mode == 'lockstep' and sample == self.handled_estimate:
            # the plant still waits at this sample, so a command it needs was lost (sent
            # before the plant's subscription matched): say the ones from there again
            for instant in sorted(self.published):
                if instant >= sample:
                    self.accel_publisher.publish(self.published[instant][0])
                    self.force_publisher.publish(self.published[instant][1])

    def _lead(self) -> int:
        """Plant samples by which a command is computed before its instant."""
        return self.move.samples_per_command if self.move.prepare_ahead else 0

    def _instant_due(self, sample: int) -> int | None:
        """Return the instant whose command the estimate of ``sample`` is for, or None.

        It is the next instant, or, when the estimate came too late for it (realtime), the
        first one still ahead by the lead; the instants passed over are deadline misses.
        """
        lead = self._lead()
        if sample < self.next_instant - lead or sample <= self.handled_estimate:
            return None
        if self.mode == 'lockstep':
            return self.next_instant if sample == self.next_instant - lead else None
        latest = self.move.next_instant(sample) - self.move.samples_per_command  # <= sample
        instant = max(self.next_instant, latest + lead)
        self.deadline_misses += (instant - self.next_instant) // self.move.samples_per_command
        return instant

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

    def _command(self, instant: int, state, observed_at: int, received: float) -> None:
        """Send the limited command for ``instant``, from the state of sample ``observed_at``."""
        plant = self.parameters.step_at(observed_at)        # sim time, as the plant has it
        if plant is not None:
            self.move.update_plant(plant)
        command = self.move.command(instant, state, observed_at)
        if self.move.stop_reason != self.reported_stop:
            self.reported_stop = self.move.stop_reason
            self.get_logger().error(f'move stopped, braking to rest: {self.reported_stop}')
        stamp = self.clock.stamp(instant)
        self.published[instant] = self._publish_command(stamp, command)
        self.sent_ns = wall.time_ns()       # host clock: another host's latency is measured by it
        for old in sorted(self.published)[:-2]:
            del self.published[old]
        self.latency_ms = 1e3 * (wall.perf_counter() - received)
        sent = self._now()
        if self.mode == 'realtime' and sent > instant:
            self.deadline_misses += 1
            self.get_logger().warn(f'deadline missed: the command for sample {instant} was '
                                   f'sent at sample {sent}', throttle_duration_sec=5.0)
        self.next_instant = instant + self.move.samples_per_command
        self._publish_plan(stamp)
        softened = self._publish_step_health(stamp, instant)
        if self.goal is not None and self.goal.metrics is not None:
            self.goal.metrics.command(instant, command.force)
            self.goal.feedback(observed_at, self.move.time(observed_at), state,
                               self.controller_type, softened)
            self._end_goal_if_due(instant, observed_at)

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
        goal.end(outcome, reason, metrics)
        self.get_logger().info(f'goal {outcome}: {reason}')

    def _commanded_speed(self, estimated: float) -> float:
        """Return the speed the move's commands so far asked of the drive (its reference).

        ``estimated`` before the move's first command.
        """
        if self.speed_reference is None or self.speed_reference[0] is not self.move:
            return estimated
        return self.speed_reference[1].speed

    def _publish_command(self, stamp, command: Command) -> tuple:
        """Publish the command for the interval from ``stamp``, in each drive's terms.

        cmd/velocity carries the speed reference for the interval's end; a move's first one
        is the estimated speed plus its first acceleration over the period.
        """
        accel_message = AccelStamped()
        accel_message.header.stamp = stamp
        accel_message.accel.linear.x = command.accel
        force_message = WrenchStamped()
        force_message.header.stamp = stamp
        force_message.wrench.force.x = command.force
        if self.speed_reference is None or self.speed_reference[0] is not self.move:
            self.speed_reference = (self.move, SpeedReference(self.estimate[1][1],
                                                              self.config.limits))
        velocity_message = TwistStamped()
        velocity_message.header.stamp = stamp
        velocity_message.twist.linear.x = self.speed_reference[1].after(
            command.accel, self.move.controller.period)
        self.accel_publisher.publish(accel_message)
        self.force_publisher.publish(force_message)
        self.velocity_publisher.publish(velocity_message)
        return accel_message, force_message, velocity_message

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
            values = {'dropped_inputs': self.dropped_inputs, 'rejected_goals': self.rejected_goals}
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
        array.status.append(DiagnosticStatus(
            level=level, name=self.get_name(), message=message,
            values=[KeyValue(key=key, value=str(value)) for key, value in values.items()]))
        self.diagnostics.publish(array)


def main() -> None:
    main_for(ControllerNode)


if __name__ == '__main__':
    main()
