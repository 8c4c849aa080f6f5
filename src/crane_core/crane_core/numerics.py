"""Floating-point trouble inside the core, as an error that says which computation failed.

A configuration can pass every check of ``crane_core.config`` and still drive a computation
out of floating point: a rope so long that the swing vanishes from the discretized model and
no LQR gain exists, a limit so large that the QP's squared scales overflow. numpy and SciPy
then warn and carry on with inf or NaN, and the run fails later, far from the cause. Inside
``numeric_errors`` such a warning or failure stops the computation at once with a
NumericalError (a ValueError, as a bad value is), which the command line reports in one line.
"""

from contextlib import contextmanager
import warnings

import numpy as np


class NumericalError(ValueError):
    """A computation of the core left floating point for the configuration's values."""


@contextmanager
def numeric_errors(what: str):
    """Run the block with overflow, invalid operations and SciPy's warnings as errors.

    ``what`` names the computation in the message (``'the LQR gain'``). Underflow stays
    silent: a quantity too small to matter is not a bad input.
    """
    try:
        with np.errstate(over='raise', invalid='raise', divide='raise', under='ignore'), \
                warnings.catch_warnings():
            warnings.simplefilter('error', RuntimeWarning)     # SciPy's LinAlgWarning too
            yield
    except (FloatingPointError, OverflowError, ZeroDivisionError, RuntimeWarning,
            np.linalg.LinAlgError) as error:
        raise NumericalError(
            f'{what} has no finite result ({str(error).splitlines()[0]}): a configuration '
            'value is outside the range the model can compute with') from None
