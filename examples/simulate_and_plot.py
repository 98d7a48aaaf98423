"""
Simulate and plot one scenario
==============================

Simulate one paper scenario with the SMC and plot it.

::

    python examples/simulate_and_plot.py [scenario] [out.png]
"""

import sys

import matplotlib.pyplot as plt

import twomass_ctrl as tm


def main(name="ks22", out="simulate_and_plot.png"):
    loop = tm.smc_loop("paper")                  # Table 3 gains
    resp = tm.simulate(loop, name)               # compiled engine
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True,
                             layout="constrained")
    t = resp.time
    get = lambda k: resp.outputs[k]
    axes[0].plot(t, get("theta_ref"), "k--", label="theta_ref")
    axes[0].plot(t, get("theta_l"), label="theta_l")
    axes[0].set_ylabel("angle (rad)")
    axes[0].legend()
    axes[1].semilogy(t, abs(get("e_l")) + 1e-12)
    axes[1].set_ylabel("|e_l| (rad)")
    axes[2].plot(t, get("T_m"))
    axes[2].set_ylabel("T_m (N m)")
    axes[2].set_xlabel("time (s)")
    axes[0].set_title(tm.scenario(name).description, fontsize=10)
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")
    return resp


if __name__ == "__main__":
    main(*sys.argv[1:])
    if plt.get_backend().lower() != "agg":
        plt.show()
