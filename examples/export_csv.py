"""
Export a run as CSV
===================

Export a run as CSV, from Python (the CLI's ``simulate --csv`` does the same).

::

    python examples/export_csv.py [scenario] [out.csv]
"""

import sys

import twomass_ctrl as tm
from twomass_ctrl.cli import write_csv


def main(name="piecewise-smooth", out="run.csv"):
    resp = tm.simulate(tm.baselines.rrc_loop(), name, params={"K_s": 25.0})
    write_csv(out, resp)                         # whole file or nothing
    print(f"{out}: {resp.time.size} rows, columns time,"
          f"{','.join(resp.output_labels)}")
    return out


if __name__ == "__main__":
    main(*sys.argv[1:])
