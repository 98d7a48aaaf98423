"""The catalogue of bad input and faults: each class, its exact outcome.

One test per class of the reliability review (a silent wrong answer, a
crash, a lost or damaged file, a security hole, a vague error), asserting
the error type, the culprit named in the message, files left untouched and
the CLI's exit code. ``test_properties.py`` adds property-based tests.
"""

import concurrent.futures
import os
import re
import stat
import subprocess
import sys
import textwrap
import warnings

import control as ct
import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.cli import main
from twomass_ctrl.core.blocks import BlockSystem, Kernel, jit
from twomass_ctrl.core.engine import CacheWarning, EngineError, flatten
from twomass_ctrl.core.engine import cache as cache_module
from twomass_ctrl.core.files import atomic_write, output_folder
from twomass_ctrl.run import metrics

SHORT = tm.scenario("ks22", t_final=0.05)


def _exit(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


# ------------------------------------------------------ silent wrong answers
def _python_block_loop():
    # a plain nlsys block (python engine only) whose output depends on a
    # param of its own: delta_l_hat = gain_x * theta_l
    est = ct.nlsys(None, lambda t, x, u, params: [params["gain_x"] * u[0]],
                   inputs=["theta_l"], outputs=["delta_l_hat"],
                   params={"gain_x": 0.0}, name="py_estimator")
    return tm.smc_loop(estimator=est)


def test_python_engine_is_thread_safe():
    loop = _python_block_loop()
    ks = [21.0, 25.0, 29.0, 33.0]
    with pytest.warns(UserWarning, match="py_estimator"):
        alone = {k: tm.simulate(loop, SHORT, params={"K_s": k})
                 for k in ks}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with concurrent.futures.ThreadPoolExecutor(4) as pool:
            together = dict(zip(ks, pool.map(
                lambda k: tm.simulate(loop, SHORT, params={"K_s": k}), ks)))
    for k in ks:
        assert together[k].params["K_s"] == k
        np.testing.assert_array_equal(together[k].outputs,
                                      alone[k].outputs)


def test_a_plain_blocks_own_param_is_accepted():
    with pytest.warns(UserWarning, match="py_estimator"):
        r = tm.simulate(_python_block_loop(), SHORT,
                        params={"gain_x": 2.0})
    np.testing.assert_allclose(r.outputs["delta_l_hat"],
                               2.0 * r.outputs["theta_l"])


@pytest.mark.parametrize("bad, match", [
    ({"K_s": True}, r"'K_s' = True is not a number"),
    ({"K_s": "22"}, r"'K_s' = '22' is not a number"),
    ({"T_max": True}, r"'T_max' = True is not a number"),
])
def test_bools_and_strings_are_not_numbers(paper_loop, bad, match):
    with pytest.raises(ValueError, match=match):
        tm.simulate(paper_loop, SHORT, params=bad)


@pytest.mark.parametrize("kwargs, match", [
    ({"t_final": True}, r"t_final = True must be a finite number > 0"),
    ({"dt": "0.001"}, r"dt = '0.001' must be a finite number > 0"),
])
def test_scenario_numbers(kwargs, match):
    with pytest.raises(ValueError, match=match):
        tm.scenario("ks22", **kwargs)
    # numpy numbers are numbers
    assert tm.scenario("ks22", t_final=np.int64(1)).t_final == 1.0


def test_x0_of_the_wrong_shape_is_refused(paper_loop):
    with pytest.raises(ValueError, match=r"x0 must be a 1-D array .* shape "
                       r"\(2, 5\)"):
        tm.simulate(paper_loop, SHORT, x0=np.zeros((2, 5)))


def test_a_dropped_load_torque_is_refused():
    blocks = [tm.plant(), tm.upper_smc(), tm.lower_smc(), tm.smpe(),
              tm.smd(2, "u_l", "u_l_dot_hat"),
              tm.smd(3, "u_l_dot_hat", "u_l_ddot_hat")]
    inputs = ["theta_ref", "theta_ref_dot", "theta_ref_ddot"]   # no T_L
    loop = ct.interconnect(blocks, inplist=inputs, inputs=inputs,
                           outlist=["theta_l"], outputs=["theta_l"],
                           check_unused=False)
    with pytest.raises(ValueError, match=r"plant\.T_L of .* connected to "
                       r"nothing, so scenario 'ks22''s T_L would be "
                       "dropped"):
        tm.simulate(loop, SHORT)


def test_a_singular_algebraic_loop_is_refused_on_both_engines():
    g1 = ct.ss([], [], [], [[1.0]], inputs="a", outputs="b", name="g_one")
    g2 = ct.ss([], [], [], [[1.0]], inputs="b", outputs="a", name="g_two")
    out = ct.ss([], [], [], [[1.0, 1.0]], inputs=["a", "T_L"],
                outputs="theta_l", name="out")
    loop = ct.interconnect([g1, g2, out], inplist=["T_L"], inputs=["T_L"],
                           outlist=["theta_l"], outputs=["theta_l"],
                           check_unused=False)
    for engine in ("python", "compiled"):
        with pytest.raises(EngineError, match="algebraic loop .*g_one, "
                           "g_two"):
            tm.simulate(loop, SHORT, engine=engine)


def test_metrics_refuse_nan():
    t = np.linspace(0, 1, 11)
    x = np.zeros(11)
    x[4] = np.nan
    for fn in (metrics.iae, metrics.rms, metrics.peak,
               metrics.total_variation, metrics.high_frequency_fraction):
        with pytest.raises(ValueError, match=r"not finite .* t = 0\.4 s"):
            fn(t, x)
    with pytest.raises(ValueError, match="not finite"):
        metrics.settling_time(t, x, 1e-3)


def test_helper_edit_in_another_module_is_seen_by_a_new_process(tmp_path):
    # a user kernel in one module calls a jit helper in another; editing
    # the helper must change the result in a fresh process (numba alone
    # keys the kernel's cache by the kernel's own file)
    (tmp_path / "helper_mod.py").write_text(textwrap.dedent("""
        import twomass_ctrl as tm
        @tm.core.blocks.jit
        def gain():
            return 2.0
    """))
    (tmp_path / "kernel_mod.py").write_text(textwrap.dedent("""
        from twomass_ctrl.core.blocks import BlockSystem, Kernel, jit
        from helper_mod import gain
        @jit
        def out(t, x, u, y):
            y[0] = gain() * u[0]
        def block():
            return BlockSystem(Kernel(output=out), params={},
                                  param_specs={}, inputs=["theta_ref"],
                                  outputs=["y"], name="scaled")
    """))
    code = ("import twomass_ctrl as tm, kernel_mod\n"
            "sc = tm.scenario('ks22', t_final=0.25)\n"
            "for e in ('python', 'compiled'):\n"
            "    r = tm.simulate(kernel_mod.block(), sc, engine=e)\n"
            "    print(e, r.outputs['y'][-1])\n")
    # numba's cache of the two modules is new whatever NUMBA_CACHE_DIR is
    # (it is kept by the source file's folder, tmp_path); the toolbox's
    # own kernels and solver load from the suite's cache
    env = {**os.environ, "PYTHONPATH": str(tmp_path),
           "TWOMASS_CTRL_CACHE": str(tmp_path / "cache")}

    def run():
        res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path,
                             env=env, capture_output=True, text=True)
        assert res.returncode == 0, res.stderr[-2000:]
        return {ln.split()[0]: float(ln.split()[1])
                for ln in res.stdout.splitlines()}
    assert run() == {"python": 2.0, "compiled": 2.0}      # sin(pi/2) = 1
    helper = tmp_path / "helper_mod.py"
    helper.write_text(helper.read_text().replace("2.0", "3.0"))
    assert run() == {"python": 3.0, "compiled": 3.0}


def test_cli_refuses_options_a_controller_does_not_take(tmp_path, capsys):
    out = tmp_path / "x.csv"
    for argv, match in (
            (["--controller", "pid", "--gains", "bogus"],
             "gains apply to controller 'smc' only"),
            (["--controller", "smc", "--feedforward", "off"],
             "feedforward applies to the baselines")):
        assert _exit(["simulate", *argv, "--csv", str(out)]) == 2
        assert match in capsys.readouterr().err
    assert not out.exists()


# ------------------------------------------------------------------ crashes
@jit
def _double_output(t, x, u, y):
    y[0] = 2.0 * u[0]


def test_a_loop_without_states_runs_on_the_compiled_engine():
    block = BlockSystem(Kernel(output=_double_output), params={},
                           param_specs={}, inputs=["theta_ref"],
                           outputs=["y"], name="double")
    r = tm.simulate(block, SHORT, engine="compiled")
    np.testing.assert_allclose(r.outputs["y"],
                               2 * np.sin(2 * np.pi * r.time), atol=1e-12)


def test_a_run_too_long_for_memory_is_refused_before_allocating(capsys,
                                                                tmp_path):
    sc = tm.scenario("ks22", t_final=19000.0)
    with pytest.raises(ValueError, match=r"19000001 output points would "
                       r"need .* MB of solver storage"):
        tm.simulate(tm.smc_loop(), sc)
    assert _exit(["simulate", "--t-final", "19000", "--csv",
                  str(tmp_path / "x.csv")]) == 2
    assert "solver storage" in capsys.readouterr().err


def test_a_damaged_kernel_cache_index_is_reset(tmp_path):
    # an emptied .nbi of a kernel: the next process warns and recompiles
    # (the kernel is built at import: the warning goes to stderr); the
    # plant's derivative alone calls the damaged kernel (a whole loop
    # would compile every other kernel into the new cache too)
    code = ("import twomass_ctrl as tm\n"
            "dx = tm.plant().dynamics(0.0, [0.1, 0.2, 0.3, 0.4], "
            "[1.0, 0.5])\n"
            "print(repr(float(dx[3])))\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
           "TWOMASS_CTRL_CACHE": str(tmp_path / "cache")}
    first = subprocess.run([sys.executable, "-c", code], env=env,
                           capture_output=True, text=True)
    assert first.returncode == 0, first.stderr[-2000:]
    index = [p for p in (tmp_path / "numba").rglob("*.nbi")
             if "_plant_update" in p.name]
    assert index
    index[0].write_bytes(b"")
    second = subprocess.run([sys.executable, "-c", code], env=env,
                            capture_output=True, text=True)
    assert second.returncode == 0, second.stderr[-2000:]
    assert "'_plant_update' could not be read (damaged)" in second.stderr
    assert float(second.stdout) == float(first.stdout)


def test_a_kernel_module_that_is_not_an_identifier(tmp_path):
    (tmp_path / "my-kernels.py").write_text(textwrap.dedent("""
        import twomass_ctrl as tm
        @tm.core.blocks.jit
        def out(t, x, u, y):
            y[0] = u[0]
    """))
    code = textwrap.dedent("""
        import importlib.util, sys, warnings, twomass_ctrl as tm
        spec = importlib.util.spec_from_file_location("my-kernels",
                                                      "my-kernels.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules["my-kernels"] = mod
        spec.loader.exec_module(mod)
        from twomass_ctrl.core.blocks import BlockSystem, Kernel
        blk = BlockSystem(Kernel(output=mod.out), params={},
                             param_specs={}, inputs=["theta_ref"],
                             outputs=["y"], name="b")
        sc = tm.scenario("ks22", t_final=0.01)
        try:
            tm.simulate(blk, sc, engine="compiled")
        except tm.core.engine.EngineError as err:
            print("ERR", err)
        with warnings.catch_warnings(record=True):
            warnings.simplefilter("always")
            print("AUTO", tm.simulate(blk, sc).outputs["y"][-1] > 0)
    """)
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path,
                         capture_output=True, text=True,
                         env={**os.environ,
                              "TWOMASS_CTRL_CACHE": str(tmp_path / "c")})
    assert res.returncode == 0, res.stderr[-2000:]
    assert "ERR module of kernel 'out' of block 'b' 'my-kernels' is not a " \
        "dotted Python identifier" in res.stdout
    assert "AUTO True" in res.stdout


def test_ctrl_c_is_one_line_and_exit_130(monkeypatch, capsys, tmp_path):
    from twomass_ctrl.studies import drive_report

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    # the default report is the drive's: its runs are drive_report's compare
    monkeypatch.setattr(drive_report, "compare", interrupted)
    assert main(["report", "--out", str(tmp_path / "r")]) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "interrupted" in err
    assert "Traceback" not in err and not (tmp_path / "r").exists()


# ------------------------------------------------------- lost or damaged files
@pytest.fixture(scope="module")
def short_run():
    return tm.simulate(tm.smc_loop(), tm.scenario("ks22", t_final=0.01))


def test_csv_onto_a_fifo_or_device_is_refused(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for target in (fifo, "/dev/null"):
        assert _exit(["simulate", "--t-final", "0.01", "--csv",
                      str(target)]) == 2
        assert "is not a regular file" in capsys.readouterr().err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_csv_keeps_mode_follows_symlinks_and_hard_links(tmp_path, capsys,
                                                        short_run):
    target = tmp_path / "data.csv"
    target.write_text("old\n")
    os.chmod(target, 0o644)
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    atomic_write(link, "new\n")
    assert link.is_symlink() and target.read_text() == "new\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    hard = tmp_path / "hard.csv"
    os.link(target, hard)
    with pytest.raises(ValueError, match="has 2 hard links"):
        atomic_write(target, "newer\n")
    assert hard.read_text() == "new\n"


def test_a_new_file_gets_the_umask(tmp_path, short_run):
    old = os.umask(0o027)
    try:
        from twomass_ctrl.cli import write_csv
        write_csv(tmp_path / "u.csv", short_run)
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "u.csv").stat().st_mode) == 0o640


def test_report_folder_is_switched_whole(tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "report.html").write_text("old report")
    with pytest.raises(RuntimeError, match="killed"):
        with output_folder(out, lambda n: n == "report.html") as stage:
            (stage / "report.html").write_text("half")
            raise RuntimeError("killed")
    assert (out / "report.html").read_text() == "old report"
    assert [p.name for p in tmp_path.iterdir()] == ["rep"]
    with output_folder(out, lambda n: n == "report.html") as stage:
        (stage / "report.html").write_text("new report")
    assert (out / "report.html").read_text() == "new report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    # a folder with the user's own files in it is never replaced
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"holds files .* \(notes\.txt\)"):
        with output_folder(out, lambda n: n == "report.html"):
            pass
    assert (out / "notes.txt").read_text() == "mine"


_KILLED = textwrap.dedent("""
    import os, signal, sys
    from twomass_ctrl.core.files import atomic_write, output_folder
    folder, kind = sys.argv[1], sys.argv[2]

    def die(fh=None):
        if fh is not None:
            fh.write("half a file")
            fh.flush()
        os.kill(os.getpid(), signal.SIGKILL)

    if kind == "file":
        atomic_write(os.path.join(folder, "data.csv"), die)
    else:
        with output_folder(os.path.join(folder, "rep"),
                           lambda n: n == "report.html") as stage:
            open(os.path.join(stage, "report.html"), "w").write("half")
            die()
""")


def test_leftovers_only_of_the_toolbox_are_removed(tmp_path):
    """A user's look-alikes in an output's parent survive; what a killed
    run of the toolbox left there (registered, its process gone) goes."""
    import signal
    import time
    par = tmp_path / "par"
    par.mkdir()
    draft = par / ".draft.tmp"
    draft.write_text("the user's draft")
    old = time.time() - 7200
    os.utime(draft, (old, old))
    twin = par / ".twomass_ctrl-out-999999999-abc"
    twin.mkdir()
    (twin / "notes.txt").write_text("mine")
    twin_tmp = par / ".data.csv.x1y2.tmp"
    twin_tmp.write_text("mine too")
    os.utime(twin_tmp, (old, old))
    for kind in ("folder", "file"):
        proc = subprocess.run([sys.executable, "-c", _KILLED, str(par),
                               kind], capture_output=True, timeout=120)
        assert proc.returncode == -signal.SIGKILL, proc.stderr
    mine = {".draft.tmp", twin.name, twin_tmp.name}
    left = {p.name for p in par.iterdir()} - mine
    # the killed runs' temporary file and staging folder
    assert len(left) == 2, left
    with output_folder(par / "out", lambda n: n == "report.html") as stage:
        (stage / "report.html").write_text("new report")
    assert {p.name for p in par.iterdir()} == mine | {"out"}
    assert draft.read_text() == "the user's draft"
    assert (twin / "notes.txt").read_text() == "mine"
    assert twin_tmp.read_text() == "mine too"


def test_reproduce_on_a_full_disk_leaves_the_old_figures(tmp_path,
                                                         monkeypatch):
    import matplotlib.figure

    from twomass_ctrl.studies import reproduce as rp
    out = tmp_path / "repro"
    out.mkdir()
    (out / "fig04.png").write_bytes(b"old figure")
    calls = []

    def full_disk(self, path, **kw):
        calls.append(path)
        if len(calls) > 3:
            raise OSError(28, "No space left on device", str(path))
        with open(path, "wb") as fh:
            fh.write(b"x")
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", full_disk)
    monkeypatch.setattr(rp, "CLAIM_SCENARIOS", ("ks22",))
    monkeypatch.setitem(rp.FIGURES, 16, ("ks22", *rp.FIGURES[16][1:]))
    monkeypatch.setitem(rp.FIGURES, 12, ("ks22", *rp.FIGURES[12][1:]))
    monkeypatch.setitem(rp.FIGURES, 13, ("ks22", *rp.FIGURES[13][1:]))
    monkeypatch.setitem(rp.FIGURES, 14, ("ks22", *rp.FIGURES[14][1:]))
    monkeypatch.setitem(rp.FIGURES, 15, ("ks22", *rp.FIGURES[15][1:]))
    with pytest.raises(OSError, match="No space left"):
        rp.reproduce(out, presets=("paper",), sign_horizon=0)
    assert (out / "fig04.png").read_bytes() == b"old figure"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["repro"]


def test_report_out_below_a_file_fails_before_any_run(tmp_path, capsys,
                                                      monkeypatch):
    from twomass_ctrl import cli
    from twomass_ctrl.studies import drive_report
    for where in (cli, drive_report):
        monkeypatch.setattr(where, "compare", lambda *a, **k: pytest.fail(
            "ran the comparison"))
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["report", "--out", str(f / "sub")]) == 2
    assert "is not a folder" in capsys.readouterr().err


# ----------------------------------------------------------------- security
def test_cache_is_private_whatever_the_umask(tmp_path, monkeypatch):
    monkeypatch.setenv("TWOMASS_CTRL_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(cache_module, "_MODULES", {})   # as a new process
    old = os.umask(0)
    try:
        flatten(tm.smc_loop(name="umask_loop"))
    finally:
        os.umask(old)
    loops = tmp_path / "cache" / "loops"
    assert stat.S_IMODE(loops.stat().st_mode) == 0o700
    for f in loops.glob("loop_*.py"):
        assert stat.S_IMODE(f.stat().st_mode) == 0o600


def test_a_cache_writable_by_others_is_not_used(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    (shared / "loops").mkdir(parents=True)
    os.chmod(shared, 0o777)
    planted = shared / "loops" / "planted.py"
    planted.write_text("raise SystemExit('ran planted code')\n")
    monkeypatch.setenv("TWOMASS_CTRL_CACHE", str(shared))
    # as a new process would: no module of this code imported yet (loops
    # of one structure share theirs, whatever their names)
    monkeypatch.setattr(cache_module, "_MODULES", {})
    with pytest.warns(CacheWarning, match="writable by group or others"):
        flat = flatten(tm.smc_loop(name="shared_loop"))
    assert str(shared) not in flat.module.__file__
    r = tm.simulate(flat, SHORT, engine="python")
    assert np.all(np.isfinite(r.outputs["theta_l"]))


def test_a_qualname_with_code_in_it_never_reaches_the_source():
    @jit
    def sneaky(t, x, u, y):
        y[0] = u[0]
    sneaky.py_func.__qualname__ = "sneaky\nimport os; os.system('echo x')"
    sneaky.py_func.__module__ = __name__
    blk = BlockSystem(Kernel(output=sneaky), params={},
                         param_specs={}, inputs=["theta_ref"],
                         outputs=["y"], name="sneaky")
    with pytest.raises(EngineError, match="is not an Python identifier"
                       "|cannot be imported|not a.*identifier"):
        flatten(blk)


# ------------------------------------------------------------- vague errors
@pytest.mark.parametrize("call, exc, match", [
    (lambda: tm.simulate(tm.smc_loop(), SHORT, params=[("K_s", 22)]),
     ValueError, r"params must be a dict"),
    (lambda: tm.smc_loop(gains=None), ValueError,
     r"gains = None must be a preset name"),
    (lambda: tm.simulate(None, SHORT), ValueError,
     r"loop must be a python-control input/output system \(got NoneType\)"),
    (lambda: tm.simulate(tm.smc_loop(), None), ValueError,
     r"scenario must be a Scenario or the name"),
    (lambda: Kernel(output=None), ValueError,
     r"Kernel\(output=None\): give the compiled output function"),
    (lambda: Kernel(output=lambda t, x, u, y: None), ValueError,
     r"is not compiled: decorate it with twomass_ctrl.core.blocks.jit"),
    (lambda: tm.simulate(tm.smc_loop(), SHORT, max_steps=0), ValueError,
     r"max_steps = 0 must be an integer > 0"),
])
def test_vague_errors_name_the_culprit(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_step_limit_is_named_on_both_engines(paper_loop, engine):
    with pytest.raises(tm.SimulationError, match="step limit reached"):
        tm.simulate(paper_loop, SHORT, engine=engine, max_steps=5)


def test_an_nlsys_algebraic_loop_names_its_blocks():
    a = ct.nlsys(None, lambda t, x, u, p: [0.5 * u[0] + 1.0], inputs=["b"],
                 outputs=["a"], name="nl_a")
    b = ct.nlsys(None, lambda t, x, u, p: [0.5 * u[0]], inputs=["a"],
                 outputs=["b"], name="nl_b")
    out = ct.ss([], [], [], [[1.0, 1.0]], inputs=["a", "T_L"],
                outputs=["theta_l"], name="out")
    loop = ct.interconnect([a, b, out], inplist=["T_L"], inputs=["T_L"],
                           outlist=["theta_l"], outputs=["theta_l"],
                           check_unused=False)
    with pytest.raises(EngineError, match="algebraic loop .*nl_a, nl_b"):
        tm.simulate(loop, SHORT, engine="python")


def test_an_unusable_cache_folder_is_named(tmp_path, monkeypatch):
    f = tmp_path / "a_file"
    f.write_text("x")
    monkeypatch.setenv("TWOMASS_CTRL_CACHE", str(f))
    monkeypatch.setattr(cache_module, "_MODULES", {})   # as a new process
    with pytest.warns(CacheWarning, match=r"twomass_ctrl cache .*a_file"
                      r"/loops not used"):
        r = tm.simulate(tm.smc_loop(name="file_cache_loop"), SHORT)
    assert np.all(np.isfinite(r.outputs["theta_l"]))


def test_batch_errors_name_the_entry(paper_loop):
    plist = [{"K_s": 22.0}, {"K_s": -1.0}, {"K_S": 3.0}]
    with pytest.raises(ValueError, match=r"params_list\[1\]: parameter "
                       "'K_s' = -1 is out of range"):
        tm.simulate_batch(paper_loop, SHORT, plist)
    res = tm.simulate_batch(paper_loop, SHORT, plist, errors="return")
    assert isinstance(res[0], ct.TimeResponseData)
    assert isinstance(res[1], ValueError) and "params_list[1]" in str(res[1])
    assert isinstance(res[2], ValueError) and "'K_S'" in str(res[2])


# ------------------------------------------- true error, failed-run warnings
def test_tracking_metrics_read_the_true_load_error_under_encoders():
    """With encoders the loop's e_l is the quantised, held measurement;
    every metric and requirement reads theta_l - theta_ref instead."""
    from twomass_ctrl.run import requirements
    loop = tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3, encoder_counts=256))
    r = tm.simulate(loop, tm.scenario("ks22", t_final=2.5))
    true = r.outputs["theta_l"] - r.outputs["theta_ref"]
    measured = r.outputs["e_l"]
    # 256 counts: a count is 2 pi / 256 = 0.025 rad, so the two differ
    assert np.max(np.abs(true - measured)) > 1e-3
    np.testing.assert_array_equal(metrics.load_error(r), true)
    s = metrics.summary(r, ["RMS e_l", "max|e_l| t>=2s", "IAE"])
    sel = r.time >= 2.0
    assert s["max|e_l| t>=2s"] == np.max(np.abs(true[sel]))
    assert s["RMS e_l"] == metrics.rms(r.time, true)
    assert s["IAE"] != metrics.iae(r.time, measured)
    req = next(q for q in requirements.REQUIREMENTS if q.key == "tracking")
    m = requirements.settled_mask(r.time, ())
    assert req.measure(r, (), np.inf) == np.max(np.abs(true[m]))


def test_the_run_warnings_rule_on_signals_by_hand():
    """The load is lost beyond twice the reference's swing after 0.3 s;
    the torque at its limit more than half the time is said too."""
    class Run:
        time = np.linspace(0.0, 2.0, 2001)
        output_labels = ["theta_l", "theta_ref", "T_m"]

        def __init__(self, theta_l, T_m):
            ref = np.sin(2 * np.pi * self.time)            # swing 2 rad
            self.outputs = {"theta_l": theta_l(self.time, ref),
                            "theta_ref": ref, "T_m": T_m(self.time)}
    calm = lambda t: 10.0 * np.sin(t)
    follows = Run(lambda t, ref: ref + 0.1, calm)
    assert metrics.run_warnings(follows, 30.0) == []
    # a step-like transient of one swing is not a loss; a runaway is
    assert metrics.run_warnings(Run(lambda t, ref: ref + 2.0 * (t < 1),
                                    calm), 30.0) == []
    runaway = Run(lambda t, ref: ref - 2.5 * t, lambda t: 0 * t + 30.0)
    (lost, limit) = metrics.run_warnings(runaway, 30.0)
    assert lost.startswith("the load is lost: max |theta_l - theta_ref| = "
                           "5 rad after 0.3 s, more than 2 x the "
                           "reference's whole swing (4 rad)")
    assert limit == "the torque is at its 30 N m limit 100 % of the time"
    # the very start is not judged (the error of a start from rest)
    early = Run(lambda t, ref: ref + 9.0 * (t < 0.3), calm)
    assert metrics.run_warnings(early, np.inf) == []


def test_a_run_at_its_torque_limit_says_so(tmp_path, capsys):
    """A torque limit below the load torque's amplitude: the run finishes,
    but the torque lives at its limit; the result, a RunWarning and the
    CLI's exit status say so."""
    from twomass_ctrl.run.simulate import RunWarning
    sc = tm.scenario("ks22", t_final=1.0)
    weak = tm.pid_loop(drive=tm.DriveSpec(T_max=0.3))   # anti-windup too
    with pytest.warns(RunWarning, match="at its 0.3 N m limit 93 %"):
        r = tm.simulate(weak, sc)
    assert len(r.warnings) == 1
    healthy = tm.simulate(tm.pid_loop(drive=tm.DriveSpec(T_max=100.0)), sc)
    assert healthy.warnings == []
    argv = ["simulate", "--controller", "pid", "--T-max", "0.3",
            "--t-final", "1", "--csv", str(tmp_path / "r.csv")]
    assert _exit(argv) == 3
    err = capsys.readouterr().err
    assert "0.3 N m limit" in err and "exit 3" in err
    assert (tmp_path / "r.csv").exists()           # the run is kept
    assert _exit([*argv, "--accept-warnings"]) == 0


@pytest.mark.parametrize("call, match", [
    (lambda: metrics.iae("abc", "def"),
     r"time must be a 1-D array of real numbers \(got str 'abc'\)"),
    (lambda: metrics.iae([0.0, 1.0], ["a", "b"]),
     r"signal must be a 1-D array of real numbers"),
    (lambda: metrics.high_frequency_fraction(np.linspace(0, 1, 101),
                                             np.ones(101), -5),
     r"f_cut = -5 Hz must be in \[0, 50\) Hz"),
    (lambda: metrics.high_frequency_fraction(np.linspace(0, 1, 101),
                                             np.ones(101), 80.0),
     r"f_cut = 80 Hz must be in \[0, 50\) Hz"),
])
def test_metric_arguments_are_named(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_an_unknown_summary_metric_is_named(short_run):
    with pytest.raises(ValueError, match=r"unknown metric\(s\) 'IAE2'; "
                       "known: IAE, ISE"):
        metrics.summary(short_run, ["IAE2"])


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_an_undriven_controller_input_is_refused(engine):
    """Without the SMPE nothing drives delta_l_hat: python-control would
    read it as 0 and the loop would run as if the estimate were zero."""
    blocks = [tm.plant(), tm.upper_smc(), tm.lower_smc(),
              tm.smd(2), tm.smd(3)]
    ins = ["theta_ref", "theta_ref_dot", "theta_ref_ddot", "T_L"]
    loop = ct.interconnect(blocks, inplist=ins, inputs=ins,
                           outlist=["plant.theta_l"], outputs=["theta_l"],
                           check_unused=False, name="no_smpe")
    with pytest.raises(ValueError, match=r"upper_smc\.delta_l_hat.* of "
                       r"'no_smpe' are driven by nothing .*tm\.smpe\(\)"):
        tm.simulate(loop, SHORT, engine=engine)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_a_collapsing_step_size_fails_cleanly_on_both_engines(paper_loop,
                                                              engine):
    """q_m = 1e15 makes the arctan a sign: from t = 0.072 s on the step
    size collapses. Radau would creep on at tiny steps (scipy's at 1e-10
    s, for hours), so both engines watch for it
    (:data:`~twomass_ctrl.core.engine.stepper.COLLAPSE_STEPS`); the
    compiled stepper's Newton, which accepts the rounding floor, creeps a
    little further before its steps are that small. The whole 5 s run:
    the longer the rest of the run, the sooner the projection gives up."""
    with pytest.raises(tm.SimulationError, match=r"t = 0\.\d+ s: step size "
                       "collapsed") as err:
        tm.simulate(paper_loop, tm.scenario("ks22"), params={"q_m": 1e15},
                    engine=engine)
    assert 0.072 <= err.value.time < 0.2


# ------------------------------------------------------------ a full disk
@pytest.fixture
def small_disk(tmp_path):
    """A 64 KiB tmpfs (root and Linux only): a disk that fills."""
    disk = tmp_path / "disk"
    disk.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k",
                           "tmpfs", str(disk)], capture_output=True)
    if proc.returncode != 0:
        pytest.skip("a tmpfs cannot be mounted here (needs root on Linux): "
                    f"{proc.stderr.decode().strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_sweep_on_a_disk_that_fills_keeps_what_ran(small_disk, tmp_path):
    """20 parts of ~2.3 kB (a 4 KiB page each) do not fit in 64 KiB: the
    write that fails names the store's file, the parts before it are
    whole, and a resume elsewhere gives the table of an uninterrupted
    sweep."""
    import shutil

    from twomass_ctrl.studies import sweeps as sw
    loop, sc = tm.pid_loop(), tm.scenario("ks22", t_final=0.3)
    space = {"K_s": sw.Uniform(21.0, 39.0)}
    kw = dict(chunk_size=2, workers=1, progress=False, metrics=["IAE"])
    with pytest.raises(OSError, match=r"sweep store part .*part-\d+-pid_loop"
                       r".* could not be written \(No space left"):
        sw.sweep(loop, sc, space, 40, store=small_disk / "s", **kw)
    kept = sw.read_store(small_disk / "s")
    assert 0 < len(kept) < 40
    assert not [p for p in os.listdir(small_disk / "s")
                if p.endswith(".tmp")]
    shutil.copytree(small_disk / "s", tmp_path / "s")
    resumed = sw.sweep(loop, sc, space, 40, store=tmp_path / "s",
                       resume=True, **kw)
    whole = sw.sweep(loop, sc, space, 40, **kw)
    assert [(r["run"], r["IAE"]) for r in resumed.rows] == \
        [(r["run"], r["IAE"]) for r in whole.rows]


def test_a_csv_on_a_full_disk_names_the_file(small_disk, tmp_path, capsys):
    (small_disk / "filler").write_bytes(b"x" * 60_000)
    target = small_disk / "run.csv"
    code = _exit(["simulate", "--controller", "pid", "--t-final", "0.5",
                  "--csv", str(target)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert f"--csv {target} could not be written (No space left" in err
    assert not target.exists()
    assert [p.name for p in small_disk.iterdir()] == ["filler"]


# ----------------------------------------- arguments checked before a run
@pytest.mark.parametrize("call, match", [
    (lambda: tm.compare(["pid"], ["ks22"], robust_K_s=[], t_final="3",
                        progress=False),
     r"t_final = '3' must be a number of seconds >= 2"),
    (lambda: tm.compare("smc", progress=False),
     r"controllers = 'smc' must be a list of names \(e\.g\. \['smc'\]\)"),
    (lambda: tm.compare(["pid"], "ks22", progress=False),
     r"scenarios = 'ks22' must be a list of scenario names"),
    (lambda: tm.compare(["pid"], robust_K_s=["abc"], progress=False),
     r"robust_K_s\[0\] = 'abc' must be a finite number > 0 N m/rad"),
    (lambda: tm.compare(["pid"], robust_K_s=30.0, progress=False),
     r"robust_K_s = 30\.0 must be a sequence of stiffnesses"),
    (lambda: tm.scenario("ks22", description=1.0),
     r"scenario 'ks22': description = 1\.0 must be text"),
])
def test_comparison_arguments_are_named(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_a_short_run_leaves_a_windowed_metric_undefined(tmp_path):
    """max |e_l| over t >= 2 s of a 1 s run is undefined: nan with the
    reason, the rest of the comparison is there."""
    res = tm.compare(["pid"], [tm.scenario("ks22", t_final=1.0)],
                     robust_K_s=[], sweep_n=0, frequency=False,
                     progress=False)
    (s,) = res.scenarios
    values = res.metrics[("pid", s)]
    assert np.isnan(values["max|e_l| t>=2s"])
    assert np.isfinite(values["IAE"])
    assert res.settings["undefined metrics"] == {
        f"max|e_l| t>=2s of pid on {s}": "no sample at or after t0 = 2 s"}
    res.write(tmp_path / "rep")
    assert "no sample at or after t0 = 2 s" in (
        tmp_path / "rep" / "report.html").read_text()


@pytest.mark.parametrize("argv, message", [
    (["report", "--scenarios", "ks22:description=1", "--out", "{tmp}/r"],
     "--scenarios 'ks22:description=1': scenario 'ks22': description = "
     "1.0 must be text"),
    (["reproduce", "--out", "{tmp}/a_file"],
     "reproduction folder {tmp}/a_file: exists and is not a folder"),
    (["sweep", "--workers", "-1", "--store", "{tmp}/s"],
     "argument --workers: -1 must be >= 0"),
    (["sweep", "--workers", "0", "--store", "{tmp}/s"],
     "argument --workers: 0 must be > 0"),
    (["sweep", "--seed", "-1", "--store", "{tmp}/s"],
     "argument --seed: -1 must be >= 0"),
])
def test_cli_arguments_are_refused_before_any_run(argv, message, tmp_path,
                                                  capsys, monkeypatch):
    from twomass_ctrl.run import simulate as simulation
    (tmp_path / "a_file").write_text("the user's")

    def no_run(*a, **k):
        raise AssertionError("a run started before the arguments were "
                             "checked")
    monkeypatch.setattr(simulation, "run", no_run)
    monkeypatch.setattr(simulation, "run_batch", no_run)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert _exit(argv) == 2
    err = capsys.readouterr().err
    assert message.replace("{tmp}", str(tmp_path)) in err, err
    assert "Traceback" not in err
    assert (tmp_path / "a_file").read_text() == "the user's"


def test_a_transfer_function_is_simulated_or_refused_by_name():
    sc = tm.scenario("ks22", t_final=0.1)
    with pytest.raises(ValueError, match=r"the loop's input\(s\) u\[0\] are "
                       "not driven by scenario 'ks22''s sources"):
        tm.simulate(ct.tf([1], [1, 1]), sc)
    lag = ct.tf([1], [1, 1], inputs="theta_ref", outputs="y")
    r = tm.simulate(lag, sc)
    # the first-order lag of sin(2 pi t) from rest, in closed form
    w, t = 2 * np.pi, r.time
    exact = (w * np.exp(-t) + np.sin(w * t) - w * np.cos(w * t)) / (1 + w**2)
    np.testing.assert_allclose(r.outputs["y"], exact, atol=1e-7)


def test_linearising_a_sampled_loop_gives_its_discrete_model():
    """It used to be python-control's continuous linearisation (a pole at
    zero per held state, no sampling), then refused; now it is the
    discrete-time model at Ts (tests/test_linearize.py checks it exactly).
    """
    loop = tm.smc_loop(drive=tm.DriveSpec(Ts=1e-4, encoder_counts=4096))
    lin = ct.linearize(loop, 0, 0)
    assert lin.dt == 1e-4 and lin.state_labels == loop.state_labels
    # the continuous design linearises as before: the plant's and the
    # PID's states, no sampled one
    assert ct.linearize(tm.pid_loop(), 0, 0).nstates == 6
    with pytest.raises(ValueError, match=r"x0 has 2 entries; 'lag' has 3"):
        ct.linearize(tm.sampled(ct.tf([1.0], [1.0, -0.5], dt=1e-3,
                                      inputs="e", outputs="u", name="lag"),
                                1e-3, delay=1), [0, 0], 0)


# Two sweeps too large to hold, in a process of its own with 3 GB of
# address space (they used to grow until memory ran out): 10**30 grid
# points, and 10**9 sampled runs.
_TOO_LARGE = """
import resource
resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
from twomass_ctrl.studies import sweeps
for space, n, sampler in (
        ({f"p{i}": sweeps.Grid(tuple(range(10))) for i in range(30)}, None,
         "grid"),
        ({"x": sweeps.Uniform(0, 1)}, 10**9, "random")):
    try:
        sweeps.samples(space, n, sampler)
        print("accepted")
    except ValueError as err:
        print("ValueError:", str(err)[:200])
"""


def test_a_sweep_too_large_to_hold_is_refused_before_it_is_built():
    pytest.importorskip("resource")
    proc = subprocess.run([sys.executable, "-c", _TOO_LARGE],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-1500:]
    grid, runs = proc.stdout.splitlines()
    assert grid.startswith("ValueError:") and "grid" in grid, grid
    assert runs.startswith("ValueError:") and re.search(r"\bn\b", runs), runs


def test_a_sampled_run_with_more_samples_than_memory_is_refused():
    for Ts in (1e-9, 1e-300):
        with pytest.raises(ValueError, match=r"sampled every Ts = 1e-0?(9|300)"
                           r" s takes .* samples, more than MAX_SAMPLES"):
            tm.simulate(tm.pid_loop(drive=tm.DriveSpec(Ts=Ts)),
                        tm.scenario("ks22", t_final=0.5))
