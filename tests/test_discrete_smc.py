"""``smc-discrete``: the implicit SMC designed for a sampled drive.

The rule's formulas are checked as written (its docstring), the speed
estimate's error bound against the estimator itself, and the designed loop
on the reference drive: it keeps the load with a smooth torque (the
paper's 2e-4 rad band it does not reach: the module notes say why, and
these tests pin the measured level so a change shows).
"""

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.control.discrete_smc import (
    EXACT_HORIZON,
    NOISE_TORQUE,
    REFERENCE_BOUNDS,
    TAU_FACTORS,
    smc_discrete_design,
    speed_error_bound,
)
from twomass_ctrl.model.drive import REFERENCE_DRIVE, quantise, speed_estimate
from twomass_ctrl.run.metrics import high_frequency_fraction, load_error


def test_the_rule_is_its_formulas():
    d = smc_discrete_design(REFERENCE_DRIVE)
    q = 2 * math.pi / 2 ** 17
    b1n = 30.0 / 0.165
    T_N = (0.02 * q / math.sqrt(12) / (b1n * NOISE_TORQUE)) ** 0.25
    assert d.T_N == pytest.approx(T_N, rel=1e-12)
    assert d.speed_filter == pytest.approx(TAU_FACTORS[0] * T_N)
    assert d.drive.speed_filter == d.speed_filter
    assert d.gains["tau_2"] == pytest.approx(TAU_FACTORS[1] * T_N)
    H = (1.5 * 2.5e-4 + d.speed_filter) / 0.37
    assert d.horizon == pytest.approx(H / 2.5e-4)
    assert d.gains["lambda_m"] == pytest.approx(1 / H)
    assert d.gains["k_l"] == d.gains["lambda_l"] == pytest.approx(
        min(0.25 / d.gains["tau_2"], math.sqrt(21.0 / 0.165)))
    assert d.gains["k_o3"] * math.pi / 2 == pytest.approx(
        2 * REFERENCE_BOUNDS["u_l_ddot"])
    assert d.gains["k_m1"] == d.gains["k_m3"] == 0.0
    assert d.gains["T_max"] == 100.0
    # a finer encoder: shorter filters, a faster lower loop
    fine = smc_discrete_design(tm.DriveSpec(Ts=2.5e-4, delay=1,
                                            encoder_counts=2 ** 20))
    assert fine.speed_filter < d.speed_filter
    assert fine.gains["lambda_m"] > d.gains["lambda_m"]
    # exact sensors: the tuned gains, implicit over >= 4 samples
    exact = smc_discrete_design(tm.DriveSpec(Ts=2.5e-4, T_max=50.0))
    assert exact.horizon == EXACT_HORIZON and exact.T_N == 0.0
    assert exact.gains == {**tm.smc_gains("tuned"), "T_max": 50.0}
    with pytest.raises(ValueError, match="designed for a sampled drive"):
        smc_discrete_design(tm.DriveSpec())
    with pytest.raises(ValueError, match="'smc-discrete' is designed for a "
                       "sampled drive"):
        tm.build_loop("smc-discrete")


@pytest.mark.parametrize("tau", [0.0, 1e-3, 3e-3])
def test_the_speed_error_bound_holds(tau):
    """The estimator on a quantised sine against the same estimator on the
    exact angles: the difference is the quantisation's, within the bound,
    with the stated rms."""
    Ts, N = 2.5e-4, 2 ** 17
    t = np.arange(0.0, 2.0, Ts)
    th = np.sin(2 * np.pi * t)
    wq = wx = 0.0
    err = []
    for k in range(1, t.size):
        wq = speed_estimate(quantise(th[k], N), quantise(th[k - 1], N), wq,
                            1.0, tau, Ts)
        wx = speed_estimate(th[k], th[k - 1], wx, 1.0, tau, Ts)
        if t[k] > 10 * tau + 0.01:
            err.append(wq - wx)
    worst, rms = speed_error_bound(N, Ts, tau)
    assert np.max(np.abs(err)) <= worst
    assert np.std(err) == pytest.approx(rms, rel=0.1)


@pytest.fixture(scope="module")
def reference_loop():
    return tm.build_loop("smc-discrete", drive=REFERENCE_DRIVE)


@pytest.mark.parametrize("name, t_final", [("ks22", 3.0), ("ks36", 3.0),
                                            ("piecewise-limited", 5.0)])
def test_on_the_reference_drive_it_keeps_the_load_smoothly(reference_loop,
                                                          name, t_final):
    r = tm.simulate(reference_loop, tm.scenario(name, t_final=t_final))
    assert r.warnings == []                 # load kept, not at the limit
    t, e, T = r.time, load_error(r), r.outputs["T_m"]
    assert high_frequency_fraction(t, T) <= 0.01
    assert np.mean(np.abs(T[t >= 0.3]) >= 0.98 * 100.0) <= 0.01
    settled = np.max(np.abs(e[t >= 1.0]))
    # measured 0.019 (ks22), 0.016 (ks36), 0.41 (the steps' blends)
    assert settled < (0.6 if name == "piecewise-limited" else 0.04)


def test_the_explicit_laws_at_the_same_gains_do_worse(reference_loop):
    """The same design with the explicit laws on the same drive: the
    torque chatters (its HF share is many times the implicit one's)."""
    d = reference_loop.design
    exp = tm.smc_loop(d.gains, drive=d.drive, discretization="explicit")
    sc = tm.scenario("ks22", t_final=2.0)
    imp = tm.simulate(reference_loop, sc)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tm.run.simulate.RunWarning)
        ex = tm.simulate(exp, sc)
    hf = [high_frequency_fraction(r.time, r.outputs["T_m"]) for r in
          (imp, ex)]
    assert hf[1] > 10 * hf[0]


def test_the_cli_runs_the_design_for_the_drive(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "twomass_ctrl", "simulate", "--scenario",
         "ks22", "--controller", "smc-discrete", "--Ts", "2.5e-4", "--delay",
         "1", "--encoder-counts", "131072", "--T-max", "100", "--t-final",
         "0.05", "--engine", "python", "--csv", str(tmp_path / "run.csv")],
        capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "filter 0.00336" in res.stdout     # the design's speed filter
    assert (tmp_path / "run.csv").stat().st_size > 0


def test_the_report_analyses_the_design_it_runs(reference_loop):
    """The frequency section linearises smc-discrete with the same gains
    and horizon (encoders at the finest count: no small-signal slope),
    not a new design for finer encoders; it is stable with a 45 deg phase
    margin on the reference drive, where the tuned explicit SMC has a
    pole outside the unit circle (its lost load)."""
    from twomass_ctrl.model.frequency import loop_frequency
    from twomass_ctrl.studies.report import _analysed_loop
    lin, note = _analysed_loop(reference_loop, "smc-discrete")
    assert "speed estimators kept" in note
    assert lin.drive.encoder_counts == 2 ** 53
    assert dict(lin.params)["k_l"] == reference_loop.design.gains["k_l"]
    fr = loop_frequency(lin, (21.0, 39.0))
    assert all(fr.stable) and min(fr.phase_margin) > 30
    tuned = tm.build_loop("smc-tuned", drive=REFERENCE_DRIVE)
    assert not any(loop_frequency(_analysed_loop(tuned, "smc-tuned")[0],
                                  (21.0, 39.0)).stable)
