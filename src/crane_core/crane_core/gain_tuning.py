"""Tuning of the energy-based laws (33)-(35) on this crane, behind ``./crane tune``.

The paper takes the gains from Sun & Fang 2012 ([21]), which we could not find. Instead, each
law's gains are chosen for the fastest arrival on the nominal task (|p - p_d| <= 1 mm and
|v| <= 1 mm/s for good, the metric ``arrival_time_s``) with the swing within
``SWING_FRACTION`` of theta_max over the whole run, half of the limit so that the disturbed
cases keep a margin. The search is Nelder-Mead over the logarithms of the gains from fixed
starting gains and a fixed number of closed-loop runs, so it is deterministic: the same
configuration gives the same gains. Each run lasts T + ``metrics.BASELINE_HOLD_S``; a run
that does not arrive in it costs the whole run plus its final distance from p_d (in mm, as
seconds), and a swing beyond the bound costs ``SWING_PENALTY`` s per theta_max of excess.
``./crane tune`` runs it with ``sensing.ideal`` (the true state fed back, as in the paper and
``./crane reproduce``).

(33) and (34) are unchanged when all four of their gains are scaled together, so one gain of
each is held at its configured value: k_v of (33), k_E of (34).
"""

import math

import numpy as np
from scipy import optimize

from crane_core.config import CraneConfig, replace
from crane_core.metrics import arrival_time, BASELINE_HOLD_S
from crane_core.registry import make_controller
from crane_core.simulation import simulate

SWING_FRACTION = 0.5
SWING_PENALTY = 100.0           # [s per theta_max]
RUNS = 40                       # closed-loop runs per law
TUNED_GAINS = {
    'e2': ('e2_kp', 'e2_kd', 'e2_ke'),
    'tke': ('tke_kp', 'tke_kd', 'tke_kv'),
    'eem': ('eem_kp', 'eem_kd', 'eem_ka'),
}
# Starting gains, the best of a coarse grid (a factor of 2 to 3 apart) looked at by hand.
START = {'e2': (0.6, 1.5, 1.0), 'tke': (10.0, 20.0, 3.0), 'eem': (4.0, 10.0, 0.4)}


def with_gains(config: CraneConfig, gains: dict[str, float]) -> CraneConfig:
    """Return ``config`` with the ``baselines`` keys of ``gains`` replaced."""
    return replace(config, baselines=replace(config.baselines, **gains))


def cost(config: CraneConfig, law: str, gains: dict[str, float]) -> float:
    """Return the tuning cost [s] of one closed-loop run of ``law`` with ``gains``."""
    run_config = with_gains(config, gains)
    run_config = replace(run_config,
                         metrics=replace(run_config.metrics, hold_window=BASELINE_HOLD_S))
    trajectory = simulate(run_config, make_controller(law, run_config))
    state = trajectory.state
    if not np.all(np.isfinite(state)):
        return math.inf
    tolerances = config.metrics
    arrived = arrival_time(trajectory.time, state[:, 0] - config.task.p_d, state[:, 1],
                           tolerances.position_tolerance, tolerances.velocity_tolerance)
    if arrived is None:
        arrived = trajectory.time[-1] + 1e3 * abs(state[-1, 0] - config.task.p_d)
    bound = SWING_FRACTION * config.limits.theta_max
    excess = max(0.0, float(np.max(np.abs(state[:, 2]))) - bound) / config.limits.theta_max
    return float(arrived) + SWING_PENALTY * excess


def tune(config: CraneConfig, law: str) -> dict[str, float]:
    """Return the tuned gains of ``law`` ('e2', 'tke' or 'eem') by their ``baselines`` keys."""
    keys = TUNED_GAINS[law]

    def gains_at(log_gains: np.ndarray) -> dict[str, float]:
        # four significant digits, as written to crane.yaml: the cost is of what is written
        return {key: float(f'{gain:.4g}') for key, gain in zip(keys, np.exp(log_gains))}

    result = optimize.minimize(lambda x: cost(config, law, gains_at(x)), np.log(START[law]),
                               method='Nelder-Mead',
                               options={'maxfev': RUNS, 'xatol': 1e-3, 'fatol': 1e-3})
    return gains_at(result.x)
