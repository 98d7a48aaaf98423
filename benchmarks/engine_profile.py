"""Where one compiled run's time goes: solver steps, right-hand side, outputs.

Run:  python benchmarks/engine_profile.py [--scenario ks22] [--method Radau]

For the paper's loop on one scenario (default settings of
:func:`twomass_ctrl.simulate`) it prints, measured side by side in one
process:

* the whole ``simulate`` call (median of repeats);
* the solver alone (CyRK, the same call the engine makes, outputs left out);
* the 18 outputs on the grid (``outputs_grid``);
* the number of steps and of right-hand-side evaluations the solver makes
  (counted by a copy of the compiled right-hand side that increments a
  slot appended to its parameter vector, which the solver owns), and the
  cost of one evaluation (timed in a compiled loop).

So it shows whether a run is bound by the model's arithmetic or by the
integrator's own work.
"""

from __future__ import annotations

import argparse
import ctypes

import numpy as np
from numba import carray, cfunc, njit

import twomass_ctrl as tm
from twomass_ctrl._blocks import stack_empty
from twomass_ctrl.engine import (DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL,
                                 _close, _cyrk, _initial_state)

from engine import _median_time     # benchmarks/engine.py, beside this file


def _median_ms(fn, repeat):
    return 1e3 * _median_time(fn, repeat)


def _solve(address, x0, p, t_end, method, rtol, atol, t_eval):
    ns, method_int = _cyrk()
    y0 = np.ascontiguousarray(x0, dtype=float)
    rt, at = np.array([rtol]), np.array([atol])
    return ns.c_numba_cysolve_ivp(
        address, 0.0, float(t_end), y0.ctypes.data, y0.size,
        method_int(method), 0, 0, p.ctypes.data, p.size * 8, 0, 2000, False,
        t_eval.ctypes.data, t_eval.size, None, None, 0, rt.ctypes.data, 1,
        at.ctypes.data, 1, ns.MAX_SIZE, 0.0, True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="ks22",
                    help="a scenario without breakpoints (ks22, ks26, ks36)")
    ap.add_argument("--method", default=DEFAULT_METHOD)
    ap.add_argument("--repeat", type=int, default=21)
    args = ap.parse_args(argv)

    loop, sc = tm.smc_loop(), tm.scenario(args.scenario)
    closed = _close(loop, sc)
    flat = tm.flatten(closed)
    if flat.breakpoints:
        ap.error(f"scenario {args.scenario!r} has breakpoints; this profile "
                 "integrates one segment")
    p = flat.pack({**flat.params, **sc.params})
    x0 = _initial_state(closed, sc.x0)
    T = np.ascontiguousarray(sc.time_grid())
    m = flat.module
    ns, _ = _cyrk()
    opts = (args.method, DEFAULT_RTOL, DEFAULT_ATOL)

    # a counting copy of the generated right-hand side
    rhs_into, NX, NP, NU = m.rhs_into, m.NX, m.NP, m.NU_EXT

    @cfunc(m._SIG, error_model="numpy")
    def counting_rhs(dy, t, y, args):
        a = carray(args, (NP + 1,))
        a[NP] += 1.0
        u = carray(stack_empty(1), (NU,))
        rhs_into(t, carray(y, (NX,)), u, a[:NP], carray(dy, (NX,)))

    pc = np.append(p, 0.0)
    ptr = _solve(counting_rhs.address, x0, pc, T[-1], *opts,
                 np.zeros(0))
    steps = ns.c_get_steps(ptr)
    n_rhs = np.ctypeslib.as_array(ctypes.cast(
        ns.c_get_args_ptr(ptr), ctypes.POINTER(ctypes.c_double)),
        (pc.size,))[NP]
    ns.c_free(ptr)

    @njit
    def rhs_loop(n, x, u, p, dx):
        acc = 0.0
        for i in range(n):
            rhs_into(i * 1e-6, x, u, p, dx)
            acc += dx[0]
        return acc

    x_mid = tm.simulate(loop, sc).states[:, T.size // 2].copy()
    u, dx = np.zeros(NU), np.zeros(NX)
    rhs_loop(10, x_mid, u, p, dx)
    n_loop = 1_000_000
    us_rhs = _median_ms(lambda: rhs_loop(n_loop, x_mid, u, p, dx), 5) \
        * 1e3 / n_loop

    def solver_only():
        ns.c_free(_solve(m.rhs_c.address, x0, p, T[-1], *opts, T))

    X = np.ascontiguousarray(tm.simulate(loop, sc).states.T)
    solver_only()
    m.outputs_grid(T, X, p)
    t_sim = _median_ms(lambda: tm.simulate(loop, sc, method=args.method),
                       args.repeat)
    t_solve = _median_ms(solver_only, args.repeat)
    t_out = _median_ms(lambda: m.outputs_grid(T, X, p), args.repeat)

    print(f"{args.scenario}, {sc.t_final:g} s, {args.method} rtol "
          f"{DEFAULT_RTOL:g} atol {DEFAULT_ATOL:g}, {T.size} output points")
    print(f"  simulate()                  {t_sim:8.2f} ms")
    print(f"  solver alone                {t_solve:8.2f} ms  ({steps} steps, "
          f"{n_rhs:.0f} right-hand sides, {n_rhs / steps:.1f} per step)")
    print(f"  right-hand sides' share     {n_rhs * us_rhs * 1e-3:8.2f} ms  "
          f"({us_rhs:.3f} us each)")
    print(f"  outputs on the grid         {t_out:8.2f} ms  "
          f"({1e3 * t_out / T.size:.3f} us per point)")
    print(f"  the rest (python, copies)   {t_sim - t_solve - t_out:8.2f} ms")


if __name__ == "__main__":
    main()
