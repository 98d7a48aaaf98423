"""A sampled loop over one period, as a discrete-time linear model.

A loop with sample-and-hold blocks (:class:`~twomass_ctrl.core.sampled.SampledSystem`)
is a *sampled-data* system: between samples its continuous blocks (the
plant) flow with the held outputs constant; at every sample instant the
due blocks take one sample (:func:`~.schedule.python_sample`, the one
sample rule of the python engine). Over one period ``T`` the loop is the
map ``x_{k+1} = F(x_k, u_k)`` of its whole state just before the sample,
and :func:`linearize` returns its Jacobian as a ``control.StateSpace``
with ``dt = T``:

* the sample: ``x^+ = S(x, u)`` linearised by central differences of
  :func:`~.schedule.python_sample` (exact for linear blocks up to
  rounding; the toolbox's kernels are evaluated as the engines evaluate
  them, the delay line shifted as they shift it);
* the flow: python-control's linearisation of the loop as a continuous
  system at ``(S(x_0, u_0), u_0)`` (the held states have zero derivative
  there), discretised exactly for inputs held over the period (zero-order
  hold, ``expm`` of the augmented matrix, as ``control.c2d(..., 'zoh')``);
* ``x_{k+1} = Phi S(x_k, u_k) + Gamma u_k`` and the outputs
  ``y_k = C S(x_k, u_k) + D u_k``: the loop's outputs at ``t_k`` after the
  sample, as :func:`twomass_ctrl.run.simulate.simulate` records them.

The loop's inputs are taken as held over each period (the zero-order-hold
model of a reference or load that the drive samples). Blocks of several
periods are composed over the shortest common multiple of their periods
(the lifted model, ``dt`` that multiple). For a linear plant and linear
(discrete) controller blocks the result equals ``control.c2d`` of the plant
fed back through the discrete controller; the tests check it.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
import scipy.linalg

from ..blocks import linearized_name, numeric_jacobian, point_vector
from ..sampled import SampledSystem
from . import ctlapi
from .schedule import python_sample, sample_plan
from .structure import LoopStructure, leaf_systems

__all__ = ["SampledLoop", "linearize", "mark_sampled", "is_sampled",
           "rest_state", "REST_SAMPLES"]

#: Samples :func:`rest_state` takes at most before the state must repeat:
#: the longest delay line (16) and a speed estimator's priming, twice over.
REST_SAMPLES = 40


def is_sampled(sys) -> bool:
    """Whether ``sys`` is, or holds, a sampled block."""
    if isinstance(sys, SampledSystem):
        return True
    return isinstance(sys, ct.InterconnectedSystem) and any(
        isinstance(leaf, SampledSystem) for leaf in leaf_systems(sys))


def _lifted_ticks(plan) -> int:
    """Base periods after which every sampled block is due again at once."""
    return math.lcm(*(int(p) for p in plan.periods))


def rest_state(sys, u0=0.0, t=0.0, params=None) -> np.ndarray:
    """The state a sampled loop's samples leave at rest.

    From zero states, samples are taken with the inputs ``u0`` (held)
    until the state repeats: a speed estimator is then primed (its first
    reading taken, ``primed = 1``), a delay line filled. This is the
    operating point "at rest" to linearise at: at ``x = 0`` an estimator
    is still before its first reading, where its output is 0 whatever it
    reads. The flow between samples is not taken: the point is an
    equilibrium of the loop when its held outputs are zero at rest (every
    toolbox controller's are) and the plant rests at zero torque.

    Raises
    ------
    ValueError
        If ``sys`` has no sampled block, or the state does not repeat
        within :data:`REST_SAMPLES` periods (naming the states that move).
    """
    s = LoopStructure.of(sys)
    plan = sample_plan(s)
    if plan is None:
        raise ValueError(f"{sys.name!r} has no sampled block: its rest state"
                         " is the one you choose (x0)")
    ctlapi.set_params(sys, params)
    u0 = point_vector(u0, sys.ninputs, "u0", sys)
    ticks = _lifted_ticks(plan)
    x = np.zeros(sys.nstates)
    for _ in range(REST_SAMPLES):
        new = x
        for k in range(ticks):
            new = python_sample(s, plan, t + k * plan.base, new, k, u0)
        if np.array_equal(new, x):
            return x
        x = new
    moving = [sys.state_labels[i] for i in np.flatnonzero(new != x)]
    raise ValueError(f"{sys.name!r} has no rest state: after "
                     f"{REST_SAMPLES} periods at u0 the samples still change"
                     f" {', '.join(moving[:6])}")


def _zoh(A, B, T):
    """``(Phi, Gamma)`` of ``x' = A x + B u`` over ``T`` with ``u`` held."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], E[:n, n:]


def linearize(sys, x0=None, u0=0.0, t=0.0, params=None, eps=1e-6,
              name=None):
    """Linearise a toolbox loop or block, names kept; a sampled one at its
    sample period.

    Parameters
    ----------
    sys : IO system
        A loop (``control.InterconnectedSystem``) or a block. Without a
        sampled block this is ``control.linearize(sys, x0, u0, t, params,
        eps, copy_names=True)``.
    x0, u0 : array or float, optional
        The operating point: the states (for a sampled loop: just before a
        sample) and the inputs (held over the period). A scalar is used
        for every entry. ``x0`` None (the default): zero for a continuous
        system; for a sampled one :func:`rest_state` (its estimators
        primed), the point to give ``control.linearize`` too.
    t : float, optional
        Time of the (first) sample (s).
    params : dict, optional
        Parameter values, as python-control's ``params``.
    eps : float, optional
        Relative perturbation of the finite differences.
    name : str, optional
        Name of the linear system (default python-control's
        ``'<name>$linearized'``).

    Returns
    -------
    control.StateSpace
        Continuous for a continuous system; for a sampled one discrete with
        ``dt`` its sample period (the common multiple of several periods),
        the system's state, input and output names kept. The states are
        the loop's, just before each sample: a held output without delay
        is overwritten at every sample, so it adds a pole at zero that no
        input or output sees.

    Raises
    ------
    ValueError
        For an operating point of the wrong size or not finite, or a
        ``eps`` not in (0, 1e-2].

    Examples
    --------
    >>> import numpy as np
    >>> import twomass_ctrl as tm
    >>> lin = tm.linearize(tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3)))
    >>> lin.dt, lin.input_labels[:1]
    (0.001, ['theta_ref'])
    >>> bool(np.all(np.abs(lin.poles()) < 1))
    True
    """
    if not isinstance(sys, ct.InputOutputSystem):
        raise ValueError(f"sys = {sys!r} is not a python-control IO system")
    if not (isinstance(eps, (int, float)) and 0 < eps <= 1e-2):
        raise ValueError(f"eps = {eps!r} must be a number in (0, 1e-2]")
    if x0 is None and is_sampled(sys) and not isinstance(sys,
                                                         SampledSystem):
        x0 = rest_state(sys, u0, t, params)
    x0 = point_vector(x0, sys.nstates, "x0", sys)
    u0 = point_vector(u0, sys.ninputs, "u0", sys)
    if isinstance(sys, SampledSystem):
        return sys.linearize(x0, u0, t=t, params=params, eps=eps, name=name)
    if not is_sampled(sys):
        base = ct.InterconnectedSystem.linearize if isinstance(
            sys, ct.InterconnectedSystem) else type(sys).linearize
        return base(sys, x0, u0, t=t, params=params, eps=eps,
                    copy_names=True, name=name or linearized_name(sys))
    return _sampled_linearize(sys, x0, u0, float(t), params, eps,
                              name or linearized_name(sys))


def _sampled_linearize(sys, x0, u0, t, params, eps, name):
    s = LoopStructure.of(sys)
    plan = sample_plan(s)
    ctlapi.set_params(sys, params)
    n, m = sys.nstates, sys.ninputs
    # the lifted period: every block due again at once
    ticks = _lifted_ticks(plan)
    Tb = plan.base

    def sample(tick):
        def f(z):
            return python_sample(s, plan, t + tick * Tb, z[:n], tick, z[n:])
        return numeric_jacobian(f, np.concatenate([x0, u0]), eps)
    # the flow at the point the first sample leaves
    x_plus = python_sample(s, plan, t, x0, 0, u0)
    lin = ct.InterconnectedSystem.linearize(sys, x_plus, u0, t=t,
                                            params=params, eps=eps)
    Ac, Bc, Cc, Dc = (np.asarray(M, dtype=float).reshape(shape) for M, shape
                      in ((lin.A, (n, n)), (lin.B, (n, m)),
                          (lin.C, (sys.noutputs, n)),
                          (lin.D, (sys.noutputs, m))))
    Phi, Gam = _zoh(Ac, Bc, Tb)
    A, B = np.eye(n), np.zeros((n, m))
    first = None
    for k in range(ticks):
        J = sample(k)
        Jx, Ju = J[:, :n], J[:, n:]
        if k == 0:
            first = (Jx, Ju)
        # x <- Phi (Jx x + Ju u) + Gam u, composed with what came before
        A, B = Phi @ Jx @ A, Phi @ (Jx @ B + Ju) + Gam
    Jx, Ju = first
    C, D = Cc @ Jx, Cc @ Ju + Dc
    return ct.ss(A, B, C, D, dt=ticks * Tb, inputs=sys.input_labels,
                 outputs=sys.output_labels, states=sys.state_labels,
                 name=name)


class SampledLoop(ct.InterconnectedSystem):
    """An interconnect with sample-and-hold blocks
    (:class:`~twomass_ctrl.core.sampled.SampledSystem`), as the loop builders
    return it for a sampled drive; it simulates as any interconnect.

    ``control.linearize`` returns its discrete-time model at the sample
    period (:func:`linearize`), names kept: python-control's continuous
    linearisation would read the held states as constants (a pole at zero
    for each, and no sampling).
    """

    def linearize(self, x0, u0=None, t=0, params=None, eps=1e-6,
                  copy_names=True, name=None, **kwargs):
        """:func:`linearize` (python-control's signature; the names are
        always kept, ``copy_names`` is accepted for it)."""
        if kwargs:
            raise ValueError(f"linearize of the sampled loop {self.name!r}:"
                             f" {sorted(kwargs)} not supported (it keeps "
                             "the loop's names)")
        return linearize(self, x0, u0, t=t, params=params, eps=eps,
                         name=name)


def mark_sampled(loop):
    """``loop`` as a :class:`SampledLoop` if it holds a sampled block
    (the same object, its class changed), else ``loop`` as it is."""
    if type(loop) is ct.InterconnectedSystem and is_sampled(loop):
        loop.__class__ = SampledLoop
    return loop
