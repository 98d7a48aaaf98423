"""
Implementation effects: which controller survives the drive?
============================================================

Every controller (the SMC with the paper's and the tuned gains, the state
feedback, PID, RRC) runs on the same drive (the report's 100 N m torque
limit for all) for a grid of sample periods, alone and with
encoder quantisation, a computation delay, friction and backlash. The
figure shows the steady tracking error and the torque's total variation
against the sample period; the printed lines say where each controller
loses its tracking, computed from the runs.

::

    python examples/implementation_study.py [--full | --table] [figure.png]

The default grid is small (the tuned SMC and the PID at 0.1 and 1 ms,
sampling alone and every effect: it runs in the test suite and the
gallery);
``--full`` is the study of the README: 20 us to 2 ms, every effect;
``--table`` the README's table of the largest sample period each
controller keeps (its tracking, and the paper's 2e-4 rad band; steady =
after 0.3 s), with exact sensors and with the reference drive's encoders
and delay, 50 us to 2 ms.
"""

import sys
import warnings

import matplotlib.pyplot as plt

from twomass_ctrl.paper import TRACKING_BAND
from twomass_ctrl.run.simulate import RunWarning
from twomass_ctrl.studies import study

#: The grid of ``--table``.
TABLE_TS = (5e-5, 1e-4, 2.5e-4, 5e-4, 1e-3, 2e-3)
TABLE_EFFECTS = ("sampling", "reference drive")


def table(res):
    """The largest sample period each controller keeps, per effect."""
    def ms(v):
        return "never" if v is None else f"{v * 1e3:g} ms"
    print(f"{'controller':13}" + "".join(
        f" | {e}: tracking / 2e-4 rad" for e in TABLE_EFFECTS))
    for c in study.STUDY_CONTROLLERS:
        print(f"{c:13}" + "".join(
            f" | {ms(res.largest_ts(c, e)):>9} / "
            f"{ms(res.largest_ts(c, e, TRACKING_BAND)):>8}"
            for e in TABLE_EFFECTS))


def main(*argv):
    full = "--full" in argv
    tab = "--table" in argv
    files = [a for a in argv if not a.startswith("--")]
    # a run that loses the load warns (RunWarning); the lines printed below
    # say which runs did, so the warnings are gathered and printed once each
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RunWarning)
        if full:
            res = study.implementation_study()
        elif tab:
            res = study.implementation_study(
                Ts_values=TABLE_TS, t_steady=0.3,
                effects={k: study.EFFECTS[k] for k in TABLE_EFFECTS})
        else:
            res = study.implementation_study(
                ("smc-tuned", "pid"), Ts_values=(1e-4, 1e-3),
                effects={k: study.EFFECTS[k] for k in ("sampling", "all")})
    for text in dict.fromkeys(str(w.message) for w in caught):
        print("warning:", text)
    for line in res.headline():
        print(line)
    if tab:
        table(res)
    fig = study.plot_study(res)
    if files:
        fig.savefig(files[0], dpi=110)
    else:
        plt.show()
    return res


if __name__ == "__main__":
    main(*sys.argv[1:])
