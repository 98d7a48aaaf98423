"""
Sweep the shaft stiffness
=========================

Sweep the true shaft stiffness over [21, 39] N m/rad (the controller keeps
its nominal 30), print the worst case of each gain preset and plot the
error after 2 s against the stiffness.

::

    python examples/sweep_stiffness.py [n_values]

The paper's gains stay near 0.07 rad whatever the stiffness (their error
is the slow ``e^{-t}`` decay of ``s_l``, not a lack of robustness); the
tuned preset stays far below the paper's 2e-4 rad band over the whole
range.
"""

import sys

import matplotlib.pyplot as plt
import numpy as np

import twomass_ctrl as tm
from twomass_ctrl.paper import TRACKING_BAND
from twomass_ctrl.run.metrics import load_error, max_abs_after, settling_time


def main(n=10):
    ks = np.linspace(21.0, 39.0, int(n))
    fig, ax = plt.subplots(figsize=(8, 3.8), layout="constrained")
    for preset in ("paper", "tuned"):
        runs = tm.simulate_batch(tm.smc_loop(preset), "ks22",
                                 [{"K_s": k} for k in ks])
        err = [max_abs_after(r.time, load_error(r), 2.0) for r in runs]
        ts = [settling_time(r.time, load_error(r), TRACKING_BAND, 0.5)
              for r in runs]
        i = int(np.argmax(err))
        print(f"{preset:6s}: worst max|e_l| (t >= 2 s) = {err[i]:.3g} rad "
              f"at K_s = {ks[i]:.1f}; worst settling to 2e-4 rad: "
              f"{max(ts):.3g} s")
        ax.semilogy(ks, err, "o-", label=f"{preset} gains")
    ax.axhline(TRACKING_BAND, color="k", ls="--", lw=0.8,
               label="2e-4 rad (paper's band)")
    ax.axvline(30.0, color="0.5", ls=":", lw=0.8, label="nominal K_s = 30")
    ax.set_xlabel("true K_s (N m/rad)")
    ax.set_ylabel("max |e_l| over t >= 2 s (rad)")
    ax.set_title("ks22 (sine reference, sine load torque), 5 s runs",
                 fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return ks


if __name__ == "__main__":
    main(*sys.argv[1:])
    if plt.get_backend().lower() != "agg":
        plt.show()
