"""The FMI 2.0 co-simulation FMU of the exported controller: fmpy validates
it, its variables carry units, stepped by fmpy it is the C controller to
the bit (alone and in the loop), it rebuilds from its sources, and bad
input is refused with the culprit named."""

import dataclasses
import os
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl._version import __version__
from twomass_ctrl.core.engine.structure import LoopStructure
from twomass_ctrl.core.export import export_c
from twomass_ctrl.core.fmu import export_fmu, fmu_loop
from twomass_ctrl.core.sampled import SampledSystem
from twomass_ctrl.core.sil import C_FLAGS, CController, sil_loop

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None,
    reason="no C compiler on PATH (export_fmu compiles the FMU's binary)")

TS = 1e-4


def _fmpy():
    return pytest.importorskip("fmpy", reason="fmpy is in the test extra "
                               "(and twomass_ctrl[fmu])")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """A PID and the tuned SMC (as the registry builds it, under its name),
    each exported once, with the export_c pair of the same loop for
    comparison."""
    out = {}
    for key, loop in (("pid", tm.pid_loop(drive=tm.DriveSpec(Ts=TS))),
                      ("smc", tm.build_loop("smc-tuned",
                                            drive=tm.DriveSpec(Ts=TS)))):
        folder = tmp_path_factory.mktemp(key)
        fx = export_fmu(loop, TS, folder / f"{key}.fmu",
                        model_name=None if key == "pid" else "smc-tuned")
        ex = export_c(loop, out_dir=folder / "c", prefix=key)
        out[key] = (loop, fx, ex)
    return out


def _slave(path, name="test"):
    fmpy = _fmpy()
    from fmpy.fmi2 import FMU2Slave
    md = fmpy.read_model_description(str(path))
    folder = str(path) if os.path.isdir(path) else fmpy.extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                    modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr = lambda c: [v.valueReference for v in md.modelVariables
                    if v.causality == c]
    return fmu, md, vr("input"), vr("output")


def _recorded_inputs(loop, ex, t_final=0.05):
    """The inputs the sampled controller read at every sample of a run of
    the loop (ks22), in the export's input order."""
    sc = dataclasses.replace(tm.scenario("ks22"), dt=TS, t_final=t_final)
    # the python engine: no compilation of the loop to wait for
    resp = tm.simulate(loop, sc, engine="python")
    outs = dict(zip(resp.output_labels, resp.outputs))
    sources = sc.sources()

    def value(label, k, t):
        if label in outs:
            return outs[label][k]
        for b in sources:
            if label in b.output_labels:
                return b.output(t, np.zeros(b.nstates), np.zeros(0))[
                    b.output_labels.index(label)]
        raise KeyError(label)
    return np.array([[value(n, k, t) for n, _ in ex.inputs]
                     for k, t in enumerate(resp.time[:-1])])


# ------------------------------------------------------------- the archive
@pytest.mark.parametrize("key", ["pid", "smc"])
def test_fmpy_validates_the_fmu(fmus, key):
    from fmpy.validation import validate_fmu
    _fmpy()
    loop, fx, ex = fmus[key]
    assert validate_fmu(str(fx.path)) == []
    names = set(zipfile.ZipFile(fx.path).namelist())
    ident = fx.model_identifier
    assert names == {"modelDescription.xml",
                     f"binaries/{fx.platform}/{ident}.so",
                     *(f"sources/{f}" for f in fx.sources)}
    assert fx.platform == "linux64" and ident == key
    # the C is export_c's, not a second generator's
    with zipfile.ZipFile(fx.path) as zf:
        assert zf.read(f"sources/{key}.c") == ex.source.read_bytes()
        assert zf.read(f"sources/{key}.h") == ex.header.read_bytes()
        for h in ("fmi2Functions.h", "fmi2FunctionTypes.h",
                  "fmi2TypesPlatform.h"):
            assert b"2-Clause BSD" in zf.read(f"sources/{h}")


def test_every_variable_is_described_with_its_unit(fmus):
    fmpy = _fmpy()
    loop, fx, ex = fmus["smc"]
    md = fmpy.read_model_description(str(fx.path))
    assert md.fmiVersion == "2.0" and md.guid == fx.guid
    assert md.generationTool == f"twomass_ctrl {__version__}"
    assert md.defaultExperiment.stepSize == repr(TS)
    cs = md.coSimulation
    assert cs.modelIdentifier == "smc"
    assert cs.canHandleVariableCommunicationStepSize
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert md.buildConfigurations[0].sourceFileSets[0].sourceFiles == [
        "smc.c", "smc_fmi2.c"]
    assert "tc <= t_k < tc + h" in md.description
    by = {v.name: v for v in md.modelVariables}
    units = {u.name for u in md.unitDefinitions}
    for causality, members in (("input", ex.inputs),
                               ("output", ex.outputs)):
        got = [v.name for v in md.modelVariables if v.causality == causality]
        assert got == [n for n, _ in members]
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    assert [v.name for v in params] == [n for n, _ in ex.params]
    assert [float(v.start) for v in params] == ex.param_values.tolist()
    for v in md.modelVariables:
        assert v.unit is None or v.unit in units
        if v.unit is None:
            assert "[unit:" in v.description, v.name
    # the units the toolbox declares
    expect = {"theta_ref": "rad", "theta_ref_dot": "rad/s",
              "theta_ref_ddot": "rad/s^2", "theta_l": "rad",
              "omega_m": "rad/s", "lower_smc_T_m": "N m",
              "upper_smc_s_l": "rad/s", "smpe_delta_l_hat": "rad/s^2",
              "K_s_n": "N m/rad", "J_m_n": "kg m^2", "k_l": "1/s",
              "k_m0": "rad/s^2", "T_max": "N m", "tau_1": "s",
              "smpe_Ts": "s"}
    assert {n: by[n].unit for n in expect} == expect
    assert by["q_m"].unit is None and "declares none" in \
        by["q_m"].description
    assert (by["K_s_n"].variability, by["lower_smc_kind"].variability) == \
        ("tunable", "fixed")
    assert by["lower_smc_T_m"].variability == "discrete"
    assert by["theta_l"].causality == "input" and by["theta_l"].start == "0.0"
    base = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert (base["N m/rad"].kg, base["N m/rad"].m, base["N m/rad"].s,
            base["N m/rad"].rad) == (1, 2, -2, -1)
    # arrays: structured names counting from 1, their C member in words
    loop, fx, ex = fmus["pid"]
    md = fmpy.read_model_description(str(fx.path))
    by = {v.name: v for v in md.modelVariables}
    assert "feedforward_D[1]" in by and "feedforward_D[20]" in by
    assert "C member feedforward_D[0]" in by["feedforward_D[1]"].description
    assert by["T_max"].start == "INF"     # no limit: xs:double infinity
    assert by["Kp_pid"].unit == "N m/rad" and by["pid_T_m"].unit == "N m"


def test_the_same_sources_give_the_same_fmu(fmus, tmp_path):
    loop, fx, _ = fmus["pid"]
    again = export_fmu(loop, TS, tmp_path / "pid.fmu")
    assert again.guid == fx.guid
    assert again.path.read_bytes() == fx.path.read_bytes()
    # the default modelIdentifier: the file name, made a C identifier
    other = export_fmu(tm.pid_loop(drive=tm.DriveSpec(Ts=2 * TS)),
                       path=tmp_path / "2 pid-v.fmu")
    assert other.model_identifier == "_2_pid_v" and other.guid != fx.guid
    assert "binaries/linux64/_2_pid_v.so" in zipfile.ZipFile(
        other.path).namelist()


# ------------------------------------------------------- stepped by fmpy
def test_the_fmu_steps_as_the_c_controller_to_the_bit(fmus):
    loop, fx, ex = fmus["pid"]
    U = _recorded_inputs(loop, ex)
    assert U.shape == (500, len(ex.inputs)) and np.ptp(U[:, 0]) > 0
    fmu, md, ins, outs = _slave(fx.path)
    c = CController(ex)
    ref, got = [], []
    for k, u in enumerate(U):
        fmu.setReal(ins, u.tolist())
        fmu.doStep(k * TS, TS)
        got.append(fmu.getReal(outs))
        ref.append(c.step(u))
    ref, got = np.array(ref), np.array(got)
    assert np.abs(ref).max() > 1.0            # it did something
    assert np.array_equal(ref, got)
    # variable communication steps: the samples k Ts in [tc, tc + h), each
    # on the inputs set before the call; outputs held between samples
    fmu.reset()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    c.reset()
    assert fmu.getReal(outs) == [0.0] * len(outs)     # before any sample
    tc, k, n = 0.0, 0, 0
    for h in (0.4, 0.4, 0.4, 2.5, 1.0, 0.3, 3.7, 1.2) * 4:
        u = U[n % len(U)]
        n += 1
        fmu.setReal(ins, u.tolist())
        fmu.doStep(tc, h * TS)
        tc += h * TS
        while k * TS < tc - 1e-9 * TS:           # the samples taken
            y = c.step(u)
            k += 1
        assert k >= 1 and np.array_equal(fmu.getReal(outs), y)
    assert fmu.getRealStatus(2) == tc         # fmi2LastSuccessfulTime
    # an FMU state restores everything (the inputs too); a serialised one
    # as well
    fmu.setReal(ins, U[7].tolist())
    state = fmu.getFMUstate()
    raw = fmu.serializeFMUstate(state)
    fmu.doStep(tc, TS)
    first = fmu.getReal(outs)
    fmu.setReal(ins, U[8].tolist())
    fmu.doStep(tc + TS, TS)
    assert fmu.getReal(outs) != first
    fmu.setFMUstate(fmu.deSerializeFMUstate(raw))
    fmu.doStep(tc, TS)
    assert fmu.getReal(outs) == first
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()


def test_the_fmu_in_the_loop_is_the_software_in_the_loop_run(fmus):
    # the FMU stepped by fmpy against the toolbox's plant: the plant's
    # states and every signal are the SIL run's (the C by ctypes), bits
    loop, fx, _ = fmus["smc"]
    sc = dataclasses.replace(tm.scenario("ks22"), t_final=0.05)
    ref = tm.simulate(sil_loop(loop), sc, engine="python")
    floop = fmu_loop(loop, fx.path)
    res = tm.simulate(floop, sc, engine="python")
    plant = [i for i, n in enumerate(ref.state_labels)
             if n.startswith("plant_")]
    assert len(plant) == 4
    assert [res.state_labels[i] for i in plant] == \
        [ref.state_labels[i] for i in plant]
    assert np.abs(ref.states[plant]).max() > 0.01
    assert np.array_equal(ref.states[plant], res.states[plant])
    assert res.output_labels == ref.output_labels
    assert np.array_equal(ref.outputs, res.outputs)
    # a second run starts the FMU afresh
    again = tm.simulate(floop, sc, engine="python")
    assert np.array_equal(again.outputs, res.outputs)
    import pickle
    block = next(b for b in floop.syslist if b.name == "fmu_controller")
    with pytest.raises(TypeError, match="FMU instance"):
        pickle.dumps(block)


def test_the_fmu_rebuilds_from_its_sources(fmus, tmp_path):
    fmpy = _fmpy()
    loop, fx, ex = fmus["pid"]
    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(fx.path) as zf:
        zf.extractall(unzipped)
    binary = unzipped / "binaries" / fx.platform / "pid.so"
    md = fmpy.read_model_description(str(unzipped))
    files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    # plain cc of the listed SourceFiles, warning free under the export's
    # flags
    binary.unlink()
    src = unzipped / "sources"
    res = subprocess.run(["cc", *C_FLAGS, "-shared", "-fPIC", "-I", str(src),
                          *(str(src / f) for f in files), "-o", str(binary),
                          "-lm"], capture_output=True, text=True)
    assert res.returncode == 0 and res.stderr == "", res.stderr
    U = np.random.default_rng(0).normal(size=(50, len(ex.inputs)))

    def run(path):
        fmu, _, ins, outs = _slave(path, "rebuilt")
        ys = []
        for k, u in enumerate(U):
            fmu.setReal(ins, u.tolist())
            fmu.doStep(k * TS, TS)
            ys.append(fmu.getReal(outs))
        fmu.terminate()
        fmu.freeInstance()
        return np.array(ys)
    ref = run(fx.path)
    assert np.array_equal(run(unzipped), ref)
    # fmpy's own build (CMake) of the same SourceFiles
    if shutil.which("cmake"):
        from fmpy.build import build_platform_binary
        binary.unlink()
        build_platform_binary(str(unzipped))
        assert binary.exists()
        np.testing.assert_array_equal(run(unzipped), ref)


# ---------------------------------------------------------------- refusals
def test_bad_exports_name_the_culprit(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="no sampled controller block"):
        export_fmu(tm.smc_loop(), path=tmp_path / "a.fmu")
    with pytest.raises(ValueError, match="give the loop, not its name"):
        export_fmu("pid", TS, path=tmp_path / "a.fmu")
    pid = tm.pid_loop(drive=tm.DriveSpec(Ts=TS))
    with pytest.raises(ValueError, match="is not the loop's sample period"):
        export_fmu(tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3)), 2e-3, tmp_path / "a.fmu")
    with pytest.raises(ValueError, match="prefix = '1abc' is not a C"):
        export_fmu(pid, TS, tmp_path / "a.fmu", prefix="1abc")
    with pytest.raises(ValueError, match="names an FMI header"):
        export_fmu(pid, TS, tmp_path / "a.fmu", prefix="fmi2Functions")
    # the target: a folder, a FIFO, a missing folder, a file as folder
    (tmp_path / "dir.fmu").mkdir()
    with pytest.raises(ValueError, match="dir.fmu: is a directory"):
        export_fmu(pid, TS, tmp_path / "dir.fmu")
    os.mkfifo(tmp_path / "fifo.fmu")
    with pytest.raises(ValueError, match="fifo.fmu: is not a regular file"):
        export_fmu(pid, TS, tmp_path / "fifo.fmu")
    with pytest.raises(ValueError, match="does not exist"):
        export_fmu(pid, TS, tmp_path / "missing" / "a.fmu")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="Nothing was written"):
        export_fmu(pid, TS, tmp_path / "file" / "a.fmu")
    # no C compiler
    keep = tmp_path / "keep.fmu"
    keep.write_bytes(b"an earlier FMU")
    monkeypatch.setattr("twomass_ctrl.core.fmu.shutil.which", lambda name: None)
    with pytest.raises(ValueError, match="needs a C compiler"):
        export_fmu(pid, TS, keep)
    monkeypatch.undo()
    # nothing already written is lost by a refused export
    with pytest.raises(ValueError):
        export_fmu(tm.smc_loop(), path=keep)
    assert keep.read_bytes() == b"an earlier FMU"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "dir.fmu", "fifo.fmu", "file", "keep.fmu"]


def test_an_fmu_refuses_bad_calls_with_a_message(fmus, capsys):
    loop, fx, ex = fmus["pid"]
    fmu, md, ins, outs = _slave(fx.path)
    from fmpy.fmi1 import FMICallException
    capsys.readouterr()
    with pytest.raises(FMICallException):
        fmu.setReal([outs[0]], [1.0])
    assert "is an output" in capsys.readouterr().out
    fmu.reset()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fixed = next(v for v in md.modelVariables if v.variability == "fixed")
    with pytest.raises(FMICallException):
        fmu.setReal([fixed.valueReference], [2.0])
    assert "is a fixed parameter" in capsys.readouterr().out
    fmu.reset()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, TS)
    with pytest.raises(FMICallException):
        fmu.doStep(5 * TS, TS)           # not where the last step ended
    assert "a step starts where the previous one ended" in \
        capsys.readouterr().out
    with pytest.raises(FMICallException):
        fmu.getReal([10_000])
    assert "value reference 10000 is no variable" in capsys.readouterr().out
    fmu.freeInstance()


def test_fmu_loop_refuses_an_fmu_of_another_loop(fmus, monkeypatch):
    _fmpy()
    _, pid, _ = fmus["pid"]
    smc, _, _ = fmus["smc"]
    with pytest.raises(ValueError, match="lacks the outputs"):
        fmu_loop(smc, pid.path)
    with pytest.raises(ValueError, match="samples at stepSize"):
        fmu_loop(tm.pid_loop(drive=tm.DriveSpec(Ts=2 * TS)), pid.path)
    with pytest.raises(ValueError, match="no sampled controller"):
        fmu_loop(tm.pid_loop(), pid.path)
    with pytest.raises(ValueError, match="'nope' is no parameter"):
        fmu_loop(tm.pid_loop(drive=tm.DriveSpec(Ts=TS)), pid.path,
                 parameters={"nope": 1.0})
    # parameters are set at every start: a 2 N m torque limit holds
    ctl = next(b for b in fmu_loop(tm.pid_loop(drive=tm.DriveSpec(Ts=TS)), pid.path,
                                   parameters={"T_max": 2.0}).syslist
               if b.name == "fmu_controller").fmu_controller
    u = np.zeros(len(ctl.in_vrs))
    u[0] = 10.0                                   # theta_ref: 10 rad away
    x, y = ctl(0.0, np.zeros(1 + ctl.nwords), u)
    assert x[0] == 1.0 and abs(y[-1]) == 2.0      # pid_T_m at the limit
    assert np.array_equal(ctl(0.0, np.zeros(1 + ctl.nwords), u)[1], y)
    x2, y2 = ctl(TS, x, u)                       # from the state it wrote
    assert abs(y2[-1]) == 2.0 and not np.array_equal(x2, x)
    import builtins
    real_import = builtins.__import__

    def no_fmpy(name, *args, **kwargs):
        if name.startswith("fmpy"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", no_fmpy)
    with pytest.raises(ImportError, match="pip install fmpy"):
        fmu_loop(tm.pid_loop(drive=tm.DriveSpec(Ts=TS)), pid.path)


def test_the_cli_exports_an_fmu_and_refuses_mistakes(tmp_path, capsys):
    from fmpy.validation import validate_fmu

    from twomass_ctrl.cli import main
    _fmpy()
    out = tmp_path / "drive.fmu"
    assert main(["export-fmu", "--controller", "pid", "--Ts", "1e-4",
                 "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "modelIdentifier drive" in said and str(out) in said
    assert validate_fmu(str(out)) == []
    for argv, message in (
            (["--prefix", "bad-name", "--out", str(out)],
             "is not a C identifier"),
            (["--out", str(tmp_path)], "is a directory"),
            (["--out", str(tmp_path / "no" / "x.fmu")], "does not exist"),
            (["--controller", "pid", "--gains", "tuned",
              "--out", str(out)], "gains")):
        assert main(["export-fmu", "--Ts", "1e-4", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
        assert err[0].startswith("twomass-ctrl export-fmu: error:")
    assert validate_fmu(str(out)) == []      # the first FMU is intact


def test_the_fmu_has_the_loops_structure(fmus):
    # one input per signal the sampled blocks read from outside, one output
    # per block output: the export's members, in value-reference order
    loop, fx, ex = fmus["smc"]
    s = LoopStructure.of(loop)
    n_out = sum(leaf.noutputs for leaf in s.leaves
                if isinstance(leaf, SampledSystem))
    assert len(fx.names("output")) == n_out == len(ex.outputs)
    assert [v.value_reference for v in fx.variables] == \
        list(range(len(fx.variables)))
