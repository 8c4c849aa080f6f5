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

The move is a ``crane_core.move.Move``: commands limited, the move stopped (braked to rest
within a_max) when the crane leaves the limits or the controller fails. Goals are accepted,
refused, started and ended by ``controller_goals``; the stale-estimate stop and the stop at
SIGINT or SIGTERM are ``controller_supervision``'s; the plan and health reports
``controller_reports``'. ``controller_type``, ``alpha`` and the config's tunables, checked by
their rules, may change while no move runs (for the next goal); a lockstep plant steps one
``command_period`` at a time, fixed at its start, so a switch to a controller of another
period is rejected with the reason. Commands are stamped with the instant they are for. With
``timing.prepare_ahead`` the command for an instant is computed from the first estimate at or
after the instant before it, predicted to its instant (the Move does it), so that it is at the
drive before its instant; otherwise (the paper's zero-delay setting) from the first estimate
at or after its own instant. In ``lockstep`` mode those are the estimates stamped at command
instants; in ``realtime`` mode an instant whose estimate comes too late is skipped and
counted as a deadline miss. The reason of a stop is an ERROR on ``/diagnostics``.
"""

import time as wall

from crane_interfaces.action import MoveTrolley
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import AccelStamped, TwistStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from crane_core.command_limits import SpeedReference
from crane_core.config import ConfigError, CraneConfig
from crane_core.move import Command, Move
from crane_core.prediction import CommandedAccelerations
from crane_core.registry import CONTROLLER_NAMES, make_controller
from crane_ros.controller_goals import GoalHandling
from crane_ros.controller_reports import ControllerReports
from crane_ros.controller_supervision import ControllerSupervision
from crane_ros.messages import (full_state, LATCHED_QOS, NEWEST_QOS, RELIABLE_QOS,
                                SampleClock)
from crane_ros.move_goal import EndedGoalServer, GoalRun
from crane_ros.runtime import (ConfigParameters, CraneNode, declare, main_for,
                               MeasuredParameters, steady_clock)


class ControllerNode(GoalHandling, ControllerReports, ControllerSupervision, CraneNode):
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
        self.action_server = EndedGoalServer(
            self, MoveTrolley, 'move_trolley', goal_callback=self._on_goal_request,
            handle_accepted_callback=self._on_accepted,
            cancel_callback=self._on_cancel)
        if self.mode == 'realtime':
            # on the steady clock: a dead plant freezes sim time
            self.create_timer(self.config.timing.t_c, self._watch_estimates,
                              clock=steady_clock())
        self.create_timer(1.0, self._report_health, clock=steady_clock())

    # -- parameters ----------------------------------------------------------------------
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

    def _now(self) -> int:
        return self.clock.sample_at(self.get_clock().now().nanoseconds)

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


def main() -> None:
    main_for(ControllerNode)


if __name__ == '__main__':
    main()
