"""Tight tolerances: steps, time and accuracy of the presets at rtol 1e-6
and 1e-8, side by side in one run.

Run:  python benchmarks/tight.py [--t-final 1]

For the paper's and the tuned SMC loop on ks22 it integrates the compiled
loop and prints, per method and tolerance, the accepted steps, the median
wall time of ``--repeat`` runs, and the largest error of theta_l against
DOP853 at rtol 1e-11 (atol 1e-13):

* the engine's Radau (``engine/stepper.py``, what ``tm.simulate`` runs:
  stops at the ends, the output grid as its dense output) with one atol
  for every state (the default 1e-8), and with the second SMD's output
  (``smd3_v``, the estimate of u_l'') held to 1e-3 instead
  (``atol={"smd3_v": 1e-3}`` of ``tm.simulate``);
* CyRK's Radau (C++, the engine's continuous integrator until the
  stepper took its place), the same two ways;
* LSODA with one atol (the algorithm of numbalsoda, which does not build on
  this machine; CyRK's implementation stands in).

The last column is the step count at rtol 1e-8 over that at 1e-6: an
order-5 method on a smooth problem needs about 100^(1/5) to 100^(1/4),
2.5 to 3.2 times the steps.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numpy as np
from _stepper import continuous_run  # benchmarks/, beside this file

import twomass_ctrl as tm
from twomass_ctrl.core.engine import flatten
from twomass_ctrl.core.engine.integrate import atol_vector
from twomass_ctrl.core.engine.solvers import solve

LOOSE = {"smd3_v": 1e-3}


@dataclasses.dataclass
class _Run:
    steps: int
    y: np.ndarray        # the states on the grid, one row per time


def _run(flat, p, t_final, method, rtol, atol):
    grid = np.linspace(0.0, t_final, 1001)
    if method == "stepper":
        X, info = continuous_run(flat, p, grid, rtol, atol)
        if info[0]:
            raise RuntimeError(f"stepper status {info[0]:g}")
        return _Run(int(info[2]), X)
    sol = solve(flat.module.rhs_c.address, 0.0, t_final,
                np.zeros(flat.nstates), p, method=method, rtol=rtol,
                atol=atol, t_eval=grid)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    sc = tm.scenario("ks22", t_final=args.t_final)
    print(f"ks22, {args.t_final:g} s; error: max |theta_l - reference| "
          "(DOP853, rtol 1e-11)")
    for preset in ("paper", "tuned"):
        flat = flatten(sc.close(tm.smc_loop(preset)))
        # the scenario's parameters (ks22: K_s = 22) over the loop's
        # defaults, as tm.simulate merges them
        p = flat.pack({**flat.params, **sc.params})
        ref = _run(flat, p, args.t_final, "DOP853", 1e-11, 1e-13).y[:, 0]
        loose = atol_vector(flat, LOOSE)
        cases = [("engine Radau, atol 1e-8", "stepper", 1e-8),
                 ("engine Radau, smd3_v 1e-3", "stepper", loose),
                 ("CyRK Radau, atol 1e-8", "Radau", 1e-8),
                 ("CyRK Radau, smd3_v 1e-3", "Radau", loose),
                 ("LSODA, atol 1e-8", "LSODA", 1e-8)]
        print(f"\n{preset} preset")
        print(f"  {'':26s}{'rtol':>6s}{'steps':>9s}{'ms':>9s}"
              f"{'error':>10s}{'x 1e-6 steps':>14s}")
        base_ms = None
        for label, method, atol in cases:
            steps = {}
            for rtol in (1e-6, 1e-8):
                sol = _run(flat, p, args.t_final, method, rtol, atol)
                times = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    _run(flat, p, args.t_final, method, rtol, atol)
                    times.append(time.perf_counter() - t0)
                ms = 1e3 * statistics.median(times)
                base_ms = base_ms or ms
                steps[rtol] = sol.steps
                err = np.abs(sol.y[:, 0] - ref).max()
                ratio = "" if rtol == 1e-6 else \
                    f"{steps[1e-8] / steps[1e-6]:14.1f}"
                print(f"  {label:26s}{rtol:6.0e}{sol.steps:9d}{ms:9.1f}"
                      f"{err:10.1e}{ratio}")
        print(f"  (times relative to the first row: divide by "
              f"{base_ms:.1f} ms)")


if __name__ == "__main__":
    main()
