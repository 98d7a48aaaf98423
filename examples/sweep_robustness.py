"""
A resumable robustness sweep
============================

A robustness sweep: SMC against RRC over the default space, resumable.

::

    python examples/sweep_robustness.py [n] [store] [figure.png]

K_s over [21, 39], J_l +-30 %, B_m and B_l x0.5-x2, load amplitude 0-2 N m
(``tm.studies.sweeps.default_space()``), Latin hypercube, metrics only; run it
again with the same store and it only finishes what is missing.
"""

import sys

import matplotlib.pyplot as plt

import twomass_ctrl as tm
from twomass_ctrl.studies import sweeps as sw


def main(n=60, store="sweep_store", png="sweep_robustness.png"):
    res = tm.sweep({"smc": tm.smc_loop(), "rrc": tm.rrc_loop()}, "ks22",
                   sw.default_space(), int(n), seed=0, store=store,
                   resume=True, metrics=["max|e_l| t>=2s", "peak|T_m|"])
    print(res.summary())
    for c, q in res.percentiles("max|e_l| t>=2s").items():
        print(f"{c}: max|e_l| after 2 s, p50 {q[50]:.3g} rad, p99 "
              f"{q[99]:.3g} rad")
    worst = res.worst("max|e_l| t>=2s", 1, controller="rrc")[0]
    print("rrc's worst corner:", {p: round(worst[p], 4)
                                  for p in res.parameters})
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    res.plot_cdf("max|e_l| t>=2s", ax=axes[0])
    res.plot_worst("max|e_l| t>=2s", controller="rrc", ax=axes[1])
    fig.savefig(png, dpi=90)
    return res


if __name__ == "__main__":
    main(*sys.argv[1:])
