"""Implicit (backward-Euler) sliding-mode laws: analytic truths first.

* the implicit switching is the projection: its closed form equals the
  backward-Euler inclusion ``s+ = s - H k zeta, zeta in Sgn(s+)`` solved
  numerically;
* it reaches the sliding surface in finite steps and stays on it without
  chattering (where the explicit sign chatters at the sample rate);
* the implicit differentiator's injection is the exact slope of a ramp
  from a finite step on (the number of steps its bound allows);
* the horizon rule's deadbeat is the smallest spectral radius;
* the implicit loop converges as Ts -> 0 at first order.
"""

import math

import numpy as np
import pytest
import scipy.optimize

import twomass_ctrl as tm
from twomass_ctrl.control.estimators import (
    implicit_injection,
    smd_implicit_step,
    smpe_implicit_step,
)
from twomass_ctrl.control.smc import implicit_horizon, implicit_switching


def _inclusion(s, k, H, eps):
    """Solve ``zeta = tanh((s - H k zeta)/eps)`` for ``zeta`` in [-1, 1]
    (the inclusion with its sign smoothed over ``eps``; increasing in
    ``zeta``, one root) and return ``-k zeta``."""
    f = lambda z: z - math.tanh((s - H * k * z) / eps)
    return -k * scipy.optimize.brentq(f, -1.0, 1.0, xtol=1e-15, rtol=1e-15)


@pytest.mark.parametrize("s", [-3.0, -0.02, -1e-3, 0.0, 4e-4, 0.05, 2.0])
@pytest.mark.parametrize("k, H", [(50.0, 1e-3), (450.0, 2.5e-4), (0.0, 1e-4)])
def test_implicit_switching_is_the_projection(s, k, H):
    got = implicit_switching(s, k, H)
    assert got == -min(k, max(-k, s / H))
    if k > 0:
        # the inclusion solved numerically, its sign smoothed ever less
        # within k (eps / (H k)) of the limit: 1e-9 relative at eps 1e-12
        want = _inclusion(s, k, H, 1e-12)
        assert got == pytest.approx(want, rel=1e-8, abs=1e-8 * k)
    # |u| <= k always, and s+ = s + H u has the sign of s or is zero
    assert abs(got) <= k
    assert (s + H * got) * s >= 0


def test_implicit_reaching_is_finite_and_does_not_chatter():
    """s' = -k Sgn(s) + d with |d| < k: the implicit step reaches s = 0 in
    the steps the bound allows and then holds |s| <= H |d| (one step of
    the disturbance), where the explicit sign chatters with amplitude
    ~H k."""
    k, H, d = 100.0, 1e-3, 30.0
    s_imp = s_exp = 1.0
    hist_imp, hist_exp = [], []
    for _ in range(40):
        s_imp = s_imp + H * (implicit_switching(s_imp, k, H) + d)
        s_exp = s_exp + H * (-k * np.sign(s_exp) + d)
        hist_imp.append(s_imp)
        hist_exp.append(s_exp)
    reach = next(i for i, v in enumerate(hist_imp) if abs(v) <= H * d + 1e-15)
    # (1 - H d) / (H (k - d)) = 14.1 steps of full bound
    assert reach <= math.ceil(1.0 / (H * (k - d))) + 1
    assert np.max(np.abs(hist_imp[reach:])) <= H * d + 1e-15
    assert np.max(np.abs(hist_exp[25:])) > 0.5 * H * k


def test_implicit_differentiator_is_exact_on_a_ramp_in_finite_steps():
    """u = a t + b: once eta has caught up (|u - eta| within one step of
    the bound K = k_o pi/2), eta equals the last reading and the
    injection w is the slope a exactly: the implicit first-order
    differentiator's finite-time exactness."""
    Ts, k_o, tau = 1e-3, 200.0, 2e-3
    K = k_o * math.pi / 2
    a, b = 37.0, 2.0
    eta = v = 0.0
    ws = []
    for n in range(200):
        u = a * n * Ts + b
        eta, v, w = smd_implicit_step(eta, v, u, k_o, tau, Ts)
        ws.append(w)
    steps = math.ceil(b / (Ts * (K - a))) + 2
    np.testing.assert_allclose(ws[steps:], a, rtol=1e-10)
    assert ws[0] == pytest.approx(K)            # on its bound while reaching
    assert v == pytest.approx(a, rel=1e-9)      # the filter has settled
    # a constant input: w is exactly 0 once reached
    eta, v, w = smd_implicit_step(5.0, 0.0, 5.0, k_o, tau, Ts)
    assert (eta, w) == (5.0, 0.0)


def test_implicit_injection_is_the_bound_of_the_arctan():
    k_o, H = 10.0, 1e-3
    assert implicit_injection(1.0, k_o, H) == pytest.approx(k_o * math.pi / 2)
    assert implicit_injection(-1.0, k_o, H) == pytest.approx(-k_o * math.pi / 2)
    assert implicit_injection(1e-3 * 1e-3, k_o, H) == pytest.approx(1e-3)


def test_implicit_smpe_recovers_a_constant_perturbation():
    """The load driven by a constant unknown acceleration d: the SMPE's
    implicit step holds omega_l_hat on the reading and its filtered
    injection converges to d (the equivalent injection, Eq. 29)."""
    a1n, a2n, b1n = -181.8, -0.0424, 181.8
    d, Ts, k_o1, tau_1 = 3.0, 2.5e-4, 100.0, 5e-3
    th_l, om_l, th_m = 0.01, 0.0, 0.0
    w_hat = v1 = 0.0
    for _ in range(4000):
        acc = a1n * th_l + a2n * om_l + b1n * th_m + d
        w_hat, v1, _ = smpe_implicit_step(w_hat, v1, th_l, om_l, th_m, a1n,
                                          a2n, b1n, k_o1, tau_1, Ts)
        om_l += Ts * acc                  # the load, the motor held at 0
        th_l += Ts * om_l
    assert v1 == pytest.approx(d, rel=0.05)


def test_horizon_rule_is_the_smallest_spectral_radius():
    assert implicit_horizon(0) == 1.0
    assert implicit_horizon(1) == pytest.approx(4.0, rel=1e-3)
    for d in (1, 2, 3):
        a = 1.0 / implicit_horizon(d)
        best = np.max(np.abs(np.roots([1.0, -1.0] + [0.0] * (d - 1) + [a])))
        for other in (0.8 * a, 1.25 * a):
            r = np.max(np.abs(np.roots([1.0, -1.0] + [0.0] * (d - 1)
                                       + [other])))
            assert r >= best - 1e-9
        assert best < 1


def test_explicit_blocks_are_unchanged_and_implicit_is_their_own_step():
    upper = tm.upper_smc(discretization="implicit", horizon=4)
    s = tm.sampled(upper, 1e-3)
    assert "implicit" in s.description
    assert s.kernel.constants["H"] == pytest.approx(4e-3)
    assert tm.sampled(tm.upper_smc(), 1e-3).kernel.output is \
        tm.upper_smc().kernel.output
    with pytest.raises(ValueError, match=r"discretization = 'backward'; "
                       r"choose one of explicit, implicit"):
        tm.smd(discretization="backward")
    with pytest.raises(ValueError, match=r"horizon = 0.5 must be a number "
                       r"of samples >= 1"):
        tm.lower_smc(discretization="implicit", horizon=0.5)


@pytest.mark.slow
def test_implicit_loop_converges_at_first_order():
    """The implicit loop (tuned gains, exact states) at Ts, Ts/2, Ts/4:
    successive differences of theta_l over the first 0.5 s halve (first
    order: each law is one backward-Euler step)."""
    sc = tm.scenario("ks22", t_final=0.5)
    runs = [tm.simulate(tm.smc_loop("tuned", drive=tm.DriveSpec(Ts=Ts),
                                    discretization="implicit"), sc)
            for Ts in (8e-5, 4e-5, 2e-5)]
    th = [r.outputs["theta_l"] for r in runs]
    d1 = np.max(np.abs(th[0] - th[1]))
    d2 = np.max(np.abs(th[1] - th[2]))
    assert d2 < d1
    assert 1.5 < d1 / d2 < 2.7


def test_both_engines_run_the_implicit_loop_alike():
    drive = tm.DriveSpec(Ts=2.5e-4, delay=1, T_max=100.0)
    loop = tm.smc_loop("tuned", drive=drive, discretization="implicit")
    sc = tm.scenario("ks22", t_final=0.1)
    a = tm.simulate(loop, sc, engine="python")
    b = tm.simulate(loop, sc, engine="compiled")
    np.testing.assert_allclose(a.outputs["theta_l"], b.outputs["theta_l"],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.outputs["T_m"], b.outputs["T_m"], rtol=0,
                               atol=1e-6)
