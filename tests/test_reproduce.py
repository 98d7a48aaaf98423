"""Figures 4-16 and the claims table come from the simulations."""

import json

import numpy as np
import pytest

from twomass_ctrl import cli
from twomass_ctrl.run.metrics import (
    first_entry_time,
    max_abs_after,
    settling_time,
    total_variation,
)
from twomass_ctrl.studies import reproduce as rp


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    """The folder ``twomass-ctrl reproduce`` wrote and the result its
    :func:`~twomass_ctrl.studies.reproduce.reproduce` call returned: one
    reproduction (some 15 s) serves the command line's check and every
    check of its figures and claims."""
    out = tmp_path_factory.mktemp("repro")
    made = []

    def recorded(*args, **kwargs):
        made.append(rp.reproduce(*args, **kwargs))
        return made[-1]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cli, "reproduce", recorded)
        code = cli.main(["reproduce", "--out", str(out), "--presets",
                         "paper", "--sign-horizon", "0.3"])
    assert code == 0 and len(made) == 1, \
        f"twomass-ctrl reproduce exited {code} (its message: stderr above)"
    return out, made[0]


def test_every_figure_is_written_with_its_data(reproduction, paper_runs):
    out, rep = reproduction
    assert sorted(rep.figures) == list(range(4, 17))
    for number, (paths, data) in rep.figures.items():
        assert [p.name for p in paths] == [f"fig{number:02d}.png",
                                          f"fig{number:02d}.svg"]
        for p in paths:
            assert p.stat().st_size > 5000         # a drawn figure, not blank
        name = rp.FIGURES[number][0]
        run = paper_runs[name]
        # the plotted arrays are the simulated signals
        for label, y in data.items():
            if label in ("time",):
                np.testing.assert_array_equal(y, run.time)
            elif label.startswith("theta_l"):
                np.testing.assert_allclose(y, run.outputs["theta_l"])
            elif label.startswith("delta_l_hat"):
                np.testing.assert_allclose(y, run.outputs["delta_l_hat"])
            assert np.all(np.isfinite(y))
    assert set(rep.figures[9][1]) == {"time", "du_l/dt (numerical)",
                                      "u_l_dot_hat (SMD)"}
    assert "|e_l|" in rep.figures[10][1]        # the error panel of Fig. 10
    np.testing.assert_allclose(rep.figures[7][1]["e_l"],
                               paper_runs["ks22"].outputs["e_l"])


def test_claims_are_recomputed_from_the_runs(reproduction, paper_runs):
    out, rep = reproduction
    rows = {r["claim"]: r for r in rep.claims}
    for name in ("ks22", "ks26", "ks36", "piecewise"):
        r = paper_runs[name]
        e = r.outputs["e_l"]
        got = rows["|e_l| < 2e-4 after that"]["measured"]["paper"][name]
        assert got == max_abs_after(r.time, e, 0.3)
        got = rows["x1 follows x1d (Fig. 10)"]["measured"]["paper"][name]
        assert got == settling_time(r.time, e, 2e-4, 0.5)
    # what Table 3's gains give (NOTES.md): not the 0.3 s claim
    assert rows["|e_l| < 2e-4 after that"]["measured"]["paper"]["ks22"] > 0.1
    on_disk = json.loads((out / "claims.json").read_text())
    assert [r["claim"] for r in on_disk] == [r["claim"] for r in rep.claims]
    md = (out / "claims.md").read_text()
    assert "| claim | paper | unit |" in md and "not reached" in md


def test_smoothing_reduces_chattering(reproduction):
    _, rep = reproduction
    rows = {r["claim"]: r for r in rep.claims}
    atan = rows["control torque is smooth (Fig. 11)"]["measured"]["paper"]
    sign = rows["  the same with bare sgn(s_m)"]["measured"]["paper"]
    # the bare sign switches the torque every solver step it crosses zero
    assert sign["ks22"] > 3 * atan["ks22"]


def test_start_up_and_steady_torque_are_given_apart(reproduction,
                                                     paper_runs):
    _, rep = reproduction
    rows = {r["claim"].strip(): r["measured"]["paper"]["ks22"]
            for r in rep.claims if "ks22" in r["measured"]["paper"]}
    r = paper_runs["ks22"]
    t, T_m = r.time, r.outputs["T_m"]
    early, late = t <= 0.5, t >= 0.5
    assert rows["T_m total variation, start-up, t < 0.5 s"] == \
        total_variation(t[early], T_m[early])
    assert rows["T_m total variation, after 0.5 s"] == \
        total_variation(t[late], T_m[late])
    # the start-up transient is what makes the torque "rough"
    assert rows["T_m total variation, start-up, t < 0.5 s"] > \
        3 * rows["T_m total variation, after 0.5 s"]


def test_sm_bands_both_named_and_staircase_counted_from_its_step(
        reproduction, paper_runs):
    _, rep = reproduction
    rows = {r["claim"]: r["measured"]["paper"] for r in rep.claims}
    rel = rows["s_m reaches zero (Fig. 4), band 1 % of max"]
    ab = rows["s_m reaches zero (Fig. 4), band 1e-2 rad/s"]
    for name in ("ks22", "ks26", "ks36"):
        s_m, t = paper_runs[name].outputs["s_m"], paper_runs[name].time
        band = 0.01 * np.abs(s_m).max()          # 1.6 rad/s, not 1e-2
        assert band > 1.0
        assert rel[name] == first_entry_time(t, s_m, band)
        assert ab[name] == first_entry_time(t, s_m, rp.S_M_BAND)
    # at rest before the first step s_m only answers the load torque, well
    # inside the 1 % band: a time from t = 0 would read 0. Counted from the
    # step (0.5 s) it is the time s_m takes to come back after the step.
    r = paper_runs["piecewise"]
    t, s_m = r.time, r.outputs["s_m"]
    band = 0.01 * np.abs(s_m).max()
    assert np.abs(s_m[t < 0.5]).max() < band
    after = t >= 0.5
    k = np.nonzero(np.abs(s_m[after]) > band)[0][0]
    t0 = t[t < 0.5][-1]                     # the last sample at rest
    assert rel["piecewise"] == pytest.approx(
        first_entry_time(t[after][k:], s_m[after][k:], band) - t0)
    assert 0 < rel["piecewise"] < 0.1 and 0 < ab["piecewise"]


def test_eq19_bound_fails_at_start_up_and_the_floor(reproduction,
                                                    paper_runs):
    _, rep = reproduction
    rows = {r["claim"]: r["measured"]["paper"] for r in rep.claims}
    s_l = paper_runs["ks22"].outputs["s_l"]
    # NOTES.md: s_l first grows from -2 pi (rest) before it decays
    assert s_l[0] == pytest.approx(-2 * np.pi)
    assert s_l.min() < 1.5 * s_l[0]
    assert rows["Eq. (19): |s_l| <= |s_l(0)| e^(-k_l t)"]["ks22"] > 1.5
    # the long run's floor: out of the 2e-4 band whatever the horizon
    long = rep.long_runs["paper"]
    assert long.time[-1] == rp.FLOOR_RUN
    floor = rows["steady-state floor of |e_l| (long run)"]["ks22"]
    assert floor == max_abs_after(long.time, long.outputs["e_l"],
                                  long.time[-1] - 1)
    e = np.abs(long.outputs["e_l"])
    second_last = e[(long.time >= long.time[-1] - 2)
                    & (long.time < long.time[-1] - 1)].max()
    assert floor == pytest.approx(second_last, rel=1e-3)   # stopped decaying
    assert floor > 5 * 2e-4


def test_figures_show_what_their_legends_name(reproduction):
    _, rep = reproduction
    runs = {**rep.runs["paper"], rp.LONG_HOLD_RUN: rep.long_hold}
    import matplotlib.pyplot as plt
    for number in (10, 16):                 # 12 and 14 are drawn as 10
        fig, _ = rp.draw_figure(number, runs)
        for ax in fig.axes:
            if ax.get_yscale() == "log":               # the |e_l| panels
                lo, hi = ax.get_ylim()
                assert lo < 2e-4 < hi, number
        plt.close(fig)
    fig, data = rp.draw_figure(7, runs)             # sliding line in the zoom
    zoom = fig.axes[1]
    (x0, x1), (y0, y1) = zoom.get_xlim(), zoom.get_ylim()
    lam = rep.runs["paper"]["ks22"].params["lambda_l"]
    assert y0 <= -lam * x1 and -lam * x0 <= y1
    plt.close(fig)
    fig, _ = rp.draw_figure(5, runs)
    assert "sic: x3 is the motor angle" in fig.axes[0].get_title()
    plt.close(fig)
    # Fig. 16 for the shipped and for long holds, the verdict computed
    fig, data = rp.draw_figure(16, runs)
    assert len(fig.axes) == 4 and "long: |e_l|" in data
    short = rp.hold_end_errors(rep.runs["paper"]["piecewise"])
    lng = rp.hold_end_errors(rep.long_hold)
    assert short.size == lng.size == 4
    assert short.min() > 0.1 and lng.max() < 1e-3
    assert f"{lng.max():.2g}" in fig.texts[0].get_text()
    plt.close(fig)


def test_unknown_figure_and_preset():
    with pytest.raises(ValueError, match="figure 3 is not one of"):
        rp.draw_figure(3, {})
    with pytest.raises(ValueError, match="unknown gain preset 'fast'"):
        rp.reproduce(None, presets=("fast",))


def test_cli_reproduce_exits_0(reproduction):
    # the fixture ran the command line (exit 0): its files are all there
    out, _ = reproduction
    assert len(list(out.glob("fig*.png"))) == 13
    assert (out / "claims.md").exists()
