"""Each block's equation against a hand computation of the paper's formula."""

import math

import control as ct
import numba
import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.control.estimators import smd_rates, smpe_rates
from twomass_ctrl.control.smc import SMOOTHING, lower_law, switching, upper_law
from twomass_ctrl.core.blocks import span
from twomass_ctrl.model.signals import smoothstep

# Nominal coefficients (Table 2, K_s = 30), NOTES.md signs
A1N, A2N, B1N = -30 / 0.165, -0.007 / 0.165, 30 / 0.165
C1N, C2N, C3N, B2N = 30 / 0.02, -30 / 0.02, -0.002 / 0.02, 1 / 0.02

POINTS = [
    # theta_ref, dot, ddot, theta_l, omega_l, delta_l_hat
    (0.5, 6.0, -20.0, 0.45, 5.2, 3.0),
    (-1.0, 0.0, 0.0, -0.2, 1.0, -0.5),
]


@pytest.mark.parametrize("r, rd, rdd, x1, x2, dh", POINTS)
def test_upper_law_eq_12_16(r, rd, rdd, x1, x2, dh):
    k_l, lam = 1.0, 25.0
    e, ed = x1 - r, x2 - rd
    s = ed + lam * e
    u_ln = -A1N * x1 - A2N * x2 + rdd - lam * ed - dh
    expected = ((u_ln - k_l * s) / B1N, s, e, ed)
    np.testing.assert_allclose(
        upper_law(r, rd, rdd, x1, x2, dh, A1N, A2N, B1N, k_l, lam,
                  math.inf), expected, rtol=1e-13)
    blk = tm.upper_smc()
    np.testing.assert_allclose(blk.output(0.0, [], [r, rd, rdd, x1, x2, dh]),
                               expected, rtol=1e-13)


@pytest.mark.parametrize("r, rd, rdd, x1, x2, dh", POINTS)
def test_upper_law_twist_bound(r, rd, rdd, x1, x2, dh):
    # the bound clips u_l to theta_l +- twist_max and leaves s_l, e_l alone
    k_l, lam = 1.0, 25.0
    free = upper_law(r, rd, rdd, x1, x2, dh, A1N, A2N, B1N, k_l, lam,
                     math.inf)
    for tw in (0.01, 0.1, 10.0):
        got = upper_law(r, rd, rdd, x1, x2, dh, A1N, A2N, B1N, k_l, lam, tw)
        assert got[0] == pytest.approx(x1 + np.clip(free[0] - x1, -tw, tw),
                                       rel=1e-14)
        assert got[1:] == free[1:]
    blk = tm.upper_smc({"twist_max": 0.01})
    y = blk.output(0.0, [], [r, rd, rdd, x1, x2, dh])
    assert abs(y[0] - x1) <= 0.01 * (1 + 1e-12)
    with pytest.raises(ValueError, match="twist_max"):
        tm.upper_smc({"twist_max": 0.0})


@pytest.mark.parametrize("kind, fn", [
    ("atan", lambda s, q: 2 / math.pi * math.atan(q * s)),     # Eq. (28)
    ("tanh", lambda s, q: math.tanh(q * s)),
    ("sat", lambda s, q: max(-1.0, min(1.0, q * s))),
    ("sign", lambda s, q: float(np.sign(s))),
])
@pytest.mark.parametrize("s", [-0.3, -0.01, 0.0, 0.02, 1.5])
def test_switching_functions(kind, fn, s):
    q = 34.0
    assert switching(s, q, SMOOTHING[kind]) == pytest.approx(fn(s, q),
                                                                rel=1e-14)


@pytest.mark.parametrize("smoothing", list(SMOOTHING))
def test_lower_law_eq_20_28(smoothing):
    x1, x3, x4, ul, uld, uldd = 0.4, 0.55, 3.0, 0.5, 2.5, -30.0
    lam, q = 25.0, 34.0
    e, ed = x3 - ul, x4 - uld
    s = ed + lam * e
    u_mn = -C1N * x1 - C2N * x3 - C3N * x4 + uldd - lam * ed
    k_m = 450 * abs(x1) + 450 * abs(x3)                       # Section V
    u_ms = -k_m * switching(s, q, SMOOTHING[smoothing])
    expected = ((u_mn + u_ms) / B2N, s, e)
    np.testing.assert_allclose(
        lower_law(x1, x3, x4, ul, uld, uldd, C1N, C2N, C3N, B2N, lam, q, 0.0,
                  450.0, 450.0, SMOOTHING[smoothing], np.inf), expected,
        rtol=1e-13)
    # an actuator limit clips the torque and nothing else
    clipped = lower_law(x1, x3, x4, ul, uld, uldd, C1N, C2N, C3N, B2N, lam,
                        q, 0.0, 450.0, 450.0, SMOOTHING[smoothing], 0.5)
    assert clipped[0] == np.clip(expected[0], -0.5, 0.5)
    assert clipped[1:] == pytest.approx(expected[1:], rel=1e-13)
    blk = tm.lower_smc(smoothing=smoothing)
    np.testing.assert_allclose(
        blk.output(0.0, [], [x1, x3, x4, ul, uld, uldd]), expected,
        rtol=1e-13)


def test_smpe_eq_29():
    x2h, v1, x1, x2, x3 = 1.0, 0.5, 0.2, 1.01, 0.25
    k, g, tau = 150.0, 50.0, 1e-3
    eta = k * math.atan(g * (x2 - x2h))
    expected = (A1N * x1 + A2N * x2 + B1N * x3 + eta, (-v1 + eta) / tau)
    np.testing.assert_allclose(
        smpe_rates(x2h, v1, x1, x2, x3, A1N, A2N, B1N, k, g, tau), expected,
        rtol=1e-13)
    blk = tm.smpe()
    np.testing.assert_allclose(blk.dynamics(0.0, [x2h, v1], [x1, x2, x3]),
                               expected, rtol=1e-13)
    np.testing.assert_allclose(blk.output(0.0, [x2h, v1], [x1, x2, x3]), [v1])


@pytest.mark.parametrize("index", [2, 3])
def test_smd_eq_30_31(index):
    eta, v, u = 0.3, -1.0, 0.32
    k, g, tau = 100.0, 50.0, 1e-3
    w = k * math.atan(g * (u - eta))
    np.testing.assert_allclose(smd_rates(eta, v, u, k, g, tau),
                               (w, (-v + w) / tau), rtol=1e-13)
    blk = tm.smd(index)
    assert sorted(blk.params) == [f"gamma_{index}", f"k_o{index}",
                                  f"tau_{index}"]
    np.testing.assert_allclose(blk.dynamics(0.0, [eta, v], [u]),
                               (w, (-v + w) / tau), rtol=1e-13)


def test_smd_differentiates_a_ramp_exactly_in_steady_state():
    # eta' = k atan(gamma (u - eta)) settles at eta' = u' for a ramp; v -> u'
    import control as ct
    blk = tm.smd(2)
    T = np.linspace(0, 0.2, 201)
    resp = ct.input_output_response(blk, T, 3.0 * T, [0, 0],
                                    solve_ivp_kwargs={"rtol": 1e-9,
                                                      "atol": 1e-12})
    np.testing.assert_allclose(resp.outputs[-1], 3.0, rtol=1e-6)


def test_sine_reference_derivatives_are_exact():
    blk = tm.sine_reference(amplitude=0.7, frequency=1.5)
    w = 2 * math.pi * 1.5
    t = 0.37
    y = blk.output(t, [], [])
    np.testing.assert_allclose(y, [0.7 * math.sin(w * t),
                                   0.7 * w * math.cos(w * t),
                                   -0.7 * w**2 * math.sin(w * t),
                                   -0.7 * w**3 * math.cos(w * t),
                                   0.7 * w**4 * math.sin(w * t)], rtol=1e-13)


def test_smoothstep_is_c4_and_monotone():
    tau = np.linspace(0, 1, 2001)
    s = np.array([smoothstep(t, 0) for t in tau])
    assert s[0] == 0 and s[-1] == 1 and np.all(np.diff(s) >= 0)
    for order in range(1, 5):
        # derivatives 1..4 vanish at both ends (C4 blend)
        assert smoothstep(1e-15, order) == pytest.approx(0, abs=1e-9)
        assert smoothstep(1 - 1e-15, order) == pytest.approx(0, abs=1e-9)
        # and match a central difference of the order below
        h = 1e-6
        for t in (0.2, 0.5, 0.81):
            fd = (smoothstep(t + h, order - 1) - smoothstep(t - h, order - 1)) \
                / (2 * h)
            # (abs: S''''(1/2) = 0, where only round-off is left)
            assert smoothstep(t, order) == pytest.approx(fd, rel=1e-5, abs=1e-6)


def test_staircase_levels_and_breakpoints():
    blk = tm.staircase_reference([1.0, 2.0], [0.0, 0.5, -0.25])
    assert blk.kernel.breakpoints == (1.0, 2.0)
    values = [blk.output(t, [], [])[0] for t in (0.5, 1.0, 1.5, 2.0, 3.0)]
    assert values == [0.0, 0.5, 0.5, -0.25, -0.25]
    smooth = tm.staircase_reference([1.0, 2.0], [0.0, 0.5, -0.25],
                                    rise_time=0.3)
    assert smooth.kernel.breakpoints == (1.0, 1.3, 2.0, 2.3)
    y = smooth.output(1.15, [], [])
    np.testing.assert_allclose(y[0], 0.25, rtol=1e-12)   # S(1/2) = 1/2
    np.testing.assert_allclose(y[1], 0.5 * smoothstep(0.5, 1) / 0.3)


@pytest.mark.parametrize("call, match", [
    (lambda: tm.upper_smc({"k_l": 0.0}), r"'k_l' = 0 is out of range"),
    (lambda: tm.upper_smc({"lambda_l": -25}), r"'lambda_l' = -25 is out"),
    (lambda: tm.lower_smc({"k_m1": -1}), r"'k_m1' = -1 is out of range"),
    (lambda: tm.lower_smc(smoothing="erf"), r"smoothing='erf' is not known"),
    (lambda: tm.smpe({"tau_1": 0}), r"'tau_1' = 0 is out of range: observer "
                                    r"1 filter time constant"),
    (lambda: tm.smd(4), r"index=4"),
    (lambda: tm.smd(2, params={"tau_3": 1e-3}), r"unknown parameter 'tau_3'"),
    (lambda: tm.staircase_reference([1, 1], [0, 1, 2]), r"strictly increas"),
    (lambda: tm.staircase_reference([1], [0]), r"need exactly 2 levels"),
    (lambda: tm.smc_gains("fast"), r"unknown gain preset 'fast'"),
    (lambda: tm.smc_gains({"q_m": float("inf")}), r"'q_m' = inf is out"),
])
def test_bad_block_inputs(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# Every block once more with all-distinct parameter values: a kernel that
# read one parameter in another's place (k_m1 for k_m3, tau_2 for gamma_2)
# passes with Table 3, where several are equal, and fails here.
DISTINCT_NOMINAL = {"K_s_n": 27.0, "J_m_n": 0.023, "J_l_n": 0.171,
                    "B_m_n": 0.0031, "B_l_n": 0.0077}


def _coeffs(n):
    K, Jm, Jl, Bm, Bl = (n[k] for k in ("K_s_n", "J_m_n", "J_l_n", "B_m_n",
                                        "B_l_n"))
    return -K / Jl, -Bl / Jl, K / Jl, K / Jm, -K / Jm, -Bm / Jm, 1 / Jm


def test_upper_block_with_distinct_values():
    g = {"k_l": 3.1, "lambda_l": 17.0}
    a1n, a2n, b1n, *_ = _coeffs(DISTINCT_NOMINAL)
    r, rd, rdd, x1, x2, dh = 0.5, 6.0, -20.0, 0.45, 5.2, 3.0
    e, ed = x1 - r, x2 - rd
    s = ed + g["lambda_l"] * e
    u = (-a1n * x1 - a2n * x2 + rdd - g["lambda_l"] * ed - dh
         - g["k_l"] * s) / b1n
    blk = tm.upper_smc({**DISTINCT_NOMINAL, **g})
    np.testing.assert_allclose(blk.output(0.0, [], [r, rd, rdd, x1, x2, dh]),
                               (u, s, e, ed), rtol=1e-13)


def test_lower_block_with_distinct_values():
    g = {"lambda_m": 23.0, "q_m": 41.0, "k_m0": 7.0, "k_m1": 310.0,
         "k_m3": 520.0, "T_max": 1e6}
    _, _, _, c1n, c2n, c3n, b2n = _coeffs(DISTINCT_NOMINAL)
    x1, x3, x4, ul, uld, uldd = 0.4, -0.55, 3.0, 0.5, 2.5, -30.0
    e, ed = x3 - ul, x4 - uld
    s = ed + g["lambda_m"] * e
    k_m = g["k_m0"] + g["k_m1"] * abs(x1) + g["k_m3"] * abs(x3)
    T = (-c1n * x1 - c2n * x3 - c3n * x4 + uldd - g["lambda_m"] * ed
         - k_m * 2 / math.pi * math.atan(g["q_m"] * s)) / b2n
    blk = tm.lower_smc({**DISTINCT_NOMINAL, **g})
    np.testing.assert_allclose(blk.output(0.0, [], [x1, x3, x4, ul, uld,
                                                     uldd]), (T, s, e),
                               rtol=1e-13)


def test_estimators_with_distinct_values():
    a1n, a2n, b1n, *_ = _coeffs(DISTINCT_NOMINAL)
    g1 = {"k_o1": 130.0, "gamma_1": 45.0, "tau_1": 2e-3}
    x2h, v1, x1, x2, x3 = 1.0, 0.5, 0.2, 1.01, 0.25
    eta = g1["k_o1"] * math.atan(g1["gamma_1"] * (x2 - x2h))
    blk = tm.smpe({**DISTINCT_NOMINAL, **g1})
    np.testing.assert_allclose(
        blk.dynamics(0.0, [x2h, v1], [x1, x2, x3]),
        (a1n * x1 + a2n * x2 + b1n * x3 + eta, (-v1 + eta) / g1["tau_1"]),
        rtol=1e-13)
    for i, (k, gam, tau) in ((2, (90.0, 35.0, 3e-3)), (3, (70.0, 55.0, 4e-3))):
        blk = tm.smd(i, params={f"k_o{i}": k, f"gamma_{i}": gam,
                                f"tau_{i}": tau})
        w = k * math.atan(gam * (0.32 - 0.3))
        np.testing.assert_allclose(blk.dynamics(0.0, [0.3, -1.0], [0.32]),
                                   (w, (1.0 + w) / tau), rtol=1e-13)


def test_plant_and_perturbation_with_distinct_values():
    p = {"K_s": 24.0, "J_m": 0.021, "J_l": 0.17, "B_m": 0.0025,
         "B_l": 0.0081}
    x, u = np.array([0.3, -1.2, 0.5, 2.0]), np.array([1.5, 0.2])
    twist = p["K_s"] * (x[2] - x[0])
    np.testing.assert_allclose(tm.plant(p).dynamics(0.0, x, u), [
        x[1], (twist - p["B_l"] * x[1] - u[1]) / p["J_l"],
        x[3], (u[0] - twist - p["B_m"] * x[3]) / p["J_m"]], rtol=1e-14)
    n = DISTINCT_NOMINAL
    blk = tm.perturbation_block({**p, **n})
    x1, x2, x3, T_L = 0.4, -0.7, 0.9, 0.3
    true = (-p["K_s"] * x1 - p["B_l"] * x2 + p["K_s"] * x3) / p["J_l"]
    nom = (-n["K_s_n"] * x1 - n["B_l_n"] * x2 + n["K_s_n"] * x3) / n["J_l_n"]
    np.testing.assert_allclose(blk.output(0, [], [x1, x2, x3, T_L]),
                               [true - nom - T_L / p["J_l"]], rtol=1e-12)


def test_pid_block_with_distinct_values():
    from twomass_ctrl.control import baselines as bl
    g = {"Kp_pid": 7.0, "Ki_pid": 12.0, "Kd_pid": 1.6, "Tf_pid": 2.5e-3,
         "Tt_pid": 0.36, "T_max": 3.0}
    e_l, e_m, T_ff, integ, x_f = 0.1, 0.02, 0.5, 0.4, 0.01
    raw = T_ff - g["Kp_pid"] * e_l + integ - g["Kd_pid"] * (e_m - x_f) / g[
        "Tf_pid"]
    T = min(g["T_max"], max(-g["T_max"], raw))
    blk = bl.pid_block(g)
    np.testing.assert_allclose(blk.output(0, [integ, x_f], [e_l, e_m, T_ff]), [T])
    np.testing.assert_allclose(
        blk.dynamics(0, [integ, x_f], [e_l, e_m, T_ff]),
        [-g["Ki_pid"] * e_l + (T - raw) / g["Tt_pid"],
         (e_m - x_f) / g["Tf_pid"]], rtol=1e-13)


def test_span_is_the_slice_it_stands_for():
    # the generated code's kernel arguments: a[start:start + size], a
    # view that writes through, for compile-time constants only
    @numba.njit
    def view(a):
        v = span(a, 2, 3)
        v[0] = -1.0
        return v.copy(), span(a, 6, 0).size

    a = np.arange(6.0)
    got, empty = view(a)
    assert got.tolist() == [-1.0, 3.0, 4.0] and empty == 0
    assert a.tolist() == [0.0, 1.0, -1.0, 3.0, 4.0, 5.0]

    @numba.njit
    def runtime_start(a, k):
        return span(a, k, 1)[0]
    with pytest.raises(numba.core.errors.TypingError):
        runtime_start(a, 1)


# A kernel declared linear must be affine in its state and input: the
# compiled stepper's one-iteration Newton solve (Kernel.linear) relies on
# it. Checked on every block whose kernel declares it, at random points.
def _linear_blocks():
    lti = ct.ss([[0.0, 1.0], [-4.0, -0.4]], [[0.0], [2.0]], [[1.0, 0.5]],
                [[0.3]], inputs="e", outputs="y", name="lti")
    return [tm.plant(), tm.linear_plant(), lti]


@pytest.mark.parametrize("block", _linear_blocks(),
                         ids=lambda b: b.name)
def test_a_kernel_declared_linear_is_affine(block):
    from twomass_ctrl.core.engine.flat import kernel_of
    kernel = kernel_of(block)
    assert kernel.linear
    args = tuple(kernel.arguments(block.params).values())
    rng = np.random.default_rng(3)

    def both(x, u):
        y, dx = np.zeros(block.noutputs), np.zeros(block.nstates)
        kernel.output(0.1, x, u, y, *args)
        kernel.update(0.1, x, u, dx, *args)
        return np.concatenate([y, dx])
    for _ in range(5):
        x1, x2 = rng.normal(size=(2, block.nstates)) * 10
        u1, u2 = rng.normal(size=(2, block.ninputs)) * 10
        a = rng.uniform(-2, 3)
        mixed = both(a * x1 + (1 - a) * x2, a * u1 + (1 - a) * u2)
        np.testing.assert_allclose(
            mixed, a * both(x1, u1) + (1 - a) * both(x2, u2),
            rtol=1e-10, atol=1e-9 * np.max(np.abs(mixed)))


def test_the_linear_declaration_is_checked_and_travels():
    import pickle

    from twomass_ctrl.core.blocks import Kernel
    from twomass_ctrl.model.plant import _plant_output, _plant_update
    kernel = tm.plant().kernel
    assert pickle.loads(pickle.dumps(kernel)).linear is True
    assert tm.plant(friction={"F_c_m": 0.5}).kernel.linear is False
    with pytest.raises(ValueError, match=r"linear='yes'.*True or False"):
        Kernel(output=_plant_output, update=_plant_update,
               param_names=kernel.param_names, linear="yes")
