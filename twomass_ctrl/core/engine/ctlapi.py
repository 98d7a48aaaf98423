"""The python-control entries the python engine calls, in one place.

python-control 0.10 evaluates a system through its public
``dynamics(t, x, u, params)`` and ``output(t, x, u, params)``, and each
call sets the parameters again: a copy of every subsystem's dict, on every
call. ``input_output_response`` itself sets them once per run and then
calls the private ``_rhs`` and ``_out``. The python engine does the same,
for the same reason (a run makes hundreds of thousands of calls), through
these four functions only.

python-control has no public entry that sets the parameters once for many
evaluations. When it gains one, this module is the one place to change.
``tests/test_engine.py`` pins the private entries: each gives what the
public entry gives.
"""

from __future__ import annotations

__all__ = ["set_params", "current_params", "rhs", "out"]


def set_params(sys, params) -> None:
    """Set ``sys``'s parameters for the evaluations that follow: its own,
    updated by ``params`` (an interconnect passes them to its blocks), as
    ``input_output_response`` does once per run."""
    sys._update_params(params)


def current_params(sys) -> dict:
    """The parameters :func:`set_params` gave a block (an interconnect
    passes them to its blocks, which keep them); its own before any were
    set."""
    return getattr(sys, "_current_params", sys.params)


def rhs(sys, t, x, u):
    """``dx/dt`` (or the next state) of ``sys`` with the parameters set
    last; ``sys.dynamics(t, x, u, params)`` without setting them again."""
    return sys._rhs(t, x, u)


def out(sys, t, x, u):
    """The outputs of ``sys`` with the parameters set last;
    ``sys.output(t, x, u, params)`` without setting them again."""
    return sys._out(t, x, u)
