"""
Export a run as CSV
===================

Export a run as CSV, from Python (the CLI's ``simulate --csv`` does the
same), then read the file back and plot two of its columns: what a
spreadsheet or another tool would see.

::

    python examples/export_csv.py [scenario] [out.csv]
"""

import csv
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import twomass_ctrl as tm
from twomass_ctrl.cli import write_csv


def main(name="piecewise-smooth", out="run.csv"):
    resp = tm.simulate(tm.control.baselines.rrc_loop(), name, params={"K_s": 25.0})
    write_csv(out, resp)                         # whole file or nothing
    out = Path(out)
    print(f"{out.name}: {resp.time.size} rows, "
          f"{out.stat().st_size / 1024:.0f} KiB, columns time,"
          f"{','.join(resp.output_labels)}")

    # the file read back: a header row, then one row per time point
    with out.open(newline="") as f:
        rows = list(csv.reader(f))
    head, data = rows[0], np.array(rows[1:], dtype=float)
    col = {k: data[:, i] for i, k in enumerate(head)}
    fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    ax.plot(col["time"], col["theta_ref"], "k--", lw=1.0, label="theta_ref")
    ax.plot(col["time"], col["theta_l"], lw=1.2, label="theta_l")
    ax.set_xlabel("time (s)  [column 'time']")
    ax.set_ylabel("angle (rad)")
    ax.set_title(f"{out.name} read back: RRC at K_s = 25 N m/rad on {name}",
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    return out


if __name__ == "__main__":
    main(*sys.argv[1:])
    if plt.get_backend().lower() != "agg":
        plt.show()
