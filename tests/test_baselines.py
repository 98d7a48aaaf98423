"""Linear baselines: design targets, analytic RRC truths, algebra, tracking."""

import math

import control as ct
import numpy as np
import pytest
from conftest import assert_poles_equal

import twomass_ctrl as tm
from twomass_ctrl.control import baselines as bl
from twomass_ctrl.design import analysis
from twomass_ctrl.model.plant import flatness_matrix

J_M, J_L = 0.02, 0.165


@pytest.fixture(scope="module")
def pid_design():
    return bl.tune_pid()


@pytest.fixture(scope="module")
def rrc_design():
    return bl.tune_rrc()


def _linearized_poles(loop):
    lin = ct.linearize(loop, np.zeros(loop.nstates), np.zeros(loop.ninputs))
    return np.linalg.eigvals(lin.A)


def test_pid_design_model_is_the_block_linearized(pid_design):
    d = pid_design
    blk = bl.pid_block(d.params())
    lin = ct.linearize(blk, [0, 0], [0, 0, 0])
    ref = bl.pid_controller_ss(d.Kp, d.Ki, d.Kd, d.Tf)
    # the law is linear below the limit: finite differences are exact up
    # to round-off
    for M, R in zip((lin.A, lin.B[:, :2], lin.C, lin.D[:, :2]),
                    (ref.A, ref.B, ref.C, ref.D)):
        np.testing.assert_allclose(M, R, rtol=1e-7, atol=1e-7)


def test_pid_closed_loop_poles_are_the_design(pid_design):
    loop = bl.pid_loop(pid_design)
    # the interconnected loop (nonlinear PID block, plant block) linearized
    # has exactly the poles the design computed on the nominal linear plant
    assert_poles_equal(_linearized_poles(loop), pid_design.nominal_poles,
                       rtol=1e-6)
    assert pid_design.worst_degree > 3.0   # 3.84 1/s: tuning rule's optimum
    # and the rule's own number: the worst stability degree over the grid
    worst = min(bl.stability_degree(_linearized_poles_A(pid_design, k))
                for k in bl.ROBUST_K_S)
    np.testing.assert_allclose(worst, pid_design.worst_degree, rtol=1e-6)


def _linearized_poles_A(design, K_s):
    loop = bl.pid_loop(design, plant_block=tm.plant({"K_s": K_s}))
    return ct.linearize(loop, np.zeros(loop.nstates),
                        np.zeros(loop.ninputs)).A


def test_rrc_closed_loop_poles_are_the_design(rrc_design):
    assert_poles_equal(_linearized_poles(bl.rrc_loop(rrc_design)),
                       rrc_design.nominal_poles, rtol=1e-6)


def test_rrc_speed_loop_analytic_polynomial():
    # ideal (very fast) observer, undamped plant: the I-P speed loop from
    # omega_ref to omega_m has Hori's quartic; at H = sqrt 5 its roots are a
    # four-fold -omega_a
    undamped = {"B_m_n": 0.0, "B_l_n": 0.0}
    H = math.sqrt(5)
    d = bl.tune_rrc(H=H, g=1e6, nominal=undamped)
    w_a = math.sqrt(30 / J_L)
    np.testing.assert_allclose([d.K_I, d.K_P], [J_M * w_a**2, 4 * J_M * w_a],
                               rtol=1e-12)
    np.testing.assert_allclose(d.K, (H**2 - 1) / (J_L / J_M), rtol=1e-12)
    blocks = [b for b in bl.rrc_blocks(d, nominal=undamped)
              if b.name in ("speed", "dob", "rrc_torque")]
    P = tm.linear_plant({"B_m": 0.0, "B_l": 0.0})
    zero_ff = ct.ss([], [], [], np.zeros((2, 1)), inputs=["omega_ref"],
                    outputs=["omega_m_ff", "T_ref_ff"], name="zero_ff")
    sys = ct.interconnect([P, zero_ff, *blocks], inplist=["omega_ref"],
                          outlist=["omega_m"], check_unused=False)
    poles = sys.poles()
    slow = poles[np.abs(poles) < 1e3]         # drop the observer pole (~-Kg)
    # compare characteristic polynomials, not roots: a four-fold root moves
    # by eps^(1/4) under a coefficient change eps (here ~omega_a/g = 1e-5)
    J_m, w2, KR = J_M, w_a**2, d.K * J_L / J_M
    quartic = [1, d.K_P / J_m, w2 * (1 + KR) + d.K_I / J_m,
               d.K_P / J_m * w2, d.K_I / J_m * w2]
    # s * quartic: the extra s is the load angle, unobservable from omega_m
    np.testing.assert_allclose(np.poly(slow).real, np.append(quartic, 0.0),
                               rtol=1e-4, atol=1e-6 * quartic[-1])
    np.testing.assert_allclose(np.poly(bl.rrc_speed_poles(
        H, d.K_P, d.K_I, nominal=undamped)).real, quartic, rtol=1e-9)
    np.testing.assert_allclose(quartic, np.poly([-w_a] * 4), rtol=1e-12)


@pytest.mark.parametrize("H", [1.5, math.sqrt(5), 3.0])
def test_rrc_apparent_resonance(H):
    # torque feedback alone (T_ref input, ideal observer): the motor acts as
    # J_m/K and the resonance moves to omega_a sqrt(1 + K R) = H omega_a
    undamped = {"B_m_n": 0.0, "B_l_n": 0.0}
    d = bl.tune_rrc(H=H, g=1e6, nominal=undamped)
    blocks = [b for b in bl.rrc_blocks(d, nominal=undamped)
              if b.name in ("dob", "rrc_torque")]
    P = tm.linear_plant({"B_m": 0.0, "B_l": 0.0})
    sys = ct.interconnect([P, *blocks], inplist=["T_ref"],
                          outlist=["omega_m"], check_unused=False)
    poles = sys.poles()
    w_a = math.sqrt(30 / J_L)
    osc = poles[np.abs(poles.imag) > 1]
    np.testing.assert_allclose(np.abs(osc.imag), H * w_a, rtol=1e-4)
    np.testing.assert_allclose(
        H * w_a, w_a * math.sqrt(1 + d.K * J_L / J_M), rtol=1e-12)


def _speed_loop_poles(design):
    blocks = [b for b in bl.rrc_blocks(design)
              if b.name in ("speed", "dob", "rrc_torque")]
    zero_ff = ct.ss([], [], [], np.zeros((2, 1)), inputs=["omega_ref"],
                    outputs=["omega_m_ff", "T_ref_ff"], name="zero_ff")
    sys = ct.interconnect([tm.linear_plant(), zero_ff, *blocks],
                          inplist=["omega_ref"], outlist=["omega_m"],
                          check_unused=False)
    p = sys.poles()
    return p[np.abs(p) > 1e-6]          # drop the unobservable load angle


def test_slow_observer_destroys_the_placement():
    # the four-fold root is fragile: even g = 10 omega_r spreads it (slowest
    # speed-loop pole -7.7 1/s, measured); g = 15 rad/s, near omega_a, slows
    # it to -3.1 1/s with a lightly damped pair
    fast = _speed_loop_poles(bl.tune_rrc())
    slow = _speed_loop_poles(bl.tune_rrc(g=15.0))
    assert -slow.real.max() < 0.5 * -fast.real.max()
    damping = lambda p: np.min(-p.real / np.abs(p))
    assert damping(slow) < 0.5 and damping(fast) > 0.8


@pytest.mark.parametrize("K_s", [21.0, 30.0, 39.0])
def test_pid_loop_transfer_equals_series_algebra(pid_design, K_s):
    d = pid_design
    L = analysis.loop_transfer("pid", K_s, d)
    P2 = tm.linear_plant({"K_s": K_s})[[0, 2], 0]        # theta_l, theta_m
    C = bl.pid_controller_ss(d.Kp, d.Ki, d.Kd, d.Tf)
    L_alg = -ct.series(P2, C)
    w = np.logspace(-1, 3, 60)
    np.testing.assert_allclose(L(1j * w), L_alg(1j * w), rtol=1e-6)
    cl = ct.feedback(P2, -C)
    assert_poles_equal(ct.feedback(L).poles(), cl.poles(), rtol=1e-6)


@pytest.mark.parametrize("K_s", [21.0, 30.0, 39.0])
def test_rrc_loop_transfer_equals_hand_algebra(rrc_design, K_s):
    d = rrc_design
    w = np.logspace(-1, 3, 60)
    s = 1j * w
    P = tm.linear_plant({"K_s": K_s})
    P_l = P[0, 0](s)                                    # theta_l / T_m
    P_w = P[3, 0](s)                                    # omega_m / T_m
    # refs zero: omega_ref = -K_pos theta_l; T_ref = K_I/s (omega_ref -
    # omega_m) - K_P omega_m; T_sp_hat = g/(s+g) (T_m - J_m s omega_m);
    # T_m = T_ref + (1-K) T_sp_hat, solved for T_m per unit plant input
    G = d.g / (s + d.g)
    T_ref = d.K_I / s * (-d.K_pos * P_l - P_w) - d.K_P * P_w
    T_m = (T_ref - (1 - d.K) * G * J_M * s * P_w) / (1 - (1 - d.K) * G)
    L = analysis.loop_transfer("rrc", K_s, d)
    np.testing.assert_allclose(L(s), -T_m, rtol=1e-6)


@pytest.mark.parametrize("controller", ["pid", "rrc"])
def test_stable_over_the_whole_range(controller):
    res = analysis.analyse_baseline(controller, np.linspace(21, 39, 13))
    assert all(r.stable for r in res)
    # margins the design leaves (measured: PID 9 dB up / 13.7 dB down and
    # 36 deg at K_s = 21; RRC 20 dB down, 65 deg)
    assert all(r.phase_margin > 30 for r in res)
    assert all(min(r.gain_margins_db) > 6 for r in res)


@pytest.fixture(scope="module")
def baseline_loops(pid_design, rrc_design):
    return {(c, ff): (bl.pid_loop(pid_design, feedforward=ff) if c == "pid"
                      else bl.rrc_loop(rrc_design, feedforward=ff))
            for c in ("pid", "rrc") for ff in (True, False)}


# max |e_l| over t >= 2 s, worst of K_s = 21, 30, 39 (measured PID / RRC):
# sine with feedforward 0.171 / 0.155, without 1.46 / 1.20 (the feedback
# alone, ~7 rad/s crossover, cannot follow 1 Hz); smooth staircase 0.116 /
# 0.103 and 0.461 / 0.426. The load torque, which no baseline feeds
# forward, dominates what the feedforward leaves.
BOUNDS = {("ks22", True): 0.25, ("ks22", False): 2.0,
          ("piecewise-smooth", True): 0.2, ("piecewise-smooth", False): 0.7}


@pytest.mark.parametrize("controller", ["pid", "rrc"])
@pytest.mark.parametrize("scenario_name, ff", list(BOUNDS))
def test_tracking_bounds(baseline_loops, controller, scenario_name, ff):
    loop = baseline_loops[(controller, ff)]
    for K_s in (21.0, 30.0, 39.0):
        r = tm.simulate(loop, scenario_name, params={"K_s": K_s})
        e = r.outputs["e_l"]
        assert np.abs(e[r.time >= 2]).max() < BOUNDS[(scenario_name, ff)]
        assert np.all(np.isfinite(r.outputs["T_m"]))


@pytest.mark.parametrize("controller", ["pid", "rrc"])
def test_feedforward_is_exact_on_the_nominal_plant(baseline_loops,
                                                   controller):
    # start on the nominal trajectory (flatness), K_s = K_s_n, no load:
    # the feedback has nothing to correct; the error stays at the solver's
    # tolerance level (rtol 1e-8 here)
    loop = baseline_loops[(controller, True)]
    w = 2 * np.pi
    ref0 = np.array([0, w, 0, -w**3, 0])          # sin(2 pi t) at t = 0
    th_m, om_m, _, _ = flatness_matrix(30.0, J_M, J_L, 0.002, 0.007) @ ref0
    x0 = {"plant_theta_l": 0.0, "plant_omega_l": w, "plant_theta_m": th_m,
          "plant_omega_m": om_m}
    if controller == "rrc":
        # the observer starts consistent, T_sp_hat(0) = 0 like its
        # feedforward model's: z = T_sp_hat + g J_m omega_m
        x0["dob_z"] = bl.tune_rrc().g * J_M * om_m
    sc = tm.scenario("ks22", K_s=30.0, x0=x0, params={"T_L_amplitude": 0.0})
    r = tm.simulate(loop, sc, rtol=1e-8, atol=1e-10)
    assert np.abs(r.outputs["e_l"]).max() < 1e-6


def test_anti_windup_keeps_the_limit_and_recovers(pid_design):
    # the smooth staircase needs 4.4 N m; with a 2 N m limit the torque
    # saturates. Back-calculation (T_t = sqrt(T_i T_d)) against effectively
    # none (T_t = 1e6 s): the integrator winds up less, so the load ends
    # each hold closer to its level (measured 0.026/0.024/0.072/0.020 rad
    # against 0.041/0.042/0.117/0.055) and the IAE is lower
    import dataclasses

    from twomass_ctrl.run.metrics import iae
    sc = tm.scenario("piecewise-smooth", K_s=30.0,
                     params={"T_L_amplitude": 0.0})
    hold_ends = (1.5, 2.5, 3.5, 5.0)
    res = {}
    for label, Tt in (("aw", pid_design.Tt), ("none", 1e6)):
        d = dataclasses.replace(pid_design, Tt=Tt)
        r = tm.simulate(bl.pid_loop(d, drive=tm.DriveSpec(T_max=2.0)), sc)
        T, e, T_m = r.time, r.outputs["e_l"], r.outputs["T_m"]
        assert np.abs(T_m).max() <= 2.0 + 1e-12 and np.abs(T_m).max() > 1.99
        res[label] = (iae(T, e), [np.abs(e[(T > a - 0.3) & (T < a)]).max()
                                  for a in hold_ends])
    assert res["aw"][0] < res["none"][0]
    assert all(x < y for x, y in zip(res["aw"][1], res["none"][1]))


def _named(blocks, name):
    return next(b for b in blocks if b.name == name)


def test_rrc_limit_block_gives_the_clip_and_its_excess():
    blk = _named(bl.rrc_blocks(bl.tune_rrc(), T_max=3.0), "rrc_limit")
    for raw, want in ((5.0, (3.0, -2.0)), (-7.5, (-3.0, 4.5)),
                      (1.25, (1.25, 0.0))):
        np.testing.assert_array_equal(blk.output(0.0, [], [raw]), want)
    # no limit: the blocks are LTI, as before the limit was the RRC's
    assert all(isinstance(b, ct.StateSpace) for b in bl.rrc_blocks(
        bl.tune_rrc())[1:])


def test_rrc_limit_that_never_binds_changes_nothing():
    # ks22 needs 7.4 N m: a 100 N m limit leaves the excess exactly zero,
    # so the run is the unlimited loop's to the bit
    a = tm.simulate(bl.rrc_loop(), "ks22")
    b = tm.simulate(bl.rrc_loop(drive=tm.DriveSpec(T_max=100.0)), "ks22")
    np.testing.assert_array_equal(a.outputs, b.outputs)


def test_rrc_limits_its_own_command_without_an_actuator():
    # the RRC's blocks around the plant alone (no actuator to clip for
    # it), on the staircase at a 3 N m limit: the command stays within
    # the limit and the excess the integral winds back by is T_m - T_m_raw
    from twomass_ctrl.core.blocks import output_specs
    from twomass_ctrl.model.signals import REFERENCE_OUTPUTS
    blocks = [tm.plant(), *bl.rrc_blocks(bl.rrc_searched_design(),
                                         T_max=3.0)]
    inputs, outs = REFERENCE_OUTPUTS + ["T_L"], ["T_m", "T_m_raw",
                                                 "T_m_excess"]
    loop = ct.interconnect(blocks, inplist=inputs, inputs=inputs,
                           outlist=output_specs(blocks, outs), outputs=outs,
                           check_unused=False, name="rrc_own_limit")
    r = tm.simulate(loop, "piecewise-limited")
    T_m, raw, excess = (r.outputs[k] for k in outs)
    assert np.abs(T_m).max() == 3.0 and np.abs(raw).max() > 3.0
    np.testing.assert_array_equal(excess, T_m - raw)
    assert np.all(excess[np.abs(raw) <= 3.0] == 0.0)


def test_rrc_limit_is_wired_on_a_sampled_delayed_drive():
    # the limit gives the command (T_m_cmd, delayed a sample), the
    # observer reads it and the speed integral reads the excess
    loop = bl.rrc_loop(drive=tm.DriveSpec(Ts=2.5e-4, delay=1, T_max=3.0))
    blocks = {b.name: b for b in loop.syslist}
    limit = blocks["rrc_limit"]
    assert limit.delay == 1
    assert limit.output_labels == ["T_m_cmd", "T_m_excess"]
    assert "T_m_cmd" in blocks["dob"].input_labels
    assert "T_m_excess" in blocks["speed"].input_labels
    assert blocks["rrc_torque"].delay == 0
    assert blocks["rrc_torque"].output_labels == ["T_m_raw"]
    # the design the report reads carries the tracking time; a loop
    # without a limit has none
    assert loop.design.T_t == bl.rrc_tracking_time(loop.design)
    assert bl.rrc_loop().design.T_t is None


@pytest.mark.filterwarnings("ignore:rrc_loop on piecewise-limited. the "
                            "torque is at its 3 N m limit")
def test_rrc_anti_windup_halves_the_error():
    # rrc-searched on the trajectory-generated staircase at a 3 N m limit
    # (it needs 26 N m): back-calculation at the default tracking time
    # (3 T_i) against effectively none (T_t = 1e9 s). Measured IAE 1.38
    # against 2.71 rad s
    from twomass_ctrl.run.metrics import iae
    d = bl.rrc_searched_design()
    drive = tm.DriveSpec(T_max=3.0)
    res = {}
    for label, T_t in (("aw", None), ("none", 1e9)):
        r = tm.simulate(bl.rrc_loop(d, drive=drive, T_t=T_t),
                        "piecewise-limited")
        res[label] = iae(r.time, r.outputs["e_l"])
    assert res["aw"] < 0.6 * res["none"], res
    assert bl.rrc_tracking_time(d) == pytest.approx(3.0 * d.K_P / d.K_I)


@pytest.mark.parametrize("call, match", [
    (lambda: bl.tune_rrc(H=1.0), r"resonance ratio H = 1.0 must be .* > 1"),
    (lambda: bl.tune_rrc(H=0.5), r"H = 0.5"),
    (lambda: bl.tune_rrc(g=0.0), r"observer bandwidth g = 0.0 must be"),
    (lambda: bl.tune_rrc(g=-5.0), r"g = -5.0"),
    (lambda: bl.pid_block({**bl.tune_pid().params(), "Kp_pid": -1.0}),
     r"'Kp_pid' = -1 is out of range"),
    (lambda: bl.pid_block({**bl.tune_pid().params(), "T_max": 0.0}),
     r"'T_max' = 0 is out of range"),
    (lambda: bl.pid_loop(drive=tm.DriveSpec(T_max=0.0)),
     r"T_max = 0.0 must lie in \(0, inf\]"),
    (lambda: analysis.loop_transfer("lqr"), r"controller='lqr'"),
    (lambda: bl.rrc_loop(drive=tm.DriveSpec(T_max=10.0), T_t=0.0),
     r"'T_t' = 0 is out of range: RRC anti-windup tracking time T_t must "
     r"lie in \(0, inf\) s"),
    (lambda: bl.rrc_loop(T_t=-1.0), r"'T_t' = -1 is out of range"),
    (lambda: bl.rrc_loop(drive=tm.DriveSpec(T_max=10.0), T_t=1e308),
     r"T_t = 1e\+308 s gives the anti-windup gain 1/\(K_I T_t\) = 0.0"),
    (lambda: bl.rrc_blocks(bl.tune_rrc(), T_max=0.0),
     r"'T_max' = 0 is out of range: motor torque limit T_max \(inf: none\) "
     r"must lie in \(0, inf\] N m"),
    (lambda: bl.rrc_blocks(bl.tune_rrc(), T_max="3"),
     r"'T_max' = '3' is not a number"),
])
def test_bad_design_inputs(call, match):
    with pytest.raises(ValueError, match=match):
        call()
