"""Re-run a recorded move through a fresh estimator and controller; compare their commands.

The bag's measurements and accepted goals go into fresh nodes in the recorded mode
(lockstep or realtime), and their commands are compared with the recorded ones: a
regression test of a controller change against a recorded run (``./crane replay --rerun``).
"""

from dataclasses import dataclass
import math
import os
from pathlib import Path

import yaml

from crane_bag.reader import Bag
from crane_bringup.domain import claim_domain
from crane_bringup.errors import GraphError
from crane_bringup.orchestrate import GRAPH_TIMEOUT_S
from crane_bringup.processes import Processes, ros_environment
from crane_bringup.progress import bar
from crane_bringup.rerun_driver import FORWARDED_ESTIMATES, RECORDED_COMMANDS, RerunDriver
from crane_bringup.rerun_recording import (COMMAND_TOPICS, first_lost_sample, PACING,
                                           read_recording, realtime_feed, realtime_start,
                                           recorded_config,
                                           recorded_controller_settings,
                                           recorded_filter_start, recorded_move_end)
from crane_bringup.run_parameters import node_key, params_file, RunOptions
from crane_bringup.tables import plain
from crane_core.registry import make_controller
from crane_ros.messages import SampleClock

RERUN_NODES = ('estimator_node', 'controller_node')
# realtime: the fresh nodes run at the feed's pace; the controller's watchdog must not stop it
RERUN_ESTIMATE_TIMEOUT_S = 10.0


@dataclass
class CommandPair:
    """One command instant of a re-run: what the bag holds and what the fresh nodes sent."""

    topic: str                     # the command topic's suffix: cmd/accel, ...
    sample: int                    # the instant, in plant samples
    recorded: float
    rerun: float

    @property
    def difference(self) -> float:
        return abs(self.rerun - self.recorded)


# the largest cmd/accel difference that passes [m/s^2]: the same inputs give the same
# commands. Lockstep, and realtime too: the fresh estimator takes the recorded commands from
# the recorded filter's state and covariance, so its estimates are the recorded ones, and
# the fresh controller takes, of those, the one each recorded command was computed from
TOLERANCE = 1e-9


@dataclass
class RerunResult:
    domain_id: int                 # the ROS domain the fresh nodes ran on
    mode: str                      # the recorded run's: lockstep or realtime
    t_0: float                     # [s] a plant sample
    pairs: list[CommandPair]       # every command compared, by topic and instant
    missing: list[int]             # recorded command samples the fresh nodes did not answer
    beyond_the_bag: int            # recorded commands whose measurements the bag lacks
    lost_from: int | None          # the first measurement sample the recording lost, if any
    after_the_move: int            # recorded commands after the move's hold: not compared
    estimate_difference: float     # fresh vs recorded, the largest component of any estimate
    # realtime: how the recorded filter started (covariance at sample 0, first measurement),
    # as identified from the bag's first estimates
    filter_start: tuple[str, int] | None
    # per topic: its tolerance per unit of the acceleration's (M + m for the force, t_c for
    # the speed: an acceleration difference held over a period)
    scales: dict[str, float]

    @property
    def compared(self) -> int:
        """Command instants compared."""
        return len({pair.sample for pair in self.pairs})

    def largest(self, topic: str) -> CommandPair | None:
        return max((pair for pair in self.pairs if pair.topic == topic),
                   key=lambda pair: pair.difference, default=None)

    @property
    def max_accel_difference(self) -> float:    # [m/s^2]
        pair = self.largest('cmd/accel')
        return math.inf if pair is None else pair.difference

    def outside(self, tolerance: float) -> list[CommandPair]:
        """Return the pairs beyond ``tolerance`` [m/s^2], scaled to each topic's unit."""
        return [pair for pair in self.pairs
                if not pair.difference <= tolerance * self.scales[pair.topic]]

    def within(self, tolerance: float) -> bool:
        return not self.missing and self.compared > 0 and not self.outside(tolerance)


def rerun(bag: Bag, controller: str | None, overrides: list[str], out: Path,
          domain_id: int | None = None) -> RerunResult:
    """Re-run the recorded move through a fresh estimator and controller; compare commands.

    The fresh nodes run in the recorded mode on the bag's time: /clock is each measurement's
    stamp as it is fed. The nodes run on ``domain_id``, or the environment's ROS_DOMAIN_ID,
    or a free domain (``claim_domain``), held until they stopped.
    """
    mode = bag.custom_data.get('crane.mode', 'lockstep')
    if mode not in ('lockstep', 'realtime'):
        raise GraphError(f'{bag.path} was recorded in mode {mode!r}: a re-run knows lockstep '
                         'and realtime')
    recorded_config_only = recorded_config(bag, [])
    clock = SampleClock(recorded_config_only.timing.t_0)
    recorded = read_recording(bag, clock)
    settings = recorded_controller_settings(bag, clock)
    settings.pop('alpha', None)         # the recorded move's own, below
    recorded_sets = [f'{name}={value}' for name, value in settings.items()
                     if name != 'controller_type']
    # the alpha of the recorded move (the node's parameter may have changed it), unless --set
    config = recorded_config(
        bag, [*recorded_sets, f'mpc.alpha={recorded.moves[-1].alpha!r}', *overrides])
    domain = claim_domain(domain_id)
    options = RunOptions(controller=controller or settings.get('controller_type')
                         or bag.custom_data.get('crane.controller_type', 'mpc'),
                         mode=mode, out=out, domain_id=domain.domain_id)
    move_end = recorded_move_end(recorded.moves, config)
    if mode == 'lockstep':
        feed = recorded.measurements
        # the fresh estimator cannot go past a measurement the bag lost: feed up to it
        lost_from = first_lost_sample([sample for _, sample in feed],
                                      round(config.sensing.period / config.timing.t_0))
    else:
        start, state = realtime_start(recorded, config)
        feed, lost_from = realtime_feed(recorded, start,
                                        round(config.sensing.delay / config.timing.t_0))
        covariance, measured_from, _ = recorded_filter_start(recorded, start, state, feed,
                                                             config)
    if lost_from is not None:
        feed = [(message, sample) for message, sample in feed if sample < lost_from]
    params = [params_file(options, config)]
    if mode == 'realtime':                  # the re-run's pace is not a crane's
        params.append(_write_params(out / 'rerun_params.yaml', {
            'crane_controller': {'estimate_timeout': RERUN_ESTIMATE_TIMEOUT_S},
            'crane_estimator': {'initial_state': [float(x) for x in state],
                                'initial_sample': start, 'initial_covariance': covariance,
                                'initial_measured_from': measured_from}}))
    os.environ.update(ros_environment(domain.domain_id))
    # realtime: the fresh estimator takes the recorded commands, and the fresh controller the
    # estimates the recorded one took, as the recorded nodes did
    remaps = {'estimator_node': {'cmd/accel': RECORDED_COMMANDS},
              'controller_node': {'estimate': FORWARDED_ESTIMATES}} if mode == 'realtime' else {}
    processes = Processes(options, params, ros_environment(domain.domain_id), RERUN_NODES,
                          remaps)
    driver = RerunDriver(config, make_controller(options.controller, config).period,
                         list(recorded.commands), realtime=mode == 'realtime')
    check = processes.check_alive
    instants = set(recorded.commands['cmd/accel'])
    moving = sorted(s for s in instants if s < move_end)
    try:
        driver.wait_connected(check)
        if mode == 'lockstep':
            last_fed = driver.feed_lockstep(bar(feed, 'rerun', unit='measurement'),
                                            recorded.moves, check)
            # a command whose estimate needs measurements after the bag's last one (the
            # sensor stopped first) cannot be re-run: left out, and said so
            reproducible = {s for s in moving if s - driver.delay_samples <= last_fed}
        else:
            # realtime: one whose estimate the fresh estimator cannot give
            sources = driver.command_sources(recorded, moving, {
                s + driver.delay_samples for s in [start, *(s for _, s in feed)]})
            driver.feed_realtime(bar(feed, 'rerun', unit='measurement'), recorded, start,
                                 sources, check)
            reproducible = set(sources)
        reproducible = {s for s in reproducible
                        if all(s in recorded.commands[topic] for topic in PACING)}
        last = max(reproducible, default=-1)
        driver.wait_until(lambda: driver.answered(last), GRAPH_TIMEOUT_S, check)
    finally:
        driver.close()
        processes.stop()
        domain.release()
    pairs = [CommandPair(topic, sample, values[sample], driver.commands[topic][sample])
             for topic, values in recorded.commands.items() for sample in sorted(reproducible)
             if sample in values and sample in driver.commands[topic]]
    answered = {pair.sample for pair in pairs}
    return RerunResult(
        domain_id=domain.domain_id, mode=mode, t_0=config.timing.t_0, pairs=pairs,
        missing=sorted(reproducible - answered),
        beyond_the_bag=len({s for s in instants if s < move_end} - reproducible),
        after_the_move=sum(s >= move_end for s in instants),
        lost_from=lost_from,
        estimate_difference=estimate_difference(recorded.estimated, driver.estimates),
        filter_start=(covariance, measured_from) if mode == 'realtime' else None,
        scales={'cmd/accel': 1.0, 'cmd/force': config.plant.M + config.plant.m,
                'cmd/velocity': config.timing.t_c})


def estimate_difference(recorded: dict[int, tuple], fresh: dict[int, tuple]) -> float:
    """Return the largest difference of any estimate both hold (nan if none).

    0 when the fresh estimator reproduced the recorded one: the same inputs and start.
    """
    common = set(recorded) & set(fresh)
    if not common:
        return math.nan
    return max(abs(a - b) for sample in common for a, b in zip(recorded[sample], fresh[sample]))


def _write_params(path: Path, nodes: dict) -> Path:
    path.write_text(yaml.safe_dump({node_key(name): {'ros__parameters': values}
                                    for name, values in nodes.items()}, sort_keys=False))
    return path


def format_rerun(result: RerunResult, tolerance: float) -> str:
    """Return the re-run's comparison: every instant, the largest per topic, what is left out.

    An instant: recorded, re-run, difference, and * beyond ``tolerance``.
    """
    outside = result.outside(tolerance)
    lines = [plain(('topic', 'instant_s', 'recorded', 're-run', 'difference', ''),
                   [(pair.topic, pair.sample * result.t_0, pair.recorded, pair.rerun,
                     pair.difference, '*' if pair in outside else '')
                    for pair in result.pairs], formats=('', '.4f', '.6g', '.6g', '.3g', '')),
             f'  command instants compared  {result.compared}']
    for topic, (_, _, unit) in COMMAND_TOPICS.items():
        largest = result.largest(topic)
        if largest is not None:
            lines.append(f'  max |{topic} difference|  {largest.difference:.3g} {unit} at '
                         f'{largest.sample * result.t_0:.4f} s')
    lines.append(f'  outside the tolerance      {len(outside)} (* above)')
    if result.filter_start is not None:
        covariance, first = result.filter_start
        lines.append(f'  recorded filter            from {covariance} at sample 0, first '
                     f'measurement at {first * result.t_0:.4f} s (fitted to its estimates)')
    lines.append(f'  max |estimate difference|  {result.estimate_difference:.3g} (fresh '
                 'against recorded, any component)')
    if result.lost_from is not None:
        lines.append(f'  the bag lost measurements  from sample {result.lost_from} (a '
                     'best-effort sensor, or a recorder too far behind): the re-run stops '
                     'there')
    if result.after_the_move:
        lines.append(f'  after the move             {result.after_the_move} (after its hold '
                     'window: not compared)')
    if result.beyond_the_bag:
        lines.append(f'  beyond the bag             {result.beyond_the_bag} (their '
                     'measurements were not recorded)')
    if result.missing:
        lines.append(f'  not answered               {len(result.missing)} (first sample '
                     f'{result.missing[0]})')
    lines.append(f'  within {tolerance:g}: {"yes" if result.within(tolerance) else "NO"} '
                 '(m/s^2; the force x (M + m), the speed x t_c)')
    return '\n'.join(lines)
