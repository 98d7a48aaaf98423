"""Sampled-data loops: sample-and-hold, delay, sensors, actuator, engines.

Analytic truths first: a discrete LTI controller on the linear plant
against python-control's all-discrete computation, the exact outputs of
the quantiser, the actuator, the delay and the speed estimator; then the
convergence to the continuous loop and the agreement of the two engines.
"""

import dataclasses
import math

import control as ct
import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.core.engine import flatten
from twomass_ctrl.core.engine.schedule import sample_plan, stops
from twomass_ctrl.core.engine.structure import LoopStructure
from twomass_ctrl.core.sampled import SampledSystem
from twomass_ctrl.model.drive import (
    gaussian_noise,
    quantise,
    speed_estimate,
    torque_rate,
)

TS = 1e-3
NO_LOAD = {"T_L_amplitude": 0.0}


def short(name="ks22", t_final=0.3):
    return dataclasses.replace(tm.scenario(name), t_final=t_final)


def out(resp, name):
    return resp.outputs[resp.output_labels.index(name)]


# --------------------------------------------------- the analytic truth
def _lead(dt):
    return ct.tf([4.0, -3.6], [1.0, -0.5], dt=dt, inputs="e", outputs="T_m",
                 name="lead")


def _discrete_lti_loop(plant=None):
    err = ct.summing_junction(["theta_ref", "-theta_l"], "e", name="err")
    return ct.interconnect(
        [plant or tm.linear_plant(), tm.sampled(err, TS),
         tm.sampled(_lead(TS), TS)],
        inplist=["theta_ref", "T_L"], inputs=["theta_ref", "T_L"],
        outlist=["theta_l", "T_m"], outputs=["theta_l", "T_m"],
        check_unused=False, name="dlti")


# the compiled stepper's two methods are two specialisations of its stop
# loop (stepper._run): each one's own run
@pytest.mark.parametrize("engine, method", [
    ("compiled", "Radau"), ("compiled", "RK45"), ("python", "Radau")])
def test_discrete_lti_controller_equals_the_all_discrete_computation(
        engine, method):
    sc = short(t_final=0.2)
    resp = tm.simulate(_discrete_lti_loop(), sc, engine=engine,
                       params=NO_LOAD, rtol=1e-11, atol=1e-13,
                       method=method)
    # python-control, all discrete: plant c2d (ZOH) in unity feedback
    P = tm.linear_plant()
    Pd = ct.c2d(ct.ss(P.A, P.B[:, :1], P.C[:1], 0), TS, method="zoh")
    cl = ct.feedback(ct.series(_lead(TS), Pd), 1)
    k = np.arange(round(sc.t_final / TS) + 1)
    r = np.sin(2 * np.pi * k * TS)
    ref = ct.forced_response(cl, T=k * TS, U=r)
    np.testing.assert_allclose(out(resp, "theta_l"), ref.outputs,
                               rtol=0, atol=1e-9)


def _recorded(monkeypatch, loop, sc, **kw):
    """A compiled run, with what the stepper was told and counted:
    ``(response, affine, accepted steps, evaluations)``."""
    from twomass_ctrl.core.engine import integrate
    seen = {}
    real = integrate.run_sampled

    def spy(*args, **kwargs):
        real(*args, **kwargs)
        seen.update(affine=kwargs.get("affine", False), info=args[-1].copy())
    monkeypatch.setattr(integrate, "run_sampled", spy)
    resp = tm.simulate(loop, sc, engine="compiled", **kw)
    return resp, seen["affine"], seen["info"][2], seen["info"][3]


def test_an_affine_loop_is_solved_in_one_newton_iteration(monkeypatch):
    """The linear plant under a sampled controller is affine between
    samples: each Radau step is one Newton iteration (3 evaluations, and
    the one after each sample), and the answer is the exact discrete one
    as closely as with the full Newton iteration on the same loop."""
    from twomass_ctrl.core.engine import flat
    sc = short(t_final=0.2)
    P = tm.linear_plant()
    Pd = ct.c2d(ct.ss(P.A, P.B[:, :1], P.C[:1], 0), TS, method="zoh")
    k = np.arange(round(sc.t_final / TS) + 1)
    truth = ct.forced_response(ct.feedback(ct.series(_lead(TS), Pd), 1),
                               T=k * TS, U=np.sin(2 * np.pi * k * TS)).outputs
    kw = {"params": NO_LOAD, "rtol": 1e-8, "atol": 1e-10}
    resp, affine, steps, evals = _recorded(monkeypatch, _discrete_lti_loop(),
                                           sc, **kw)
    assert affine
    # three per step, one after each stop (every step here ends on one)
    # and a Jacobian of the plant's four states at the start: 1244
    # evaluations for 310 steps, against 1487 with the full iteration
    assert evals <= 4 * steps + 2 * 4
    monkeypatch.setattr(flat, "affine_between_samples", lambda s, k: False)
    full, affine_full, _, evals_full = _recorded(
        monkeypatch, _discrete_lti_loop(), sc, **kw)
    assert not affine_full and evals_full > evals
    err = np.max(np.abs(out(resp, "theta_l") - truth))
    err_full = np.max(np.abs(out(full, "theta_l") - truth))
    assert err < 1e-9 and err <= 2 * err_full + 1e-12


def _drive_loop(**drive):
    return tm.smc_loop("paper", drive=tm.DriveSpec(**drive))


@pytest.mark.parametrize(("make", "affine"), [
    (lambda: _discrete_lti_loop(), True),
    (lambda: _discrete_lti_loop(tm.plant()), True),
    # the paper's plant under the sampled SMC, and on the reference
    # drive: encoders, a delay and a clip of the held command
    (lambda: _drive_loop(Ts=1e-4), True),
    (lambda: _drive_loop(Ts=2.5e-4, delay=1, encoder_counts=2 ** 17,
                         T_max=100.0), True),
    # friction, a torque lag that clips its state, the continuous laws
    (lambda: _discrete_lti_loop(tm.plant(friction={"F_c_m": 0.5})), False),
    (lambda: _drive_loop(Ts=1e-4, T_max=100.0, tau_torque=1e-3), False),
    (lambda: tm.smc_loop("paper"), False),
], ids=["lti", "plant", "smc", "reference-drive", "friction", "lag",
        "continuous"])
def test_which_loops_are_affine_between_samples(make, affine):
    assert flatten(short().close(make())).affine is affine


def test_a_sample_reads_the_signals_of_the_same_instant():
    # err and lead are due together: lead uses e_k (one interrupt), so
    # T_m at t_k already answers theta_ref at t_k
    resp = tm.simulate(_discrete_lti_loop(), short(t_final=0.01),
                       engine="compiled", params=NO_LOAD)
    e0 = 0.0
    e1 = math.sin(2 * math.pi * TS) - out(resp, "theta_l")[1]
    # lead: T_m[k] = 0.5 T_m[k-1] + 4 e[k] - 3.6 e[k-1]
    T_m = out(resp, "T_m")
    assert T_m[0] == pytest.approx(4.0 * e0)
    assert T_m[1] == pytest.approx(0.5 * T_m[0] + 4.0 * e1 - 3.6 * e0,
                                   rel=1e-9)


def test_a_delay_shifts_the_applied_output_by_whole_samples():
    gain = ct.ss([], [], [], [[1.0]], inputs="a", outputs="b", name="g")
    blk = tm.sampled(gain, TS, delay=2)
    assert blk.state_labels == ["b_held", "b_buf1", "b_buf2"]
    x, applied = np.zeros(3), []
    for k in range(6):
        x = blk.sample(k * TS, x, np.array([float(k + 1)]), {})
        applied.append(x[0])
    assert applied == [0.0, 0.0, 1.0, 2.0, 3.0, 4.0]


def test_the_stop_plan_merges_samples_and_output_times():
    loop = _discrete_lti_loop()
    plan = sample_plan(LoopStructure.of(loop))
    T = np.linspace(0.0, 0.01, 6)             # every 2 ms
    t, tick, row, reset = stops(plan, T, [0.0035])
    assert t.size == 10 + 1 + 1               # 10 ticks, the end, a break
    assert np.all(np.diff(t) > 0)
    assert list(row[row >= 0]) == list(range(6))
    assert tick[-1] == -1                     # no sample at the end
    assert reset.sum() == 1 and t[reset == 1][0] == pytest.approx(0.0035)


# ------------------------------------------------- sensors and actuator
def test_the_quantiser_reads_the_nearest_count():
    q = 2 * math.pi / 8
    assert quantise(0.0, 8.0) == 0.0
    assert quantise(0.49 * q, 8.0) == 0.0
    assert quantise(0.51 * q, 8.0) == pytest.approx(q)
    assert quantise(-1.6 * q, 8.0) == pytest.approx(-2 * q)
    assert quantise(1.234, 0.0) == 1.234      # no encoder: exact


def test_the_speed_estimate_is_the_backward_difference():
    assert speed_estimate(0.3, 0.1, 0.0, 1.0, 0.0, 0.01) == pytest.approx(20)
    assert speed_estimate(0.3, 0.1, 0.0, 0.0, 0.0, 0.01) == 0.0  # unprimed
    # through the filter: one exact step of w' = (raw - w)/tau
    a = math.exp(-0.01 / 0.02)
    assert speed_estimate(0.3, 0.1, 5.0, 1.0, 0.02, 0.01) == \
        pytest.approx(5.0 + (20.0 - 5.0) * (1 - a))


def test_the_actuator_saturates_lags_and_limits_its_slew():
    assert torque_rate(50.0, 0.0, 30.0, math.inf, 1e-3) == \
        pytest.approx(30.0 / 1e-3)
    assert torque_rate(50.0, 0.0, 30.0, 1e3, 1e-3) == 1e3
    assert torque_rate(-50.0, 0.0, 30.0, 1e3, 1e-3) == -1e3
    static = tm.actuator(T_max=30.0)
    assert static.nstates == 0
    assert static.output(0.0, [], [45.0])[0] == 30.0
    assert static.output(0.0, [], [-12.0])[0] == -12.0


def test_noise_is_seeded_and_standard_normal():
    a = np.array([gaussian_noise(7, 0, k) for k in range(20000)])
    b = np.array([gaussian_noise(7, 0, k) for k in range(20000)])
    c = np.array([gaussian_noise(8, 0, k) for k in range(200)])
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[:200], c)
    assert abs(a.mean()) < 0.03 and abs(a.std() - 1.0) < 0.03


def test_sensors_replace_the_exact_states_and_say_so():
    loop = tm.smc_loop(drive=tm.DriveSpec(Ts=TS, encoder_counts=1024))
    readers = {u for leaf in LoopStructure.of(loop).leaves
               if leaf.name in ("upper_smc", "lower_smc", "smpe")
               for u in leaf.input_labels}
    assert {"theta_l_meas", "omega_l_meas", "theta_m_meas",
            "omega_m_meas"} <= readers
    assert not readers & {"omega_l", "omega_m"}
    assert any(n.startswith("omega_l: estimated") for n in
               loop.implementation_notes)


# --------------------------------------------------------- the engines
def _every_effect(make):
    drive = tm.DriveSpec(Ts=5e-4, delay=1, encoder_counts=4096,
                         noise_std=2e-4, seed=3, T_max=30.0, slew_rate=2e4,
                         tau_torque=2e-4)
    plant = tm.plant(friction={"F_c_l": 0.05, "F_s_l": 0.08,
                               "F_c_m": 0.05, "F_s_m": 0.08},
                     backlash=1e-3)
    return make(drive=drive, plant_block=plant)


@pytest.mark.parametrize("make", [
    lambda **kw: tm.smc_loop("tuned", **kw),
    lambda **kw: tm.pid_loop(**kw)], ids=["smc", "pid"])
def test_both_engines_agree_with_every_effect_on(make):
    loop = _every_effect(make)
    sc = short(t_final=0.04)
    a = tm.simulate(loop, sc, engine="compiled", rtol=1e-9, atol=1e-11)
    b = tm.simulate(loop, sc, engine="python", rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(out(a, "theta_l"), out(b, "theta_l"),
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(out(a, "T_m"), out(b, "T_m"), rtol=0,
                               atol=1e-4 * np.abs(out(b, "T_m")).max())


def test_the_sampled_loop_tends_to_the_continuous_one_at_first_order():
    # the SMPE and SMD injections are stepped by explicit Euler and the
    # torque is held: the error is O(Ts)
    sc = short(t_final=0.5)
    ref = out(tm.simulate(tm.smc_loop("paper"), sc, engine="compiled",
                          rtol=1e-9, atol=1e-11), "theta_l")
    # (at Ts = 4e-4 the paper's gains lose the load: 0.58 rad)
    loops = [tm.smc_loop("paper", drive=tm.DriveSpec(Ts=Ts))
             for Ts in (2e-4, 1e-4, 5e-5)]
    errs = [float(np.abs(out(tm.simulate(loop, sc, engine="compiled",
                                         rtol=1e-9, atol=1e-11), "theta_l")
                         - ref).max())
            for loop in loops]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert errs[2] < 3e-4
    assert all(1.6 < r < 2.5 for r in ratios), (errs, ratios)


def test_two_rates_in_one_loop():
    fast = tm.sampled(ct.summing_junction(["theta_ref", "-theta_l"], "e",
                                          name="err"), TS)
    slow = tm.sampled(_lead(2 * TS), 2 * TS)
    loop = ct.interconnect([tm.linear_plant(), fast, slow],
                           inplist=["theta_ref", "T_L"],
                           inputs=["theta_ref", "T_L"],
                           outlist=["theta_l", "T_m"],
                           outputs=["theta_l", "T_m"], check_unused=False)
    sc = short(t_final=0.02)
    a = tm.simulate(loop, sc, engine="compiled", params=NO_LOAD)
    b = tm.simulate(loop, sc, engine="python", params=NO_LOAD)
    np.testing.assert_allclose(out(a, "T_m"), out(b, "T_m"), atol=1e-9)
    T_m = out(a, "T_m")
    # the slow block changes its output every second sample only
    assert np.all(T_m[1::2] == T_m[0:-1:2])


def test_continuous_loops_are_unchanged_by_default():
    a = tm.smc_loop()
    assert a.drive is None and a.implementation_notes == []
    assert not any(isinstance(leaf, SampledSystem)
                   for leaf in LoopStructure.of(a).leaves)


# ------------------------------------------------------------ bad input
@pytest.mark.parametrize("kwargs, match", [
    ({"Ts": 0.0}, "Ts = 0.0 must be a finite number > 0"),
    ({"Ts": -1e-3}, "Ts = -0.001"),
    ({"Ts": math.nan}, "Ts = nan"),
    ({"Ts": 1e-3, "delay": -1}, "delay = -1 must be a whole number"),
    ({"Ts": 1e-3, "delay": 1.5}, "delay = 1.5"),
    ({"delay": 1}, "delay = 1 needs a sample period"),
    ({"Ts": 1e-3, "encoder_counts": 0}, "encoder_counts = 0"),
    ({"encoder_counts": 4096}, "needs a sample period"),
    ({"Ts": 1e-3, "noise_std": -1.0}, "noise_std = -1.0"),
    ({"slew_rate": 1e3}, "slew_rate = 1000.0 acts through"),
    ({"T_max": -3.0}, r"T_max = -3.0 must lie in \(0, inf\]"),
])
def test_bad_drive_settings_name_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        tm.DriveSpec(**kwargs)


def test_bad_sampling_names_the_argument():
    with pytest.raises(ValueError, match="dt = 0.002, not the sample period"):
        tm.sampled(_lead(2e-3), 1e-3)
    with pytest.raises(ValueError, match="Ts = 0"):
        tm.smc_loop(drive=tm.DriveSpec(Ts=0))
    with pytest.raises(ValueError, match="already sampled"):
        tm.sampled(tm.sampled(_lead(TS), TS), TS)
    fast = tm.sampled(ct.summing_junction(["theta_ref", "-theta_l"], "e",
                                          name="err"), 1e-3)
    odd = tm.sampled(_lead(1.5e-3), 1.5e-3)
    loop = ct.interconnect([tm.linear_plant(), fast, odd],
                           inplist=["theta_ref", "T_L"],
                           inputs=["theta_ref", "T_L"], outlist=["theta_l"],
                           outputs=["theta_l"], check_unused=False)
    with pytest.raises(ValueError, match="not whole multiples"):
        tm.simulate(loop, short(t_final=0.01), engine="compiled")
    with pytest.raises(ValueError, match="method='BDF' is not available"):
        tm.simulate(_discrete_lti_loop(), short(t_final=0.01),
                    engine="compiled", method="BDF")


def test_the_stepper_refuses_a_method_it_does_not_have():
    from twomass_ctrl.core.engine.stepper import run_sampled
    none = np.full(1, -1, np.int64)
    with pytest.raises(ValueError, match="method must be one of"):
        run_sampled(0, 0, np.zeros(1), np.zeros(1), 0,
                    np.zeros(0, np.int64), np.zeros(1), none, none.copy(),
                    np.zeros(1, np.int64), np.zeros(0, np.int64), 7, 1e-6,
                    np.zeros(0), 0, np.zeros((0, 1)), np.zeros(4))


def test_seeded_noise_is_the_same_on_both_engines():
    enc = tm.encoder("theta_ref", 4096, noise_std=1e-3, seed=5, Ts=TS)
    hold = tm.sampled(ct.ss([], [], [], [[1.0]], inputs="theta_ref_meas",
                            outputs="y", name="read"), TS)
    loop = ct.interconnect([enc, hold], inplist=["theta_ref"],
                           inputs=["theta_ref"], outlist=["y"],
                           outputs=["y"], name="noisy")
    sc = short(t_final=0.05)
    a = tm.simulate(loop, sc, engine="compiled")
    b = tm.simulate(loop, sc, engine="python")
    np.testing.assert_array_equal(out(a, "y"), out(b, "y"))
    other = tm.encoder("theta_ref", 4096, noise_std=1e-3, seed=6, Ts=TS)
    c = tm.simulate(ct.interconnect(
        [other, hold], inplist=["theta_ref"], inputs=["theta_ref"],
        outlist=["y"], outputs=["y"]), sc, engine="compiled")
    assert not np.array_equal(out(a, "y"), out(c, "y"))
    # the reading is the truth plus sample k's noise, within half a count
    # (the last output time takes no sample: it holds the one before)
    t = a.time[:-1]
    noise = 1e-3 * np.array([gaussian_noise(5, 0, k) for k in range(t.size)])
    err = out(a, "y")[:-1] - np.sin(2 * np.pi * t) - noise
    assert np.abs(err).max() <= np.pi / 4096 * (1 + 1e-9)


def test_a_flattened_sampled_loop_runs_on_the_python_engine():
    sc = short(t_final=0.05)
    loop = tm.smc_loop("tuned", drive=tm.DriveSpec(Ts=5e-4, delay=1))
    flat = flatten(tm.core.engine.closed_loop(loop, sc))
    a = tm.simulate(loop, sc, engine="compiled")
    b = tm.simulate(flat, sc, engine="python", rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(out(a, "theta_l"), out(b, "theta_l"),
                               atol=1e-6)


def test_the_cli_refuses_a_bad_drive_in_one_line(tmp_path, capsys):
    from twomass_ctrl.cli import main
    csv = str(tmp_path / "run.csv")
    # argparse's own check (usage, then the error line) exits with 2 too
    with pytest.raises(SystemExit) as stop:
        main(["simulate", "--Ts", "-1", "--csv", csv])
    assert stop.value.code == 2
    assert "--Ts: -1 must be a finite" in \
        capsys.readouterr().err.strip().splitlines()[-1]
    for argv, words in ((["--delay", "1"], "delay = 1 needs a sample"),
                        (["--Ts", "1e-3", "--encoder-counts", "0"],
                         "--encoder-counts must be > 0"),
                        (["--slew-rate", "5"], "acts through the torque")):
        assert main(["simulate", *argv, "--csv", csv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "run.csv").exists()


def test_the_study_rule_finds_where_tracking_is_lost():
    from twomass_ctrl.studies.study import StudyResult

    def row(c, e, Ts, err, status="ok"):
        return {"controller": c, "effect": e, "Ts": Ts, "status": status,
                "max|e| steady": err, "RMS e": err, "TV T_m": 1.0,
                "HF T_m": 0.0}
    rows = [row("a", "ideal", None, 0.01), row("b", "ideal", None, 1e-5),
            row("a", "s", 1e-4, 0.015), row("a", "s", 1e-3, 0.03),
            row("b", "s", 1e-4, 5e-4), row("b", "s", 1e-3, math.nan,
                                               "failed at t = 0.2 s")]
    res = StudyResult(rows, 1.0, "ks22")
    # a: 2 x 0.01 + 1e-3 = 0.021 is crossed at 1 ms; b: fails at 1 ms
    assert res.lost_at("a", "s") == 1e-3
    assert res.lost_at("b", "s") == 1e-3
    assert res.table()[("b", "s")][1][1] != res.table()[("b", "s")][1][1]
    assert "a (ideal steady error 0.01 rad): s: lost at Ts = 1 ms" in \
        res.headline()[0]
    rows[3]["max|e| steady"] = 0.02
    assert res.lost_at("a", "s") is None
    # the largest Ts kept: a keeps it over the grid, within 0.016 rad only
    # to 0.1 ms; b keeps it to 0.1 ms (within 1e-3 rad), never within 1e-4
    assert res.largest_ts("a", "s") == 1e-3
    assert res.largest_ts("a", "s", band=0.016) == 1e-4
    assert res.largest_ts("b", "s", band=1e-3) == 1e-4
    assert res.largest_ts("b", "s", band=1e-4) is None
    # a controller without a continuous form is judged against its own
    # shortest-Ts row: 2 x 0.002 + 1e-3 = 0.005 is crossed at 1 ms
    rows += [row("d", "ideal", None, math.nan, "designed for sampled "
                 "drives only"), row("d", "s", 1e-4, 0.002),
             row("d", "s", 1e-3, 0.006)]
    res = StudyResult(rows, 1.0, "ks22")
    assert res.lost_at("d", "s") == 1e-3 and res.largest_ts("d", "s") == 1e-4
    assert "d (designed for sampled drives only): s: lost at" in \
        res.headline()[2]


def test_implementation_notes_are_lines_of_text():
    """Each note is a string (a sampled block's description is a property:
    a bound method in the notes crashed the CLI's drive summary)."""
    loop = tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3, encoder_counts=4096))
    assert loop.implementation_notes
    assert all(isinstance(n, str) for n in loop.implementation_notes)
    assert any("sampled at Ts = 0.001 s" in n
               for n in loop.implementation_notes)
