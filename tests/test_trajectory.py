"""The trajectory generator: limits met, derivatives exact, sizing stated."""

import math

import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.control.smc_loop import trajectory_limits
from twomass_ctrl.model import signals as sg

TIMES, LEVELS = (0.1, 0.6), (0.0, 0.5, -0.25)


def _outputs(block, t):
    return np.array([block.output(ti, np.zeros(0), np.zeros(0)) for ti in t])


def test_smoothstep_peaks_are_the_polynomials():
    tau = np.linspace(0, 1, 200001)
    for k, c in enumerate(sg.SMOOTHSTEP_PEAKS, start=1):
        dense = max(abs(sg.smoothstep(x, k)) for x in tau[::50])
        assert dense <= c * (1 + 1e-12)
        assert dense == pytest.approx(c, rel=1e-4)
    assert sg.SMOOTHSTEP_PEAKS[3] == pytest.approx(622.5, abs=0.1)


def test_each_step_meets_its_binding_limit_exactly():
    lim = {"a_max": 50.0, "s_max": 2e4}
    ref = sg.trajectory_reference(TIMES, LEVELS, **lim)
    t = np.linspace(0, 1.2, 24001)
    y = _outputs(ref, t)
    np.testing.assert_allclose(y[t >= 0.6 + 0.5, 0], -0.25)   # levels held
    np.testing.assert_allclose(y[(t > 0.45) & (t < 0.6), 0], 0.5)
    for k, key in ((2, "a_max"), (4, "s_max")):
        assert np.abs(y[:, k]).max() <= lim[key] * (1 + 1e-9)
    # each blend: the binding limit reached, the other respected
    for t0, h in zip(TIMES, np.diff(LEVELS)):
        T = sg.blend_duration(h, **lim)
        sel = (t >= t0) & (t <= t0 + T)
        peaks = {k: np.abs(y[sel, k]).max() for k in (2, 4)}
        ratio = max(peaks[2] / lim["a_max"], peaks[4] / lim["s_max"])
        assert ratio == pytest.approx(1.0, rel=2e-3)
    # the larger step (0.75 rad) takes longer than the smaller (0.5 rad)
    assert sg.blend_duration(0.75, **lim) > sg.blend_duration(0.5, **lim)


def test_derivatives_are_the_angles():
    ref = sg.trajectory_reference(TIMES, LEVELS, j_max=400.0)
    t = np.linspace(0, 1.2, 120001)
    y = _outputs(ref, t)
    for k in range(4):                        # each output the next's integral
        np.testing.assert_allclose(np.gradient(y[:, k], t), y[:, k + 1],
                                   atol=2e-3 * np.abs(y[:, k + 1]).max())


def test_bad_limits_and_overlapping_steps_are_refused():
    with pytest.raises(ValueError, match="at least one finite limit"):
        sg.trajectory_reference(TIMES, LEVELS)
    with pytest.raises(ValueError, match="a_max = -1"):
        sg.trajectory_reference(TIMES, LEVELS, a_max=-1)
    with pytest.raises(ValueError, match="the step at t = 0.1 s needs"):
        sg.trajectory_reference(TIMES, LEVELS, a_max=1.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        sg.trajectory_reference((0.5, 0.1), LEVELS, a_max=10.0)


def test_limits_are_the_torque_and_the_differentiators_range():
    g = tm.smc_gains("tuned")
    lim = trajectory_limits("tuned")
    J = 0.02 + 0.165
    assert lim["a_max"] == pytest.approx(0.5 * 100.0 / J)
    assert lim["s_max"] == pytest.approx(0.5 * g["k_o3"] * math.pi / 2
                                         * 30.0 / 0.165)
    assert trajectory_limits("tuned", T_max=50, share=1.0)["a_max"] == \
        pytest.approx(50 / J)
    with pytest.raises(ValueError, match="share"):
        trajectory_limits(share=0)
    with pytest.raises(ValueError, match="T_max"):
        trajectory_limits(T_max=math.inf)


def test_limited_staircase_stays_within_its_limits():
    sc = tm.scenario("piecewise-limited")
    ref = sc.reference()
    lim = trajectory_limits("tuned")
    t = np.linspace(0, 5, 50001)
    y = _outputs(ref, t)
    assert np.abs(y[:, 2]).max() <= lim["a_max"] * (1 + 1e-9)
    assert np.abs(y[:, 4]).max() <= lim["s_max"] * (1 + 1e-9)
    np.testing.assert_allclose(y[-1, 0], tm.run.scenarios.STAIRCASE[1][-1])
