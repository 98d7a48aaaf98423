"""The compiled kernel of a python-control LTI block (``ss``, ``tf``, gains).

``x' = A x + B u``, ``y = C x + D u``; the matrices are the kernel's
constants, stored row-major, so a new design (other gains) reuses the
compiled loop.
"""

from __future__ import annotations

import numpy as np

from .blocks import EngineError, Kernel, jit

__all__ = ["lti_kernel", "feedthrough_inputs"]


@jit
def _affine(M, rows, x, N, u, out):
    # out = M x + N u, with M (rows x nx) and N (rows x nu) row-major
    nx, nu = x.size, u.size
    for i in range(rows):
        acc = 0.0
        for j in range(nx):
            acc += M[i * nx + j] * x[j]
        for j in range(nu):
            acc += N[i * nu + j] * u[j]
        out[i] = acc


@jit
def _lti_output(t, x, u, y, A, B, C, D):
    _affine(C, y.size, x, D, u, y)


@jit
def _lti_update(t, x, u, dx, A, B, C, D):
    _affine(A, x.size, x, B, u, dx)


def feedthrough_inputs(ss) -> tuple:
    """Indices of the inputs that reach an LTI block's outputs directly
    (the nonzero columns of D)."""
    return tuple(int(i) for i in np.nonzero(np.any(
        np.asarray(ss.D, dtype=float) != 0, axis=0))[0])


def lti_kernel(ss, discrete: bool = False) -> Kernel:
    """Kernel of a ``control.StateSpace`` block.

    Parameters
    ----------
    ss : control.StateSpace
        Continuous-time (``update`` gives dx/dt), or with ``discrete`` a
        discrete-time system (``update`` gives ``x_{k+1} = A x_k + B u_k``,
        for :class:`twomass_ctrl.core.sampled.SampledSystem`).
    discrete : bool, optional
        Accept a discrete-time system.

    Raises
    ------
    EngineError
        If the block is discrete-time and ``discrete`` is false.
    """
    if not discrete and not ss.isctime():
        raise EngineError(f"block {ss.name!r} is discrete-time; put it in a "
                          "continuous loop with twomass_ctrl.sampled(sys, Ts)")
    A, B, C, D = (np.asarray(M, dtype=float) for M in (ss.A, ss.B, ss.C,
                                                         ss.D))
    return Kernel(output=_lti_output,
                  update=_lti_update if ss.nstates else None,
                  constants={"A": A.ravel(), "B": B.ravel(), "C": C.ravel(),
                             "D": D.ravel()},
                  feedthrough=feedthrough_inputs(ss), linear=True)
