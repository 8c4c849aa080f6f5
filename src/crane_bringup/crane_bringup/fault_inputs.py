"""The fault rows of bad input: non-finite messages on every topic, bad parameters and goals."""

from geometry_msgs.msg import AccelStamped
from sensor_msgs.msg import JointState

from crane_bringup.clients import set_parameter, side_node
from crane_bringup.errors import GraphError
from crane_bringup.fault_bench import Bench, completes, Outcome, SHORT_MOVE, WATCH_S
from crane_ros.messages import JOINTS, RELIABLE_QOS


BAD_VALUES = (float('nan'), float('inf'), -float('inf'), 1e308)


def bad_messages(stamp) -> dict[str, list]:
    """Return messages no node may act on, per topic a node subscribes.

    Non-finite values, 1e308, empty arrays and wrong joint names, stamped ``stamp`` so that
    every node examines them.
    """

    def joint_state(names, positions, velocities=()):
        message = JointState(name=names, position=positions, velocity=velocities)
        message.header.stamp = stamp
        return message

    def accel(value):
        message = AccelStamped()
        message.header.stamp = stamp
        message.accel.linear.x = value
        return message
    states = [joint_state(JOINTS, [value, 0.0], [0.0, value]) for value in BAD_VALUES]
    states += [joint_state(JOINTS, [], []), joint_state(['x', 'y'], [0.0, 0.0], [0.0, 0.0])]
    return {'state': states, 'estimate': states,
            'measurements': [joint_state(JOINTS, [value, 0.0]) for value in BAD_VALUES[1:]]
            + [joint_state(JOINTS, [0.0]), joint_state(['x', 'y'], [0.0, 0.0])],
            'cmd/accel': [accel(value) for value in BAD_VALUES]}


def bad_goals() -> list[tuple[float, float]]:
    """Return goals (target [m], duration [s]) no controller may take."""
    return ([(value, 3.0) for value in BAD_VALUES]
            + [(0.1, value) for value in (*BAD_VALUES, 0.0, -3.0)])


def bad_inputs(bench: Bench) -> Outcome:
    outcome = Outcome()
    graph = bench.graph('bad_inputs', *SHORT_MOVE)
    with graph:
        graph.wait_connected()
        monitor = graph.monitor
        goals = bad_goals()
        answers = [monitor.answer_to(*goal, WATCH_S, graph.check_alive) for goal in goals]
        outcome.check(f'the {len(goals)} bad goals are rejected with a reason',
                      '; '.join(sorted({answer.message for answer in answers})),
                      all(answer.level == b'\x02' and answer.message for answer in answers))
        node, executor = side_node(monitor.context, 'crane_bad_inputs')
        start = graph.start_move()
        messages = bad_messages(monitor.clock.stamp(start))
        publishers = {topic: node.create_publisher(type(batch[0]), topic, RELIABLE_QOS)
                      for topic, batch in messages.items()}
        monitor.wait_for(lambda: all(p.get_subscription_count() for p in publishers.values()),
                         WATCH_S)
        for topic, batch in messages.items():
            for message in batch:
                publishers[topic].publish(message)
        metrics, _ = graph.finish_move()
        dropped, dead = monitor.dropped_inputs(), graph.processes.dead()
        executor.shutdown()
        node.destroy_node()
    completes(outcome, metrics)
    droppable = sum(len(batch) for batch in messages.values())
    outcome.check(f'the {droppable} bad samples and commands are dropped and counted',
                  f'{dropped} dropped', dropped >= droppable)
    outcome.check('every node is alive, and exits 0 at the stop',
                  f'dead: {dead or "none"}; exit codes {set(graph.exit_codes.values())}',
                  not dead and set(graph.exit_codes.values()) == {0})
    return outcome


def parameters_and_goals(bench: Bench) -> Outcome:
    outcome = Outcome()
    graph = bench.graph('parameters_and_goals', *SHORT_MOVE)
    with graph:
        graph.wait_connected()
        monitor = graph.monitor
        for node, name, value in (('crane_controller', 'estimate_timeout', -1.0),
                                  ('crane_controller', 'controller_type', 'bogus'),
                                  ('crane_plant', 'command_timeout', 1e9),
                                  ('crane_plant', 'mode', 'realtime')):
            result = set_parameter(monitor, node, name, value)
            outcome.check(f'{node} {name} = {value!r} is rejected with a reason',
                          result.reason or 'accepted', not result.successful and result.reason)
        try:
            graph.send_goal(5.0, 7.0)
            refused = ''
        except GraphError as error:
            refused = str(error)
        outcome.check('an infeasible goal is rejected naming the limit; the crane stays',
                      refused or 'accepted', 'limits.v_max' in refused
                      and monitor.latest_state() == (0.0, 0.0, 0.0, 0.0))
        graph.start_move()
        during = set_parameter(monitor, 'crane_controller', 'controller_type', 'open_loop')
        outcome.check('a controller switch during the move is rejected',
                      during.reason or 'accepted', not during.successful
                      and 'a move is running' in during.reason)
        try:
            graph.send_goal(0.1, 3.0)
            second = ''
        except GraphError as error:
            second = str(error)
        outcome.check('a second goal during the move is rejected', second or 'accepted',
                      'a move is running' in second)
        metrics, _ = graph.finish_move()
    completes(outcome, metrics)
    return outcome
