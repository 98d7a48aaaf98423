"""
Compare the controllers and write the report
============================================

Compare the SMC with the PID and RRC baselines and write the report.

::

    python examples/compare_controllers.py [out_dir]
"""

import sys

from twomass_ctrl.report import compare


def main(out="compare_report"):
    res = compare(["smc", "smc-tuned", "pid", "rrc"], ["ks22", "ks36"],
                  robust_K_s=[21.0, 30.0, 39.0], t_final=3.0)
    print(res)                                   # the summary table
    print("written:", res.write(out))
    return res


if __name__ == "__main__":
    main(*sys.argv[1:])
