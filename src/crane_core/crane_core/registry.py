"""Controllers by name: the values of ``--controller`` and of the ``controller_type`` parameter."""

from typing import Callable

from crane_core.config import CraneConfig
from crane_core.controller import Controller, CosineProfile
from crane_core.energy_laws import E2Law, EemLaw, TkeLaw
from crane_core.input_shaping import ShapedMove
from crane_core.lqr import IntegralLqr
from crane_core.mpc import EnergySwingMpc, OpenLoopPlan
from crane_core.numerics import numeric_errors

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
BASELINE_NAMES = ('e2', 'tke', 'eem', 'lqr', 'zv', 'zvd')


def make_controller(name: str, config: CraneConfig, alpha: float | None = None) -> Controller:
    """Build the controller ``name`` for one move; ``alpha`` overrides ``mpc.alpha``."""
    if name not in _CONSTRUCTORS:
        raise ValueError(
            f'unknown controller {name!r}: choose one of {", ".join(CONTROLLER_NAMES)}')
    with numeric_errors(f'the {name} controller'):
        return _CONSTRUCTORS[name](config, alpha)
