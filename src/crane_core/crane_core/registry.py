"""Controllers by name: the values of ``--controller`` and of the ``controller_type`` parameter.

``start_controller`` is how every driver accepts a goal: it builds the controller, lets it plan
from the crane's state, and checks that the move stays within the limits, or raises
InfeasibleTaskError with the reason.
"""

from typing import Callable, Sequence

import numpy as np

from crane_core.config import CraneConfig, replace
from crane_core.controller import (check_reachable, Controller, CosineProfile,
                                   InfeasibleTaskError)
from crane_core.energy_laws import E2Law, EemLaw, TkeLaw
from crane_core.input_shaping import ShapedMove
from crane_core.lqr import IntegralLqr
from crane_core.mpc import EnergySwingMpc, OpenLoopPlan
from crane_core.numerics import numeric_errors
from crane_core.simulation import simulate

# name -> constructor from (config, alpha); alpha only matters to the MPC and the open loop
_CONSTRUCTORS: dict[str, Callable[[CraneConfig, float | None], Controller]] = {
    'mpc': EnergySwingMpc,
    'open_loop': OpenLoopPlan,
    'profile': lambda config, alpha: CosineProfile(config),
    'e2': lambda config, alpha: E2Law(config),
    'tke': lambda config, alpha: TkeLaw(config),
    'eem': lambda config, alpha: EemLaw(config),
    'lqr': lambda config, alpha: IntegralLqr(config),
    'zv': lambda config, alpha: ShapedMove(config, 'zv'),
    'zvd': lambda config, alpha: ShapedMove(config, 'zvd'),
}
CONTROLLER_NAMES = tuple(_CONSTRUCTORS)
SPEED_TRACKING = 0.01      # a predicted run may pass v_max by this fraction: the drive's lag
BASELINE_NAMES = ('e2', 'tke', 'eem', 'lqr', 'zv', 'zvd')


def make_controller(name: str, config: CraneConfig, alpha: float | None = None) -> Controller:
    """Build the controller ``name`` for one move; ``alpha`` overrides ``mpc.alpha``."""
    if name not in _CONSTRUCTORS:
        raise ValueError(
            f'unknown controller {name!r}: choose one of {", ".join(CONTROLLER_NAMES)}')
    with numeric_errors(f'the {name} controller'):
        return _CONSTRUCTORS[name](config, alpha)


def predicted_excess(name: str, config: CraneConfig, alpha: float | None,
                     distance: float) -> str | None:
    """Say which limit a move over ``distance`` [m] would break, predicted; None if none.

    The prediction runs the controller on the nominal crane (true state, no disturbance, no
    parameter steps) from rest, unsupervised, over the task and its hold window.
    """
    nominal = replace(config, task=replace(config.task, p_d=distance), changes=(),
                      disturbance=replace(config.disturbance, kind='none'),
                      sensing=replace(config.sensing, ideal=True))
    run = simulate(nominal, make_controller(name, nominal, alpha), supervised=False)
    limits = config.limits
    speed, swing = np.max(np.abs(run.state[:, 1])), np.max(np.abs(run.state[:, 2]))
    if speed > limits.v_max * (1.0 + SPEED_TRACKING):
        return (f'{name} would reach {speed:.4g} m/s on this move (predicted on the nominal '
                f'crane), above limits.v_max = {limits.v_max} m/s')
    if swing > limits.theta_max:
        return (f'{name} would swing the payload to {swing:.4g} rad on this move (predicted '
                f'on the nominal crane), above limits.theta_max = {limits.theta_max} rad')
    return None


def start_controller(name: str, config: CraneConfig, alpha: float | None,
                     state: Sequence[float]) -> Controller:
    """Return the controller ``name`` started for the task of ``config`` from ``state``.

    InfeasibleTaskError with the reason when the goal cannot be done within the limits: the
    MPC and the open loop find no plan (their constraints are the limits); for every other
    controller the move is longer than the limits allow in T, or it breaks a limit on a
    predicted run of the move.
    """
    controller = make_controller(name, config, alpha)
    controller.start(state)
    if not controller.plans_within_limits:
        check_reachable(config, config.task.p_d - float(state[0]))
        excess = predicted_excess(name, config, alpha, config.task.p_d - float(state[0]))
        if excess is not None:
            raise InfeasibleTaskError(excess)
    return controller
