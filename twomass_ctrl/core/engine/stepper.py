"""The compiled engine's sampled-data loop: integrators that never return to
Python between samples.

A loop with sample-and-hold blocks (:class:`twomass_ctrl.core.sampled.SampledSystem`)
is a continuous plant whose inputs jump at the sample instants. CyRK's solver
integrates one interval per call from Python; at 50,000 samples a run that
would cost as much as the mathematics many times over. :func:`run_sampled`
therefore walks the whole run in compiled code: at each *stop* (a sample
instant, an output time or a source breakpoint) it applies the due blocks'
discrete updates (the generated ``sample_c``), records the state, and
integrates the continuous states to the next stop with one of two methods,
ported line by line from scipy's ``solve_ivp`` so that the python engine
(which calls scipy between samples) runs the same algorithms:

* ``'Radau'``: Radau IIA of order 5, scipy's ``Radau`` (Hairer and Wanner,
  *Solving ODEs II*, IV.8): simplified Newton on the transformed collocation
  system, a real and a complex LU, the third-order embedded error estimate
  and Gustafsson's step-size predictor. The Jacobian is a forward-difference
  estimate, refreshed when Newton stalls (as scipy's ``num_jac``, but with a
  fixed increment ``sqrt(eps) max(|z_j|, atol_j/rtol)``). Stiff parts (friction,
  a fast torque loop) stay on it: this is the default. Where the loop's
  right-hand side is affine in the integrated states between samples (a
  linear plant under sampled controllers), each step's Newton solve is the
  one iteration that is exact for it.
* ``'RK45'``: Dormand-Prince 5(4), scipy's ``RK45``, for non-stiff plants.

The step size carries over from one interval to the next (a sample instant
is not a restart: the method is one-step, and its error control copes with
the jump of the held inputs); a source breakpoint selects a fresh first step
as scipy would at the start of a new call. Only the continuous states
(``cidx``) are integrated; the held and discrete states are constants
between samples.

The module also holds the calls into a generated module's compiled
entries by their addresses (the intrinsics ``call_rhs`` and ``call_at``,
:func:`outputs_grid`, :func:`rhs_at`, :func:`outputs_at`,
:func:`sample_at`), beside every compiled function that uses them.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

#: The step loops and their helpers allocate nothing (every array comes
#: from :func:`run_sampled`), so they are compiled without numba's
#: reference counting (``_nrt=False``): at one step per sample the atomic
#: increments and decrements of every array argument cost more than the
#: arithmetic (perf showed NRT_incref/decref at a third of the run; without
#: them the paper loop at Ts = 1e-4 runs about twice as fast).
nonrt = njit(cache=True, nogil=True, error_model="numpy", _nrt=False)

__all__ = ["METHODS", "run_sampled", "compile_stop_loop",
           "stop_loop_compiled", "call_rhs", "call_at", "outputs_grid",
           "rhs_at", "outputs_at", "sample_at"]

#: What a step calls on every step or stop (the step functions, the
#: right-hand side's scatter and gather, what happens at a stop) is
#: inlined by numba into the one stop loop (:func:`_run`): as calls, with
#: the run's arrays as their arguments (below), the step functions made
#: the paper loop at Ts = 1e-4 1.4x slower, and the stop and the
#: right-hand side's calls another 1.2x. The small helpers (LU solve,
#: norm, step-size predictor) stay calls: inlined at their many call
#: sites they made the stepper compile 5 s longer for 2 to 4 % of a run.
inline_nonrt = njit(cache=True, nogil=True, error_model="numpy", _nrt=False,
                    inline="always")

#: Methods of :func:`run_sampled`, by number.
METHODS = {"Radau": 0, "RK45": 1}

EPS = float(np.finfo(float).eps)
DIVERGENCE_LIMIT = 1e8

# --- Radau IIA (5): scipy.integrate._ivp.radau's constants ---------------
S6 = 6 ** 0.5
RADAU_C = np.array([(4 - S6) / 10, (4 + S6) / 10, 1.0])
RADAU_E = np.array([-13 - 7 * S6, -13 + 7 * S6, -1.0]) / 3
MU_REAL = 3 + 3 ** (2 / 3) - 3 ** (1 / 3)
MU_COMPLEX = (3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3))
              - 0.5j * (3 ** (5 / 6) + 3 ** (7 / 6)))
RADAU_T = np.array([
    [0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
    [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
    [1, 1, 0]])
RADAU_TI = np.array([
    [4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
    [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
    [0.50287263494578682, -2.57192694985560522, 0.59603920482822492]])
# the collocation polynomial (dense output) of the last step: Q = Z^T P
RADAU_P = np.array([
    [13 / 3 + 7 * S6 / 3, -23 / 3 - 22 * S6 / 3, 10 / 3 + 5 * S6],
    [13 / 3 - 7 * S6 / 3, -23 / 3 + 22 * S6 / 3, 10 / 3 - 5 * S6],
    [1 / 3, -8 / 3, 10 / 3]])
NEWTON_MAXITER = 6
#: A Newton increment below this (in the error norm's units: 1 is the
#: tolerance) that no longer contracts counts as converged: the iteration
#: has reached the rounding of the right-hand side. A stiff loop's
#: right-hand side (the SMC's differentiators: d(v')/d(theta_l) ~ 1e10)
#: is noisy at a few hundredths of the tolerance at rtol 1e-6, above
#: scipy's Newton tolerance (``min(0.03, rtol ** 0.5)`` = 1e-3 there);
#: scipy's test then calls it divergence, and halves the step, refreshes
#: the Jacobian and fails again (the tuned SMC on the staircase: 25,000
#: failed solves in 16,000 steps, 24 evaluations per step). 0.03 is
#: scipy's loosest Newton tolerance, and about what Hairer's RADAU5 asks
#: in these units (its tolerance is ``0.1 rtol^(2/3)``). A slow
#: contraction (rate < 1) counts only where the error it predicts,
#: ``rate / (1 - rate)`` times the increment, is below it too.
NEWTON_NOISE = 0.03
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
SAFETY = 0.9

# --- Dormand-Prince 5(4): scipy.integrate._ivp.rk.RK45's tableau ----------
DP_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1])
DP_A = np.array([
    [0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]])
DP_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
DP_E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200,
                 -22 / 525, 1 / 40])

#: The step-size collapse, on both engines: a run gives up when, at the
#: mean step of its last COLLAPSE_STEPS accepted steps, the rest of the
#: run (of the segment, on the python engine) would take more than
#: COLLAPSE_PROJECTED steps. Where a loop's switching becomes a true
#: discontinuity (q_m = 1e15 on ks22), Radau creeps on at tiny steps:
#: scipy's at 1e-10 s from t = 0.0724 s, each step costing a
#: python-control Jacobian, for hours; this stepper, whose Newton accepts
#: the rounding floor (:data:`NEWTON_NOISE`), at about 1e-8 s, which ran
#: the 5 s through in 390 s before this rule (now it stops at t = 0.088 s,
#: in 0.6 s). A hard run takes fewer: the tuned SMC on the ideal drive's
#: staircase at rtol 1e-8, where its right-hand side's rounding is above
#: the tolerance, 2.2 to 2.7 million steps (35 to 49 s); 1e7 would stop
#: it. The stepper counts in blocks of COLLAPSE_STEPS, beyond the steps
#: its remaining stops force, the python engine over its last
#: COLLAPSE_STEPS.
COLLAPSE_STEPS = 500
COLLAPSE_PROJECTED = 1e8

# status codes of run_sampled (info[0])
OK, DIVERGED, STEP_LIMIT, STEP_TOO_SMALL, SINGULAR = 0, 1, 2, 3, 4


@nonrt
def _rms(v, scale):
    acc = 0.0
    for i in range(v.size):
        acc += (v[i] / scale[i]) ** 2
    return math.sqrt(acc / max(v.size, 1))


@nonrt
def _lu_factor(A, piv):
    """In-place LU with partial pivoting (LAPACK's row swaps in ``piv``);
    the diagonal of U is stored inverted, so a solve only multiplies.
    False if a pivot is exactly zero. A row whose multiplier is zero is
    left as it is (Hairer's ``DEC`` does): the same factors, except that
    an infinite entry of the pivot row no longer spreads NaN into it, so
    a non-finite matrix may fail here as singular."""
    n = A.shape[0]
    for k in range(n):
        p, m = k, abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > m:
                m, p = abs(A[i, k]), i
        piv[k] = p
        if p != k:
            for j in range(n):
                A[k, j], A[p, j] = A[p, j], A[k, j]
        if A[k, k] == 0:
            return False
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            A[i, k] *= inv
            f = A[i, k]
            if f != 0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
        A[k, k] = inv
    return True


@nonrt
def _lu_solve(A, piv, b):
    """Solve with :func:`_lu_factor`'s result, in place on ``b``."""
    n = A.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    # each sum in a local: b[i] updated in memory would be stored and
    # reloaded at every term (b may alias A as far as the compiler knows)
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= A[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= A[i, j] * b[j]
        b[i] = acc * A[i, i]            # the inverted pivot


# --- calls into a generated module's compiled entries, by address -------
#
# A generated module compiles its body once, as the C function rhs_c
# (with sample_c, a sampled loop's samples: codegen): the right-hand side,
# and with the parameter vector's last slot set the loop's outputs. The
# integrators here, CyRK (which takes rhs_c's address itself), the grid
# of outputs after a run (outputs_grid) and the python path's single calls
# (rhs_at, outputs_at, sample_at) reach them through their addresses with
# the two intrinsics below, compiled once for every loop. numba compiles a
# function that another one calls in the callee's own module, links it
# into the caller's and optimises and emits its machine code there once
# more: a generated function that called its body's @jit twin paid for
# the body twice. A call through an address is not inlined; it costs a
# few nanoseconds against the tens to hundreds of the body.
#
# They live in this file with every compiled function that uses them:
# numba keys a cached function by its own source file only, and an
# intrinsic is compiled into its callers' machine code, so an edit here
# must invalidate them all.


def _contiguous(*arrays) -> bool:
    """Whether every argument is a C-contiguous array: a call passes each
    one's data pointer, which is the array only for those."""
    return all(isinstance(a, types.Array) and a.layout == "C"
               for a in arrays)


def _data(context, builder, arrty, value):
    return cgutils.create_struct_proxy(arrty)(context, builder,
                                              value=value).data


@intrinsic
def call_rhs(typingctx, address, dy, t, y, args):
    """Call a generated ``rhs_c(dy, t, y, args)`` at ``address`` (a C
    function pointer) on C-contiguous arrays (CyRK's signature: the
    derivative first)."""
    if not _contiguous(dy, y, args):
        return None
    sig = types.void(types.intp, dy, types.float64, y, args)

    def codegen(context, builder, signature, llargs):
        ptr = ir.DoubleType().as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ir.DoubleType(), ptr,
                                               ptr])
        fn = builder.inttoptr(llargs[0], fnty.as_pointer())
        a = signature.args
        builder.call(fn, [_data(context, builder, a[1], llargs[1]),
                          llargs[2],
                          _data(context, builder, a[3], llargs[3]),
                          _data(context, builder, a[4], llargs[4])])
        return context.get_dummy_value()
    return sig, codegen


@intrinsic
def call_at(typingctx, address, t, x, p, z):
    """Call a generated ``f(t, x, p, z)`` at ``address`` on arrays, each
    passed as a pointer to its data: ``sample_c`` (``z`` the int64 due
    flags); C-contiguous arrays only."""
    if not _contiguous(x, p, z):
        return None
    sig = types.void(types.intp, types.float64, x, p, z)

    def codegen(context, builder, signature, llargs):
        a = signature.args
        fnty = ir.FunctionType(ir.VoidType(), [ir.DoubleType()] + [
            context.get_value_type(arr.dtype).as_pointer()
            for arr in a[2:]])
        fn = builder.inttoptr(llargs[0], fnty.as_pointer())
        builder.call(fn, [llargs[1]] + [
            _data(context, builder, arr, v)
            for arr, v in zip(a[2:], llargs[2:])])
        return context.get_dummy_value()
    return sig, codegen


# compiled once for every loop
_jit = njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _flagged(p):
    """A copy of the parameter vector ``p`` with its last slot, the
    generated ``rhs_c``'s outputs flag, set."""
    q = p.copy()
    q[q.size - 1] = 1.0
    return q


@_jit
def outputs_grid(address, T, X, p, out):
    """The outputs at every row of ``X`` (one per time of ``T``) into the
    rows of ``out``, by the generated ``rhs_c`` at ``address``."""
    q = _flagged(p)
    for i in range(T.size):
        call_rhs(address, out[i], T[i], X[i], q)


@_jit
def rhs_at(address, t, x, p, dx):
    """``dx`` at ``(t, x)`` by the generated ``rhs_c`` at ``address``."""
    call_rhs(address, dx, t, x, p)


@_jit
def outputs_at(address, t, x, p, y):
    """The outputs ``y`` at ``(t, x)`` by the generated ``rhs_c`` at
    ``address``."""
    call_rhs(address, y, t, x, _flagged(p))


@_jit
def sample_at(address, t, x, p, due):
    """The due samples at ``t``, in place on ``x``, by ``sample_c``."""
    call_at(address, t, x, p, due)


# The run's arrays travel in five tuples, each unpacked where it is used
# (numba passes a tuple's arrays as it passes them one by one):
#
# * ``ev = (rhs, x, cidx, u, p, dx)``: what evaluates the right-hand side
#   (the address of the loop's ``rhs_c``, the full state, the continuous
#   states' indices, the held-at-zero inputs, the parameters, the full dx);
# * ``stops = (stop_t, stop_tick, stop_row, stop_reset, periods, due, X,
#   sample, dense_t, dense_row)``: the run's stops (:func:`run_sampled`),
#   the due flags, the recorded states, the address of the loop's
#   ``sample_c``, and the times between stops whose states Radau's
#   collocation polynomial gives (:func:`_dense`), with their rows of ``X``;
# * ``st = (z, f, work, f1, scale, J, sc, counts, tinfo)``: the
#   integrator's state (continuous states, their derivative, scratch,
#   tolerance scale, Jacobian, the solver's scalars ``sc``, step and
#   evaluation counts, the time of the last stop begun, or where the run
#   failed);
# * ``tol = (rtol, atol, newton_tol, affine, polynomial)``: the
#   tolerances, 1 where the right-hand side is affine in ``z``
#   (:func:`_radau_newton`), and 1 where a Radau step's collocation
#   polynomial is read: as the next Newton's seed (not affine) or for the
#   dense output (:func:`_radau_step`);
# * ``rw = (F, Z, W, ynew, err, fr, Q, yold, LUr, LUc, fc, piv_r, piv_c)``:
#   Radau's work arrays; ``kw = (K, ynew, err)``: Dormand-Prince's (the
#   other method's is None: :func:`_run`).


@inline_nonrt
def _f_row(ev, t, z, out, row):
    """:func:`_f` into row ``row`` of ``out`` (a row view would cost a
    reference count per call, as much as the mathematics)."""
    rhs, x, cidx, u, p, dx = ev
    for i in range(cidx.size):
        x[cidx[i]] = z[i]
    call_rhs(rhs, dx, t, x, p)
    for i in range(cidx.size):
        out[row, i] = dx[cidx[i]]


@inline_nonrt
def _f(ev, t, z, out):
    """dz/dt of the continuous states ``z`` (the others held in ``x``)
    into ``out``; ``ev[0]`` is the address of the loop's ``rhs_c``."""
    rhs, x, cidx, u, p, dx = ev
    for i in range(cidx.size):
        x[cidx[i]] = z[i]
    call_rhs(rhs, dx, t, x, p)
    for i in range(cidx.size):
        out[i] = dx[cidx[i]]


@nonrt
def _initial_step(ev, t0, t_bound, order, st, tol):
    """scipy's ``select_initial_step`` (Hairer, Norsett and Wanner, I.II.4)
    from ``z`` and its derivative ``f``."""
    z, f0, work, f1, scale = st[0], st[1], st[2], st[3], st[4]
    rtol, atol = tol[0], tol[1]
    n = z.size
    length = abs(t_bound - t0)
    if n == 0 or length == 0.0:
        return length
    for i in range(n):
        scale[i] = atol[i] + abs(z[i]) * rtol
    d0, d1 = _rms(z, scale), _rms(f0, scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, length)
    for i in range(n):
        work[i] = z[i] + h0 * f0[i]
    _f(ev, t0 + h0, work, f1)
    for i in range(n):
        work[i] = f1[i] - f0[i]
    d2 = _rms(work, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1))
    return min(100 * h0, h1, length)


@nonrt
def _jacobian(ev, t, st, tol):
    """Forward-difference Jacobian ``J`` of the continuous part at ``z``
    (whose derivative is ``f``).

    The increment is ``sqrt(eps)`` of the state's scale, which balances
    the difference's truncation and rounding errors. An affine right-hand
    side (``tol[3]``) has no truncation error: there the increment is the
    state's scale itself, and ``J`` is ``A`` to the rounding of ``f``
    (about ``eps |f| / |z|``, against ``sqrt(eps)`` relatively): the one
    Newton iteration of :func:`_radau_newton` is then exact to that."""
    z, f, work, f1, J = st[0], st[1], st[2], st[3], st[5]
    rtol, atol = tol[0], tol[1]
    n = z.size
    rel = 1.0 if tol[3] == 1 else math.sqrt(EPS)
    for i in range(n):
        work[i] = z[i]
    for j in range(n):
        d = rel * max(abs(z[j]), atol[j] / rtol)
        work[j] = z[j] + d
        d = work[j] - z[j]                 # the increment actually taken
        _f(ev, t, work, f1)
        for i in range(n):
            J[i, j] = (f1[i] - f[i]) / d
        work[j] = z[j]


@inline_nonrt
def _begin(k, ev, stops, st, tol, order):
    """What happens at stop ``k``: the due samples, the recorded state, and
    for the interval that follows a fresh derivative (the held inputs may
    have jumped: the Jacobian is marked stale, refreshed if Newton stalls)
    and, after a source breakpoint, a fresh first step. Returns
    ``DIVERGED``, -1 (nothing to integrate) or ``OK``."""
    stop_t, stop_tick, stop_row, stop_reset, periods, due, X, sample = \
        stops[:8]
    x, cidx, p = ev[1], ev[2], ev[4]
    z, sc, counts = st[0], st[6], st[7]
    n = cidx.size
    t = stop_t[k]
    for i in range(n):
        x[cidx[i]] = z[i]
    if stop_tick[k] >= 0:
        for j in range(periods.size):
            # SamplePlan.due's rule, compiled (a block at the base period
            # is due at every tick: no integer division for it)
            due[j] = 1 if periods[j] == 1 or \
                stop_tick[k] % periods[j] == 0 else 0
        call_at(sample, t, x, p, due)
        for i in range(x.size):
            if not abs(x[i]) <= DIVERGENCE_LIMIT:
                return DIVERGED
    if stop_row[k] >= 0:
        for i in range(x.size):
            X[stop_row[k], i] = x[i]
    if k == stop_t.size - 1 or n == 0:
        return -1
    _f(ev, t, z, st[1])
    counts[1] += 1
    if stop_reset[k] == 1 or math.isnan(sc[0]):
        sc[0] = _initial_step(ev, t, stop_t[k + 1], order, st, tol)
        sc[1], sc[2] = np.nan, np.nan
        sc[6] = 0.0
        if order == 3:                      # Radau
            _jacobian(ev, t, st, tol)
            counts[1] += n
            sc[3], sc[4] = 1.0, 0.0
    elif stop_tick[k] >= 0:
        sc[3] = 0.0
    return OK


@nonrt
def _run(ev, stops, st, tol, max_steps, rw, kw):
    """A whole run: at each stop :func:`_begin`, then steps to the next
    stop, of :func:`_radau_step` when ``kw`` is None, of
    :func:`_rk45_step` when ``rw`` is (exactly one is). Returns a status
    code; ``tinfo[0]`` (``st[8]``) is the last stop begun, or the time
    where the run failed.

    The method is chosen by which work tuple is None, not by a number:
    numba prunes, before it inlines, a branch whose test is an argument
    that the specialisation types as None, so each method's run is its
    own specialisation with only its own step in it. The Radau run, the
    one every continuous run and most sampled runs take, compiles without
    Dormand-Prince's step (about a quarter shorter: medians of about 14 s
    against 19.6 s on this project's 2-core machine, alternating compiles
    on empty caches), and an RK45 run compiles its own on first use."""
    stop_t = stops[0]
    z, counts, tinfo = st[0], st[7], st[8]
    n = z.size
    gi = 0                                  # the next dense output time
    t_end = stop_t[-1]
    mark_t, mark_n = stop_t[0], 0           # the collapse's block
    seg0 = 0                                # steps before this segment
    stop_reset = stops[3]
    for k in range(stop_t.size):
        t = stop_t[k]
        tinfo[0] = t
        if stop_reset[k] == 1:
            seg0 = counts[0]
        status = _begin(k, ev, stops, st, tol, 3 if kw is None else 4)
        if status == DIVERGED:
            return DIVERGED
        if status < 0:
            continue
        t_bound = stop_t[k + 1]
        while t < t_bound:
            if max_steps > 0 and counts[0] - seg0 >= max_steps:
                tinfo[0] = t
                return STEP_LIMIT
            # two tests, each on the argument that is None in the run
            # that must not have the branch (numba prunes only on that)
            if rw is not None:
                status, t = _radau_step(ev, t, t_bound, st, tol, rw)
                gi = _dense(gi, t, ev, stops, st, rw)
            if kw is not None:
                status, t = _rk45_step(ev, t, t_bound, st, tol, kw)
            if status != OK:
                tinfo[0] = t
                return status
            counts[0] += 1
            for i in range(n):
                if not abs(z[i]) <= DIVERGENCE_LIMIT:
                    tinfo[0] = t
                    return DIVERGED
            if counts[0] - mark_n >= COLLAPSE_STEPS:
                # beyond the steps the remaining stops force (a sampled
                # run takes one or a few per sample)
                if (t_end - t) * COLLAPSE_STEPS > (
                        COLLAPSE_PROJECTED + 4 * (stop_t.size - k)) * (
                        t - mark_t):
                    tinfo[0] = t
                    return STEP_TOO_SMALL
                mark_t, mark_n = t, counts[0]
    return OK


@inline_nonrt
def _collocation(Q, yold, i, x):
    """Component ``i`` of the last step's collocation polynomial at ``x =
    (t - t_old) / h`` (scipy's ``RadauDenseOutput``: ``yold + Q (x, x^2,
    x^3)``): the dense output, and the next Newton's seed."""
    return yold[i] + x * (Q[0, i] + x * (Q[1, i] + x * Q[2, i]))


@inline_nonrt
def _dense(gi, t_new, ev, stops, st, rw):
    """The states at the dense output times up to ``t_new`` from ``gi``
    on, by the collocation polynomial of the step just taken
    (:func:`_collocation`), into their rows of ``X``; the held states as
    they are.
    Returns the index of the next time."""
    x, cidx = ev[1], ev[2]
    X, dense_t, dense_row = stops[6], stops[8], stops[9]
    sc = st[6]
    Q, yold = rw[6], rw[7]
    while gi < dense_t.size and dense_t[gi] <= t_new:
        xk = (dense_t[gi] - sc[7]) / sc[8]
        r = dense_row[gi]
        for j in range(x.size):
            X[r, j] = x[j]
        for i in range(cidx.size):
            X[r, cidx[i]] = _collocation(Q, yold, i, xk)
        gi += 1
    return gi


@inline_nonrt
def _radau_factor(h, st, rw):
    """The real and complex LUs of ``mu/h I - J``, refactored when the
    step taken changes (the interval ends differ in their last bits: the
    same h). False if one is singular."""
    J, sc = st[5], st[6]
    LUr, LUc, piv_r, piv_c = rw[8], rw[9], rw[11], rw[12]
    n = J.shape[0]
    if sc[4] == 0.0 or abs(h - sc[5]) > 1e-9 * h:
        mr, mc = MU_REAL / h, MU_COMPLEX / h
        for i in range(n):
            for j in range(n):
                LUr[i, j] = -J[i, j]
                LUc[i, j] = -J[i, j]
            LUr[i, i] += mr
            LUc[i, i] += mc
        ok = _lu_factor(LUr, piv_r) and _lu_factor(LUc, piv_c)
        if not ok:
            return False
        sc[4] = 1.0
        sc[5] = h
    return True


# C901: one simplified-Newton solve as scipy writes it (numba: split, its
# state would travel through still more arguments)
@inline_nonrt
def _radau_newton(ev, t, h, st, tol, rw):  # noqa: C901
    """scipy's ``solve_collocation_system``, seeded by the last step's
    polynomial: ``(converged, iterations, rate)`` of the simplified Newton
    iteration on ``Z`` (``W`` its transform). As Hairer's RADAU5, the
    previous solve's rate (``sc[9]``) seeds the convergence test of the
    first iteration.

    Where the right-hand side is affine in ``z`` (``A z + c(t)``, ``A``
    constant, ``tol[3]``), the collocation system is linear and the
    simplified Newton matrices (``mu/h I - J`` in ``W``) are its exact
    Jacobian, so one iteration from any start is the solution: it starts
    from ``Z = 0`` (every stage evaluated at ``z`` itself) and stops
    there, with no convergence test and no Jacobian refresh. The
    forward-difference ``J`` (:func:`_jacobian`) is ``A`` to the rounding
    of ``f`` (about ``eps |f| / d`` for the increment ``d``); the
    iteration's error is that times ``h |A| / |mu|``, far below the
    tolerances for the loops that declare it (a state that starts at 0
    with an atol many decades below ``rtol |f|`` would strain it). A
    solve that is not finite counts as a stalled one. The same loop's code
    serves both: the stepper's compile grew by about 1 s of 14 (a solve
    of its own, inlined, cost 4 s).

    Length: scipy's ``solve_collocation_system`` line for line (the stopping
    rules and the transformed update belong together).
    """
    # st[4]: the reciprocal of scipy's scale (set by _radau_step), so the
    # norm multiplies instead of dividing
    z, work, iscale, sc, counts = st[0], st[2], st[4], st[6], st[7]
    F, Z, W, fr, Q, yold = rw[0], rw[1], rw[2], rw[5], rw[6], rw[7]
    LUr, LUc, fc, piv_r, piv_c = rw[8], rw[9], rw[10], rw[11], rw[12]
    newton_tol, affine = tol[2], tol[3] == 1
    n = z.size
    mr, mc = MU_REAL / h, MU_COMPLEX / h
    seeded = sc[6] == 1.0 and not affine
    for k in range(3):
        xk = (t + RADAU_C[k] * h - sc[7]) / sc[8] if seeded else 0.0
        for i in range(n):
            Z[k, i] = (_collocation(Q, yold, i, xk) - z[i]) if seeded \
                else 0.0
    for k in range(3):
        for i in range(n):
            W[k, i] = (RADAU_TI[k, 0] * Z[0, i] + RADAU_TI[k, 1]
                       * Z[1, i] + RADAU_TI[k, 2] * Z[2, i]) \
                if seeded else 0.0
    dw_old = np.nan
    rate = np.nan
    faccon = 0.0 if affine else max(sc[9], EPS) ** 0.8
    converged = False
    noise = False
    k_it = 0
    for k_it in range(NEWTON_MAXITER):
        finite = True
        for s in range(3):
            for i in range(n):
                work[i] = z[i] + Z[s, i]
            _f_row(ev, t + RADAU_C[s] * h, work, F, s)
            counts[1] += 1
            for i in range(n):
                if not math.isfinite(F[s, i]):
                    finite = False
        if not finite:
            break
        for i in range(n):
            fr[i] = (F[0, i] * RADAU_TI[0, 0] + F[1, i] *
                     RADAU_TI[0, 1] + F[2, i] * RADAU_TI[0, 2]
                     - mr * W[0, i])
            # (TI[1] + i TI[2]) F - mc (W1 + i W2) in real arithmetic:
            # numba multiplies a real by a complex as two complex numbers
            fc[i] = complex(
                F[0, i] * RADAU_TI[1, 0] + F[1, i] * RADAU_TI[1, 1]
                + F[2, i] * RADAU_TI[1, 2]
                - (mc.real * W[1, i] - mc.imag * W[2, i]),
                F[0, i] * RADAU_TI[2, 0] + F[1, i] * RADAU_TI[2, 1]
                + F[2, i] * RADAU_TI[2, 2]
                - (mc.real * W[2, i] + mc.imag * W[1, i]))
        _lu_solve(LUr, piv_r, fr)
        _lu_solve(LUc, piv_c, fc)
        dw = 0.0
        if not affine:
            acc = 0.0
            for i in range(n):
                a, b, c = fr[i] * iscale[i], fc[i].real * iscale[i], \
                    fc[i].imag * iscale[i]
                acc += a * a + b * b + c * c
            dw = math.sqrt(acc / (3 * n))
            if not math.isnan(dw_old):
                rate = dw / dw_old
            if not math.isnan(rate) and (
                    rate >= 1 or rate ** (NEWTON_MAXITER - k_it) /
                    (1 - rate) * dw > newton_tol):
                # at the rounding floor: converged, where the iterate is
                # within NEWTON_NOISE (no contraction: the increment
                # itself; a slow one: the error it predicts)
                if dw >= NEWTON_NOISE or (rate < 1 and rate / (1 - rate)
                                          * dw >= NEWTON_NOISE):
                    break
                noise = True
        for i in range(n):
            W[0, i] += fr[i]
            W[1, i] += fc[i].real
            W[2, i] += fc[i].imag
        for s in range(3):
            for i in range(n):
                Z[s, i] = (RADAU_T[s, 0] * W[0, i] +
                           RADAU_T[s, 1] * W[1, i] +
                           RADAU_T[s, 2] * W[2, i])
        if affine:                  # a non-finite solve: as a stall
            for i in range(n):
                if not (math.isfinite(fr[i]) and math.isfinite(fc[i].real)
                        and math.isfinite(fc[i].imag)):
                    return False, 1, 0.0
            return True, 1, 0.0
        if noise:                   # its rate says nothing of J
            sc[9] = faccon
            return True, k_it + 1, 0.0
        if not math.isnan(rate):
            faccon = rate / (1 - rate)
        if dw == 0 or faccon * dw < newton_tol:
            converged = True
            break
        dw_old = dw
    sc[9] = faccon
    return converged, k_it + 1, rate


@inline_nonrt
def _radau_error(ev, t, h, rejected, st, tol, rw):
    """The embedded third-order error estimate's norm (scipy's, smoothed by
    the real LU; after a rejected step, once more from ``z + err``), and
    the new state ``ynew``."""
    z, f, work, f1, scale, counts = st[0], st[1], st[2], st[3], st[4], st[7]
    rtol, atol = tol[0], tol[1]
    Z, ynew, err, LUr, piv_r = rw[1], rw[3], rw[4], rw[8], rw[11]
    n = z.size
    for i in range(n):
        ynew[i] = z[i] + Z[2, i]
        err[i] = f[i] + (Z[0, i] * RADAU_E[0] + Z[1, i] * RADAU_E[1]
                         + Z[2, i] * RADAU_E[2]) / h
    _lu_solve(LUr, piv_r, err)
    for i in range(n):
        scale[i] = atol[i] + max(abs(z[i]), abs(ynew[i])) * rtol
    error_norm = _rms(err, scale)
    if rejected and error_norm > 1:
        for i in range(n):
            work[i] = z[i] + err[i]
        _f(ev, t, work, f1)
        counts[1] += 1
        for i in range(n):
            err[i] = f1[i] + (Z[0, i] * RADAU_E[0] + Z[1, i] *
                              RADAU_E[1] + Z[2, i] * RADAU_E[2]) / h
        _lu_solve(LUr, piv_r, err)
        error_norm = _rms(err, scale)
    return error_norm


# C901: one step with its rejections as scipy writes it (numba: split, its
# state would travel through still more arguments)
@inline_nonrt
def _radau_step(ev, t, t_bound, st, tol, rw):  # noqa: C901
    """One accepted step of Radau IIA (5) from ``t`` toward ``t_bound``:
    scipy's ``Radau._step_impl``. Returns ``(status, t_new)``.

    Length: scipy's ``Radau._step_impl`` step for step, so that it reads beside
    scipy's source; its LU refactor, Newton solve and error estimate are
    functions of their own.

    ``sc`` (``st[6]``) holds the solver's scalars: step, previous step,
    previous error norm (nan: none), whether ``J`` is current, whether the
    LUs are valid, the step they were factored for, whether the last step's
    collocation polynomial (``Q``, from ``yold`` at ``sc[7]`` over
    ``sc[8]``) may seed Newton, and Newton's last rate term (``sc[9]``).

    Four departures from scipy, all for the sampled regime where every
    step ends on a sample instant: the LUs are refactored when the step
    actually taken changes (scipy also refactors whenever the predicted
    step grows by 20 %, and keeps a stale one when a step is clipped to
    the interval's end); the polynomial of the step before seeds Newton
    across a sample as within an interval; as in Hairer's RADAU5
    (``FACCON``, ``sc[9]``), the first Newton iteration may already count
    as converged by the previous solve's contraction rate, where scipy
    always takes a second; and where the right-hand side is affine in
    ``z`` (``tol[3]``: the paper's plant under sampled controllers) the
    collocation system is solved in the one iteration that is exact for
    it (:func:`_radau_newton`), without a seed or a convergence test."""
    z, f, scale, sc, counts = st[0], st[1], st[4], st[6], st[7]
    Z, ynew, Q, yold = rw[1], rw[3], rw[6], rw[7]
    rtol, atol = tol[0], tol[1]
    n = z.size
    min_step = 10 * abs(np.nextafter(t, np.inf) - t)
    h_abs = sc[0]
    h_abs_old, err_old = sc[1], sc[2]
    if h_abs < min_step:
        h_abs = min_step
        h_abs_old, err_old = np.nan, np.nan
    rejected = False
    accepted = False
    n_iter = 0
    rate = np.nan
    error_norm = 0.0
    safety = 0.0
    h = 0.0
    t_new = t
    while not accepted:
        if h_abs < min_step:
            return STEP_TOO_SMALL, t
        t_new = t + h_abs
        if t_new > t_bound:
            t_new = t_bound
        h = t_new - t
        h_abs = abs(h)
        for i in range(n):              # Newton's norm: 1 / scale
            scale[i] = 1.0 / (atol[i] + abs(z[i]) * rtol)
        converged = False
        while not converged:
            if not _radau_factor(h, st, rw):
                return SINGULAR, t
            converged, n_iter, rate = _radau_newton(ev, t, h, st, tol, rw)
            if not converged:
                if sc[3] == 1.0:
                    break
                _jacobian(ev, t, st, tol)
                counts[1] += n
                sc[3] = 1.0
                sc[4] = 0.0
        if not converged:
            h_abs *= 0.5
            sc[4] = 0.0
            continue
        error_norm = _radau_error(ev, t, h, rejected, st, tol, rw)
        safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER +
                                                   n_iter)
        if error_norm > 1:
            factor = _predict_factor(h_abs, h_abs_old, error_norm,
                                     err_old)
            h_abs *= max(MIN_FACTOR, safety * factor)
            sc[4] = 0.0
            rejected = True
        else:
            accepted = True
    recompute_jac = n_iter > 2 and rate > 1e-3
    factor = _predict_factor(h_abs, h_abs_old, error_norm, err_old)
    factor = min(MAX_FACTOR, safety * factor)
    if not recompute_jac and factor < 1.2:
        factor = 1.0
    elif recompute_jac:
        sc[4] = 0.0
    # the step's collocation polynomial: the next Newton's seed and the
    # dense output; an affine run without dense output reads neither
    # (forming it was 5 % of the paper's sampled run at Ts = 1e-4)
    if tol[4] == 1:
        for i in range(n):
            yold[i] = z[i]
            for q in range(3):
                Q[q, i] = (Z[0, i] * RADAU_P[0, q] + Z[1, i] *
                           RADAU_P[1, q] + Z[2, i] * RADAU_P[2, q])
        sc[6], sc[7], sc[8] = 1.0, t, h
    for i in range(n):
        z[i] = ynew[i]
    # at the interval's end the next stop computes it afresh
    if t_new < t_bound or recompute_jac:
        _f(ev, t_new, z, f)
        counts[1] += 1
    if recompute_jac:
        _jacobian(ev, t_new, st, tol)
        counts[1] += n
        sc[3] = 1.0
    else:
        sc[3] = 0.0
    sc[1] = h_abs
    sc[2] = error_norm
    sc[0] = h_abs * factor
    return OK, t_new


@nonrt
def _predict_factor(h_abs, h_abs_old, error_norm, error_norm_old):
    """Gustafsson's predictor (scipy's ``predict_factor``)."""
    if math.isnan(error_norm_old) or math.isnan(h_abs_old) or \
            error_norm == 0:
        multiplier = 1.0
    else:
        multiplier = h_abs / h_abs_old * math.sqrt(math.sqrt(
            error_norm_old / error_norm))
    if error_norm == 0:
        return math.inf
    return min(1.0, multiplier) / math.sqrt(math.sqrt(error_norm))


# C901: one step with its rejections as scipy writes it (numba: split, its
# state would travel through still more arguments)
@inline_nonrt
def _rk45_step(ev, t, t_bound, st, tol, kw):  # noqa: C901
    """One accepted step of Dormand-Prince 5(4) from ``t`` toward
    ``t_bound``: scipy's ``RungeKutta._step_impl`` (``sc[0]``: the step).
    Returns ``(status, t_new)``."""
    z, f, work, scale, sc, counts = st[0], st[1], st[2], st[4], st[6], st[7]
    K, ynew, err = kw
    rtol, atol = tol[0], tol[1]
    n = z.size
    exponent = -1.0 / 5.0
    min_step = 10 * abs(np.nextafter(t, np.inf) - t)
    h_abs = max(sc[0], min_step)
    accepted = False
    rejected = False
    t_new = t
    while not accepted:
        if h_abs < min_step:
            return STEP_TOO_SMALL, t
        t_new = t + h_abs
        if t_new > t_bound:
            t_new = t_bound
        h = t_new - t
        h_abs = abs(h)
        for i in range(n):
            K[0, i] = f[i]
        for s in range(1, 6):
            for i in range(n):
                acc = 0.0
                for q in range(s):
                    acc += K[q, i] * DP_A[s, q]
                work[i] = z[i] + acc * h
            _f_row(ev, t + DP_C[s] * h, work, K, s)
        for i in range(n):
            acc = 0.0
            for q in range(6):
                acc += K[q, i] * DP_B[q]
            ynew[i] = z[i] + h * acc
        _f_row(ev, t + h, ynew, K, 6)
        counts[1] += 6
        for i in range(n):
            scale[i] = atol[i] + max(abs(z[i]), abs(ynew[i])) * rtol
            acc = 0.0
            for q in range(7):
                acc += K[q, i] * DP_E[q]
            err[i] = acc * h
        error_norm = _rms(err, scale)
        if error_norm < 1:
            if error_norm == 0:
                factor = MAX_FACTOR
            else:
                factor = min(MAX_FACTOR, SAFETY * error_norm ** exponent)
            if rejected:
                factor = min(1.0, factor)
            h_abs *= factor
            accepted = True
        else:
            h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** exponent)
            rejected = True
    for i in range(n):
        z[i] = ynew[i]
        f[i] = K[6, i]
    sc[0] = h_abs
    return OK, t_new


# PLR0913: the engine's call convention, the run's arrays positionally.
# Python, not compiled: the work arrays are numpy's and the compiled entry
# is _run. As a compiled function it cost a quarter of the stepper's first
# compile (a first sampled run 23.4 s against 17.3 s): numba optimised and
# emitted the whole linked stepper once more in its module, with numpy's
# allocators typed in, for a call made once per run
def run_sampled(rhs, sample, x, p, nu, cidx, stop_t, stop_tick, stop_row,  # noqa: PLR0913
                stop_reset, periods, method, rtol, atol, max_steps, X,
                info, *, affine=False, dense_t=None, dense_row=None):
    """Walk a sampled-data run through its stops, all in compiled code.

    Parameters
    ----------
    rhs : int
        Address of the loop's ``rhs_c(dx, t, x, p)`` (held states have
        dx = 0).
    sample : int
        Address of its ``sample_c(t, x, p, due)``: the due blocks'
        discrete updates, in place on ``x``.
    x : ndarray
        Full state at ``stop_t[0]``, before its samples; overwritten.
    p : ndarray
        Packed parameters.
    nu : int
        Number of loop inputs (held at zero).
    cidx : ndarray of int64
        Indices of the continuous states in ``x``.
    stop_t : ndarray
        Increasing stop times.
    stop_tick : ndarray of int64
        Base-period sample number at each stop, -1 for none.
    stop_row : ndarray of int64
        Row of ``X`` to record the state in (after the samples), -1 none.
    stop_reset : ndarray of int64
        1 where the sources jump: a fresh first step.
    periods : ndarray of int64
        Each sampled block's period in base periods.
    method : int
        :data:`METHODS`.
    rtol : float
        Relative tolerance.
    atol : ndarray of float
        Absolute tolerance of each integrated state (``x[cidx]``).
    max_steps : int
        Step limit of each segment between the sources' breakpoints
        (``stop_reset``), as on the python engine; 0 for none.
    X : ndarray, (rows, len(x))
        Recorded states.
    info : ndarray of float, (4,)
        Written: status, time reached, accepted steps, evaluations.
    affine : bool, optional
        Whether the right-hand side is affine in the integrated states
        between samples (:attr:`FlatSystem.affine
        <twomass_ctrl.core.engine.flat.FlatSystem>`): Radau then solves
        each step in the one Newton iteration that is exact for it. True for
        a loop that is not affine gives wrong answers; False is always
        correct.
    dense_t : ndarray, optional
        Increasing times strictly between stops (none by default) whose
        states are wanted without stopping there: the states of Radau's
        collocation polynomial at them (its dense output, as scipy's and
        CyRK's solvers give at ``t_eval``), so that the steps are as long
        as the error allows (a continuous run's output grid). Radau only.
    dense_row : ndarray of int64, optional
        Row of ``X`` for each of ``dense_t``.
    """
    if method not in METHODS.values():
        raise ValueError(f"method must be one of {METHODS} by number, got "
                         f"{method!r}")
    if dense_t is None:
        dense_t, dense_row = np.zeros(0), np.zeros(0, np.int64)
    elif method != METHODS["Radau"] or len(dense_t) != len(dense_row):
        raise ValueError("dense output (dense_t, one dense_row each) is "
                         "Radau's only")
    n = cidx.size
    u = np.zeros(nu)
    dx = np.zeros(x.size)
    due = np.zeros(periods.size, np.int64)
    z = x[cidx]
    f = np.empty(n)
    # every work array made once: slicing per interval costs as much as
    # the mathematics at one step per sample
    ws = np.zeros((20, n))
    F, Z, W = ws[1:4], ws[4:7], ws[7:10]
    work, f1, ynew, err, scale, fr = ws[10], ws[11], ws[12], ws[13], \
        ws[14], ws[15]
    Q, yold = ws[16:19], ws[19]
    K = ws[0:7]
    LUc = np.zeros((n, n), np.complex128)
    fc = np.zeros(n, np.complex128)
    J = np.zeros((n, n))
    LUr = np.zeros((n, n))
    piv_r = np.zeros(n, np.int64)
    piv_c = np.zeros(n, np.int64)
    sc = np.array([np.nan, np.nan, np.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
                   1.0])
    counts = np.zeros(2, np.int64)
    tinfo = np.zeros(1)
    tinfo[0] = stop_t[0]
    ev = (rhs, x, cidx, u, p, dx)
    stops = (stop_t, stop_tick, stop_row, stop_reset, periods, due, X,
             sample, dense_t, dense_row)
    st = (z, f, work, f1, scale, J, sc, counts, tinfo)
    tol = (rtol, atol, max(10 * EPS / rtol, min(0.03, rtol ** 0.5)),
           1 if affine else 0, 0 if affine and dense_t.size == 0 else 1)
    radau = method == METHODS["Radau"]
    status = _run(ev, stops, st, tol, max_steps,
                  (F, Z, W, ynew, err, fr, Q, yold, LUr, LUc, fc, piv_r,
                   piv_c) if radau else None,
                  None if radau else (K, ynew, err))
    x[cidx] = z
    info[:] = status, tinfo[0], counts[0], counts[1]


def compile_stop_loop() -> bool:
    """Compile the stop loop that every Radau run calls (sampled or
    continuous), without a run.

    The stepper is the same machine code for every loop (the loop's own
    code is reached through addresses), and its first compile is the
    longest of any (12 to 18 s on this project's 2-core machine, once per
    machine: numba caches it on disk; an RK45 run has a stop loop of its
    own, compiled on its first use). :func:`precompile
    <twomass_ctrl.core.engine.flat.precompile>` calls this in one of its
    compiling processes, beside the loops' modules, so that a first run
    finds it in the cache instead of compiling it alone.

    Returns
    -------
    bool
        False if it was already compiled or loaded in this process.

    Notes
    -----
    The call is :func:`run_sampled` on a run of one stop with nothing to
    integrate, with arguments of the types every Radau run passes (the
    addresses are never called), so numba compiles, or loads from its
    cache, the one specialisation that the Radau runs use. An RK45 run's
    stop loop is not among them: it compiles on that run's first use
    (about 5 s), in the process that runs it.
    """
    if stop_loop_compiled():
        return False
    none = np.full(1, -1, np.int64)
    run_sampled(0, 0, np.zeros(1), np.zeros(1), 0, np.zeros(0, np.int64),
                np.zeros(1), none, none.copy(), np.zeros(1, np.int64),
                np.zeros(0, np.int64), METHODS["Radau"], 1e-6, np.zeros(0),
                0, np.zeros((0, 1)), np.zeros(4))
    return True


def stop_loop_compiled() -> bool:
    """Whether this process has the Radau stop loop compiled or loaded
    (the specialisation of ``_run`` whose Radau work tuple is not
    None)."""
    return any(not isinstance(sig[5], types.NoneType)
               for sig in _run.signatures)
