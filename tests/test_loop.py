"""Invariants of the paper's closed loop (Table 3 gains, compiled engine).

Tolerances are set from what the equations give with Table 3's gains
(measured values in the comments) with a margin, and each says why it is
what it is; none is loosened to what the paper's figures claim.
"""

import control as ct
import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.control.smc_loop import LOOP_INPUTS, SMC_OUTPUTS
from twomass_ctrl.core.engine import EngineError

SINE_RUNS = ["ks22", "ks26", "ks36"]


def test_loop_signals_and_params(paper_loop):
    assert paper_loop.input_labels == LOOP_INPUTS
    assert paper_loop.output_labels == SMC_OUTPUTS
    assert paper_loop.nstates == 10
    # true plant and nominal model are separate keys; all gains present once
    for key in ["K_s", "K_s_n", "J_m", "J_m_n", "k_l", "q_m", "k_o2", "k_o3",
                "tau_1", "tau_2", "tau_3"]:
        assert key in paper_loop.params
    assert paper_loop.params["K_s"] == paper_loop.params["K_s_n"] == 30.0


def test_true_K_s_changes_plant_not_controller(paper_loop):
    sc = tm.scenario("ks22", t_final=0.05)
    r22 = tm.simulate(paper_loop, sc)
    r30 = tm.simulate(paper_loop, sc, params={"K_s": 30.0})
    # the shaft torque differs (true plant changed) ...
    assert np.abs(r22.outputs["T_sp"] - r30.outputs["T_sp"]).max() > 1e-3
    # ... while at t = 0, from rest, the controller's output is identical:
    # it depends only on the nominal model and the (equal) states
    assert r22.outputs["T_m"][0] == r30.outputs["T_m"][0]
    assert r22.params["K_s"] == 22.0 and r22.params["K_s_n"] == 30.0
    # the true perturbation is Eq. (7): with K_s = K_s_n only d = -T_L/J_l
    np.testing.assert_allclose(r30.outputs["delta_l"],
                               -r30.outputs["T_L"] / 0.165, rtol=1e-12,
                               atol=1e-12)


@pytest.mark.parametrize("name", SINE_RUNS)
def test_s_l_decays_at_rate_k_l(paper_runs, name):
    # Eq. (19): |s_l| <= |s_l0| e^{-k_l t}. With k_l = 1 the envelope of s_l
    # over 1 s windows must shrink by e^{-1} per second once the lower loop
    # tracks (t >= 1 s); the SMPE and SMD errors perturb it by a few percent
    # (measured ratio 0.38-0.40 on ks22 against e^-1 = 0.368).
    r = paper_runs[name]
    T, s_l = r.time, r.outputs["s_l"]
    env = [np.abs(s_l[(T >= a) & (T < a + 1)]).max() for a in (1, 2, 3, 4)]
    rates = -np.log(np.array(env[1:]) / env[:-1])
    np.testing.assert_allclose(rates, 1.0, rtol=0.15)


@pytest.mark.parametrize("name", SINE_RUNS)
def test_theta_l_converges_to_reference(paper_runs, name):
    r = paper_runs[name]
    T, e = r.time, r.outputs["e_l"]
    # e_l(0) = 0, but s_l(0) = -2 pi; the error peaks near 0.4 rad and then
    # decays with s_l (k_l = 1 s^-1 and lambda_l = 25 s^-1): max over the
    # last second is 1.0e-2..1.2e-2 rad measured, bounded here by 2e-2
    assert np.abs(e[T >= 4]).max() < 2e-2
    assert np.abs(e[T >= 4]).max() < 0.25 * np.abs(e[(T >= 2) & (T < 3)]).max()


@pytest.mark.parametrize("name", SINE_RUNS)
def test_s_m_reaches_and_stays_near_zero(paper_runs, name):
    r = paper_runs[name]
    T, s_m = r.time, r.outputs["s_m"]
    # from rest s_m(0) = -lambda_m u_l(0) - ... = -22.5; the smoothed
    # switching with k_m = 450(|x1| + |x3|) keeps it in a boundary layer of
    # width ~ (SMD error)/(k_m q_m): after 0.5 s |s_m| <= 0.082 measured
    assert abs(s_m[0]) > 20
    assert np.abs(s_m[T >= 0.5]).max() < 0.1
    assert np.abs(s_m[T >= 0.5]).max() < 0.01 * abs(s_m[0])


@pytest.mark.parametrize("name", SINE_RUNS)
def test_smpe_follows_true_perturbation(paper_runs, name):
    r = paper_runs[name]
    T = r.time
    d, dh = r.outputs["delta_l"], r.outputs["delta_l_hat"]
    m = T >= 0.5
    # after the start-up transient the estimate lags by ~tau_1 = 1 ms: the
    # error is below 1% of max |delta_l| (0.7% measured on ks22), 2% allowed
    assert np.abs(d - dh)[m].max() < 0.02 * np.abs(d[m]).max()


@pytest.mark.parametrize("name", SINE_RUNS)
def test_smd_outputs_follow_numerical_derivatives(paper_runs, name):
    r = paper_runs[name]
    T = r.time
    m = T >= 0.5
    ul_dot = np.gradient(r.outputs["u_l"], T)
    ul_ddot = np.gradient(r.outputs["u_l_dot_hat"], T)
    # each SMD lags by ~tau = 1 ms; on the 1 Hz content that is a 0.6% phase
    # error per stage, plus the central difference's own O(dt^2) error:
    # 0.7% (first) and 3.4% (second, cascaded) of the peak measured
    assert np.abs(ul_dot - r.outputs["u_l_dot_hat"])[m].max() < \
        0.02 * np.abs(ul_dot[m]).max()
    assert np.abs(ul_ddot - r.outputs["u_l_ddot_hat"])[m].max() < \
        0.06 * np.abs(ul_ddot[m]).max()


def test_piecewise_jumps_are_simulated_exactly(paper_runs):
    r = paper_runs["piecewise"]
    T, ref = r.time, r.outputs["theta_ref"]
    times, levels = tm.run.scenarios.STAIRCASE
    for k, t in enumerate(times):
        i = np.searchsorted(T, t)
        # the grid point at a switching time is reported after the jump
        assert ref[i] == levels[k + 1] and ref[i - 1] == levels[k]
    smooth = paper_runs["piecewise-smooth"]
    # the C4 blend keeps the motor torque small (4.4 N m measured vs 42 N m
    # for ideal steps) and the error small after the start-up
    assert np.abs(smooth.outputs["T_m"]).max() < \
        0.25 * np.abs(r.outputs["T_m"]).max()


def test_user_block_replaces_smd_and_runs():
    # "dirty" differentiators s/(tau s + 1) in place of the two SMDs: plain
    # python-control LTI blocks, which the compiled engine also flattens
    tau = 2e-3
    d1 = ct.tf([1, 0], [tau, 1], inputs="u_l", outputs="u_l_dot_hat",
               name="diff1")
    d2 = ct.tf([1, 0], [tau, 1], inputs="u_l_dot_hat",
               outputs="u_l_ddot_hat", name="diff2")
    loop = tm.smc_loop(differentiators=[d1, d2])
    sc = tm.scenario("ks22", t_final=1.0)
    r = tm.simulate(loop, sc, engine="compiled")
    rp = tm.simulate(loop, tm.scenario("ks22", t_final=0.1), engine="python")
    np.testing.assert_allclose(r.outputs["theta_l"][:101],
                               rp.outputs["theta_l"], atol=1e-6)
    # still tracks: the error shrinks over the second
    e = r.outputs["e_l"]
    assert np.abs(e[-100:]).max() < np.abs(e).max()


def test_user_python_block_runs_on_python_engine_with_warning():
    zero = ct.nlsys(None, lambda t, x, u, params: np.zeros(1), inputs=0,
                    outputs=["delta_l_hat"], name="no_estimator")
    loop = tm.smc_loop(estimator=zero)
    sc = tm.scenario("ks22", t_final=0.02)
    with pytest.warns(UserWarning, match="block 'no_estimator' .*has no "
                      "compiled kernel"):
        r = tm.simulate(loop, sc)
    assert np.all(r.outputs["delta_l_hat"] == 0)
    with pytest.raises(EngineError, match="'no_estimator'"):
        tm.simulate(loop, sc, engine="compiled")
