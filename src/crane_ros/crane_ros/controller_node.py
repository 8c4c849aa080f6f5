"""The controller node: one crane_core controller, chosen by ``controller_type``.

Subscribes ``estimate`` (sensor_msgs/JointState) and ``goal`` (trajectory_msgs/JointTrajectory:
the last point's trolley position is the target p_d [m], its time_from_start the duration
T [s]). Publishes ``cmd/accel`` (geometry_msgs/AccelStamped) and ``cmd/force``
(geometry_msgs/WrenchStamped) every controller period, ``plan`` (JointTrajectory, the MPC's
predicted states), ``goal/status`` (diagnostic_msgs/DiagnosticStatus: OK accepted, ERROR
rejected with the reason) and solver health on ``/diagnostics``.

A goal outside the limits, or one that cannot be reached in time, is rejected and the
crane stays where it is. ``controller_type`` may change while no move runs; during a move
the change is rejected with the reason. In ``lockstep`` mode a command is computed for each
estimate stamped at a command instant; in ``realtime`` mode on a timer, and no estimate
received for ``estimate_timeout`` (steady time) triggers a safe stop (decelerate within
a_max, then hold) with an ERROR on ``/diagnostics``. Commands are always finite and within a_max.
"""

import math
import time as wall

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from crane_core.controller import command_pair, config_for_goal, InfeasibleTaskError, SafeStop
from crane_core.registry import CONTROLLER_NAMES, make_controller
from crane_ros.messages import (full_state, goal_of, JOINTS, LATCHED_QOS, NEWEST_QOS,
                                RELIABLE_QOS, SampleClock)
from crane_ros.runtime import (declare, load_crane_config, main_for, MeasuredParameters,
                               steady_clock)


class ControllerNode(Node):
    NAME = 'crane_controller'

    def __init__(self):
        super().__init__(self.NAME)
        self.config = load_crane_config(self)
        self.controller_type = declare(self, 'controller_type', 'mpc')
        self.alpha = declare(self, 'alpha', self.config.mpc.alpha)
        self.estimate_timeout = declare(self, 'estimate_timeout', 0.3)
        self.mode = declare(self, 'mode', 'lockstep')
        self.add_on_set_parameters_callback(self._check_parameters)
        self.clock = SampleClock(self.config.timing.t_0)
        self.controller = None          # the running move's controller
        self.move_start = 0             # sample of the move's t = 0
        self.move_samples = 0
        self.next_command = 0           # sample of the next command instant
        self.samples_per_command = round(self.config.timing.t_c / self.config.timing.t_0)
        self.estimate: tuple[int, tuple, float] | None = None   # (sample, state, wall s)
        self.stale_ticks = 0            # realtime: ticks in a row with no recent estimate
        self.stopping: SafeStop | None = None
        self.pending_goal: JointTrajectory | None = None
        self.last_command: tuple | None = None      # (sample, accel, force messages)
        self.dropped_inputs = 0
        self.deadline_misses = 0
        self.softened_periods = 0
        self.latencies_ms: list[float] = []
        self.accel_publisher = self.create_publisher(AccelStamped, 'cmd/accel', RELIABLE_QOS)
        self.force_publisher = self.create_publisher(WrenchStamped, 'cmd/force', RELIABLE_QOS)
        self.plan_publisher = self.create_publisher(JointTrajectory, 'plan', RELIABLE_QOS)
        self.status_publisher = self.create_publisher(DiagnosticStatus, 'goal/status',
                                                      LATCHED_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE_QOS)
        # realtime commands use the newest estimate only: after a long callback (planning a
        # move) the next delivery is then the newest, not the oldest of a queue
        self.create_subscription(JointState, 'estimate', self._on_estimate,
                                 NEWEST_QOS if self.mode == 'realtime' else RELIABLE_QOS)
        self.create_subscription(JointTrajectory, 'goal', self._on_goal, LATCHED_QOS)
        if self.mode == 'realtime':
            self.create_timer(self.config.timing.t_c, self._on_timer)
        self.create_timer(1.0, self._report_health, clock=steady_clock())

    # -- parameters and goals --------------------------------------------------------------
    def _moving(self) -> bool:
        return self.controller is not None and self.next_command - self.move_start \
            < self.move_samples

    def _check_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'controller_type':
                if parameter.value not in CONTROLLER_NAMES:
                    return SetParametersResult(
                        successful=False, reason=f'controller_type must be one of '
                        f'{", ".join(CONTROLLER_NAMES)}, got {parameter.value!r}')
                if self._moving():
                    return SetParametersResult(
                        successful=False, reason='a move is running: switch when it is over')
                self.controller_type = parameter.value
            elif parameter.name == 'alpha':
                if self._moving():
                    return SetParametersResult(successful=False, reason='a move is running')
                self.alpha = parameter.value
        return SetParametersResult(successful=True)

    def _on_goal(self, message: JointTrajectory) -> None:
        if self.estimate is None:                 # decided on the first estimate
            self.pending_goal = message
            return
        try:
            if self._moving():
                raise InfeasibleTaskError('a move is running')
            target, duration = goal_of(message)
            config = config_for_goal(self.config, target, duration)
            sample, state, _ = self.estimate
            controller = make_controller(self.controller_type, config, self.alpha)
            if hasattr(controller, 'start'):
                controller.start(state)          # plans now: an infeasible task fails here
        except (InfeasibleTaskError, ValueError, IndexError) as error:
            self._goal_status(DiagnosticStatus.ERROR, f'goal rejected: {error}')
            self.get_logger().error(f'goal rejected: {error}')
            return
        self.controller, self.stopping = controller, None
        self.samples_per_command = round(controller.period / config.timing.t_0)
        self.parameters = MeasuredParameters(self.config)
        if self.mode == 'realtime':       # the move starts when its plan is ready (the sim
            # clock may not have reached this node yet, nor passed the estimate's stamp)
            sample = max(sample, self.clock.sample(self.get_clock().now().to_msg()))
        self.move_start = self.next_command = sample
        self.move_samples = round(config.task.T / config.timing.t_0)
        self.goal_config = config
        self._goal_status(DiagnosticStatus.OK, f'goal accepted: p_d = {config.task.p_d} m in '
                          f'T = {config.task.T} s by {self.controller_type}', sample)
        if self.mode == 'lockstep':
            self._command(sample, state, wall.perf_counter())

    def _goal_status(self, level: bytes, text: str, start_sample: int | None = None) -> None:
        values = [] if start_sample is None else [KeyValue(key='start_sample',
                                                           value=str(start_sample))]
        self.status_publisher.publish(DiagnosticStatus(level=level, name=self.get_name(),
                                                       message=text, values=values))

    # -- commands --------------------------------------------------------------------------
    def _on_estimate(self, message: JointState) -> None:
        received = wall.perf_counter()
        state = full_state(message)
        if state is None or not all(math.isfinite(x) for x in state):
            self.dropped_inputs += 1
            return
        sample = self.clock.sample(message.header.stamp)
        self.estimate = (sample, state, received)
        if self.pending_goal is not None:
            goal, self.pending_goal = self.pending_goal, None
            self._on_goal(goal)
            return
        if self.mode == 'lockstep' and self.controller is not None:
            if sample == self.next_command:
                self._command(sample, state, received)
            elif self.last_command is not None and sample == self.last_command[0]:
                # the plant still waits at the last command instant, so that command was
                # lost (sent before the plant's subscription matched): say it again
                self.accel_publisher.publish(self.last_command[1])
                self.force_publisher.publish(self.last_command[2])

    def _on_timer(self) -> None:
        if self.controller is None or self.estimate is None:
            return
        now = self.clock.sample(self.get_clock().now().to_msg())
        sample, state, received = self.estimate
        # The estimator is silent when no estimate has arrived for estimate_timeout. A tick
        # that fell due during a long callback (planning a move) can be served before the
        # estimates that queued meanwhile: silent at two ticks in a row.
        silent_s = wall.perf_counter() - received
        self.stale_ticks = self.stale_ticks + 1 if silent_s > self.estimate_timeout else 0
        if self.stopping is None and self.stale_ticks >= 2:
            self.stopping = SafeStop(self.config, state[1])
            self.get_logger().error(f'stale estimate: safe stop, none received for '
                                    f'{silent_s:.3f} s')
        started = wall.perf_counter()
        self._command(now, state, received)
        took = wall.perf_counter() - started
        if took > self.config.timing.t_c:
            self.deadline_misses += 1
            self.get_logger().warn(f'deadline missed: the command at sample {now} took '
                                   f'{1e3 * took:.1f} ms')

    def _command(self, sample: int, state, received: float) -> None:
        plant = self.parameters.step_at(sample)          # sim time, as the plant has it
        if plant is not None and hasattr(self.controller, 'update_plant'):
            self.controller.update_plant(plant)
        controller = self.stopping or self.controller
        time = (sample - self.move_start) * self.config.timing.t_0
        try:
            value = float(controller.command(time, state))
            kind = controller.command_kind
            accel, force = command_pair(kind, value, state, self.goal_config)
        except (ArithmeticError, ValueError) as error:       # a failing controller stops
            self.get_logger().error(f'{self.controller_type} failed ({error}): safe stop')
            accel = force = math.nan
        if not (math.isfinite(accel) and math.isfinite(force)):
            self.stopping = SafeStop(self.config, state[1])
            kind, value = 'acceleration', self.stopping.command(time, state)
            accel, force = command_pair(kind, value, state, self.goal_config)
        stamp = self.clock.stamp(sample)
        accel_message = AccelStamped()
        accel_message.header.stamp = stamp
        accel_message.accel.linear.x = accel
        force_message = WrenchStamped()
        force_message.header.stamp = stamp
        force_message.wrench.force.x = force
        self.accel_publisher.publish(accel_message)
        self.force_publisher.publish(force_message)
        self.last_command = (sample, accel_message, force_message)
        self.latencies_ms.append(1e3 * (wall.perf_counter() - received))
        self.next_command = sample + self.samples_per_command
        self._publish_plan(stamp)
        self._publish_step_health(stamp)

    def _publish_plan(self, stamp) -> None:
        plan = getattr(self.controller, 'plan', None)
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

    def _publish_step_health(self, stamp) -> None:
        reports = getattr(self.controller, 'reports', None)
        report = reports[-1] if reports else None
        if report is not None and report.softened:
            self.softened_periods += 1
        level = DiagnosticStatus.ERROR if self.stopping else (
            DiagnosticStatus.WARN if report is not None and report.softened
            else DiagnosticStatus.OK)
        message = ('safe stop: stale estimate' if self.stopping
                   else f'{self.controller_type} running')
        values = {'controller_type': self.controller_type,
                  'softened_periods': self.softened_periods,
                  'deadline_misses': self.deadline_misses,
                  'dropped_inputs': self.dropped_inputs,
                  'latency_ms': f'{self.latencies_ms[-1]:.4f}'}
        if report is not None:
            values.update(solver_status=report.status, iterations=report.iterations,
                          solve_time_ms=f'{1e3 * report.solve_time_s:.4f}')
        self._publish_health(stamp, level, message, values)

    def _report_health(self) -> None:
        if self.controller is None:
            self._publish_health(self.clock.stamp(0), DiagnosticStatus.OK, 'idle',
                                 {'dropped_inputs': self.dropped_inputs})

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
