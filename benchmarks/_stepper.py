"""The engine's continuous Radau run, called as the engine calls it, for
the benchmarks that count its steps (``tm.simulate`` does not report them).

The stops and the dense output are the engine's own
(``integrate._continuous_stops``), so that a benchmark times the very run
``tm.simulate`` makes (``_Runner._compiled_continuous``), outputs left out.
"""

from __future__ import annotations

import numpy as np

from twomass_ctrl.core.engine.integrate import _continuous_stops
from twomass_ctrl.core.engine.stepper import METHODS, run_sampled


def continuous_run(flat, p, T, rtol, atol, rhs=None):
    """States on ``T`` of the flattened continuous loop ``flat`` from rest,
    with packed parameters ``p``: ``(X, info)``, ``X`` one row per time,
    ``info`` :func:`run_sampled`'s (status, time reached, accepted steps,
    evaluations). ``rhs`` is the address of the right-hand side to call
    (default the loop's own ``rhs_c``); ``atol`` a scalar or one per state.
    """
    (stop_t, stop_tick, stop_row, stop_reset), (dense_t, dense_row) = \
        _continuous_stops(T, flat.breakpoints)
    n = flat.nstates
    X, info = np.zeros((T.size, n)), np.zeros(4)
    run_sampled(flat.module.rhs_c.address if rhs is None else rhs, 0,
                np.zeros(n), p, 0, flat.cidx, stop_t, stop_tick, stop_row,
                stop_reset, np.zeros(0, np.int64), METHODS["Radau"],
                float(rtol),
                np.ascontiguousarray(np.broadcast_to(
                    np.asarray(atol, dtype=float), (n,))[flat.cidx]),
                0, X, info, dense_t=dense_t, dense_row=dense_row)
    return X, info
