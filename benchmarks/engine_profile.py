"""Where one compiled run's time goes: solver steps, right-hand side, outputs.

Run:  python benchmarks/engine_profile.py [--scenario ks22] [--method Radau]

For the paper's loop on one scenario (default settings of
:func:`twomass_ctrl.simulate`) it prints, measured side by side in one
process:

* the whole ``simulate`` call (median of repeats);
* the solver alone (the same call the engine makes, outputs left out:
  Radau on the engine's stepper, with the grid as its dense output; another
  method on CyRK);
* the 18 outputs on the grid (the generated ``rhs_c``, its outputs flag
  set, at every point);
* the number of steps and of right-hand-side evaluations the solver makes
  (counted by a wrapper of the compiled right-hand side that increments a
  slot appended to its parameter vector, which the solver owns), and the
  cost of one evaluation (timed in a compiled loop that calls ``rhs_c``
  by its address, as the solver does).

So it shows whether a run is bound by the model's arithmetic or by the
integrator's own work.
"""

from __future__ import annotations

import argparse

import numpy as np
from _stepper import continuous_run  # benchmarks/, beside this file
from engine import _median_time  # benchmarks/engine.py, beside this file
from numba import carray, cfunc, njit, types

import twomass_ctrl as tm
from twomass_ctrl.core.engine import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, flatten
from twomass_ctrl.core.engine.solvers import solve
from twomass_ctrl.core.engine.stepper import call_rhs, outputs_grid


def _median_ms(fn, repeat):
    return 1e3 * _median_time(fn, repeat)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="ks22",
                    help="a scenario without breakpoints (ks22, ks26, ks36)")
    ap.add_argument("--method", default=DEFAULT_METHOD)
    ap.add_argument("--repeat", type=int, default=21)
    args = ap.parse_args(argv)

    loop, sc = tm.smc_loop(), tm.scenario(args.scenario)
    closed = sc.close(loop)
    flat = flatten(closed)
    if flat.breakpoints:
        ap.error(f"scenario {args.scenario!r} has breakpoints; this profile "
                 "integrates one segment")
    p = flat.pack({**flat.params, **sc.params})
    x0 = np.zeros(closed.nstates)
    T = np.ascontiguousarray(sc.time_grid())
    m = flat.module
    opts = {"method": args.method, "rtol": DEFAULT_RTOL,
            "atol": DEFAULT_ATOL}

    # a counting wrapper of the generated right-hand side: it counts in a
    # slot appended to the parameters, then calls rhs_c by its address
    # (this process's: the wrapper is not cached)
    rhs_addr, NX, NP = m.rhs_c.address, m.NX, m.NP
    ptr = types.CPointer(types.float64)

    @cfunc(types.void(ptr, types.float64, ptr, ptr), error_model="numpy")
    def counting_rhs(dy, t, y, args):
        a = carray(args, (NP + 1,))
        a[NP] += 1.0
        call_rhs(rhs_addr, carray(dy, (NX,)), t, carray(y, (NX,)), a[:NP])

    def stepper(rhs, params):
        # the engine's continuous Radau run; (steps, evaluations)
        info = continuous_run(flat, params, T, DEFAULT_RTOL, DEFAULT_ATOL,
                              rhs=rhs)[1]
        return info[2], info[3]

    if args.method == "Radau":
        steps, n_rhs = stepper(m.rhs_c.address, p)
    else:
        pc = np.append(p, 0.0)
        sol = solve(counting_rhs.address, 0.0, T[-1], x0, pc, t_eval=T,
                    return_args=True, **opts)
        steps, n_rhs = sol.steps, sol.args[NP]

    @njit
    def rhs_loop(n, x, p, dx):
        acc = 0.0
        for i in range(n):
            call_rhs(rhs_addr, dx, i * 1e-6, x, p)
            acc += dx[0]
        return acc

    x_mid = tm.simulate(loop, sc).states[:, T.size // 2].copy()
    dx = np.zeros(NX)
    rhs_loop(10, x_mid, p, dx)
    n_loop = 1_000_000
    us_rhs = _median_ms(lambda: rhs_loop(n_loop, x_mid, p, dx), 5) \
        * 1e3 / n_loop

    def solver_only():
        if args.method == "Radau":
            stepper(m.rhs_c.address, p)
        else:
            solve(m.rhs_c.address, 0.0, T[-1], x0, p, t_eval=T, **opts)

    X = np.ascontiguousarray(tm.simulate(loop, sc).states.T)
    solver_only()
    Y = np.empty((T.size, m.NY_OUT))
    outputs_grid(m.rhs_c.address, T, X, p, Y)
    t_sim = _median_ms(lambda: tm.simulate(loop, sc, method=args.method),
                       args.repeat)
    t_solve = _median_ms(solver_only, args.repeat)
    t_out = _median_ms(lambda: outputs_grid(m.rhs_c.address, T, X, p,
                                            Y), args.repeat)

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
