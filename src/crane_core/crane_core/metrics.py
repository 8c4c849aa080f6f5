"""Metrics of a sampled run, under the names that every command writes as JSON keys.

Energy is the paper's E = integral of F_a v dt (25) over [0, T]. With F_a held over each
plant interval the work of that interval is exactly F_a (p(n + 1) - p(n)), so that is what is
summed: braking work counts negative (regenerated), as in the paper; ``energy_positive_J``
counts only the intervals where the drive delivers work.
"""

from bisect import bisect_left

import numpy as np

from crane_core.config import CraneConfig, replace
from crane_core.simulation import LostSamplesError, sampled_trajectory, Trajectory

METRIC_KEYS = (
    'energy_J', 'energy_positive_J', 'max_swing_rad', 'residual_swing_rad',
    'residual_swing_after_rad', 'final_position_m', 'final_velocity_mps', 'final_swing_rad',
    'arrival_time_s', 'max_force_N', 'max_inertial_force_N', 'objective', 'terminal_met',
)


def arrival_time(time: np.ndarray, position_error: np.ndarray, velocity: np.ndarray,
                 position_tolerance: float, velocity_tolerance: float) -> float | None:
    """First time after which |p - p_d| and |v| stay within tolerance to the end, or None."""
    outside = ((np.abs(position_error) > position_tolerance)
               | (np.abs(velocity) > velocity_tolerance))
    if outside[-1]:
        return None
    last_outside = np.flatnonzero(outside)
    return float(time[last_outside[-1] + 1]) if last_outside.size else float(time[0])


def compute_metrics(trajectory: Trajectory, config: CraneConfig, alpha: float) -> dict:
    """All of METRIC_KEYS for a run; ``alpha`` weighs energy against swing in J of eq. (27).

    Swing and force metrics cover [0, T]; ``residual_swing_rad`` is the mean |theta| over the
    last ``metrics.residual_window`` seconds of [0, T] (the paper's), and
    ``residual_swing_after_rad`` the largest |theta| in the hold window after T (None when the
    run stops at T). ``max_inertial_force_N`` is the largest |F_a - F_r|, the actuating force
    less the friction it overcomes; Table 3 of the paper appears to report that one.
    """
    time, state = trajectory.time, trajectory.state
    tolerances = config.metrics
    period = float(time[1] - time[0])      # t_0 for a simulated run, a recorded run's own

    def index(seconds: float) -> int:
        return max(0, int(round((seconds - time[0]) / period)))
    end = index(config.task.T)                              # sample index of t = T
    position, velocity, swing = state[:, 0], state[:, 1], np.abs(state[:, 2])
    work = trajectory.actuating_force[:end] * np.diff(position[:end + 1])
    energy = float(np.sum(work))
    max_swing = float(np.max(swing[:end + 1]))
    residual_start = index(config.task.T - tolerances.residual_window)
    after = swing[end + 1:]
    final = state[end]
    terminal_met = bool(abs(final[0] - config.task.p_d) <= tolerances.position_tolerance
                        and abs(final[1]) <= tolerances.velocity_tolerance
                        and abs(final[2]) <= tolerances.swing_tolerance)
    metrics = {
        'energy_J': energy,
        'energy_positive_J': float(np.sum(np.maximum(work, 0.0))),
        'max_swing_rad': max_swing,
        'residual_swing_rad': float(np.mean(swing[residual_start:end + 1])),
        'residual_swing_after_rad': float(np.max(after)) if after.size else None,
        'final_position_m': float(final[0]),
        'final_velocity_mps': float(final[1]),
        'final_swing_rad': float(final[2]),
        'arrival_time_s': arrival_time(time, position - config.task.p_d, velocity,
                                       tolerances.position_tolerance,
                                       tolerances.velocity_tolerance),
        'max_force_N': float(np.max(np.abs(trajectory.actuating_force[:end]))),
        'max_inertial_force_N': float(np.max(np.abs(
            trajectory.actuating_force[:end] - trajectory.friction[:end]))),
        'objective': alpha * energy + (1.0 - alpha) * max_swing,
        'terminal_met': terminal_met,
    }
    return metrics


def partial_metrics(trajectory: Trajectory, config: CraneConfig, alpha: float) -> dict:
    """Return the metrics of a move cut short, over its samples; ``complete`` is False.

    Everything is computed as compute_metrics does, with T taken as the end of the record
    when it ends before T, and the residual window shortened to fit; ``terminal_met`` is
    False, since the move did not end, and ``ended_at_s`` says where the record ends.
    """
    covered = float(trajectory.time[-1])                # since the move's start
    task_time = min(config.task.T, covered)
    cut = replace(config, task=replace(config.task, T=task_time),
                  metrics=replace(config.metrics,
                                  residual_window=min(config.metrics.residual_window, task_time),
                                  hold_window=covered - task_time))
    metrics = compute_metrics(trajectory, cut, alpha)
    metrics.update(terminal_met=False, complete=False, ended_at_s=covered)
    return metrics


IDLE_HISTORY = 10_000      # samples kept between moves
# The baselines settle after T (the paper's settling times t_s reach 14.1 s, T + 7.1 s on its
# nominal task): their runs, in ./crane reproduce and ./crane tune, are held this long after T
# instead of metrics.hold_window, so that each settles within the run it is measured on.
BASELINE_HOLD_S = 13.0


class MoveMetrics:
    """The metrics of the latest move, computed as its samples come in (every plant step).

    ``start`` at the move's first sample with the move's configuration and alpha; ``add``
    each sample (state [p, v, theta, omega], effort = F_a over the interval before it); once
    the hold window after T is complete, ``add`` returns the move's metrics (compute_metrics).
    """

    def __init__(self):
        self.samples: dict[int, tuple] = {}
        self.config: CraneConfig | None = None
        self.alpha = 0.0
        self.start_sample = self.end_sample = 0

    def start(self, start_sample: int, config: CraneConfig, alpha: float) -> bool:
        """Take the move that starts at ``start_sample``; False if it cannot be measured.

        The start must be one of the samples kept (IDLE_HISTORY of them back), or at most
        IDLE_HISTORY samples ahead of the latest (a move announced before its first command
        instant, as a controller that prepares its commands does): an announcement of a move
        from further back, or from further ahead, cannot be measured.
        """
        latest = max(self.samples, default=-1)
        if start_sample not in self.samples and not latest < start_sample <= latest + IDLE_HISTORY:
            return False
        self.config, self.alpha, self.start_sample = config, alpha, start_sample
        self.end_sample = start_sample + round(
            (config.task.T + config.metrics.hold_window) / config.timing.t_0)
        self.samples = {n: x for n, x in self.samples.items() if n >= start_sample}
        return True

    def add(self, sample: int, state, effort: float) -> dict | None:
        """Take one sample; return the move's metrics when it completes the hold window.

        Between moves the recent samples are kept, since the news that a move started may
        come after its first samples.
        """
        self.samples[sample] = (state, effort)
        if self.config is None:
            if len(self.samples) > 2 * IDLE_HISTORY:
                self.samples = dict(sorted(self.samples.items())[-IDLE_HISTORY:])
            return None
        if sample != self.end_sample:
            return None
        trajectory, _ = sampled_trajectory(self.samples, self.start_sample, self.end_sample,
                                           self.config, fill_gaps=False)
        metrics = compute_metrics(trajectory, self.config, self.alpha)
        self.config = None
        return metrics


class EstimatedMoveMetrics:
    """The metrics of a move from what a controller knows: its estimates and its commands.

    On a real crane no simulator measures the move, so the controller judges it itself: its
    estimates every ``step`` plant samples (interpolated where one is missing), and as the
    effort over each interval the force F_a of the command that acted over it. Energy (25) is
    then that force times the estimated travel; ``terminal_met`` is judged on the estimate.
    """

    def __init__(self, config: CraneConfig, alpha: float, start_sample: int, step: int):
        self.config, self.alpha = config, alpha
        self.start_sample, self.step = start_sample, step
        self.samples: dict[int, tuple] = {}      # sample -> (state, effort)
        self.instants: list[int] = []            # command instants, in order
        self.forces: list[float] = []            # F_a [N] commanded from each

    def command(self, instant: int, force: float) -> None:
        """Take the force F_a [N] commanded from plant sample ``instant`` on (in order)."""
        if self.instants and instant <= self.instants[-1]:
            return                                # said again: the first one stands
        self.instants.append(instant)
        self.forces.append(force)

    def add(self, sample: int, state) -> None:
        """Take the estimate [p, v, theta, omega] of plant sample ``sample``."""
        acting = bisect_left(self.instants, sample) - 1      # the last instant before it
        if sample >= self.start_sample:
            self.samples[sample] = (state, self.forces[acting] if acting >= 0 else 0.0)

    def settled_sample(self) -> int:
        """Return the sample a goal is judged at: settle_time after T, within the hold."""
        metrics = self.config.metrics
        return self.start_sample + round(
            (self.config.task.T + min(metrics.settle_time, metrics.hold_window))
            / self.config.timing.t_0)

    def goal_reached(self) -> tuple[bool, tuple | None]:
        """Say whether the goal is reached, and the estimate it was judged on (None: none).

        The latest estimate at or before ``settled_sample`` within the goal tolerances of
        p_d and of zero swing.
        """
        settled = self.settled_sample()
        earlier = [sample for sample in self.samples if sample <= settled]
        if not earlier:
            return False, None
        state = self.samples[max(earlier)][0]
        metrics = self.config.metrics
        return (abs(state[0] - self.config.task.p_d) <= metrics.goal_position_tolerance
                and abs(state[2]) <= metrics.goal_swing_tolerance), state

    def metrics(self, end_sample: int) -> dict:
        """Return the move's metrics over [start, end_sample]; {} without two estimates.

        ``compute_metrics`` when the record covers T and the hold window, else
        ``partial_metrics`` (a move stopped or cancelled).
        """
        if end_sample - self.start_sample < self.step:
            return {}
        try:
            trajectory, _ = sampled_trajectory(self.samples, self.start_sample, end_sample,
                                               self.config, fill_gaps=True, step=self.step)
        except LostSamplesError:
            return {}
        full = round((self.config.task.T + self.config.metrics.hold_window)
                     / self.config.timing.t_0)
        if end_sample - self.start_sample >= full:
            return compute_metrics(trajectory, self.config, self.alpha)
        return partial_metrics(trajectory, self.config, self.alpha)


def solver_summary(reports) -> dict:
    """Per-period solver figures of an MPC run (the start-of-move plan counted apart).

    ``reports``: a solving controller's ``reports``, one per command; those of the hold
    after T (status 'hold') are left out.
    """
    periods = [r for r in reports if r.status != 'hold']
    times = sorted(r.solve_time_s for r in periods[1:])
    return {
        'periods': len(periods),
        'softened_periods': [round(r.time, 6) for r in periods if r.softened],
        'statuses': sorted({r.status for r in periods}),
        'start_plan_ms': 1e3 * periods[0].solve_time_s,
        'start_plan_rounds': periods[0].convexification_rounds,
        'median_solve_ms': 1e3 * times[len(times) // 2] if times else None,
        'max_solve_ms': 1e3 * times[-1] if times else None,
        'max_iterations': max((r.iterations for r in periods[1:]), default=None),
    }
