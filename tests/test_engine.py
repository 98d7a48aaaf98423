"""The compiled engine and the flattened loop give python-control's answer."""

import dataclasses
import json
import os
import subprocess
import sys

import control as ct
import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.control.smc_loop import LOOP_INPUTS
from twomass_ctrl.core.blocks import BlockSystem, Kernel, ParamSpec, jit
from twomass_ctrl.core.engine import EngineError, flatten

COMPARED = ["theta_l", "T_m", "delta_l_hat", "u_l_dot_hat", "u_l_ddot_hat"]
TIGHT = {"rtol": 1e-8, "atol": 1e-10, "method": "RK45"}


def _max_diff(a, b):
    return {k: np.abs(a.outputs[k] - b.outputs[k]).max() for k in COMPARED}


def test_three_paths_agree_on_the_paper_run(paper_loop):
    # the plain interconnect is ~25x slower per call: 0.2 s of ks22, which
    # covers the start-up transient where every signal moves fastest
    sc = tm.scenario("ks22", t_final=0.2)
    flat = flatten(sc.close(paper_loop))
    plain = tm.simulate(paper_loop, sc, engine="python", **TIGHT)
    flat_r = tm.simulate(flat, sc, engine="python", **TIGHT)
    comp = tm.simulate(paper_loop, sc, engine="compiled", **TIGHT)
    for other in (flat_r, comp):
        for key, d in _max_diff(plain, other).items():
            assert d < 1e-6, (key, d)
    assert plain.output_labels == comp.output_labels == flat_r.output_labels
    assert plain.state_labels == comp.state_labels == flat.state_labels


@pytest.mark.parametrize("name", ["piecewise", "piecewise-smooth"])
def test_compiled_equals_flattened_input_output_response(paper_loop, name):
    # the quick check of the staircases: 0.6 s covers the start-up and the
    # first switching time (the sine runs: above, and all of them in full
    # below)
    sc = tm.scenario(name, t_final=0.6)
    flat = flatten(sc.close(paper_loop))
    a = tm.simulate(flat, sc, engine="python", **TIGHT)
    b = tm.simulate(paper_loop, sc, engine="compiled", **TIGHT)
    for key, d in _max_diff(a, b).items():
        assert d < 1e-6, (key, d)


@pytest.mark.slow
@pytest.mark.parametrize("name", [
    pytest.param("ks22", marks=pytest.mark.repeat),
    pytest.param("ks36", marks=pytest.mark.repeat), "piecewise"])
def test_compiled_equals_flattened_over_whole_run(paper_loop, name):
    # 5 s each; python-control needs 25-110 s. The suite keeps one whole
    # run, the staircase (its jumps restart the integrator at every
    # breakpoint: the harder case); the sines at both ends of the paper's
    # K_s (the same code as ks26, whose start-up the 0.2 s three-path
    # check above covers) run with --repeats
    sc = tm.scenario(name)
    flat = flatten(sc.close(paper_loop))
    a = tm.simulate(flat, sc, engine="python", **TIGHT)
    b = tm.simulate(paper_loop, sc, engine="compiled", **TIGHT)
    for key, d in _max_diff(a, b).items():
        assert d < 1e-6, (key, d)


def test_default_solver_accuracy(paper_runs, paper_loop):
    # the defaults (Radau, rtol 1e-6) against DOP853 at rtol 1e-12: within
    # 1e-6 rad on theta_l and 1e-3 N m on T_m (measured 1e-7 and 1e-4)
    ref = tm.simulate(paper_loop, "ks22", method="DOP853", rtol=1e-12,
                      atol=1e-14)
    r = paper_runs["ks22"]
    assert np.abs(r.outputs["theta_l"] - ref.outputs["theta_l"]).max() < 1e-6
    assert np.abs(r.outputs["T_m"] - ref.outputs["T_m"]).max() < 1e-3


def test_lti_prefilter_loop_flattens_exactly():
    # a second-order prefilter on the reference angle, and a static gain:
    # python-control LTI blocks mixed with kernel blocks, nested interconnect
    wn = 30.0
    pre = ct.tf([wn**2], [1, 2 * wn, wn**2], inputs="r", outputs="r_f",
                name="prefilter")
    gain = ct.ss([], [], [], [[0.5]], inputs="r_f", outputs="theta_ref",
                 name="half")
    src = tm.sine_reference(name="src")
    src_r = ct.interconnect([src], outlist=["src.theta_ref"], outputs=["r"],
                            name="src_r", check_unused=False)
    sys = ct.interconnect([src_r, pre, gain, tm.plant(),
                           ct.ss([], [], [], [[2.0]], inputs="theta_ref",
                                 outputs="T_m", name="p_gain")],
                          inplist=["T_L"], inputs=["T_L"],
                          outlist=["theta_l", "r_f", "T_m"],
                          outputs=["theta_l", "r_f", "T_m"], name="pre_loop",
                          check_unused=False)
    flat = flatten(sys)
    assert flat.state_labels == sys.state_labels
    T = np.linspace(0, 1, 501)
    U = 0.1 * np.sin(3 * T)
    kw = {"solve_ivp_kwargs": {"rtol": 1e-9, "atol": 1e-12}}
    a = ct.input_output_response(sys, T, U, np.zeros(sys.nstates), **kw)
    b = ct.input_output_response(flat, T, U, np.zeros(sys.nstates), **kw)
    np.testing.assert_allclose(b.outputs, a.outputs, atol=1e-9)


@jit
def _dirty_output(t, x, u, y, T_d):
    y[0] = (u[0] - x[0]) / T_d


@jit
def _dirty_update(t, x, u, dx, T_d):
    dx[0] = (u[0] - x[0]) / T_d


def _dirty_derivative(T_d):
    # a user's own compiled block: s / (T_d s + 1) on theta_ref
    kernel = Kernel(output=_dirty_output, update=_dirty_update,
                       param_names=("T_d",))
    spec = ParamSpec(0.0, np.inf, True, True, "s", "time constant T_d")
    return BlockSystem(kernel, params={"T_d": T_d},
                          param_specs={"T_d": spec}, inputs=["theta_ref"],
                          outputs=["y"], states=["z"], name="dirty")


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_user_kernel_block_matches_its_analytic_response(engine):
    # z' = (u - z)/T, z(0) = 0, u = sin(w t): z = (sin wt - wT cos wt
    # + wT e^{-t/T}) / (1 + (wT)^2), and y = (u - z)/T
    T_d, w = 0.05, 2 * np.pi
    r = tm.simulate(_dirty_derivative(T_d), tm.scenario("ks22", t_final=1.0),
                    engine=engine, rtol=1e-9, atol=1e-12)
    t = r.time
    z = (np.sin(w * t) - w * T_d * np.cos(w * t)
         + w * T_d * np.exp(-t / T_d)) / (1 + (w * T_d) ** 2)
    np.testing.assert_allclose(r.outputs["y"], (np.sin(w * t) - z) / T_d,
                               atol=1e-6)
    with pytest.raises(ValueError, match="'T_d' = -1 is out of range"):
        tm.simulate(_dirty_derivative(T_d), "ks22", engine=engine,
                    params={"T_d": -1.0})


def test_kernel_that_cannot_be_imported_is_refused_by_name():
    @jit
    def local_output(t, x, u, y):
        y[0] = 2.0 * u[0]

    block = BlockSystem(Kernel(output=local_output), params={},
                           param_specs={}, inputs=["theta_ref"],
                           outputs=["y"], name="local_gain")
    sc = tm.scenario("ks22", t_final=0.1)
    with pytest.raises(EngineError, match="'.*local_output' of block "
                       "'local_gain' cannot be imported"):
        tm.simulate(block, sc, engine="compiled")
    with pytest.warns(UserWarning, match="'local_gain'"):
        r = tm.simulate(block, sc, engine="auto")
    np.testing.assert_allclose(r.outputs["y"], 2 * np.sin(2 * np.pi * r.time),
                               atol=1e-12)


def test_algebraic_loop_is_named():
    g1 = ct.ss([], [], [], [[0.5]], inputs="a", outputs="b", name="gain_one")
    g2 = ct.ss([], [], [], [[0.5]], inputs="b", outputs="a", name="gain_two")
    src = tm.sine_load_torque(name="torque")
    add = ct.summing_junction(inputs=["T_L", "a"], output="c", name="sum")
    sys = ct.interconnect([src, add, g1, g2], connections=[
        ["sum.T_L", "torque.T_L"], ["gain_one.a", "gain_two.a"],
        ["gain_two.b", "gain_one.b"], ["sum.a", "gain_two.a"]],
        outlist=["sum.c"], outputs=["c"])
    with pytest.raises(EngineError, match="algebraic loop.*gain_one.*"
                       "gain_two"):
        flatten(sys)


def test_uncompilable_block_is_refused_by_name():
    py = ct.nlsys(lambda t, x, u, params: -x, None, states=1, inputs=1,
                  outputs=1, name="my_python_block")
    with pytest.raises(EngineError, match="'my_python_block'.*no compiled "
                       "kernel"):
        flatten(ct.interconnect([py], inplist=["u[0]"],
                                   outlist=["y[0]"]))


def test_batch_equals_one_at_a_time_in_order(paper_loop):
    sc = tm.scenario("ks22", t_final=0.5)
    values = [21.0, 39.0, 30.0, 25.5]
    batch = tm.simulate_batch(paper_loop, sc, [{"K_s": k} for k in values],
                              workers=2)
    assert [r.params["K_s"] for r in batch] == values
    for k, r in zip(values, batch):
        one = tm.simulate(paper_loop, sc, params={"K_s": k})
        np.testing.assert_array_equal(r.outputs, one.outputs)


def _diverging_loop():
    # x' = 5 x + theta_ref grows as e^{5t}: crosses the divergence limit
    # (1e8) near t = ln(1e8 * 5 * 2 pi) / 5 ~ 4.5 s from a sine input
    unstable = ct.ss([[5.0]], [[1.0, 0, 0, 0]], [[1.0]], [[0, 0, 0, 0]],
                     inputs=LOOP_INPUTS, outputs=["theta_l"],
                     name="unstable")
    return ct.interconnect([unstable], inplist=LOOP_INPUTS,
                           inputs=LOOP_INPUTS, outlist=["theta_l"],
                           outputs=["theta_l"], name="unstable_loop")


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_divergence_stops_with_the_time(engine):
    with pytest.raises(tm.SimulationError, match=r"stopped at t = 4\.\d+ s") \
            as info:
        tm.simulate(_diverging_loop(), "ks22", engine=engine)
    assert 4.0 < info.value.time < 5.0


def test_batch_reports_failed_runs_in_place():
    res = tm.simulate_batch(_diverging_loop(), "ks22",
                            [{"ref_amplitude": 1.0}, {"ref_amplitude": 0.0}],
                            errors="return")
    assert isinstance(res[0], tm.SimulationError) and 4 < res[0].time < 5
    assert np.all(res[1].outputs == 0)


@pytest.mark.parametrize("kwargs, match", [
    ({"params": {"K_S": 22.0}}, r"unknown parameter\(s\) 'K_S'"),
    ({"params": {"K_s": 0.0}}, r"'K_s' = 0 is out of range"),
    ({"params": {"tau_2": -1e-3}}, r"'tau_2' = -0.001 is out of range"),
    ({"rtol": 0.0}, r"rtol = 0.0 must lie in \(0, 1\)"),
    ({"method": "Euler"}, r"method='Euler'"),
    ({"engine": "gpu"}, r"engine='gpu'"),
    ({"x0": {"theta_l": 1.0}}, r"initial state 'theta_l' is not a state"),
    ({"x0": [0.0, 1.0]}, r"x0 has 2 entries"),
])
def test_bad_simulation_inputs(paper_loop, kwargs, match):
    with pytest.raises(ValueError, match=match):
        tm.simulate(paper_loop, tm.scenario("ks22", t_final=0.01), **kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"t_final": -1.0}, r"t_final = -1.0 must be a finite number > 0"),
    ({"dt": 0.0}, r"dt = 0.0 must be a finite number > 0"),
    ({"dt": 10.0}, r"dt = 10 s exceeds t_final"),
    ({"K_s": -2.0}, r"'K_s' = -2 is out of range"),
    ({"horizon": 2.0}, r"unknown override\(s\) horizon"),
])
def test_bad_scenarios(kwargs, match):
    with pytest.raises(ValueError, match=match):
        tm.scenario("ks22", **kwargs)
    with pytest.raises(ValueError, match=r"unknown scenario 'ks23'; known "
                       r"scenarios: ks22, ks26"):
        tm.scenario("ks23")


def test_initial_state_is_settable(paper_loop):
    sc = tm.scenario("ks22", t_final=0.01, x0={"plant_theta_l": 0.2})
    r = tm.simulate(paper_loop, sc)
    assert r.outputs["theta_l"][0] == 0.2


def test_second_process_loads_compiled_code_from_disk(tmp_path):
    # numba records cache hits; a fresh process with a warm cache folder
    # must not compile the loop again
    code = (
        "import json, twomass_ctrl as tm\n"
        "loop = tm.smc_loop(); sc = tm.scenario('ks22', t_final=0.01)\n"
        "tm.simulate(loop, sc, engine='compiled')\n"
        "m = tm.core.engine.flatten(sc.close(loop)).module\n"
        "print(json.dumps({'hits': m.rhs_c.cache_hits}))\n")
    env = {**os.environ, "TWOMASS_CTRL_CACHE": str(tmp_path)}
    runs = [json.loads(subprocess.run(
        [sys.executable, "-c", code], env=env, check=True,
        capture_output=True, text=True).stdout.strip().splitlines()[-1])
        for _ in range(2)]
    # the module's compiled entry (its body): compiled, then loaded
    assert runs[0]["hits"] == 0
    assert runs[1]["hits"] == 1
    assert list((tmp_path / "loops").glob("loop_*.py"))


def test_the_private_python_control_entries_give_what_the_public_give():
    # engine/ctlapi.py is the one place the python engine calls
    # python-control's private _rhs, _out and _update_params (set the
    # params once per run, as input_output_response does); pinned here
    # against the public dynamics() and output(), on an interconnect and on
    # one of its blocks
    from twomass_ctrl.core.engine import ctlapi
    closed = tm.scenario("ks22").close(tm.smc_loop())
    params = {"K_s": 31.0, "ref_amplitude": 0.5}
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=closed.nstates), np.zeros(closed.ninputs)
    ctlapi.set_params(closed, params)
    np.testing.assert_array_equal(ctlapi.rhs(closed, 0.3, x, u),
                                  closed.dynamics(0.3, x, u, params))
    ctlapi.set_params(closed, params)
    np.testing.assert_array_equal(ctlapi.out(closed, 0.3, x, u),
                                  closed.output(0.3, x, u, params))
    block = closed.syslist[0]
    assert ctlapi.current_params(block)["K_s"] == 31.0
    xb, ub = rng.normal(size=block.nstates), rng.normal(size=block.ninputs)
    np.testing.assert_array_equal(
        ctlapi.out(block, 0.1, xb, ub),
        block.output(0.1, xb, ub, ctlapi.current_params(block)))


# ------------------------------------------- continuous runs on the stepper
def _stepper_info(monkeypatch):
    """What the compiled engine's stepper counted in the runs that follow:
    a dict with ``info`` (status, time, accepted steps, evaluations) and
    the dense output times it was given."""
    from twomass_ctrl.core.engine import integrate
    seen = {}
    real = integrate.run_sampled

    def spy(*args, **kwargs):
        real(*args, **kwargs)
        seen.update(info=args[-1].copy(), dense=kwargs.get("dense_t"))
    monkeypatch.setattr(integrate, "run_sampled", spy)
    return seen


def test_a_continuous_run_is_radau_with_dense_output(monkeypatch):
    """x' = -a x + sin(2 pi t) from 0 has a closed form; on ks22's 1 ms
    grid the stepper takes its own steps (far fewer than the 5,001 output
    times) and the collocation polynomials give the outputs between them
    within the tolerance."""
    seen = _stepper_info(monkeypatch)
    a, w = 5.0, 2 * np.pi
    lag = ct.ss([[-a]], [[1.0, 0, 0, 0]], [[1.0]], [[0, 0, 0, 0]],
                inputs=LOOP_INPUTS, outputs=["theta_l"], name="lag")
    loop = ct.interconnect([lag], inplist=LOOP_INPUTS, inputs=LOOP_INPUTS,
                           outlist=["theta_l"], outputs=["theta_l"],
                           name="lag_loop")
    r = tm.simulate(loop, "ks22", engine="compiled")
    t = r.time
    exact = (a * np.sin(w * t) - w * np.cos(w * t) + w * np.exp(-a * t)) \
        / (a * a + w * w)
    steps = seen["info"][2]
    assert 10 < steps < 1000 and seen["dense"].size == t.size - 2
    # twice the error scale of rtol 1e-6, atol 1e-8 at the largest |x|
    assert np.abs(r.outputs["theta_l"] - exact).max() < 2 * (
        1e-6 * np.abs(exact).max() + 1e-8)


def test_a_stiff_loops_rounding_does_not_stall_newton(monkeypatch):
    """The tuned SMC on the ideal drive's staircase: its differentiators
    make the right-hand side noisy at a few hundredths of the tolerance
    (d(v')/d(theta_l) ~ 1e10). A Newton that calls that noise divergence
    halves the step over and over (CyRK's Radau, as scipy's: 143,920
    steps at K_s = 27); the stepper's accepts it as converged
    (:data:`~twomass_ctrl.core.engine.stepper.NEWTON_NOISE`), and the
    run stays within its tolerance of an rtol 1e-7 run (1.7e-8 rad
    measured; at rtol 1e-8 the rounding is above the tolerance and the
    stepper creeps: 2.2 million steps for the 5 s)."""
    from twomass_ctrl.design.for_drive import ideal_loops, report_scenarios
    from twomass_ctrl.run.drivefile import load_drive_file
    df = load_drive_file("paper_reference")
    loop = ideal_loops(df, ("smc",))[0]["smc-designed"]
    sc, = [s for s in report_scenarios(df)[0]
           if s.name.startswith("steps ") and s.params["K_s"] == 27]
    sc = dataclasses.replace(sc, t_final=2.5)
    seen = _stepper_info(monkeypatch)
    r = tm.simulate(loop, sc, engine="compiled")
    steps, evals = seen["info"][2], seen["info"][3]
    assert steps < 20_000 and evals < 20 * steps
    ref = tm.simulate(loop, sc, engine="compiled", rtol=1e-7, atol=1e-9)
    assert np.abs(r.outputs["theta_l"] - ref.outputs["theta_l"]).max() \
        < 1e-6


@pytest.mark.parametrize("dtype", [float, complex])
def test_the_steppers_lu_solves_a_sparse_system_that_needs_pivots(dtype):
    """The stepper's LU (real, and complex for Radau's complex pair) on a
    sparse matrix whose first pivot is a swap and whose columns have zero
    multipliers (skipped in the elimination): the solution of
    ``numpy.linalg.solve`` to rounding."""
    from twomass_ctrl.core.engine.stepper import _lu_factor, _lu_solve
    rng = np.random.default_rng(3)
    n = 10
    A = np.where(rng.random((n, n)) < 0.25, rng.normal(size=(n, n)), 0.0)
    A = (A + 4 * np.eye(n)).astype(dtype)
    if dtype is complex:
        A += 1j * np.diag(rng.normal(size=n))
    A[0, 0] = 0.0                       # row 0 must be swapped away
    A[1:, 0] = 0.0
    A[5, 0] = 2.0
    b = rng.normal(size=n).astype(dtype)
    LU, piv = A.copy(), np.zeros(n, np.int64)
    assert _lu_factor(LU, piv)
    assert piv[0] == 5
    x = b.copy()
    _lu_solve(LU, piv, x)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12,
                               atol=1e-14)
    singular = A.copy()
    singular[:, 3] = 0.0
    assert not _lu_factor(singular, piv)
