"""
Simulate and plot one scenario
==============================

Simulate one paper scenario with the SMC (Table 3's gains) and draw it with
:func:`twomass_ctrl.run.plotting.plot_response`: the angles, the load error on
a log axis with the paper's 2e-4 rad band, the torques and the two sliding
variables, on shared time axes.

::

    python examples/simulate_and_plot.py [scenario] [out.png]

With Table 3's gains the error decays as ``e^{-t}`` (``k_l = 1``): the run
shows it still far above the paper's 2e-4 rad band after 2 s
(:doc:`/reproduction` says why).
"""

import sys
from pathlib import Path

import matplotlib.pyplot as plt

import twomass_ctrl as tm
from twomass_ctrl.run.metrics import load_error, max_abs_after


def main(name="ks22", out="simulate_and_plot.png"):
    loop = tm.smc_loop("paper")                  # Table 3 gains
    resp = tm.simulate(loop, name)               # compiled engine
    err = max_abs_after(resp.time, load_error(resp), 2.0)
    print(f"{name}: max |e_l| over t >= 2 s = {err:.3g} rad "
          "(the paper's band: 2e-4 rad)")
    fig = tm.plot_response(resp, label=f"SMC, Table 3 gains, {name}: "
                           f"{tm.scenario(name).description}")
    fig.savefig(out, dpi=90)
    out = Path(out)
    print(f"wrote {out.name} ({out.stat().st_size / 1024:.0f} KiB)")
    return resp


if __name__ == "__main__":
    main(*sys.argv[1:])
    if plt.get_backend().lower() != "agg":
        plt.show()
