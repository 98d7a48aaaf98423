"""plot_response: the signals that matter, readable, for every loop."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

import twomass_ctrl as tm


@pytest.fixture(scope="module")
def runs():
    sc = tm.scenario("ks22", t_final=0.6)
    return {"smc": tm.simulate(tm.smc_loop("tuned"), sc),
            "pid": tm.simulate(tm.build_loop("pid"), sc)}


def _lines(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_smc_run_gets_four_readable_panels(runs):
    r = runs["smc"]
    assert len(r.output_labels) == 18        # resp.plot() would draw 18
    fig = tm.plot_response(r, label="smc-tuned")
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == [
        "angle (rad)", "|e_l| (rad)", "torque (N m)",
        "sliding variable (rad/s)"]
    np.testing.assert_array_equal(_lines(axes[0])["theta_l"].get_ydata(),
                                  r.outputs["theta_l"])
    err = axes[1]
    assert err.get_yscale() == "log"
    lo, hi = err.get_ylim()
    assert lo < 2e-4 < hi                     # the band it names is visible
    np.testing.assert_allclose(_lines(err)["|e_l|"].get_ydata(),
                               np.maximum(np.abs(r.outputs["e_l"]), 1e-12))
    # the tuned preset's 100 N m limit, drawn where it is inside the axis
    torque = _lines(axes[2])
    if "T_max = 100 N m" in torque:
        assert axes[2].get_ylim()[1] >= 100
    assert {"T_m", "T_sp"} <= set(torque)
    plt.close(fig)


def test_baseline_run_has_no_sliding_panel_and_custom_panels(runs):
    fig = tm.plot_response(runs["pid"])
    assert len(fig.axes) == 3
    plt.close(fig)
    fig = tm.plot_response(runs["pid"], [("speed (rad/s)",
                                          ("omega_l", "omega_m"))])
    assert len(fig.axes) == 1 and set(_lines(fig.axes[0])) == {"omega_l",
                                                               "omega_m"}
    plt.close(fig)
    with pytest.raises(ValueError, match="s_m.*not in the response"):
        tm.plot_response(runs["pid"], [("s", ("s_m",))])


def test_the_plant_bode_plot_has_units_and_legible_resonance_labels():
    # the magnitude's unit is on its axis; omega_a and omega_r are named
    # with their unit, level, and their labels do not overlap each other
    from twomass_ctrl.design.analysis import plant_bode, resonance_frequencies
    cplt = plant_bode()
    top = cplt.axes.ravel()[0]
    assert top.get_ylabel() == "Magnitude [(rad/s)/(N m)]"
    texts = [t for t in top.texts if "rad/s" in t.get_text()]
    w_a, w_r = resonance_frequencies()
    assert [t.get_text() for t in texts] == [
        rf"$\omega_a$ = {w_a:.1f} rad/s", rf"$\omega_r$ = {w_r:.1f} rad/s"]
    assert all(t.get_rotation() == 0 for t in texts)
    fig = cplt.figure
    fig.canvas.draw()
    a, r = (t.get_window_extent(fig.canvas.get_renderer()) for t in texts)
    assert not a.overlaps(r)
    assert a.x1 <= r.x0                     # omega_a's left of omega_r's
    plt.close(fig)


def test_controllers_of_a_family_share_a_colour_and_differ_in_style():
    from twomass_ctrl.control.registry import DEFAULT_CONTROLLERS
    from twomass_ctrl.run.plotting import controller_styles
    st = controller_styles(DEFAULT_CONTROLLERS)
    assert list(st) == list(DEFAULT_CONTROLLERS)
    assert st["pid"]["color"] == st["pid-fast"]["color"] == \
        st["pid-searched"]["color"] != st["rrc"]["color"]
    assert st["smc"]["color"] == st["smc-tuned"]["color"]
    assert len({st[c]["linestyle"] for c in ("pid", "pid-fast",
                                              "pid-searched")}) == 3
    # every controller is told apart by colour and line style together
    pairs = {(s["color"], str(s["linestyle"])) for s in st.values()}
    assert len(pairs) == len(DEFAULT_CONTROLLERS)
    # a family's first member is solid: the reference design
    assert all(st[c]["linestyle"] == "-" for c in ("smc", "statefb", "pid",
                                                    "rrc"))
