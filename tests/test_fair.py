"""Equal terms: the state feedback, the equal-effort designs, the drive
every controller shares, the requirements and the computed conclusion."""

import dataclasses
import math

import control as ct
import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.control import baselines as bl
from twomass_ctrl.control import pid, rrc
from twomass_ctrl.control import statefb as sf
from twomass_ctrl.control.smc_loop import GAIN_PRESETS
from twomass_ctrl.design import search as ds
from twomass_ctrl.model.drive import REPORT_DRIVE
from twomass_ctrl.model.frequency import controller_lti, loop_frequency
from twomass_ctrl.model.plant import PLANT_PARAMS, flatness_matrix
from twomass_ctrl.paper import k_s_grid
from twomass_ctrl.run import requirements as rq
from twomass_ctrl.run.metrics import max_abs_after
from twomass_ctrl.studies import report

J_M, J_L, B_M, B_L, K_S = 0.02, 0.165, 0.002, 0.007, 30.0


def _sorted(p):
    return np.sort_complex(np.round(np.asarray(p), 8))


def test_nominal_values_are_table_2():
    assert PLANT_PARAMS == {"K_s": K_S, "J_m": J_M, "J_l": J_L,
                               "B_m": B_M, "B_l": B_L}


# ------------------------------------------------------------- statefb
def _plant_AB(K_s=K_S):
    # the design model written out from Eq. (1)-(2), not from the toolbox
    A = np.array([[0, 1, 0, 0],
                  [-K_s / J_L, -B_L / J_L, K_s / J_L, 0],
                  [0, 0, 0, 1],
                  [K_s / J_M, 0, -K_s / J_M, -B_M / J_M]])
    return A, np.array([[0], [0], [0], [1 / J_M]])


def test_statefb_rule_places_the_nominal_poles():
    d = sf.statefb_design()
    A, B = _plant_AB()
    expected = -d.omega_c * np.array(sf.POLE_PATTERN)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(
        A - B @ d.K.reshape(1, 4)).real), np.sort(expected), rtol=1e-9)
    assert d.bandwidths == sf.STATEFB_BANDWIDTHS


def test_statefb_block_linearises_to_its_design_model():
    d = sf.statefb_design()
    blk = sf.statefb_block(d.params())
    lin = ct.linearize(blk, np.zeros(7), np.zeros(9), params=blk.params)
    ss = sf.statefb_controller_ss(d)
    scale = np.abs(ss.A).max()
    np.testing.assert_allclose(lin.A, ss.A, atol=1e-9 * scale)
    np.testing.assert_allclose(lin.B[:, :4], ss.B, atol=1e-9 * scale)
    np.testing.assert_allclose(lin.C[:1], ss.C, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(lin.D[:1, :4], ss.D, rtol=1e-9)


def test_statefb_loop_has_the_feedbacks_and_the_observers_poles():
    # separation on the nominal plant: the characteristic polynomial is
    # the state feedback's times (s + omega_ol)^4 (s + omega_om)^3, so no
    # slow mode hides anywhere (the LQR design it replaces had -0.62 rad/s)
    d = sf.statefb_design()
    fr = loop_frequency(tm.build_loop("statefb"), [K_S])
    expected = np.polymul(np.poly(d.poles), np.polymul(
        np.poly([-d.omega_ol] * 4), np.poly([-d.omega_om] * 3)))
    got = np.real(np.poly(fr.poles[0]))
    np.testing.assert_allclose(got / expected, 1.0, rtol=1e-6)
    assert d.worst_degree >= 0.75 * d.omega_c        # over K_s 21 ... 39


def test_the_observers_gains_are_the_binomial_coefficients():
    # (s + w)^4 and (s + w)^3, and the discrete bandwidth puts the Euler
    # step's error poles at exp(-w Ts)
    w, Ts = 700.0, 2.5e-4
    g = sf.eso_gains(w)
    np.testing.assert_allclose(g[:4], np.poly([-w] * 4)[1:], rtol=1e-12)
    np.testing.assert_allclose(g[4:], np.poly([-w] * 3)[1:], rtol=1e-12)
    wd = sf.discrete_bandwidth(w, Ts)
    l1, l2, l3, l4 = sf.eso_gains(wd)[:4]
    F = np.diag(np.ones(3), 1) - np.outer([l1, l2, l3, l4], [1, 0, 0, 0])
    np.testing.assert_allclose(np.poly(np.eye(4) + Ts * F),
                               np.poly([np.exp(-w * Ts)] * 4), atol=1e-12)


@pytest.mark.parametrize("order, beta", [(5, B_L / J_L), (4, B_M / J_M)])
def test_the_angle_fed_observers_poles_are_at_minus_omega(order, beta):
    # the error chain written out: angle measured, speed damped by -beta;
    # its polynomial is (s + w)^n, and the Euler step with the discrete
    # bandwidth puts every pole at exp(-w Ts)
    w, Ts = 300.0, 2.5e-4
    for bw, step in ((w, None), (sf.discrete_bandwidth(w, Ts), Ts)):
        g = sf.angle_eso_gains(bw, beta, order)[:order]
        F = np.diag(np.ones(order - 1), 1) - np.outer(g, np.eye(order)[0])
        F[1, 1] -= beta
        if step is None:
            np.testing.assert_allclose(np.poly(F)[1:],
                                       np.poly([-w] * order)[1:], rtol=1e-9)
        else:
            np.testing.assert_allclose(
                np.poly(np.eye(order) + Ts * F),
                np.poly([np.exp(-w * Ts)] * order), atol=1e-12)


def test_the_angle_fed_loop_has_the_feedbacks_and_the_observers_poles():
    d = sf.design_statefb(40.0, 300.0, 400.0, observer="angle",
                          K_s_grid=(21.0, 39.0))
    loop = sf.statefb_loop(d)
    assert loop.nstates == 4 + 9
    fr = loop_frequency(loop, [K_S])
    expected = np.polymul(np.poly(d.poles), np.polymul(
        np.poly([-d.omega_ol] * 5), np.poly([-d.omega_om] * 4)))
    got = np.real(np.poly(fr.poles[0]))
    np.testing.assert_allclose(got / expected, 1.0, rtol=1e-5)
    # stable over the band, if less damped than the speed-fed loop (11.2
    # 1/s at K_s = 21 or 39 for these bandwidths: the stiffness error is
    # the angle-fed chain's perturbation to find from angles)
    assert 5.0 < d.worst_degree < d.omega_c
    with pytest.raises(ValueError, match="observer = 'count'"):
        sf.design_statefb(40.0, 300.0, 400.0, observer="count")


def test_the_angle_fed_observers_read_no_speed():
    # the speeds are not read: a loop whose speed inputs are garbage runs
    # as one whose speeds are true
    d = sf.design_statefb(40.0, 300.0, 400.0, observer="angle")
    blk = sf.statefb_block(d.params(), observer="angle")
    u = np.array([0.1, 0.0, 0.12, 0.0, 0.1, 0.0, 0.12, 0.0, 0.5])
    x = np.linspace(0.01, 0.09, 9)
    bad = u.copy()
    bad[[1, 3]] = [1e3, -1e3]
    np.testing.assert_array_equal(blk.dynamics(0, x, u), blk.dynamics(0, x, bad))
    np.testing.assert_array_equal(blk.output(0, x, u), blk.output(0, x, bad))


def test_a_sampled_design_places_the_feedback_in_z():
    # the zero-order-hold model written out (expm of the augmented matrix),
    # its closed-loop poles at exp(-omega_c Ts pattern); as Ts -> 0 the
    # gain tends to the continuous placement's
    from scipy.linalg import expm
    A, B = _plant_AB()
    Ts = 1e-3
    M = expm(np.block([[A, B], [np.zeros((1, 5))]]) * Ts)
    Ad, Bd = M[:4, :4], M[:4, 4:]
    d = sf.design_statefb(**sf.STATEFB_BANDWIDTHS, Ts=Ts, K_s_grid=())
    expected = np.exp(-d.omega_c * Ts * np.array(sf.POLE_PATTERN))
    got = np.linalg.eigvals(Ad - Bd @ d.K.reshape(1, 4))
    np.testing.assert_allclose(np.sort(got.real), np.sort(expected),
                               rtol=1e-9)
    np.testing.assert_allclose(np.abs(got.imag), 0.0, atol=1e-9)
    fine = sf.design_statefb(**sf.STATEFB_BANDWIDTHS, Ts=1e-7, K_s_grid=())
    np.testing.assert_allclose(fine.K, sf.statefb_design().K, rtol=1e-4)
    assert not np.allclose(d.K, sf.statefb_design().K, rtol=1e-3)
    with pytest.raises(ValueError, match="Ts = 0"):
        sf.design_statefb(**sf.STATEFB_BANDWIDTHS, Ts=0)


def test_statefb_tracks_the_nominal_plant_to_solver_tolerance():
    # start on the nominal trajectory, K_s = K_s_n, no load, observers at
    # the measured speeds: nothing for the observers to find, nothing for
    # the feedback to correct
    w = 2 * np.pi
    ref0 = np.array([0, w, 0, -w**3, 0])            # sin(2 pi t) at t = 0
    th_m, om_m, _, _ = flatness_matrix(
        K_S, J_M, J_L, B_M, B_L) @ ref0
    x0 = {"plant_theta_l": 0.0, "plant_omega_l": w, "plant_theta_m": th_m,
          "plant_omega_m": om_m, "statefb_w_l": w, "statefb_w_m": om_m}
    sc = tm.scenario("ks22", K_s=K_S, x0=x0, params={"T_L_amplitude": 0.0})
    r = tm.simulate(tm.build_loop("statefb"), sc, rtol=1e-8, atol=1e-10)
    assert np.abs(r.outputs["e_l"]).max() < 1e-7
    assert np.abs(r.outputs["T_L_hat"]).max() < 1e-5


def test_statefb_rejects_the_load_torque_it_estimates():
    # with the paper's load torque on the nominal plant the estimate
    # follows T_L to 4 (2 pi/omega_ol)^3 and more (1 Hz)
    r = tm.simulate(tm.build_loop("statefb"), tm.scenario("ks22", K_s=K_S))
    late = r.time >= 2.0
    T_L, est = r.outputs["T_L"][late], r.outputs["T_L_hat"][late]
    assert np.abs(est - T_L).max() < 1e-3 * np.abs(T_L).max()


def test_statefb_is_the_accuracy_an_expert_reaches():
    # the linear design's targets on the ideal 100 N m drive: max |e_l|
    # over t >= 2 s at most 1e-5 rad on ks22 and 2e-5 rad on the worst
    # K_s of 21 ... 39
    loop = tm.build_loop("statefb", drive=REPORT_DRIVE)
    sc = tm.scenario("ks22")
    worst = {}
    for k in (22.0, *k_s_grid(5)):
        r = tm.simulate(loop, sc, params={"K_s": k})
        worst[k] = max_abs_after(r.time, r.outputs["e_l"], 2.0)
    assert worst[22.0] <= 1e-5
    assert max(worst.values()) <= 2e-5, worst


def test_statefb_design_refuses_bad_bandwidths():
    with pytest.raises(ValueError, match="omega_c"):
        sf.design_statefb(0.0, 500.0, 500.0)
    with pytest.raises(ValueError, match="omega_om"):
        sf.design_statefb(40.0, 500.0, math.inf)
    with pytest.raises(ValueError, match="omega_ol"):
        sf.design_statefb(40.0, True, 500.0)


# ------------------------------------------------------- shipped designs
def test_robust_designs_are_the_rules_numbers():
    # the defaults are shipped as numbers; the rules give them again
    Kp, Ki, Kd, deg = pid.ROBUST_PID
    d = pid._pid_rule({}, tuple(bl.ROBUST_K_S))
    assert (d.Kp, d.Ki, d.Kd, d.worst_degree) == pytest.approx(
        (Kp, Ki, Kd, deg), rel=1e-9)
    r = rrc._rrc_rule(math.sqrt(5), None, {}, tuple(bl.ROBUST_K_S))
    assert (r.K_pos, r.worst_degree) == pytest.approx(rrc.ROBUST_RRC,
                                                      rel=1e-9)
    assert isinstance(bl.tune_pid().Kp, float)      # prints as a number


# ------------------------------------------- the bandwidth-maximising rules
GRID = tuple(bl.ROBUST_K_S)


def test_frequency_response_is_python_controls():
    from twomass_ctrl.model.frequency import frequency_response
    w = np.logspace(-1, 4, 37)
    for c in ("rrc", "statefb"):
        K = controller_lti(tm.build_loop(c))
        np.testing.assert_allclose(frequency_response(K, w),
                                   np.asarray(K(1j * w)).reshape(1, 4, -1),
                                   rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", ["pid-fast", "rrc-fast"])
def test_state_controllers_are_the_loops_linearised(name):
    # the rules' state controllers are the loops linearised
    loop = tm.build_loop(name)
    if name == "pid-fast":
        d = bl.pid_fast_design()
        K = bl.pid_state_controller(d.Kp, d.Ki, d.Kd, d.Tf)
    else:
        d = bl.rrc_fast_design()
        K = bl.rrc_state_controller(d.H, d.K_P, d.K_I, d.K_pos, d.g)
    from twomass_ctrl.model.frequency import frequency_response
    w = np.logspace(-1, 4, 41)
    np.testing.assert_allclose(frequency_response(K, w),
                               frequency_response(controller_lti(loop), w),
                               rtol=1e-9, atol=1e-12)


def _measures(K):
    from twomass_ctrl.model.frequency import loop_measures
    return loop_measures(K, GRID, None, bl.BANDWIDTH_OMEGA)


def test_bandwidth_rules_are_local_maxima_under_their_constraints():
    from twomass_ctrl.model.frequency import MODULUS_MARGIN
    d = bl.pid_fast_design()
    pid = lambda x: bl.pid_state_controller(*x, d.Tf)
    r = bl.rrc_fast_design()
    rrc = lambda x: bl.rrc_state_controller(*x, r.g)
    for build, x, w_B in ((pid, bl.PID_BANDWIDTH[:3], bl.PID_BANDWIDTH[3]),
                          (rrc, bl.RRC_BANDWIDTH[:4], bl.RRC_BANDWIDTH[4])):
        degree, peak, got = _measures(build(x))
        assert got == pytest.approx(w_B, rel=1e-9)
        assert peak <= MODULUS_MARGIN + 1e-6
        assert degree >= bl.BANDWIDTH_MIN_DEGREE - 1e-6
        # a constraint is active: the optimum sits on the boundary
        assert (peak > MODULUS_MARGIN - 1e-3
                or degree < bl.BANDWIDTH_MIN_DEGREE + 1e-3)
        # no feasible 2 % step in any one value gains bandwidth
        for i in range(len(x)):
            for f in (0.98, 1.02):
                y = list(x)
                y[i] *= f
                deg, pk, wb = _measures(build(y))
                if pk <= MODULUS_MARGIN and deg >= bl.BANDWIDTH_MIN_DEGREE:
                    assert wb <= w_B * (1 + 1e-3), (i, f)


def test_pid_bandwidth_rule_gives_the_shipped_numbers():
    got = pid._pid_bandwidth_rule({}, GRID)
    assert got == pytest.approx(bl.PID_BANDWIDTH, rel=1e-6)


def test_bandwidth_variants_are_faster_than_the_robust_designs():
    # what the names say: every fast variant has the larger worst-case
    # sensitivity bandwidth; the cascades stay near 10 rad/s, pinned by the
    # non-collocated resonance, while the full-state design is ~10x faster
    from twomass_ctrl.model.frequency import sensitivity_bandwidth
    wb = {c: sensitivity_bandwidth(tm.build_loop(c), GRID)[2]
          for c in ("pid", "pid-fast", "rrc", "rrc-fast", "statefb")}
    assert wb["pid-fast"] > 1.5 * wb["pid"]
    assert wb["rrc-fast"] > 1.5 * wb["rrc"]
    assert max(wb["pid-fast"], wb["rrc-fast"]) < 15.0
    assert wb["statefb"] > 5 * max(wb["pid-fast"], wb["rrc-fast"])


def test_statefb_bandwidths_are_the_searchs_result():
    # the whole shipped search (budget 150, seed 1, the best of seeds
    # 0-2): the same bandwidths
    res = ds.design_search("statefb", budget=ds.DEFAULT_BUDGET, seed=1)
    assert res.values == pytest.approx(sf.STATEFB_BANDWIDTHS, rel=1e-9)


@pytest.mark.parametrize("family, values", [
    ("pid", bl.PID_SEARCHED), ("rrc", bl.RRC_SEARCHED),
    ("smc", {k: GAIN_PRESETS["searched"][k]
             for k in ds.FAMILIES["smc"].space}),
])
def test_shipped_designs_score_what_the_search_recorded(family, values):
    # every family was searched on the same objective; its shipped values
    # beat the family's start (the rule-based design or the first preset)
    fam = ds.FAMILIES[family]
    loop, params = fam.build(values, ds.DESIGN_T_MAX)
    shipped, _ = ds.objective(loop, ds.DESIGN_T_MAX, params=params)
    loop0, params0 = fam.build(fam.start(), ds.DESIGN_T_MAX)
    start, _ = ds.objective(loop0, ds.DESIGN_T_MAX, params=params0)
    assert shipped < start


def test_design_scenarios_are_held_out():
    scored = {tm.scenario(s).params["K_s"] for s in report.DEFAULT_SCENARIOS}
    assert not scored & set(ds.DESIGN_K_S)
    assert not set(ds.DESIGN_SCENARIOS) & set(tm.run.scenarios.scenario_names())


def test_design_search_refuses_bad_input():
    with pytest.raises(ValueError, match="unknown design family"):
        ds.design_search("lqg")
    with pytest.raises(ValueError, match="budget"):
        ds.design_search("pid", budget=-1)


# ------------------------------------------------- the safe tuned preset
@pytest.mark.parametrize("name", tm.run.scenarios.scenario_names())
def test_tuned_preset_has_no_limit_cycle(name):
    # after each transient the torque is off the limit and the error is
    # back in the paper's band: no bang-bang cycle, no stall (the first
    # preset cycled at +-100 N m on piecewise)
    sc = tm.scenario(name)
    r = tm.simulate(tm.build_loop("smc-tuned", drive=REPORT_DRIVE), sc)
    steps = rq.steps_of(sc)
    settled = rq.settled_mask(r.time, steps, after=0.5)
    T = np.abs(r.outputs["T_m"][settled])
    assert T.max() < 0.98 * REPORT_DRIVE.T_max
    e = np.abs(r.outputs["e_l"])
    assert e[r.time >= r.time[-1] - 0.3].max() < 2e-4
    assert np.abs(r.outputs["T_sp"]).max() < REPORT_DRIVE.T_max


def test_smd_headroom_trades_the_sampled_drive():
    # what GAIN_PRESETS states: the shipped headroom (2000) loses the load
    # on a drive sampled at 0.1 ms, a smaller one (500) keeps it; and too
    # little (155) brings back the limit cycle on the ideal steps
    from twomass_ctrl.model.drive import DriveSpec
    sc = tm.scenario("ks22", t_final=2.0, dt=1e-4)

    def steady(k_o):
        g = {**tm.smc_gains("tuned"), "k_o2": k_o, "k_o3": k_o}
        r = tm.simulate(tm.smc_loop(g, drive=DriveSpec(Ts=1e-4, T_max=100.0)),
                        sc)
        return max_abs_after(r.time, r.outputs["theta_l"]
                             - r.outputs["theta_ref"], 1.0)
    assert steady(2000.0) > 0.1
    assert steady(500.0) < 1e-4
    g = {**tm.smc_gains("tuned"), "k_o2": 155.0, "k_o3": 155.0}
    pw = tm.scenario("piecewise")
    r = tm.simulate(tm.smc_loop(g, drive=REPORT_DRIVE), pw)
    settled = rq.settled_mask(r.time, rq.steps_of(pw), after=0.5)
    assert np.abs(r.outputs["T_m"][settled]).max() >= 0.98 * 100.0


def test_a_bounded_twist_holds_and_does_not_replace_the_headroom():
    # the fourth remedy (smc.upper_law's twist_max), as measured: the bound
    # holds along an ideal-step run, but with small SMDs (k_o = 350) a
    # 1 rad bound leaves the design search's 1.5 rad steps on the torque
    # limit to the end of the run, where the shipped headroom converges
    from twomass_ctrl.model.drive import DriveSpec
    g = {**tm.smc_gains("tuned"), "k_o2": 350.0, "k_o3": 350.0,
         "twist_max": 1.0}
    r = tm.simulate(tm.smc_loop(g, drive=REPORT_DRIVE), "piecewise")
    assert np.abs(r.outputs["u_l"] - r.outputs["theta_l"]).max() <= \
        1.0 + 1e-9
    steps = ds.DESIGN_SCENARIOS["design-steps"]
    drive = DriveSpec(T_max=100.0)

    def tail(gains):
        r = tm.simulate(tm.smc_loop(gains, drive=drive), steps,
                        params={"K_s": 30.0})
        late = r.time >= r.time[-1] - 0.3
        return (np.abs(r.outputs["T_m"][late]).max(),
                np.abs(r.outputs["e_l"][late]).max())
    T, e = tail(g)
    assert T >= 0.98 * 100.0 and e > 0.1
    T, e = tail("tuned")
    assert T < 0.5 * 100.0 and e < 0.05


# ------------------------------------------------------- equal terms
@pytest.fixture(scope="module")
def fair():
    return report.compare(["smc", "smc-tuned", "statefb", "pid"],
                          ["ks22", "piecewise"], robust_K_s=[], t_final=2.0,
                          progress=False, sweep_n=0)


def test_every_controller_runs_under_the_same_torque_limit(fair):
    for c in fair.controllers:
        assert fair.drives[c] == REPORT_DRIVE
        assert fair.T_max(c) == REPORT_DRIVE.T_max
        for s in fair.scenarios:
            peak = np.abs(fair.runs[(c, s)].outputs["T_m"]).max()
            assert peak <= REPORT_DRIVE.T_max * (1 + 1e-12)
    assert fair.settings["drive"]["T_max"] == REPORT_DRIVE.T_max


def test_every_factory_takes_its_limit_from_the_drive():
    # one rule (drive.torque_limit): a factory given a drive limits its
    # controller there, as build_loop's do, and a smaller own limit stays
    drive = tm.DriveSpec(T_max=50.0)
    for make in (tm.pid_loop, tm.statefb_loop, tm.smc_loop):
        assert make(drive=drive).params["T_max"] == 50.0
        assert make().params["T_max"] in (math.inf, 100.0)
    # the 0.2 keyword T_max= still says a smaller limit, with a
    # FutureWarning that shows the drive to give instead
    with pytest.warns(FutureWarning, match=r"pid_loop\(T_max=30.0\) is "
                      r"now pid_loop\(drive=twomass_ctrl.DriveSpec\("
                      r"T_max=30.0, \.\.\.\)\)"):
        old = tm.pid_loop(T_max=30.0, drive=drive)
    assert old.params["T_max"] == 30.0 and old.drive.T_max == 30.0
    # the PID winds up against the drive's 50 N m, not an infinite limit:
    # the same run as the registry's loop, and another than without it
    sc = tm.scenario("piecewise", t_final=1.0)
    direct = tm.simulate(tm.pid_loop(drive=drive), sc)
    built = tm.simulate(tm.build_loop("pid", drive=drive), sc)
    np.testing.assert_array_equal(direct.outputs, built.outputs)
    windup = tm.simulate(tm.pid_loop(drive=drive), sc,
                         params={"T_max": math.inf})
    assert np.abs(direct.outputs - windup.outputs).max() > 1e-3


def test_a_loop_built_for_another_drive_is_refused():
    with pytest.raises(ValueError, match="unequal|built for drive"):
        report.compare({"mine": tm.smc_loop()}, ["ks22"], robust_K_s=[],
                       progress=False, sweep_n=0, frequency=False)
    res = report.compare({"mine": tm.smc_loop(drive=REPORT_DRIVE)},
                         ["ks22"], robust_K_s=[], t_final=2.0,
                         progress=False, sweep_n=0, frequency=False)
    assert res.T_max("mine") == REPORT_DRIVE.T_max


def test_conclusion_numbers_are_the_metrics(fair):
    a = fair.requirements()
    text = " ".join(fair.conclusion())
    for s in fair.scenarios:
        err = {c: a[(c, s)]["tracking"][0] for c in fair.controllers}
        best = min(fair.controllers, key=lambda c: (err[c], c))
        assert f"most accurate from 0.3 s after the start and after each "\
            f"step is {best}" in text
        assert f"max |e_l| {err[best]:.2g} rad" in text
        bs = min(("smc", "smc-tuned"), key=lambda c: (err[c], c))
        bl_ = min(("statefb", "pid"), key=lambda c: (err[c], c))
        ratio = err[bl_] / err[bs]
        # two significant digits, never an exponent (120x, not 1.2e+02x;
        # the formatter's own cases: tests/test_report.py)
        shown = rq._ratio(ratio if ratio >= 1 else 1 / ratio)
        assert "e+" not in shown
        assert (f"{shown}x more accurate than the best linear" in text
                if ratio >= 1 else
                f"{shown}x more accurate than the best SMC" in text)
    # Table 3's gains miss the claim (0.068 rad on ks22 in the paper's
    # 5 s run; the numbers here are this 2 s run's)
    assert "Table 3's gains (smc) miss the paper's tracking claim" in text


def test_a_changed_result_changes_the_conclusion(fair):
    changed = dataclasses.replace(fair, runs=dict(fair.runs),
                                  _assessment=None)
    r = changed.runs[("pid", "ks22")]
    out = {n: r.outputs[n] for n in r.output_labels}
    # pid: suddenly perfect (the true load error, which every metric reads)
    out["theta_l"] = out["theta_ref"] + 1e-6 * (out["theta_l"]
                                                - out["theta_ref"])
    changed.runs[("pid", "ks22")] = _Run(r.time, out)
    assert changed.conclusion() != fair.conclusion()
    assert "after each step is pid" in \
        changed.conclusion()[0]


class _Run:
    def __init__(self, time, outputs):
        self.time, self.outputs = time, outputs


def test_stars_only_among_those_that_pass_and_by_a_margin(fair):
    best = fair.best()
    a = fair.requirements()
    for (s, m), c in best.items():
        v = fair.metrics[(c, s)][m]
        assert all(p for _, _, p in a[(c, s)].values())
        assert all(fair.metrics[(o, s)][m] * (1 - report.STAR_MARGIN) > v
                   for o in fair.controllers if o != c and all(
                       p for _, _, p in a[(o, s)].values()))
    tied = dataclasses.replace(fair, metrics={
        k: {**v, "t_settle 2e-4": math.inf} for k, v in fair.metrics.items()})
    assert not any(m == "t_settle 2e-4" for _, m in tied.best())


def test_settled_mask_leaves_out_the_transients():
    t = np.linspace(0, 2, 2001)
    m = rq.settled_mask(t, (0.5, 1.5), after=0.3)
    assert not m[t < 0.3].any() and m[(t >= 0.3) & (t < 0.5)].all()
    assert not m[(t >= 0.5) & (t < 0.8)].any()
    assert m[(t >= 0.8) & (t < 1.5)].all() and not m[(t > 1.5) &
                                                     (t < 1.8)].any()


# ------------------------------------------------------ frequency domain
def test_pid_frequency_analysis_is_the_design_algebra():
    # the generic cut at T_m gives the PID's own design model and poles
    d = bl.tune_pid()
    loop = tm.build_loop("pid")
    K = controller_lti(loop)
    pid = bl.pid_controller_ss(d.Kp, d.Ki, d.Kd, d.Tf)
    w = np.array([0.3, 3.0, 30.0, 300.0])
    np.testing.assert_allclose(K[0, 0](1j * w), pid[0, 0](1j * w),
                               rtol=1e-6)
    np.testing.assert_allclose(K[0, 2](1j * w), pid[0, 1](1j * w),
                               rtol=1e-6)
    fr = loop_frequency(loop, [K_S])
    np.testing.assert_allclose(_sorted(fr.poles[0]),
                               _sorted(d.nominal_poles), rtol=1e-6)
    assert fr.stable.all()
    # |S| = 1/|1 + L| and the margins of L
    L = -K * tm.linear_plant()[0:4, 0]
    assert fr.sens[0][0] == pytest.approx(abs(1 / (1 + L(1j * fr.omega[0]))))


def test_smc_linearised_at_rest_is_in_the_band():
    fr = loop_frequency(tm.build_loop("smc-tuned"), (21.0, 30.0, 39.0))
    assert fr.dist.shape == (3, len(fr.omega))
    assert np.all(np.isfinite(fr.dist)) and np.all(np.isfinite(fr.sens))
