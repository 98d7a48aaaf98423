"""The compiled-module cache's key, and compiling several loops at once."""

import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

import twomass_ctrl as tm
from twomass_ctrl.core.blocks import jit
from twomass_ctrl.core.engine import cache, flat, flatten
from twomass_ctrl.core.engine.flat import _generated

SHORT = tm.scenario("ks22", t_final=0.05)
GAIN = 1.0


@jit
def _scaled(t, x, u, y):
    y[0] = GAIN * u[0]


def test_loops_of_one_structure_share_one_module():
    # pid and pid-fast differ in gains only, the renamed SMC loop in its
    # name only: one compiled module each, and each loop keeps its answer
    pid, fast = tm.build_loop("pid"), tm.build_loop("pid-fast")
    a, b = flatten(SHORT.close(pid)), flatten(SHORT.close(fast))
    assert a.module is b.module
    assert a.fingerprint() != b.fingerprint()
    assert flatten(tm.smc_loop(name="renamed")).module is \
        flatten(tm.smc_loop()).module
    ra, rb = tm.simulate(pid, SHORT), tm.simulate(fast, SHORT)
    pa = tm.simulate(pid, SHORT, engine="python")
    np.testing.assert_allclose(ra.outputs, pa.outputs, rtol=1e-5, atol=1e-8)
    assert np.abs(ra.outputs - rb.outputs).max() > 1e-6


def test_loops_that_differ_in_their_reference_share_one_module():
    # the sine, the staircase and the trajectory are one kernel with padded
    # tables: a report's three scenarios of a controller compile once
    loop = tm.build_loop("pid")
    modules = {flatten(tm.scenario(name).close(loop)).module
               for name in ("ks22", "piecewise", "piecewise-smooth",
                            "piecewise-limited")}
    assert len(modules) == 1
    # a staircase longer than the tables is a structure of its own, and
    # still runs every step
    from twomass_ctrl.model.signals import REFERENCE_STEPS
    n = REFERENCE_STEPS + 1
    times = np.arange(1, n + 1) * 0.01
    levels = np.arange(n + 1) * 0.1
    long = tm.Scenario("long", "more steps than the tables", lambda:
                       tm.staircase_reference(times, levels),
                       tm.sine_load_torque, t_final=0.2)
    flat = flatten(long.close(loop))
    assert flat.module not in modules
    r = tm.simulate(loop, long)
    ref = dict(zip(r.output_labels, r.outputs))["theta_ref"]
    for t, level in ((0.055, levels[5]), (0.195, levels[-1])):
        assert ref[np.argmin(np.abs(r.time - t))] == pytest.approx(level)


def test_the_key_ignores_comments_but_not_code():
    _, _, _, source, fns = _generated(tm.smc_loop())
    key = cache.module_key(source, fns)
    renamed = source.replace("# upper_smc.output", "# another name")
    assert renamed != source
    assert cache.module_key(renamed, fns) == key
    changed = source.replace("U[11] = Y[5]", "U[11] = Y[6]")
    assert changed != source
    assert cache.module_key(changed, fns) != key


def test_the_key_follows_a_global_that_a_kernel_freezes(monkeypatch):
    # numba compiles GAIN into the machine code: another value is another
    # module, although no source text changed
    key = cache.module_key("x = 1\n", [_scaled])
    monkeypatch.setattr(__import__(__name__), "GAIN", 2.0)
    assert cache.module_key("x = 1\n", [_scaled]) != key


def test_only_the_files_the_kernels_live_in_are_in_the_key():
    # an edit to the report or a plot keeps every compiled loop
    _, _, _, _, fns = _generated(tm.smc_loop())
    files = {t.split()[1] for t in cache.dependency_texts(fns)
             if t.startswith("file ")}
    assert {"plant.py", "smc.py", "estimators.py"} <= files
    assert not files & {"report.py", "plotting.py", "cli.py", "study.py"}


def test_precompile_compiles_each_structure_once_over_processes(
        tmp_path, monkeypatch):
    monkeypatch.setenv("TWOMASS_CTRL_CACHE", str(tmp_path))
    monkeypatch.setattr(cache, "_MODULES", {})          # as a new process
    loops = [tm.build_loop(c) for c in ("pid", "pid-fast", "rrc")]
    assert tm.precompile(loops, [SHORT], workers=2) == 2
    assert len(list((tmp_path / "loops").glob("loop_*.ready"))) == 2
    assert tm.precompile(loops, [SHORT], workers=2) == 0
    # what the child process compiled, this one loads from the cache
    monkeypatch.setattr(cache, "_MODULES", {})
    for loop in loops[1:]:
        tm.simulate(loop, SHORT)
        module = flatten(SHORT.close(loop)).module
        assert module.rhs_c.cache_hits == 1


def test_precompile_adds_the_stepper_to_its_jobs(monkeypatch):
    # the stop loop (one compile for every loop that Radau runs, sampled or
    # continuous) is a job of the compiling processes, unless this process
    # has it already
    seen = []
    monkeypatch.setattr(flat, "precompile_modules",
                        lambda items, workers, show, extra: seen.append(
                            (len(list(items)), extra)) or 0)
    monkeypatch.setattr(flat, "stop_loop_compiled", lambda: False)
    sampled = tm.smc_loop(drive=tm.DriveSpec(Ts=1e-3))
    tm.precompile([tm.build_loop("pid"), sampled], [SHORT])
    tm.precompile([tm.build_loop("pid")], [SHORT])
    monkeypatch.setattr(flat, "stop_loop_compiled", lambda: True)
    tm.precompile([sampled], [SHORT])
    stop = [(flat.STOP_LOOP, flat.STOP_LOOP_WEIGHT)]
    assert seen == [(2, stop), (1, stop), (1, [])]


def test_the_shares_balance_the_jobs_by_their_weight():
    modules = [("src", [], f"m{i}") for i in range(6)]
    main, child = cache._shares([], modules, [("pkg.mod:fn", 4.0)], 2)
    # the heavy job stays here (no import to pay), after this process's
    # module; the child takes the other modules
    assert main[-1] == "pkg.mod:fn" and len(main) == 2 and len(child) == 5
    assert sorted(main[:-1] + child) == sorted(modules)
    # a module only this process can import: the heavy job goes to the child
    main, child = cache._shares(modules[:1], modules[1:2],
                                [("pkg.mod:fn", 4.0)], 2)
    assert main == modules[:2] and child == ["pkg.mod:fn"]
    # one process: the modules that only it can import, the other modules,
    # then the extra compile
    only, = cache._shares(modules[:1], modules[1:3], [("pkg.mod:fn", 4.0)],
                          1)
    assert only == modules[:3] + ["pkg.mod:fn"]
    assert cache._job_arg("pkg.mod:fn") == "call:pkg.mod:fn"
    assert cache._job_arg(modules[0]) == "m0"


def test_an_extra_job_is_called_by_its_name(monkeypatch):
    called = []
    monkeypatch.setattr(tm, "_precompile_probe", lambda: called.append(1),
                        raising=False)
    cache._call("twomass_ctrl:_precompile_probe")
    assert called == [1]


def test_an_extra_job_is_spread_until_it_has_run_once(tmp_path,
                                                      monkeypatch):
    # one module to compile and an extra job (the stepper's compile): the
    # first time, the module takes a process of its own and the extra runs
    # here beside it; once it has run with this source (its mark), it only
    # loads from numba's cache, here after the module, and no child is
    # started
    monkeypatch.setenv("TWOMASS_CTRL_CACHE", str(tmp_path))
    # its mark is numba's cache's: a folder of this test's
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "numba"))
    (tmp_path / "numba").mkdir()
    monkeypatch.setattr(cache, "_MODULES", {})
    started = []

    class Child:
        def __init__(self, args, **kwargs):
            started.append(args[3:])
            for arg in args[3:]:          # what a compiling child leaves
                if not arg.startswith("call:"):
                    cache._mark(Path(arg))

        def wait(self):
            return 0

        def poll(self):
            return 0
    monkeypatch.setattr(cache.subprocess, "Popen", Child)
    called = []
    monkeypatch.setattr(tm, "_precompile_probe", lambda: called.append(1),
                        raising=False)
    target = "twomass_ctrl:_precompile_probe"
    loop = tm.build_loop("pid")
    _, _, _, source, fns = _generated(SHORT.close(loop))

    def uncompiled():
        for ready in (tmp_path / "loops").glob("loop_*.ready"):
            ready.unlink()
        monkeypatch.setattr(cache, "_MODULES", {})
    assert not cache._extra_mark(target).exists()
    assert cache.precompile_modules([(source, fns)], workers=2,
                                    extra=[(target, 4.0)]) == 1
    module, = started[0]
    assert len(started) == 1 and module.endswith(".py") and called == [1]
    assert cache._extra_mark(target).exists()
    # one process allowed: the extra runs here, after the module, and
    # leaves its mark
    cache._extra_mark(target).unlink()
    uncompiled()
    assert cache.precompile_modules([(source, fns)], workers=1,
                                    extra=[(target, 4.0)]) == 1
    assert called == [1, 1] and cache._extra_mark(target).exists()
    uncompiled()
    assert cache.precompile_modules([(source, fns)], workers=2,
                                    extra=[(target, 4.0)]) == 1
    assert called == [1, 1, 1] and len(started) == 1
    # a module compiled by an ordinary run is marked as compiled too, so
    # a later precompile (here or in another process) leaves it alone
    ready, = (tmp_path / "loops").glob("loop_*.ready")
    ready.unlink()
    monkeypatch.setattr(cache, "_MODULES", {})
    flatten(SHORT.close(loop))
    assert ready.exists()
    monkeypatch.setattr(cache, "_MODULES", {})
    assert tm.precompile([loop], [SHORT], workers=2) == 0
    # a new loops folder over the same numba cache: the mark is still there
    monkeypatch.setenv("TWOMASS_CTRL_CACHE", str(tmp_path / "other"))
    monkeypatch.setattr(cache, "_MODULES", {})
    assert cache.precompile_modules([(source, fns)], workers=2,
                                    extra=[(target, 4.0)]) == 1
    assert called == [1, 1, 1, 1] and len(started) == 1
    # without NUMBA_CACHE_DIR (numba caches beside the sources) the mark
    # is the loops folder's
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    assert cache._extra_mark(target).parent == tmp_path / "other" / "loops"
    # nor in a numba folder that is missing, or writable by others
    shared = tmp_path / "shared"
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(shared))
    assert cache._extra_mark(target).parent == tmp_path / "other" / "loops"
    shared.mkdir()
    shared.chmod(0o777)
    assert cache._extra_mark(target).parent == tmp_path / "other" / "loops"


def test_the_stop_loop_compiles_for_the_types_of_every_run():
    # in a new process: compiled (or loaded from the disk cache) without a
    # run, then a sampled and a continuous Radau run use that very
    # specialisation (a second one would be a second compile of the
    # stepper, about 15 s); an RK45 run has its own, without Radau's step
    code = (
        "import twomass_ctrl as tm\n"
        "from twomass_ctrl.core.engine import stepper\n"
        "assert not stepper.stop_loop_compiled()\n"
        # a first compiled run's precompile adds the Radau loop whenever it
        # is missing (here, where its module is new): without it, the RK45
        # run is alone, whatever the cache holds
        "from twomass_ctrl.core.engine import integrate\n"
        "integrate.precompile = lambda loops: 0\n"
        "sc = tm.scenario('ks22', t_final=0.01)\n"
        "sampled = tm.smc_loop(drive=tm.DriveSpec(Ts=1e-3))\n"
        "tm.simulate(sampled, sc, method='RK45')\n"
        "print(len(stepper._run.signatures), stepper.stop_loop_compiled())\n"
        "assert stepper.compile_stop_loop() is True\n"
        "assert stepper.compile_stop_loop() is False\n"
        "tm.simulate(sampled, sc)\n"
        "tm.simulate(tm.smc_loop(), sc)\n"
        "print(sorted(str(s[5]) for s in stepper._run.signatures)[-1])\n"
        "print(len(stepper._run.signatures))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    # an RK45 run alone is not the Radau stop loop
    assert res.stdout.split()[-4:] == ["1", "False", "none", "2"]


@pytest.mark.parametrize("workers", [0, -1, 1.5, "2", True])
def test_precompile_refuses_a_bad_worker_count(workers):
    with pytest.raises(ValueError, match="workers must be a positive"):
        tm.precompile([tm.build_loop("pid")], workers=workers)
