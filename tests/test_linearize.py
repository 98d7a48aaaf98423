"""Linearisation of sampled loops and blocks, against exact answers.

The exact discrete model of a linear plant under a discrete LTI
controller with zero-order hold is python-control's own ``c2d`` of the
plant fed back through the controller (``interconnect`` in discrete
time): :func:`twomass_ctrl.linearize` of the same loop built from the
toolbox's blocks (the nonlinear plant block, a sampled controller) must
give it, with and without a computation delay and over two rates.
"""

import control as ct
import numpy as np
import pytest

import twomass_ctrl as tm

TS = 1e-3
STATES = ["theta_l", "omega_l", "theta_m", "omega_m"]
# a discrete controller T_m = PI on the load error + state damping: any
# stable discrete LTI law does; this one has a state, a feedthrough and
# reads the reference and all four plant states
K_FB = np.array([[-200.0, -20.0, 150.0, -2.0]])


def _controller(Ts):
    A = [[1.0]]
    B = [[Ts, -Ts, 0.0, 0.0, 0.0]]          # integral of theta_ref - theta_l
    C = [[300.0]]
    D = np.hstack([[[200.0]], K_FB])
    return ct.ss(A, B, C, D, dt=Ts, inputs=["theta_ref"] + STATES,
                 outputs=["T_m"], states=["z"], name="ctrl")


def _exact(Ts, delay=0, period=None):
    """c2d of the plant, fed back through the controller (and its delay)."""
    period = period or Ts
    Pd = ct.c2d(tm.linear_plant()[0:4, :], period, method="zoh")
    Pd = ct.ss(Pd, inputs=["T_m", "T_L"], outputs=STATES, name="Pd")
    K = _controller(period)
    blocks = [Pd]
    if delay:
        K = ct.ss(K, outputs=["T_c"], name="ctrl")
        line = ct.ss(ct.tf([1.0], [1.0] + [0.0] * delay, dt=period),
                     inputs="T_c", outputs="T_m", name="line")
        blocks.append(line)
    blocks.append(K)
    return ct.interconnect(blocks, inputs=["theta_ref", "T_L"],
                           outputs=["theta_l", "T_m"])


def _toolbox_loop(Ts, delay=0):
    ctrl = tm.sampled(_controller(Ts), Ts, delay=delay)
    return ct.interconnect([tm.plant(), ctrl], inputs=["theta_ref", "T_L"],
                           outputs=["theta_l", "T_m"], name="dloop",
                           check_unused=False)


def _assert_same_response(lin, exact, period):
    w = np.logspace(-1, np.log10(0.9 * np.pi / period), 40)
    z = np.exp(1j * w * period)
    got, want = lin(z), exact(z)
    np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_sampled_lti_loop_is_c2d_and_feedback(delay):
    loop = _toolbox_loop(TS, delay)
    lin = tm.linearize(loop, 0, 0)
    assert lin.dt == TS
    assert lin.input_labels == ["theta_ref", "T_L"]
    assert lin.output_labels == ["theta_l", "T_m"]
    assert lin.state_labels == loop.state_labels
    exact = _exact(TS, delay)
    _assert_same_response(lin, exact, TS)
    # every pole of the exact loop, and zeros for the overwritten held
    # outputs (none with a delay: then the held state is the line's)
    nonzero = np.sort_complex(lin.poles()[np.abs(lin.poles()) > 1e-9])
    np.testing.assert_allclose(nonzero, np.sort_complex(
        exact.poles()[np.abs(exact.poles()) > 1e-9]), rtol=1e-8)


def test_two_rates_are_lifted_to_the_common_period():
    """A unity gain sampled at Ts before the controller sampled at 2 Ts is
    the controller alone at 2 Ts: the lifted model has dt = 2 Ts."""
    gate = tm.sampled(ct.ss([], [], [], np.eye(4), inputs=STATES,
                            outputs=[f"{n}_s" for n in STATES], name="gate"),
                      TS)
    K = ct.ss(_controller(2 * TS), inputs=["theta_ref"] + [
        f"{n}_s" for n in STATES], name="ctrl")
    loop = ct.interconnect([tm.plant(), gate, tm.sampled(K, 2 * TS)],
                           inputs=["theta_ref", "T_L"],
                           outputs=["theta_l", "T_m"], name="two_rate",
                           check_unused=False)
    # a user's own interconnect is python-control's class: tm.linearize
    # (ct.linearize cannot know it holds sampled blocks)
    lin = tm.linearize(loop, 0, 0)
    assert lin.dt == pytest.approx(2 * TS)
    _assert_same_response(lin, _exact(TS, period=2 * TS), 2 * TS)


@pytest.mark.parametrize("delay", [0, 1])
def test_a_sampled_block_linearises_to_what_it_samples(delay):
    pi = ct.tf([2.0, 1.0], [1.0, 0.0], inputs="e", outputs="u", name="pi")
    block = tm.sampled(pi, TS, delay=delay)
    lin = ct.linearize(block, 0, 0, name="pi_d")
    assert (lin.dt, lin.name, lin.input_labels, lin.output_labels) == (
        TS, "pi_d", ["e"], ["u"])
    want = ct.c2d(ct.ss(pi), TS, method="zoh") * ct.tf(
        [1.0], [1.0] + [0.0] * delay, dt=TS)
    _assert_same_response(lin, want, TS)


def test_the_pid_drive_model_predicts_the_sampled_run():
    """The discrete model's free response equals the sampled simulation's
    plant states at every sample (the loop is linear: rounding only)."""
    loop = tm.pid_loop(drive=tm.DriveSpec(Ts=TS))
    lin = ct.linearize(loop, 0, 0)           # the method python-control calls
    np.testing.assert_array_equal(lin.A, tm.linearize(loop, 0, 0).A)
    assert lin.dt == TS and lin.state_labels == loop.state_labels
    assert np.max(np.abs(lin.poles())) < 1
    sc = tm.scenario("ks22", params={"ref_amplitude": 0.0,
                                     "T_L_amplitude": 0.0, "K_s": 30.0},
                     x0={"plant_theta_l": 1e-4}, t_final=0.05, dt=TS)
    X = np.asarray(tm.simulate(loop, sc, engine="python", rtol=1e-10,
                               atol=1e-13).states)
    x = np.zeros(loop.nstates)
    x[loop.state_labels.index("plant_theta_l")] = 1e-4
    model = [x]
    for _ in range(X.shape[1] - 1):
        model.append(lin.A @ model[-1])
    idx = [loop.state_labels.index(f"plant_{n}") for n in STATES]
    err = np.abs(np.array(model).T[idx] - X[idx])
    scale = np.max(np.abs(X[idx]), axis=1, keepdims=True)
    assert np.max(err / scale) < 1e-9


def test_continuous_loops_are_python_controls_linearisation_with_names():
    loop = tm.pid_loop()
    lin = tm.linearize(loop, 0, 0)
    ref = ct.linearize(loop, 0, 0, copy_names=True)
    for m in "ABCD":
        np.testing.assert_array_equal(getattr(lin, m), getattr(ref, m))
    assert lin.isctime() and lin.input_labels == loop.input_labels
    assert lin.state_labels == loop.state_labels


def test_a_named_linearised_block_keeps_its_signals_and_wires_by_name():
    """python-control drops the names when name= is given; the toolbox's
    blocks keep them, so the linear block wires like the block."""
    pl = tm.plant()
    lin = ct.linearize(pl, np.zeros(4), np.zeros(2), name="plant_lin")
    assert lin.name == "plant_lin"
    assert lin.input_labels == ["T_m", "T_L"]
    assert lin.output_labels == pl.output_labels
    gain = ct.ss([], [], [], [[-10.0, -1.0, 0.0, 0.0]],
                 inputs=["theta_l", "omega_l", "theta_m", "omega_m"],
                 outputs=["T_m"], name="k")
    loop = ct.interconnect([lin, gain], inputs=["T_L"], outputs=["theta_l"],
                           check_unused=False)
    assert loop.nstates == 4


@pytest.mark.parametrize("kw, match", [
    (dict(x0=np.zeros(3)), r"x0 has 3 entries; 'dloop' has 6"),
    (dict(u0=[0.0, np.nan]), r"u0 = .* must be finite"),
    (dict(eps=0.5), r"eps = 0.5 must be a number in \(0, 1e-2\]"),
])
def test_bad_operating_points_are_refused_by_name(kw, match):
    with pytest.raises(ValueError, match=match):
        tm.linearize(_toolbox_loop(TS), **kw)


# ------------------------------------------------ the frequency section
def test_sampled_controller_and_disturbance_response_are_exact():
    """controller_lti of the sampled LTI loop is the discrete controller's
    state part, and loop_frequency's disturbance response is the exact
    c2d loop's T_L -> theta_l, up to Nyquist (nan above it)."""
    from twomass_ctrl.model.frequency import (
        controller_lti,
        frequency_response,
        loop_frequency,
    )
    loop = _toolbox_loop(TS, delay=1)
    w = np.logspace(-1, 4, 60)
    K = controller_lti(loop)
    assert K.dt == TS and K.output_labels == ["T_m"]
    want = _controller(TS)[0, 1:] * ct.tf([1.0], [1.0, 0.0], dt=TS)
    ok = w < np.pi / TS
    np.testing.assert_allclose(frequency_response(K, w[ok])[0],
                               frequency_response(ct.ss(want), w[ok])[0],
                               rtol=1e-7, atol=1e-12)
    fr = loop_frequency(loop, [30.0], omega=w)
    exact = frequency_response(_exact(TS, delay=1)[0, 1], w[ok])[0, 0]
    np.testing.assert_allclose(fr.dist[0, ok], np.abs(exact), rtol=1e-7)
    assert np.all(np.isnan(fr.dist[0, ~ok])) and fr.dt == TS
    # this delayed loop is unstable (|z| = 1.025): the analysis says so
    poles = _exact(TS, delay=1).poles()
    assert fr.stable[0] == (np.max(np.abs(poles)) < 1) == False  # noqa: E712
    np.testing.assert_allclose(np.sort_complex(fr.poles[0][
        np.abs(fr.poles[0]) > 1e-9]), np.sort_complex(poles), rtol=1e-8)


def test_sampling_fast_keeps_the_continuous_margins_and_slow_loses_them():
    """The PID at 0.1 ms has its continuous margins (within 0.3 dB and
    1.5 deg: half a sample's phase lag at crossover is ~0.2 deg); the
    tuned SMC, stable in continuous time, is unstable sampled at 0.1 ms,
    as its sampled runs lose the load there."""
    from twomass_ctrl.model.frequency import loop_frequency
    ks = (21.0, 39.0)
    cont = loop_frequency(tm.build_loop("pid"), ks)
    samp = loop_frequency(tm.build_loop("pid", drive=tm.DriveSpec(Ts=1e-4)),
                          ks)
    np.testing.assert_allclose(20 * np.log10(samp.gain_margin),
                               20 * np.log10(cont.gain_margin), atol=0.3)
    np.testing.assert_allclose(samp.phase_margin, cont.phase_margin,
                               atol=1.5)
    assert samp.dt == 1e-4 and all(samp.stable)
    smc = loop_frequency(tm.build_loop("smc-tuned",
                                       drive=tm.DriveSpec(Ts=1e-4)), ks)
    assert all(loop_frequency(tm.build_loop("smc-tuned"), ks).stable)
    assert not any(smc.stable)


def test_an_encoder_drive_is_linearised_at_rest_primed():
    """At x = 0 a speed estimator has not read yet (its output is 0
    whatever it reads); the rest state has it primed, so the RRC on an
    encoder drive keeps its speed feedback and is stable."""
    from twomass_ctrl.core.engine.discrete import rest_state
    loop = tm.build_loop("rrc", drive=tm.DriveSpec(
        Ts=1e-4, encoder_counts=2**53))
    x = rest_state(loop)
    primed = [i for i, n in enumerate(loop.state_labels)
              if n.endswith("primed")]
    assert primed and np.all(x[primed] == 1.0)
    assert np.max(np.abs(tm.linearize(loop).poles())) < 1
    assert np.max(np.abs(tm.linearize(loop, 0, 0).poles())) > 1
