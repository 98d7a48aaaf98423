"""The exported C controller: compiles clean, equals the toolbox's sampled
controller at every sample, follows a change of a kernel's equation, runs
in the loop."""

import dataclasses
import importlib
import shutil
import sys

import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.core.blocks import BlockSystem, Kernel, ParamSpec
from twomass_ctrl.core.engine.structure import LoopStructure
from twomass_ctrl.core.export import export_c
from twomass_ctrl.core.sampled import SampledSystem
from twomass_ctrl.core.sil import CController, build_shared, sil_loop

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None,
    reason="no C compiler on PATH (the export is tested by compiling it)")

TS = 1e-3


def _replay(loop, scenario, real="double", tmp=None):
    """The C controller fed, sample by sample, the inputs the simulated
    loop read; returns (C states, the loop's states) at every sample."""
    sc = dataclasses.replace(scenario, dt=TS)
    resp = tm.simulate(loop, sc, engine="compiled")
    ex = export_c(loop, out_dir=tmp, prefix=f"ctl_{real}", real=real)
    c = CController(ex, build_shared(ex))
    s = LoopStructure.of(loop)
    idx = [i for a, leaf in enumerate(s.leaves)
           if isinstance(leaf, SampledSystem)
           for i in range(s.x_off[a], s.x_off[a + 1])]
    outs = dict(zip(resp.output_labels, resp.outputs))
    sources = sc.sources()

    def source(label, t):
        for b in sources:
            if label in b.output_labels:
                return b.output(t, np.zeros(b.nstates), np.zeros(0))[
                    b.output_labels.index(label)]
        raise KeyError(label)
    C, X = [], resp.states[idx]
    for k, t in enumerate(resp.time[:-1]):      # no sample at the end
        c.step([outs[n][k] if n in outs else source(n, t)
                for n, _ in ex.inputs])
        C.append(c.x.astype(float).copy())
    return np.array(C).T, X[:, :-1], ex


@pytest.mark.parametrize("name", ["ks22", "ks26", "ks36", "piecewise"])
def test_the_c_smc_equals_the_sampled_smc_at_every_sample(name, tmp_path):
    C, X, _ = _replay(tm.smc_loop("paper", drive=tm.DriveSpec(Ts=TS)),
                      tm.scenario(name),
                      tmp=tmp_path)
    scale = np.maximum(np.abs(X).max(axis=1, keepdims=True), 1e-300)
    assert np.abs(C - X).max() <= 1e-12 * scale.max()
    assert np.all(np.abs(C - X) <= 1e-12 * scale)


@pytest.mark.parametrize("gains", ["paper", "tuned"])
def test_the_implicit_smc_exports_exactly(gains, tmp_path):
    """The implicit laws, SMPE and SMDs (with the delay's horizon) in C
    equal the sampled blocks at every sample."""
    drive = tm.DriveSpec(Ts=TS, delay=1, T_max=100.0)
    loop = tm.smc_loop(gains, drive=drive, discretization="implicit")
    C, X, ex = _replay(loop, tm.scenario("ks22", t_final=1.0), tmp=tmp_path)
    assert "implicit_switching" in ex.source.read_text()
    scale = np.maximum(np.abs(X).max(axis=1, keepdims=True), 1e-300)
    assert np.all(np.abs(C - X) <= 1e-12 * scale)


@pytest.mark.parametrize("controller", ["smc-tuned", "pid", "rrc",
                                        "statefb"])
def test_every_controller_exports_exactly(controller, tmp_path):
    loop = tm.build_loop(controller, drive=tm.DriveSpec(Ts=TS, delay=1))
    C, X, ex = _replay(loop, tm.scenario("ks22"), tmp=tmp_path)
    scale = np.maximum(np.abs(X).max(axis=1, keepdims=True), 1e-300)
    assert np.all(np.abs(C - X) <= 1e-12 * scale)
    assert "#include <stdlib.h>" not in ex.source.read_text()


def test_the_rrcs_own_limit_exports_exactly(tmp_path):
    # the RRC on a drive whose 3 N m limit binds on the staircase (it
    # needs 26 N m): its limit block, the anti-windup's excess and the
    # shared clip are in the C, equal at every sample
    loop = tm.rrc_loop(drive=tm.DriveSpec(Ts=TS, delay=1, T_max=3.0))
    sc = tm.scenario("piecewise-limited")
    assert np.abs(tm.simulate(loop, sc).outputs["T_m"]).max() == 3.0
    C, X, ex = _replay(loop, sc, tmp=tmp_path)
    scale = np.maximum(np.abs(X).max(axis=1, keepdims=True), 1e-300)
    assert np.all(np.abs(C - X) <= 1e-12 * scale)
    assert "saturate" in ex.source.read_text()


def test_a_bounded_twist_exports_exactly(tmp_path):
    # the optional bound of the upper law (twist_max) is in the C too
    g = {**tm.smc_gains("tuned"), "twist_max": 1.0}
    loop = tm.smc_loop(g, drive=tm.DriveSpec(Ts=TS, delay=1))
    C, X, ex = _replay(loop, tm.scenario("piecewise"), tmp=tmp_path)
    scale = np.maximum(np.abs(X).max(axis=1, keepdims=True), 1e-300)
    assert np.all(np.abs(C - X) <= 1e-12 * scale)
    assert "twist_max" in ex.source.read_text()


# float: the bound. Rounding is eps_f = 2^-24 ~ 6e-8 relative per
# operation; a linear controller (PID, RRC) adds errors of that size a
# few times per sample and its filters contract them, so its states stay
# within about 1e3 eps_f of their range (measured: 1e-5 and 3e-6). The
# tuned SMC's torque inherits the rounding of s_m through the switching
# slope k_m q_m (2/pi) / b2n, ~1e4 here: about 1e4 eps_f (measured 5e-4).
FLOAT_BOUND = {"pid": 1e3 * 6e-8, "rrc": 1e3 * 6e-8, "smc-tuned": 1e4 * 6e-8}


@pytest.mark.parametrize("controller", sorted(FLOAT_BOUND))
def test_float_stays_within_its_bound(controller, tmp_path):
    loop = tm.build_loop(controller, drive=tm.DriveSpec(Ts=TS))
    C, X, _ = _replay(loop, tm.scenario("ks22"), real="float",
                      tmp=tmp_path)
    scale = np.maximum(np.abs(X).max(axis=1, keepdims=True), 1e-12)
    assert np.max(np.abs(C - X) / scale) <= FLOAT_BOUND[controller]


def test_a_changed_equation_changes_the_c(tmp_path, monkeypatch):
    src = tmp_path / "mykernels.py"
    body = '''
import twomass_ctrl as tm

@tm.core.blocks.jit
def law(e, k):
    return -k * e

@tm.core.blocks.jit
def my_output(t, x, u, y, k):
    y[0] = law(u[0], k)
'''
    src.write_text(body)
    monkeypatch.syspath_prepend(str(tmp_path))
    import control as ct

    def export(folder):
        mod = importlib.import_module("mykernels")
        mod = importlib.reload(mod)
        blk = BlockSystem(Kernel(output=mod.my_output,
                                       param_names=("k",)),
                             params={"k": 2.0},
                             param_specs={"k": ParamSpec(
                                 0, 1e9, True, True, "", "gain k")},
                             inputs=["e"], outputs=["y"], name="p")
        loop = ct.interconnect([tm.sampled(blk, TS)], inplist=["e"],
                               inputs=["e"], outlist=["y"], outputs=["y"])
        ex = export_c(loop, out_dir=tmp_path / folder, prefix="mine")
        build_shared(ex)
        return ex.source.read_text()
    before = export("a")
    assert "(-k) * e" in before
    src.write_text(body.replace("return -k * e", "return -k * e * e"))
    sys.modules.pop("mykernels", None)
    after = export("b")
    assert before != after and "((-k) * e) * e" in after


def test_the_c_controller_runs_in_the_loop(tmp_path):
    # compiled: the generated loop calls the C step by its address, and the
    # run is the sampled loop's, to the bit
    loop = tm.smc_loop("tuned", drive=tm.DriveSpec(Ts=1e-4))
    sc = dataclasses.replace(tm.scenario("ks22"), t_final=1.0)
    ref = tm.simulate(loop, sc, engine="compiled")
    res = tm.simulate(sil_loop(loop), sc, engine="compiled")
    np.testing.assert_array_equal(ref.outputs, res.outputs)
    # float, through ctypes on the python engine
    loop = tm.pid_loop(drive=tm.DriveSpec(Ts=TS, delay=1))
    sc = dataclasses.replace(tm.scenario("ks22"), t_final=0.3)
    ref = tm.simulate(loop, sc, engine="compiled", rtol=1e-9, atol=1e-11)
    ex = export_c(loop, out_dir=tmp_path, prefix="pidf", real="float")
    res = tm.simulate(sil_loop(loop, ex), sc, engine="python", rtol=1e-9,
                      atol=1e-11)
    for name in ("theta_l", "T_m"):
        a = ref.outputs[ref.output_labels.index(name)]
        b = res.outputs[res.output_labels.index(name)]
        np.testing.assert_allclose(a, b, atol=1e-4 * max(1, np.abs(a).max()))


def test_a_c_block_refuses_to_travel_to_another_process():
    import pickle
    block = next(b for b in sil_loop(tm.pid_loop(drive=tm.DriveSpec(Ts=TS))).syslist
                 if b.name == "c_controller")
    with pytest.raises(TypeError, match="loaded in this process"):
        pickle.dumps(block)


def test_bad_exports_name_the_culprit(tmp_path):
    with pytest.raises(ValueError, match="no sampled controller block"):
        export_c(tm.smc_loop(), out_dir=tmp_path)
    # a name is the registry's to resolve: the message says how
    with pytest.raises(ValueError, match=r"give the loop, not its name, "
                       r"e.g. tm.build_loop\('smc'"):
        export_c("smc", 1e-3, out_dir=tmp_path)
    pid = tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3))
    with pytest.raises(ValueError, match="prefix = '1abc' is not a C"):
        export_c(pid, 1e-3, tmp_path, prefix="1abc")
    with pytest.raises(ValueError, match="real = 'half'"):
        export_c(pid, 1e-3, tmp_path, real="half")
    with pytest.raises(ValueError, match="is not the loop's sample period"):
        export_c(tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3)), 2e-3, tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="out_dir"):
        export_c(pid, 1e-3, blocker / "sub")


def test_the_cli_exports_and_refuses(tmp_path, capsys):
    from twomass_ctrl.cli import main
    assert main(["export-c", "--controller", "smc-tuned", "--Ts", "1e-4",
                 "--out", str(tmp_path), "--prefix", "drive"]) == 0
    assert (tmp_path / "drive.h").exists() and (tmp_path / "drive.c").exists()
    capsys.readouterr()
    assert main(["export-c", "--Ts", "1e-4", "--out", str(tmp_path),
                 "--prefix", "bad-name"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a C identifier" in err[0]


def test_the_report_takes_the_exported_c_as_one_more_controller():
    from twomass_ctrl.run.metrics import summary
    res = tm.compare(["smc-tuned-c"], ["ks22"], robust_K_s=[], t_final=2.0,
                     progress=False, sweep_n=0)
    sc = tm.scenario("ks22", t_final=2.0)
    ref = summary(tm.simulate(tm.build_loop(
        "smc-tuned", drive=tm.DriveSpec(Ts=1e-4, T_max=100.0)), sc))
    assert res.metrics[("smc-tuned-c", "ks22")] == ref
