"""Two hosts and the link between them, checked from a third (``-m crane_bringup.link_check``).

The crane's estimator and controller run on one host (``./crane up --hardware``), its drive
on another (a real drive, or ``./crane drive-emulator``); this check runs on a third host
that is a named peer of both (an operator's), on their ROS_DOMAIN_ID. It

1. waits for the crane: its action server, the drive's true state (``state``) and an
   estimate at the controller (the drive's measurements crossed the link); the time each
   took is the discovery time, from ``--started-at`` (when the hosts' processes started);
2. moves the crane to ``--target`` in ``--duration`` and judges the drive's true state
   SETTLE_S after T: within POSITION_TARGET_M of the target, the move not stopped (its
   result's success, the goal tolerances on the estimate, is reported);
3. moves it back, and ``--cut-after`` s into that move runs ``--cut`` (a shell command that
   cuts the link between the two hosts), ``--cut-for`` s later ``--restore``. The
   controller's estimate timeout stops the move and the drive's command timeout brakes the
   crane: it must be at rest within estimate_timeout + v_max / a_max of the cut, and no
   command that came later than the drive's command timeout may have been applied (the
   drive's ``latest_applied_late_ms``: older ones are stale and refused);
4. moves it to the target again: it must run to its end, within POSITION_TARGET_M;

and reports the cross-host command latency: a ``cmd/velocity``'s arrival here after the
controller sent it (``sent_ns`` of its /diagnostics; the hosts' clocks must agree, as the
driver contract asks). Exit status 0 when every target is met; the figures are printed and,
with ``--json``, written.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time as wall

import numpy as np

from crane_bringup.errors import GraphError
from crane_bringup.hardware_bench import POSITION_TARGET_M, SETTLE_S
from crane_bringup.link_watch import LinkWatch, NS, WAIT_S
from crane_bringup.move_command import no_processes
from crane_bringup.service_clients import use_shell_domain
from crane_core.config import load_config
from crane_core.drive_emulator import load_drive_config
from crane_ros.messages import SampleClock

CUT_COMMAND_S = 10.0        # for the cut and restore commands to finish
RESTORED_S = 1.0            # commands this long after the restore came in a backlog
# a move's result: the controller stopped it (a fault), else it ran to its end (and its
# success is the goal tolerances at T + 1 s: under load here one missed by its swing once,
# 3.1 mrad against 2 mrad, 2.7 mm from p_d)
STOPPED = 'stopped'


def discover(watch: LinkWatch, started_ns: int) -> dict:
    """Wait for the crane across the hosts; the seconds each part took from ``started_ns``."""
    parts = {'action_server': watch.goals.action.server_is_ready,
             'drive_state': lambda: bool(watch.truth),
             'estimate_at_controller': watch.fresh_estimate}
    found = {}
    for name, ready in parts.items():
        if not watch.wait_for(ready, WAIT_S):
            raise GraphError(f'discovery: no {name.replace("_", " ")} within {WAIT_S:g} s')
        found[name] = (wall.time_ns() - started_ns) / NS
    return found


def send(watch: LinkWatch, target: float, duration: float):
    """Send the move; return its start [ns] on the host clock (GraphError if refused)."""
    watch.move_time = None
    move = watch.goals.send(target, duration, WAIT_S, no_processes, watch.on_feedback)
    return move.start_sample * watch.clock.t_0_ns


def judged_move(watch: LinkWatch, target: float, duration: float) -> dict:
    """Move to ``target`` in ``duration``; its result and the true state SETTLE_S after T."""
    start_ns = send(watch, target, duration)
    result, _ = watch.goals.wait_result(duration + WAIT_S, no_processes)
    p, v, theta, _ = watch.truth_after(start_ns + round((duration + SETTLE_S) * NS))
    return {'target_m': target, 'success': bool(result.success), 'reason': result.reason,
            'position_error_m': p - target, 'speed_mps': v, 'swing_rad': theta}


def run_command(command: str, what: str) -> None:
    done = subprocess.run(command, shell=True, capture_output=True, text=True,
                          timeout=CUT_COMMAND_S)
    if done.returncode:
        raise GraphError(f'the {what} command {command!r} failed ({done.returncode}): '
                         f'{done.stderr.strip()}')


def rest_after(truth: list, cut_ns: int, until_ns: int, tolerance: float) -> float | None:
    """Seconds from ``cut_ns`` to the first true state from which |v| stays within tolerance.

    Judged up to ``until_ns``; None if the trolley was not at rest by then.
    """
    window = [(stamp, state[1]) for stamp, state in truth if cut_ns <= stamp <= until_ns]
    rest = None
    for stamp, speed in window:
        if abs(speed) > tolerance:
            rest = None
        elif rest is None:
            rest = stamp
    return None if rest is None else (rest - cut_ns) / NS


def cut_move(watch: LinkWatch, options: argparse.Namespace, tolerance: float) -> dict:
    """Move back with the link cut meanwhile; return the crane's rest and the drive's counters."""
    timeouts_before = int(watch.drive.get('command_timeouts', 0))
    send(watch, 0.0, options.duration)
    if not watch.wait_for(lambda: (watch.move_time or 0.0) >= options.cut_after, WAIT_S):
        raise GraphError(f'the move back did not reach {options.cut_after:g} s')
    speed_at_cut = watch.truth[-1][1][1]
    cut_ns = wall.time_ns()
    run_command(options.cut, 'cut')
    try:
        wall.sleep(options.cut_for)         # the cut's length, not a wait for something
    finally:
        run_command(options.restore, 'restore')
    restored_ns = wall.time_ns()
    result, _ = watch.goals.wait_result(WAIT_S, no_processes)
    if not watch.wait_for(watch.fresh_estimate, WAIT_S):
        raise GraphError('no estimate at the controller after the restore')
    counted_ns = restored_ns + round(RESTORED_S * NS)      # the backlog's fate included
    if not watch.wait_for(lambda: watch.drive_stamp_ns >= counted_ns, WAIT_S):
        raise GraphError('the drive sent no diagnostics after the restore')
    watch.truth_after(wall.time_ns())
    return {'speed_at_cut_mps': speed_at_cut, 'cut_s': (restored_ns - cut_ns) / NS,
            'at_rest_after_s': rest_after(watch.truth, cut_ns, wall.time_ns(), tolerance),
            'move_success': bool(result.success), 'move_reason': result.reason,
            'drive_command_timeouts': int(watch.drive.get('command_timeouts', 0))
            - timeouts_before,
            'stale_commands': int(watch.drive.get('stale_commands', 0)),
            'latest_applied_late_ms': float(watch.drive.get('latest_applied_late_ms', 0.0)),
            'cut_ns': cut_ns, 'restored_ns': restored_ns}


def latencies_ms(watch: LinkWatch, cut: dict) -> dict:
    """Cross-host command latency (p50, p99) outside the cut and its backlog."""
    excluded = (cut['cut_ns'], cut['restored_ns'] + round(RESTORED_S * NS))
    values = [(watch.arrived[instant] - sent) / 1e6 for instant, sent in watch.sent.items()
              if instant in watch.arrived
              and not excluded[0] <= watch.arrived[instant] <= excluded[1]]
    if not values:
        raise GraphError('no cmd/velocity arrived here with its sent time on /diagnostics')
    return {'p50': float(np.percentile(values, 50)), 'p99': float(np.percentile(values, 99)),
            'commands': len(values)}


def judge(figures: dict) -> list[str]:
    """Name every target the figures miss."""
    failures = []
    for when, move in zip(('before', 'after'), figures['moves']):
        if move['reason'].startswith(STOPPED):
            failures.append(f'the move {when} the cut was stopped: {move["reason"]}')
        if abs(move['position_error_m']) > POSITION_TARGET_M:
            failures.append(f'the move {when} the cut ended '
                            f'{1e3 * move["position_error_m"]:+.2f} mm from its target')
    cut, bound = figures['cut'], figures['limits']['rest_bound_s']
    if cut['at_rest_after_s'] is None or cut['at_rest_after_s'] > bound:
        failures.append(f'the crane was not at rest within {bound:.2f} s of the cut '
                        f'({cut["at_rest_after_s"]})')
    if cut['latest_applied_late_ms'] > 1e3 * figures['limits']['command_timeout_s']:
        failures.append(f'the drive applied a command {cut["latest_applied_late_ms"]} ms late')
    if cut['drive_command_timeouts'] < 1:
        failures.append("the drive's command timeout did not brake during the cut")
    if cut['move_success'] or 'stale estimate' not in cut['move_reason']:
        failures.append("the controller's estimate timeout did not stop the move: "
                        + cut['move_reason'])
    return failures


def check(options: argparse.Namespace) -> dict:
    """Run the check; return its figures and the targets missed (``failures``)."""
    config_dir = Path(os.environ.get('CRANE_CONFIG_DIR', 'config'))
    config = load_config(config_dir / 'crane.yaml', [config_dir / 'hardware.yaml'])
    drive_file = options.drive_file or config_dir / 'drive_emulator.yaml'
    command_timeout = load_drive_config(drive_file).drive.command_timeout
    use_shell_domain()
    watch = LinkWatch(SampleClock(config.timing.t_0), options.namespace)
    try:
        figures = {'discovery_s': discover(watch, round(options.started_at * NS))}
        limits = watch.controller_parameters(['estimate_timeout', 'limits.v_max',
                                              'limits.a_max'])
        figures['limits'] = {'command_timeout_s': command_timeout, **limits,
                             'rest_bound_s': limits['estimate_timeout']
                             + limits['limits.v_max'] / limits['limits.a_max']}
        tolerance = config.metrics.velocity_tolerance
        figures['moves'] = [judged_move(watch, options.target, options.duration)]
        figures['cut'] = cut_move(watch, options, tolerance)
        figures['moves'].append(judged_move(watch, options.target, options.duration))
        figures['latency_ms'] = latencies_ms(watch, figures['cut'])
    finally:
        watch.close()
    figures['failures'] = judge(figures)
    return figures


def probe(options: argparse.Namespace) -> dict:
    """Look ``--probe`` s for the crane from a host that may not be its peer; what it saw.

    The crane's nodes, its action server; if found, a goal (to 0 m, cancelled as soon as it
    is accepted: the crane brakes at once) and whether it was accepted.
    """
    use_shell_domain()
    watch = LinkWatch(SampleClock(1.0), options.namespace)
    try:
        def nodes():
            return sorted(name for name in watch.node.get_node_names()
                          if name != watch.node.get_name())
        watch.wait_for(lambda: watch.goals.action.server_is_ready()
                       and 'crane_controller' in nodes(), options.probe)
        server = watch.goals.action.server_is_ready()
        seen = {'nodes': nodes(), 'action_server': server, 'goal_accepted': False}
        if server:
            handle = watch.goals.request(0.0, options.duration, WAIT_S, no_processes)
            seen['goal_accepted'] = bool(handle.accepted)
            if handle.accepted:
                watch.goals.cancel(WAIT_S, no_processes)
                watch.goals.wait_result(WAIT_S, no_processes)
    finally:
        watch.close()
    return seen


def format_figures(figures: dict) -> str:
    discovery, cut, latency = figures['discovery_s'], figures['cut'], figures['latency_ms']
    lines = ['discovery [s]: ' + ', '.join(f'{name.replace("_", " ")} {seconds:.2f}'
                                           for name, seconds in discovery.items())]
    for when, move in zip(('before', 'after'), figures['moves']):
        lines.append(f'move {when} the cut, to {move["target_m"]:g} m: '
                     f'{"success" if move["success"] else move["reason"].split(":")[0]}, '
                     f'p - p_d {1e3 * move["position_error_m"]:+.2f} mm, '
                     f'swing {1e3 * move["swing_rad"]:+.2f} mrad (true state, T + {SETTLE_S:g} s)')
    rest = cut['at_rest_after_s']
    lines.append(f'cut for {cut["cut_s"]:.2f} s at {1e3 * cut["speed_at_cut_mps"]:.0f} mm/s: '
                 f'at rest {"never" if rest is None else f"{rest:.2f} s"} after it (bound '
                 f'{figures["limits"]["rest_bound_s"]:.2f} s); the move: {cut["move_reason"]}; '
                 f'drive timeouts {cut["drive_command_timeouts"]}, stale commands refused '
                 f'{cut["stale_commands"]}, latest applied {cut["latest_applied_late_ms"]:g} ms '
                 f'late (timeout {1e3 * figures["limits"]["command_timeout_s"]:g} ms)')
    lines.append(f'command latency across hosts: p50 {latency["p50"]:.2f} ms, '
                 f'p99 {latency["p99"]:.2f} ms ({latency["commands"]} commands)')
    lines += [f'target missed: {failure}' for failure in figures['failures']]
    return '\n'.join(lines)


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='python -m crane_bringup.link_check',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--cut', help='shell command that cuts the link')
    parser.add_argument('--restore', help='shell command that restores it')
    parser.add_argument('--probe', type=float, metavar='SECONDS',
                        help='instead: look this long for the crane, send it a goal if found '
                        '(cancelled at once), and say what was seen')
    parser.add_argument('--target', type=float, default=0.3, help='p_d of the moves [m]')
    parser.add_argument('--duration', type=float, default=4.0, help='T of the moves [s]')
    parser.add_argument('--cut-after', type=float, default=1.0,
                        help='the cut this long into the move back [s]')
    parser.add_argument('--cut-for', type=float, default=2.0, help='the cut lasts this [s]')
    parser.add_argument('--started-at', type=float, default=wall.time(),
                        help="when the hosts' processes started (host clock, s since the "
                        'epoch): discovery is timed from it (default: now)')
    parser.add_argument('--drive-file', type=Path,
                        help="the drive's configuration (default: config/drive_emulator.yaml)")
    parser.add_argument('--namespace', default='', help="the crane's ROS namespace")
    parser.add_argument('--json', type=Path, help='write the figures here')
    options = parser.parse_args(argv)
    if options.probe is None and not (options.cut and options.restore):
        parser.error('--cut and --restore are needed (or --probe)')
    return options


def main(argv: list[str] | None = None) -> int:
    options = parse(argv)
    try:
        figures = check(options) if options.probe is None else probe(options)
    except GraphError as error:
        print(f'link_check: {error}', file=sys.stderr)
        return 1
    print(format_figures(figures) if options.probe is None else json.dumps(figures))
    if options.json is not None:
        options.json.write_text(json.dumps(figures, indent=2) + '\n')
    return 1 if figures.get('failures') else 0


if __name__ == '__main__':
    sys.exit(main())
