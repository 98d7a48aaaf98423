"""
Compare the controllers and write the report
============================================

Compare the SMC (Table 3's and the tuned gains) with the PID and RRC
baselines on two paper scenarios, print the summary table, write the
report (``report.html``, ``metrics.csv``, ``metrics.json``) and draw the
two numbers that decide the comparison: the tracking error after the
transients and the torque spent on it.

::

    python examples/compare_controllers.py [out_dir]

Every controller runs on the same drive, the report's default
(continuous time, a 100 N m torque limit).
"""

import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from twomass_ctrl.paper import TRACKING_BAND
from twomass_ctrl.studies.report import compare


def main(out="compare_report"):
    res = compare(["smc", "smc-tuned", "pid", "rrc"], ["ks22", "ks36"],
                  robust_K_s=[21.0, 30.0, 39.0], t_final=3.0,
                  progress=False)
    print(res)                                   # the summary table
    folder = Path(res.write(out)).parent
    print(f"written to {folder.name}/:",
          ", ".join(sorted(p.name for p in folder.iterdir())))

    # the summary as bars: error after 2 s (log) and RMS torque
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    x = np.arange(len(res.controllers))
    width = 0.8 / len(res.scenarios)
    for j, s in enumerate(res.scenarios):
        err = [res.metrics[(c, s)]["max|e_l| t>=2s"] for c in res.controllers]
        trq = [res.metrics[(c, s)]["RMS T_m"] for c in res.controllers]
        axes[0].bar(x + j * width, err, width, label=s)
        axes[1].bar(x + j * width, trq, width, label=s)
    axes[0].set_yscale("log")
    axes[0].set_ylim(top=10 * max(m["max|e_l| t>=2s"]
                                  for m in res.metrics.values()))
    axes[0].axhline(TRACKING_BAND, color="k", ls="--", lw=0.8,
                    label="2e-4 rad (paper's band)")
    axes[0].set_ylabel("max |e_l| over t >= 2 s (rad)")
    axes[1].set_ylabel("RMS T_m (N m)")
    for ax in axes:
        ax.set_xticks(x + width * (len(res.scenarios) - 1) / 2,
                      res.controllers)
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[0].legend(fontsize=8, ncols=3, loc="upper center")
    axes[1].legend(fontsize=8, loc="upper right")
    axes[0].set_title("tracking after the transients (lower is better)",
                      fontsize=10)
    axes[1].set_title("torque spent", fontsize=10)
    return res


if __name__ == "__main__":
    main(*sys.argv[1:])
    if plt.get_backend().lower() != "agg":
        plt.show()
