"""DAQP on the condensed QPs of one horizon, each period warm-started from the last active set.

The active set carries over by constraint key (``CondensedQp.keys``): a period's QP shares
most of its constraints with the one before, so DAQP starts where the last solve ended.
"""

from dataclasses import dataclass
import time as clock

import daqp
import numpy as np

from crane_core.qp_condensed import ACTIVE, CondensedHorizon, IMMUTABLE, LOWER

STATUS = {1: 'solved', 2: 'solved', -1: 'primal infeasible', -2: 'cycling',
          -4: 'maximum iterations reached'}


@dataclass(frozen=True)
class DaqpResult:
    """A DAQP solve of a condensed QP, in the sparse QP's variables."""

    z: np.ndarray | None
    status: str
    iterations: int
    seconds: float             # condensing and DAQP
    solver_seconds: float      # DAQP's own set-up and solve


class DaqpSolver:
    """Solves a horizon's QPs one after the other, each warm-started from the last active set."""

    def __init__(self, horizon: CondensedHorizon, primal_tolerance: float):
        self.horizon = horizon
        self.primal_tolerance = primal_tolerance
        # the last active set, by constraint key: ACTIVE, with LOWER at the lower bound
        self._active = np.zeros(horizon.key_count, dtype=np.int32)

    def solve(self, k: int, p_data, q, low, high, max_iter: int) -> DaqpResult:
        """Condense and solve; the time counts condensing and DAQP's own set-up and solve."""
        started = clock.perf_counter()
        qp = self.horizon.condense(k, p_data, q, low, high)
        if not qp.feasible:
            return DaqpResult(None, 'primal infeasible', 0, clock.perf_counter() - started, 0.0)
        sense = np.where(qp.sense & IMMUTABLE, qp.sense, self._active[qp.keys])
        x, _, exitflag, info = daqp.solve(qp.h, qp.f, qp.c, qp.upper, qp.lower, sense,
                                          primal_tol=self.primal_tolerance, iter_limit=max_iter)
        iterations = int(info['iterations'])
        solver_seconds = info['setup_time'] + info['solve_time']
        if exitflag == -6 and iterations < max_iter:    # a dependent carried-over set: cold
            x, _, exitflag, info = daqp.solve(qp.h, qp.f, qp.c, qp.upper, qp.lower, qp.sense,
                                              primal_tol=self.primal_tolerance,
                                              iter_limit=max_iter - iterations)
            iterations += int(info['iterations'])
            solver_seconds += info['setup_time'] + info['solve_time']
        seconds = clock.perf_counter() - started
        status = STATUS.get(exitflag, f'daqp exit flag {exitflag}')
        if exitflag not in (1, 2):
            return DaqpResult(None, status, iterations, seconds, solver_seconds)
        multipliers = np.asarray(info['lam'])
        nonzero = multipliers != 0.0
        self._active[:] = 0
        self._active[qp.keys[nonzero]] = ACTIVE | np.where(multipliers[nonzero] < 0.0, LOWER, 0)
        return DaqpResult(qp.expand(np.asarray(x)), status, iterations, seconds, solver_seconds)
