"""
Sweep the shaft stiffness
=========================

Sweep the true shaft stiffness over [21, 39] and print the worst case.

::

    python examples/sweep_stiffness.py [n_values]
"""

import sys

import numpy as np

import twomass_ctrl as tm
from twomass_ctrl.metrics import max_abs_after, settling_time


def main(n=10):
    ks = np.linspace(21.0, 39.0, int(n))
    for preset in ("paper", "tuned"):
        runs = tm.simulate_batch(tm.smc_loop(preset), "ks22",
                                 [{"K_s": k} for k in ks])
        err = [max_abs_after(r.time, r.outputs["e_l"], 2.0) for r in runs]
        ts = [settling_time(r.time, r.outputs["e_l"], 2e-4, 0.5)
              for r in runs]
        i = int(np.argmax(err))
        print(f"{preset:6s}: worst max|e_l| (t >= 2 s) = {err[i]:.3g} rad "
              f"at K_s = {ks[i]:.1f}; worst settling to 2e-4 rad: "
              f"{max(ts):.3g} s")
    return ks


if __name__ == "__main__":
    main(*sys.argv[1:])
