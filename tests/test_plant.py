"""Analytic truths of the two-mass plant."""

import math

import control as ct
import numpy as np
import pytest
from conftest import assert_poles_equal

import twomass_ctrl as tm
from twomass_ctrl.core.engine import flatten
from twomass_ctrl.model.plant import (
    PLANT_PARAMS,
    backlash_twist,
    friction_torque,
    load_perturbation,
    model_coefficients,
    two_mass_accelerations,
)

K_S_VALUES = [21.0, 30.0, 39.0]


@pytest.mark.parametrize("K_s", K_S_VALUES)
def test_linearization_equals_analytic_ss(K_s):
    sys = tm.plant({"K_s": K_s})
    lin = ct.linearize(sys, np.zeros(4), np.zeros(2))
    ref = tm.linear_plant({"K_s": K_s})
    # the plant is linear: finite differences are exact up to round-off
    for M, R in zip((lin.A, lin.B, lin.C, lin.D), (ref.A, ref.B, ref.C, ref.D)):
        np.testing.assert_allclose(M, R, rtol=1e-9, atol=1e-9)
    assert ref.state_labels == sys.state_labels
    assert ref.input_labels == ["T_m", "T_L"]
    assert ref.output_labels == sys.output_labels


def test_table4_coefficients():
    a1, a2, b1, c1, c2, c3, b2 = model_coefficients(30.0, 0.02, 0.165, 0.002,
                                                    0.007)
    # NOTES.md's signed nominal values (Table 4 lists magnitudes)
    np.testing.assert_allclose([a1, a2, b1, c1, c2, c3, b2],
                               [-181.818, -0.042424, 181.818, 1500, -1500,
                                -0.1, 50], rtol=1e-4)


@pytest.mark.parametrize("K_s", K_S_VALUES)
def test_undamped_poles_and_zeros_at_resonances(K_s):
    p = {"K_s": K_s, "B_m": 0.0, "B_l": 0.0}
    w_a, w_r = tm.resonance_frequencies(p)
    np.testing.assert_allclose(w_a, np.sqrt(K_s / 0.165), rtol=1e-12)
    np.testing.assert_allclose(w_r, w_a * np.sqrt(1 + 0.165 / 0.02),
                               rtol=1e-12)
    sys = tm.linear_plant(p)
    # rigid-body double pole at 0 and the resonance pair +-j omega_r
    assert_poles_equal(sys.poles(), [0, 0, 1j * w_r, -1j * w_r], rtol=1e-7)
    # invariant zeros of the state-space channels (no ss2tf round-off):
    # omega_m/T_m = s (J_l s^2 + K_s) / (s^2 (J_m J_l s^2 + K_s (J_m + J_l)))
    # has the anti-resonance pair +-j omega_a; omega_l/T_m = K_s s / (...)
    # has none. Both keep the s = 0 zero that a velocity output of this
    # angle-state realisation has (it cancels one rigid-body pole).
    z_m = sys[sys.output_labels.index("omega_m"), 0].zeros()
    assert_poles_equal(z_m, [1j * w_a, -1j * w_a, 0], rtol=1e-9)
    z_l = sys[sys.output_labels.index("omega_l"), 0].zeros()
    assert_poles_equal(z_l, [0], rtol=1e-9)


@pytest.mark.parametrize("K_s", K_S_VALUES)
def test_damped_transfer_function_matches_analytic(K_s):
    J_m, J_l, B_m, B_l = 0.02, 0.165, 0.002, 0.007
    G = ct.ss2tf(tm.linear_plant({"K_s": K_s})[1, 0])   # T_m -> omega_l
    # omega_l/T_m = K_s s / ((J_m s^2 + B_m s + K_s)(J_l s^2 + B_l s + K_s)
    #                        - K_s^2), from Eq. (1)-(2) in Laplace form
    den = np.polysub(np.polymul([J_m, B_m, K_s], [J_l, B_l, K_s]), [K_s**2])
    ref = ct.tf([K_s, 0], den)
    w = np.logspace(0, 3, 50)
    np.testing.assert_allclose(G(1j * w), ref(1j * w), rtol=1e-8)


def test_nonlinear_plant_matches_eq_1_2():
    x = np.array([0.3, -1.2, 0.5, 2.0])
    u = np.array([1.5, 0.2])
    p = PLANT_PARAMS
    dx = tm.plant().dynamics(0.0, x, u)
    twist = p["K_s"] * (x[2] - x[0])
    np.testing.assert_allclose(dx, [
        x[1], (twist - p["B_l"] * x[1] - u[1]) / p["J_l"],
        x[3], (u[0] - twist - p["B_m"] * x[3]) / p["J_m"]], rtol=1e-14)
    y = tm.plant().output(0.0, x, u)
    np.testing.assert_allclose(y, [*x, twist], rtol=1e-14)
    assert two_mass_accelerations(*x, *u, *p.values()) == tuple(dx[[1, 3]])


@pytest.mark.parametrize("K_s", [21.0, 22.0, 36.0, 39.0])
def test_perturbation_is_eq_7(K_s):
    x1, x2, x3, T_L = 0.4, -0.7, 0.9, 0.3
    J_l, B_l = 0.165, 0.007
    # Eq. (7): Delta a1 x1 + Delta b1 x3 + d, Delta a1 = -(K_s - 30)/J_l
    expected = -(K_s - 30) / J_l * x1 + (K_s - 30) / J_l * x3 - T_L / J_l
    a1, a2, b1, *_ = model_coefficients(K_s, 0.02, J_l, 0.002, B_l)
    a1n, a2n, b1n, *_ = model_coefficients(30.0, 0.02, J_l, 0.002, B_l)
    got = load_perturbation(x1, x2, x3, T_L, a1 - a1n, a2 - a2n, b1 - b1n,
                            J_l)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    blk = tm.perturbation_block({"K_s": K_s})
    np.testing.assert_allclose(blk.output(0, [], [x1, x2, x3, T_L]),
                               [expected], rtol=1e-12)
    # the uncertainty bound of Table 4: |Delta a1| <= 9/0.165 over [21, 39]
    assert abs(-(K_s - 30) / J_l) <= 9 / 0.165 + 1e-12


@pytest.mark.parametrize("bad, match", [
    ({"K_s": -1.0}, r"'K_s' = -1 is out of range: shaft stiffness K_s must "
                    r"lie in \(0, inf\)"),
    ({"J_m": 0.0}, r"'J_m' = 0 is out of range"),
    ({"B_l": -0.1}, r"'B_l' = -0.1 is out of range: load viscous friction"),
    ({"K_s": float("nan")}, r"'K_s' = nan is out of range"),
    ({"K_s": "stiff"}, r"'K_s' = 'stiff' is not a number"),
    ({"k_s": 22.0}, r"unknown parameter 'k_s' \(did you mean 'K_s'\?\)"),
])
def test_bad_plant_parameters(bad, match):
    with pytest.raises(ValueError, match=match):
        tm.plant(bad)
    with pytest.raises(ValueError, match=match):
        tm.linear_plant(bad)


# ------------------------------------------------ friction and backlash


@pytest.mark.parametrize("twist, expected", [
    (0.0, 0.0), (0.009, 0.0), (-0.01, 0.0), (0.025, 0.015), (-0.03, -0.02)])
def test_backlash_is_a_dead_zone(twist, expected):
    b, K_s = 0.01, 30.0
    assert backlash_twist(twist, b) == pytest.approx(expected, abs=1e-15)
    sys = tm.plant(backlash=b)
    y = sys.output(0.0, [0.1, 0.0, 0.1 + twist, 0.0], [0.0, 0.0])
    # no shaft torque inside the dead zone; outside, K_s times the excess
    assert y[4] == pytest.approx(K_s * expected, abs=1e-12)


def test_friction_torque_closed_forms():
    B, F_c, F_s, w_s, w_eps = 0.002, 0.1, 0.15, 0.5, 1e-4
    assert friction_torque(0.0, B, F_c, F_s, w_s, w_eps) == 0.0
    for w in (0.3, 2.0, 40.0):
        f = friction_torque(w, B, F_c, F_s, w_s, w_eps)
        assert f == pytest.approx(-friction_torque(-w, B, F_c, F_s, w_s,
                                                   w_eps))   # odd
        # tanh(w/w_eps) = 1 to double precision this far from rest
        assert f == pytest.approx(B * w + F_c + (F_s - F_c) * math.exp(
            -(w / w_s) ** 2), rel=1e-14)
    # just off rest the breakaway level holds
    assert friction_torque(1e-2, 0.0, F_c, F_s, w_s, w_eps) == \
        pytest.approx(F_s, rel=1e-3)


def test_without_friction_or_backlash_the_plant_is_unchanged():
    x, u = np.array([0.3, -1.2, 0.5, 2.0]), np.array([1.5, 0.2])
    np.testing.assert_array_equal(
        tm.plant(friction={}, backlash=0.0).dynamics(0.0, x, u),
        tm.plant().dynamics(0.0, x, u))


def test_a_torque_below_breakaway_holds_the_mass():
    # T = 0.05 N m against F_c = 0.1 N m on the motor: the regularised
    # model creeps at w_eps atanh(T/F_c) = 5.5e-5 rad/s at most (closed
    # form of F(w) = T with F_s = F_c), i.e. it is held
    T, F_c, w_eps = 0.05, 0.1, 1e-4
    src = tm.sine_load_torque(amplitude=0.0, name="no_load")
    p = tm.plant(friction={"F_c_m": F_c, "F_c_l": F_c, "w_eps": w_eps})
    # the motor torque is the loop's input c, held at T
    loop = ct.interconnect([p, src, ct.ss([], [], [], [[1.0]],
                                          inputs="c", outputs="T_m",
                                          name="bias")],
                           connections=[["plant.T_L", "no_load.T_L"]],
                           inplist=["bias.c"], inputs=["c"],
                           outlist=["plant.omega_m", "plant.theta_m"],
                           outputs=["omega_m", "theta_m"],
                           check_unused=False)
    t = np.linspace(0, 2.0, 2001)
    r = ct.input_output_response(loop, t, T * np.ones_like(t), np.zeros(4),
                                 solve_ivp_method="Radau",
                                 solve_ivp_kwargs={"rtol": 1e-9,
                                                   "atol": 1e-12})
    creep = w_eps * math.atanh(T / F_c)
    assert np.abs(r.outputs[0]).max() <= 1.01 * creep
    assert abs(r.outputs[1][-1]) <= 1.01 * creep * 2.0


def test_above_breakaway_the_momentum_grows_at_the_closed_form_rate():
    # no viscous friction, Coulomb on the motor only, a light free load:
    # once the motor moves, (J_m w_m + J_l w_l)' = T - F_c exactly. With
    # J_l = 0.005 the motor's speed rises monotonically (its shaft
    # oscillation, (a_m - a_mean)/omega_r = 0.17 rad/s, never outruns the
    # mean acceleration 60 rad/s^2), so the friction never turns round
    T, F_c, J_m, J_l = 2.0, 0.5, 0.02, 0.005
    p = tm.plant({"B_m": 0.0, "B_l": 0.0, "J_l": J_l},
                 friction={"F_c_m": F_c, "w_eps": 1e-4})
    t = np.linspace(0, 1.0, 1001)
    U = np.vstack([T * np.ones_like(t), np.zeros_like(t)])
    r = ct.input_output_response(p, t, U, np.zeros(4),
                                 solve_ivp_method="Radau",
                                 solve_ivp_kwargs={"rtol": 1e-9,
                                                   "atol": 1e-12})
    w_l, w_m = r.outputs[1], r.outputs[3]
    momentum = J_m * w_m + J_l * w_l
    m = t >= 0.01
    # the motor keeps moving forward (friction = +F_c all along)
    assert np.all(w_m[m] > 0.01)
    np.testing.assert_allclose(momentum[m], (T - F_c) * t[m], rtol=1e-4,
                               atol=1e-6)


@pytest.mark.parametrize("bad, match", [
    ({"friction": {"F_c_m": -0.1}}, r"'F_c_m' = -0.1 is out of range"),
    ({"backlash": -1e-3}, r"'b_bl' = -0.001 is out of range: shaft "
                          r"backlash"),
    ({"friction": {"mu": 0.1}}, r"unknown parameter 'mu'"),
    ({"friction": 0.1}, r"friction = 0.1 must be a dict"),
    ({"friction": {"w_eps": 0.0}}, r"'w_eps' = 0 is out of range"),
])
def test_bad_friction_and_backlash(bad, match):
    with pytest.raises(ValueError, match=match):
        tm.plant(**bad)


def test_friction_and_backlash_on_both_engines():
    # the SMC loop on a plant with every nonlinearity: the compiled engine
    # against python-control on the flattened loop (same RK45 settings)
    p = tm.plant(friction={"F_c_m": 0.05, "F_s_m": 0.08, "F_c_l": 0.1,
                           "w_eps": 1e-2}, backlash=2e-3)
    loop = tm.smc_loop(plant_block=p)
    sc = tm.scenario("ks22", t_final=0.3)
    tight = {"method": "RK45", "rtol": 1e-8, "atol": 1e-10}
    a = tm.simulate(flatten(sc.close(loop)), sc, engine="python", **tight)
    b = tm.simulate(loop, sc, engine="compiled", **tight)
    assert np.abs(a.outputs["theta_l"] - b.outputs["theta_l"]).max() < 1e-6
    assert "F_c_m" in b.params and b.params["b_bl"] == 2e-3
