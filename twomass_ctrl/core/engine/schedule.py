"""Sample instants of a loop's sample-and-hold blocks, and one sample.

Both engines use the same *stops*: the sample instants of the base period
(the shortest one), the output times and the sources' breakpoints, merged
where they coincide. At a sample instant the due blocks are evaluated as
one interrupt service routine would (:mod:`twomass_ctrl.core.sampled`):

1. every block's output is evaluated in signal order, a due block giving
   the output it holds after the sample (``y_k`` from the inputs it reads
   directly, or a delayed older one);
2. then each due block reads all its inputs and steps its state.

The python engine does this here, with python-control's output functions;
the compiled engine runs the same two phases in generated code.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from ..blocks import BlockSystem
from ..lti import feedthrough_inputs
from ..sampled import SampledSystem
from . import ctlapi
from .program import SampleProgram, sample_program

__all__ = ["SamplePlan", "direct_inputs", "sample_plan", "stops",
           "python_sample"]

#: Periods that differ from a whole multiple of the shortest by more than
#: this relative amount are refused.
RATE_TOLERANCE = 1e-9


def _probe_feedthrough(leaf) -> tuple:
    """Inputs a plain python-control block's output depends on, probed at
    rest (its output at u = 0 against u = e_i); all if it cannot be
    probed."""
    try:
        x = np.zeros(leaf.nstates)
        y0 = np.asarray(leaf.output(0.0, x, np.zeros(leaf.ninputs)))
        out = []
        for i in range(leaf.ninputs):
            u = np.zeros(leaf.ninputs)
            u[i] = 1.0
            if not np.array_equal(np.asarray(leaf.output(0.0, x, u)), y0):
                out.append(i)
        return tuple(out)
    except Exception:
        return tuple(range(leaf.ninputs))


def direct_inputs(leaf) -> tuple:
    """Local indices of the inputs a leaf's output reads directly, between
    samples (a sampled block reads none: it holds its output; at a sample
    it reads ``leaf.direct_inputs``, which the sample program takes)."""
    if isinstance(leaf, SampledSystem):
        return ()
    if isinstance(leaf, BlockSystem):
        return leaf.kernel.direct_inputs(leaf.ninputs)
    if isinstance(leaf, ct.StateSpace):
        return feedthrough_inputs(leaf)
    return _probe_feedthrough(leaf)


@dataclass(frozen=True)
class SamplePlan:
    """Which leaves are sampled, and how often.

    Attributes
    ----------
    leaves : tuple of int
        Leaf numbers of the sampled blocks, in structure order.
    base : float
        The shortest period (s).
    periods : ndarray of int64
        Each sampled block's period in base periods.
    program : SampleProgram
        What one sample instant does, every leaf evaluated
        (:func:`twomass_ctrl.core.engine.program.sample_program`; the
        python engine's executor is :func:`python_sample`).
    """

    leaves: tuple
    base: float
    periods: np.ndarray
    program: SampleProgram

    def due(self, tick) -> np.ndarray:
        """The due flags (int64, one per sampled leaf) at base sample
        ``tick``: a block samples when ``tick`` is a multiple of its
        period (the compiled stepper's ``_begin`` is this rule's compiled
        twin)."""
        return (tick % self.periods == 0).astype(np.int64)


def sample_plan(structure):
    """The :class:`SamplePlan` of a loop, or None without sampled blocks.

    Raises
    ------
    ValueError
        If a period is not a whole multiple of the shortest, or the
        feedthrough at a sample instant forms an algebraic loop.
    """
    leaves = [a for a, leaf in enumerate(structure.leaves)
              if isinstance(leaf, SampledSystem)]
    if not leaves:
        return None
    Ts = [structure.leaves[a].Ts for a in leaves]
    base = min(Ts)
    periods = []
    for a, T in zip(leaves, Ts):
        m = round(T / base)
        if abs(T / base - m) > RATE_TOLERANCE * m:
            names = ", ".join(f"{structure.leaves[b].name} "
                              f"({structure.leaves[b].Ts:g} s)"
                              for b in leaves)
            raise ValueError(
                f"sample periods are not whole multiples of the shortest "
                f"(Ts = {base:g} s): block {structure.leaves[a].name!r} has "
                f"Ts = {T:g} s; sampled blocks: {names}")
        periods.append(m)
    program = sample_program(
        structure, leaves, [direct_inputs(leaf) for leaf in structure.leaves],
        evaluate=range(len(structure.leaves)))
    return SamplePlan(tuple(leaves), float(base),
                      np.array(periods, dtype=np.int64), program)


#: The most samples one sampled run may take (its stop arrays hold 32
#: bytes a sample: 320 MB at the bound; Ts = 1e-7 s over 0.5 s is 5e6 and
#: runs in seconds, Ts = 1e-9 s would be 5e8 and 16 GB).
MAX_SAMPLES = 10**7


def stops(plan, T, breakpoints):
    """Stop times of one run, with what happens at each.

    Returns
    -------
    stop_t : ndarray
        Increasing times from ``T[0]`` to ``T[-1]``.
    stop_tick : ndarray of int64
        Base-period sample number (``t = T[0] + k base``), -1 if none. No
        sample is taken at ``T[-1]``: the last output is the state
        reached, before a sample there (as a breakpoint there is not
        applied either).
    stop_row : ndarray of int64
        Index into ``T`` of the output recorded there, -1 if none.
    stop_reset : ndarray of int64
        1 at a breakpoint of the sources.
    """
    T = np.asarray(T, dtype=float)
    t0, t1 = float(T[0]), float(T[-1])
    tol = RATE_TOLERANCE * plan.base
    count = (t1 - t0) / plan.base
    if count > MAX_SAMPLES:
        # the stops are four arrays of every sample: 32 bytes each
        raise ValueError(
            f"a run of {t1 - t0:g} s sampled every Ts = {plan.base:g} s "
            f"takes {count:.3g} samples, more than MAX_SAMPLES = "
            f"{MAX_SAMPLES:.0e}; use a larger Ts or a shorter run")
    n_ticks = int(np.ceil(count - RATE_TOLERANCE)) if t1 > t0 else 0
    ticks = t0 + np.arange(n_ticks) * plan.base
    ticks = ticks[ticks < t1 - tol]
    br = np.array([b for b in breakpoints if t0 + tol < b < t1 - tol],
                  dtype=float)
    times = np.concatenate([T, ticks, br])
    tick_id = np.concatenate([np.full(T.size, -1), np.arange(ticks.size),
                              np.full(br.size, -1)]).astype(np.int64)
    row = np.concatenate([np.arange(T.size), np.full(ticks.size, -1),
                          np.full(br.size, -1)]).astype(np.int64)
    reset = np.concatenate([np.zeros(T.size + ticks.size),
                            np.ones(br.size)]).astype(np.int64)
    # the output times come first among equals: their time is kept
    order = np.lexsort((np.concatenate([np.zeros(T.size),
                                        np.ones(ticks.size + br.size)]),
                        times))
    times, tick_id, row, reset = (a[order] for a in (times, tick_id, row,
                                                      reset))
    new = np.concatenate(([True], np.diff(times) > tol))
    starts = np.flatnonzero(new)
    stop_t = times[starts]
    # equal times are adjacent after the sort: one reduction per run
    stop_tick = np.maximum.reduceat(tick_id, starts)
    stop_row = np.maximum.reduceat(row, starts)
    stop_reset = np.maximum.reduceat(reset, starts)
    return stop_t, stop_tick, stop_row, stop_reset


def python_sample(structure, plan, t, x, tick, u=None):
    """The loop's states after the samples due at base sample ``tick``.

    ``x`` is the loop's state just before ``t``; returns a new array.
    ``u`` holds the loop's inputs at ``t`` (none for a closed loop, as the
    engines run it; :func:`twomass_ctrl.core.engine.discrete.linearize` passes
    them). python-control's output functions evaluate every block, with
    the params the interconnect gave it (:func:`.ctlapi.set_params` of
    the run, as ``input_output_response`` does).
    """
    s, leaves = structure, structure.leaves
    x = np.array(x, dtype=float)
    due = {a for a, d in zip(plan.leaves, plan.due(tick)) if d}
    Y = np.zeros(s.y_off[-1])
    ext = None if u is None else s.MU @ np.asarray(u, dtype=float)

    def inputs(a):
        r0, r1 = s.u_off[a], s.u_off[a + 1]
        v = s.MY[r0:r1] @ Y
        return v if ext is None else v + ext[r0:r1]

    def states(a):
        return x[s.x_off[a]:s.x_off[a + 1]]
    def params(leaf):
        return ctlapi.current_params(leaf)
    # the python printer of the sample program: each operation executed by
    # the block's own python (python-control's output, a sampled block's
    # applied output and its sample)
    for op in plan.program.outputs:
        a, leaf = op.leaf, leaves[op.leaf]
        if a in due:
            y = leaf.applied_output(t, states(a), inputs(a), params(leaf))
        else:
            y = ctlapi.out(leaf, t, states(a), inputs(a))
        Y[s.y_off[a]:s.y_off[a + 1]] = np.asarray(y, dtype=float).ravel()
    for op in plan.program.steps:
        a = op.leaf
        if a in due:
            x[s.x_off[a]:s.x_off[a + 1]] = leaves[a].sample(
                t, states(a), inputs(a), params(leaves[a]))
    return x
