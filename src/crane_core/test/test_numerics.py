"""A configuration that passes the load checks but leaves floating point stops cleanly."""

import warnings

import pytest

from crane_core.numerics import NumericalError
from crane_core.registry import make_controller
from crane_core.simulation import simulate


@pytest.fixture
def no_warnings():
    """Fail on any warning: numpy's and SciPy's must become errors inside the core."""
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        yield


@pytest.mark.parametrize('override, controller, what', [
    ('plant.l=1e20', 'lqr', 'the LQR gain'),                 # the swing out of the input's reach
    ('plant.g=1e-300', 'mpc', "the MPC's plan"),           # its squared swing scale overflows
])
def test_a_computation_out_of_floating_point_is_a_numerical_error(
        load, no_warnings, override, controller, what):
    config = load(override)
    with pytest.raises(NumericalError, match=what):
        simulate(config, make_controller(controller, config))


def test_a_plant_that_leaves_floating_point_stops_the_simulation(load, no_warnings):
    config = load('plant.M=1e-300')                # a weightless trolley: infinite acceleration
    with pytest.raises(NumericalError, match='left floating point at t = 0.0 s'):
        simulate(config, make_controller('lqr', config))
