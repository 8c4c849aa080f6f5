"""The fault rows of ``./crane run`` itself: Ctrl-C and SIGTERM mid-move, two runs at once."""

import json
import re
import signal

import numpy as np

from crane_bringup.clients import watch_ground_truth
from crane_bringup.fault_bench import (Bench, DECELERATION_MARGIN, largest_deceleration,
                                       LONGER_MOVE, Outcome, SHORT_MOVE, WATCH_S)


def interrupted(bench: Bench, number: signal.Signals) -> Outcome:
    outcome = Outcome()
    name = number.name.lower()
    run = bench.crane_run(name, '--mode', 'realtime', *(f'--set={o}' for o in LONGER_MOVE))
    try:
        domain = int(re.search(r'ROS_DOMAIN_ID=(\d+)', run.stdout.readline()).group(1))
        moving = wait_for_speed(domain, 0.05, WATCH_S)
        run.send_signal(number)
        _, errors = run.communicate(timeout=120)
    finally:
        run.kill()
    outcome.check(f'{number.name} mid-move: exit status 130, no traceback',
                  f'{run.returncode}, {"a traceback" if "Traceback" in errors else "none"}',
                  moving and run.returncode == 130 and 'Traceback' not in errors)
    rest = next((line for line in errors.splitlines() if 'the crane was' in line), 'not said')
    outcome.check('the user is told the crane is at rest', rest, 'was at rest' in rest)
    out = bench.out / name
    metrics = json.loads((out / 'metrics.json').read_text()) \
        if (out / 'metrics.json').is_file() else {}
    outcome.check('partial metrics written, at rest at their end',
                  f'v = {metrics.get("final_velocity_mps")}, complete: '
                  f'{metrics.get("complete")}', metrics.get('complete') is False
                  and abs(metrics['final_velocity_mps']) <= 1e-3)
    if (out / 'trajectory.csv').is_file():
        rows = np.loadtxt(out / 'trajectory.csv', delimiter=',', skiprows=1, usecols=(0, 2),
                          ndmin=2)
        deceleration = largest_deceleration(rows[:, 0], rows[:, 1])
        a_max = bench.config().limits.a_max
        outcome.check(f'|dv/dt| <= a_max = {a_max} m/s^2 over the move and the stop',
                      f'{deceleration:.3g} m/s^2', deceleration <= DECELERATION_MARGIN * a_max)
    outcome.check('the bag is finished', 'metadata.yaml' if (out / 'bag' / 'metadata.yaml')
                  .is_file() else 'no metadata.yaml', (out / 'bag' / 'metadata.yaml').is_file())
    return outcome


def wait_for_speed(domain_id: int, speed: float, timeout: float) -> bool:
    """Watch the ground truth on ``domain_id`` until the trolley is this fast [m/s]."""
    return watch_ground_truth(domain_id, lambda state: abs(state[1]) >= speed, timeout)


def two_graphs(bench: Bench) -> Outcome:
    outcome = Outcome()
    first = bench.crane_run('first', '--no-bag', *(f'--set={o}' for o in SHORT_MOVE),
                            domain_id=57)
    try:
        first.stdout.readline()
        second = bench.crane_run('second', '--no-bag', domain_id=57)
        _, refused = second.communicate(timeout=WATCH_S)
        free = bench.crane_run('free', '--no-bag', *(f'--set={o}' for o in SHORT_MOVE))
        free.communicate(timeout=2 * WATCH_S)
        first.communicate(timeout=2 * WATCH_S)
    finally:
        first.kill()
    outcome.check('a second run asking for the same ROS_DOMAIN_ID is refused',
                  refused.strip().splitlines()[-1] if refused.strip() else 'not refused',
                  second.returncode != 0 and 'ROS_DOMAIN_ID=57 is in use' in refused)
    runs = [json.loads((bench.out / name / 'metrics.json').read_text())
            for name in ('first', 'free') if (bench.out / name / 'metrics.json').is_file()]
    outcome.check('two runs at once, on two domains, give the same move',
                  f'exit {first.returncode} and {free.returncode}', len(runs) == 2
                  and first.returncode == free.returncode == 0
                  and abs(runs[0]['energy_J'] - runs[1]['energy_J']) < 1e-9)
    return outcome
