"""Sweeps: samplers, reducers, the store and its resume, three executors."""

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pandas as pd
import pytest

import twomass_ctrl as tm
from twomass_ctrl.cli import main
from twomass_ctrl.core.blocks import BlockSystem, Kernel, ParamSpec, jit
from twomass_ctrl.studies import sweeps as sw

SHORT = tm.scenario("ks22", t_final=0.3)
SPACE = {"K_s": sw.Uniform(21.0, 39.0), "B_l": sw.LogUniform(0.0035, 0.014),
         "T_L_amplitude": sw.Choice((0.0, 0.5, 2.0))}


def _table(res):
    return res.to_pandas().drop(columns=[])


def _same(a, b):
    pd.testing.assert_frame_equal(a.to_pandas(), b.to_pandas())


# ---------------------------------------------------------------- samplers
@pytest.mark.parametrize("sampler", ["lhs", "sobol", "random"])
def test_samples_lie_in_their_bounds_and_repeat_by_seed(sampler):
    a = sw.samples(SPACE, 64, sampler, seed=3)
    assert a == sw.samples(SPACE, 64, sampler, seed=3)
    assert a != sw.samples(SPACE, 64, sampler, seed=4)
    ks = np.array([s["K_s"] for s in a])
    bl = np.array([s["B_l"] for s in a])
    assert np.all((ks >= 21) & (ks < 39))
    assert np.all((bl >= 0.0035) & (bl < 0.014))
    assert {s["T_L_amplitude"] for s in a} <= {0.0, 0.5, 2.0}


def test_latin_hypercube_is_stratified():
    # n samples: exactly one in each of the n equal strata of every axis
    n = 50
    s = sw.samples({"a": sw.Uniform(0, 1), "b": sw.Uniform(-2, 2)}, n, "lhs",
                   seed=1)
    for key, lo, hi in (("a", 0, 1), ("b", -2, 2)):
        strata = np.floor((np.array([x[key] for x in s]) - lo) / (hi - lo)
                          * n).astype(int)
        assert sorted(strata) == list(range(n))


def test_grid_and_normal():
    g = sw.samples({"a": sw.Grid((1, 2, 3)), "b": sw.Grid((10, 20))}, None,
                   "grid")
    assert [(x["a"], x["b"]) for x in g] == [
        (1, 10), (1, 20), (2, 10), (2, 20), (3, 10), (3, 20)]
    v = [x["c"] for x in sw.samples({"c": sw.Normal(30, 10, 21, 39)}, 500,
                                    "random", seed=0)]
    assert 21 <= min(v) and max(v) <= 39 and abs(np.mean(v) - 30) < 1.0


# ------------------------------------------------------------------ reducer
def test_rows_are_the_metrics_of_the_runs_by_hand(paper_loop):
    def final_error(resp):
        return float(abs(resp.outputs["e_l"][-1]))
    res = sw.sweep(paper_loop, SHORT, SPACE, 6, seed=2,
                   metrics=["IAE", final_error], progress=False)
    for row, params in zip(res.rows, sw.samples(SPACE, 6, "lhs", seed=2)):
        r = tm.simulate(paper_loop, SHORT, params=params)
        assert row["status"] == "ok"
        assert row["IAE"] == tm.run.metrics.iae(r.time, r.outputs["e_l"])
        assert row["final_error"] == abs(r.outputs["e_l"][-1])
        assert {k: row[k] for k in params} == params
    # a row stays small: no trace, no response
    assert all(len(repr(r)) < 1024 for r in res.rows)
    assert res.percentiles("IAE")[paper_loop.name][50] == pytest.approx(
        np.percentile([r["IAE"] for r in res.rows], 50))


@jit
def _grow_out(t, x, u, y, growth):
    # the rig's "load angle" x and the reference it received: the metrics
    # read the true load error theta_l - theta_ref
    y[0] = x[0]
    y[1] = u[0]


@jit
def _grow_update(t, x, u, dx, growth):
    dx[0] = growth * x[0] + u[0]


def _grower():
    # x' = growth x + theta_ref: growth 5 crosses the divergence limit near
    # t = 4.5 s; the range of growth is [-10, 10]
    spec = ParamSpec(-10.0, 10.0, False, False, "1/s", "growth rate")
    return BlockSystem(Kernel(output=_grow_out, update=_grow_update,
                                    param_names=("growth",)),
                          params={"growth": -1.0},
                          param_specs={"growth": spec},
                          inputs=["theta_ref"],
                          outputs=["theta_l", "theta_ref"],
                          states=["x"], name="grower")


def test_failed_runs_are_rows_with_their_status():
    res = sw.sweep(_grower(), "ks22", {"growth": sw.Grid((-1.0, 5.0, 20.0))},
                   sampler="grid", metrics=["IAE"], progress=False)
    by = {r["growth"]: r for r in res.rows}
    assert by[-1.0]["status"] == "ok" and math.isfinite(by[-1.0]["IAE"])
    assert by[5.0]["status"] == "diverged" and 4 < by[5.0]["fail_time"] < 5
    assert math.isnan(by[5.0]["IAE"])
    assert by[20.0]["status"] == "invalid" and "growth" in by[20.0][
        "message"]
    assert res.counts()["grower"] == {"ok": 1, "diverged": 1, "invalid": 1}
    assert res.worst("IAE", 1)[0]["status"] != "ok"   # failures first


def test_a_sweep_compiles_its_controllers_at_once_before_its_runs(
        monkeypatch):
    # every controller closed on the sweep's scenario, handed to
    # tm.precompile in one call (their structures compile over the CPUs,
    # a sampled loop's stepper beside them) before the runs
    calls = []
    real = sw.precompile

    def spy(loops, scenarios, **kw):
        calls.append(([getattr(lp, "name", None) for lp in loops],
                      [s.name for s in scenarios], kw))
        return real(loops, scenarios, **kw)
    monkeypatch.setattr(sw, "precompile", spy)
    loops = {"pid": tm.build_loop("pid"),
             "rrc": tm.build_loop("rrc", drive=tm.DriveSpec(Ts=1e-3))}
    sc = tm.scenario("ks22", t_final=0.05)
    res = sw.sweep(loops, sc, {"K_s": sw.Grid((22.0, 30.0))},
                   sampler="grid", metrics=["IAE"], progress=False)
    assert calls == [([lp.name for lp in loops.values()], [sc.name],
                      {"progress": False})]
    assert res.counts() == {"pid": {"ok": 2}, "rrc": {"ok": 2}}
    # one loop: nothing to share out, built once by the sweep itself
    sw.sweep(loops["pid"], sc, {"K_s": sw.Grid((22.0,))}, sampler="grid",
             metrics=["IAE"], progress=False)
    assert len(calls) == 1


# --------------------------------------------------------------------- store
def test_resume_after_a_killed_process_gives_the_uninterrupted_table(
        tmp_path, paper_loop):
    space = {"K_s": sw.Uniform(21.0, 39.0)}
    n, kw = 240, dict(sampler="lhs", seed=5, metrics=["IAE"],
                      chunk_size=20, workers=1)
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import twomass_ctrl as tm
        from twomass_ctrl.studies import sweeps as sw
        sw.sweep(tm.smc_loop(), tm.scenario("ks22", t_final=1.0),
                 {{"K_s": sw.Uniform(21.0, 39.0)}}, {n},
                 store={str(tmp_path / 'store')!r}, progress=False,
                 sampler="lhs", seed=5, metrics=["IAE"], chunk_size=20,
                 workers=1)
    """))
    proc = subprocess.Popen([sys.executable, str(script)])
    store = tmp_path / "store"
    deadline = time.time() + 120
    # a chunk of 20 one-second runs takes ~0.1 s: kill right after the first
    while time.time() < deadline and not list(store.glob("part-*.parquet")):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    parts = len(list(store.glob("part-*.parquet")))
    assert 1 <= parts < n // 20, "killed too late to test a resume"
    sc = tm.scenario("ks22", t_final=1.0)
    resumed = sw.sweep(paper_loop, sc, space, n, store=store, resume=True,
                       progress=False, **kw)
    whole = sw.sweep(paper_loop, sc, space, n, progress=False, **kw)
    _same(resumed, whole)
    assert len(resumed.rows) == n
    assert len({r["run"] for r in resumed.rows}) == n       # no duplicate


def test_a_store_of_another_sweep_is_refused_and_kept(tmp_path, paper_loop):
    store = tmp_path / "s"
    sw.sweep(paper_loop, SHORT, SPACE, 4, store=store, progress=False)
    before = sorted((p.name, p.read_bytes()) for p in store.iterdir())
    with pytest.raises(ValueError, match="belongs to a different sweep "
                       r"\(differs in seed\)"):
        sw.sweep(paper_loop, SHORT, SPACE, 4, seed=9, store=store,
                 progress=False)
    with pytest.raises(ValueError, match="is not a sweep store"):
        sw.read_store(tmp_path)
    with pytest.raises(ValueError, match="already holds runs"):
        sw.sweep(paper_loop, SHORT, SPACE, 4, store=store, progress=False)
    assert sorted((p.name, p.read_bytes()) for p in store.iterdir()) == \
        before


def test_ctrl_c_keeps_what_finished_and_says_how_to_resume(tmp_path,
                                                           paper_loop):
    calls = []

    def interrupting(resp):
        calls.append(1)
        if len(calls) == 7:
            raise KeyboardInterrupt
        return 0.0
    interrupting.__name__ = "probe"
    store = tmp_path / "s"
    with pytest.raises(KeyboardInterrupt, match="resume=True"):
        sw.sweep(paper_loop, SHORT, SPACE, 12, metrics=[interrupting],
                 store=store, chunk_size=3, workers=1, progress=False)
    kept = sorted(r["run"] for r in sw.read_store(store))
    # the chunks that finished are stored (the two before the interrupted
    # one, and the next if the worker finished it meanwhile); the
    # interrupted chunk's runs are not
    assert kept[:6] == list(range(6)) and not {6, 7, 8} & set(kept)

    def probe(resp):
        return 0.0
    res = sw.sweep(paper_loop, SHORT, SPACE, 12, metrics=[probe],
                   store=store, chunk_size=3, workers=1, resume=True,
                   progress=False)
    assert sorted(r["run"] for r in res.rows) == list(range(12))


@pytest.mark.slow
def test_threads_processes_and_a_local_cluster_give_the_same_table(
        paper_loop):
    pytest.importorskip("distributed")
    kw = dict(seed=1, metrics=["IAE", "peak|T_m|"], progress=False,
              workers=2)
    sc = tm.scenario("ks22", t_final=0.2)
    threads = sw.sweep(paper_loop, sc, SPACE, 8, **kw)
    procs = sw.sweep(paper_loop, sc, SPACE, 8, executor="processes", **kw)
    cluster = sw.sweep(paper_loop, sc, SPACE, 8, client="local", **kw)
    _same(threads, procs)
    _same(threads, cluster)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("call, match", [
    (lambda lp: sw.sweep(lp, SHORT, {"K_S": sw.Uniform(1, 2)}, 2,
                        progress=False), r"unknown parameter\(s\) K_S"),
    (lambda lp: sw.sweep(lp, SHORT, {}, 2, progress=False), "non-empty dict"),
    (lambda lp: sw.Uniform(3, 3), r"need low < high"),
    (lambda lp: sw.LogUniform(0, 1), r"need 0 < low < high"),
    (lambda lp: sw.Choice(()), "at least one value"),
    (lambda lp: sw.sweep(lp, SHORT, SPACE, 0, progress=False),
     r"n = 0 must be an integer > 0"),
    (lambda lp: sw.sweep(lp, SHORT, SPACE, 2, sampler="halton",
                        progress=False), r"sampler = 'halton'"),
    (lambda lp: sw.sweep(lp, SHORT, SPACE, 2, metrics=["IAEE"],
                        progress=False), r"unknown metric 'IAEE'"),
    (lambda lp: sw.sweep(lp, SHORT, SPACE, 2, resume=True, progress=False),
     "resume=True needs a store"),
    (lambda lp: sw.sweep(lp, SHORT, SPACE, 2, client="tcp://127.0.0.1:9",
                        progress=False), "cannot be reached"),
    (lambda lp: sw.parse_distribution("uniform:1"), "wrong number"),
    (lambda lp: sw.parse_distribution("triangle:1:2"), "give kind:number"),
])
def test_bad_sweeps_are_refused_by_name(paper_loop, call, match,
                                       monkeypatch):
    if "tcp://" in match or "reached" in match:
        pytest.importorskip("distributed")
        # nothing listens on the discard port: a second is as good a
        # wait for the refusal as the default's ten
        monkeypatch.setattr(sw, "SCHEDULER_TIMEOUT", "1s")
    with pytest.raises(ValueError, match=match):
        call(paper_loop)


@pytest.mark.parametrize("argv, message", [
    (["--param", "K_s=uniform:39:21"], "need low < high"),
    (["--param", "K_s"], "give NAME=DIST"),
    (["--param", "nope=uniform:1:2"], "unknown parameter(s) nope"),
    (["--n", "-3"], "n = -3 must be an integer > 0"),
    (["--metrics", "bogus"], "unknown metric 'bogus'"),
])
def test_cli_sweep_bad_input_exits_2(argv, message, capsys, tmp_path):
    assert main(["sweep", "--t-final", "0.1", "--store",
                 str(tmp_path / "s"), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_cli_sweep_runs_and_resumes(tmp_path, capsys):
    argv = ["sweep", "--controllers", "smc,rrc", "--n", "6", "--t-final",
            "0.2", "--store", str(tmp_path / "s"), "--metrics",
            "IAE,peak|T_m|"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "IAE percentiles" in out and "worst IAE of rrc" in out
    assert "6 parameter sets x 2 controllers" in out
    assert main(argv) == 2                       # already there
    assert main([*argv, "--resume"]) == 0
    assert len(list((tmp_path / "s").glob("part-*.parquet"))) >= 2
    assert not [p for p in os.listdir(tmp_path / "s") if p.endswith(".tmp")]


# ------------------------------------------- what a store and a cache key
def test_labels_that_read_alike_keep_their_own_parts(tmp_path, paper_loop):
    store = tmp_path / "s"
    res = sw.sweep({"smc-x": paper_loop, "smc_x": paper_loop}, SHORT, SPACE,
                   4, store=store, progress=False, metrics=["IAE"])
    assert len(res.rows) == 8
    stored = sw.read_store(store)
    assert sorted((r["run"], r["controller"]) for r in stored) == sorted(
        (r["run"], r["controller"]) for r in res.rows)
    again = sw.sweep({"smc-x": paper_loop, "smc_x": paper_loop}, SHORT,
                     SPACE, 4, store=store, resume=True, progress=False,
                     metrics=["IAE"])
    assert len(again.rows) == 8


def test_a_loop_with_the_same_name_and_params_is_another_sweep(tmp_path):
    """The sweep's in-process runners and its store are keyed on what the
    loop computes (here the sample period, which neither the name nor the
    params hold), not on its name and params."""
    fast = tm.pid_loop(drive=tm.DriveSpec(Ts=1e-3))
    slow = tm.pid_loop(drive=tm.DriveSpec(Ts=4e-3))
    assert fast.name == slow.name and fast.params == slow.params
    space = {"K_s": sw.Grid((22.0, 36.0))}
    kw = dict(sampler="grid", metrics=["IAE"], progress=False)
    a = sw.sweep(fast, SHORT, space, **kw)
    b = sw.sweep(slow, SHORT, space, **kw)
    for loop, res in ((fast, a), (slow, b)):
        iae = tm.run.metrics.METRICS["IAE"][0]
        by_hand = [iae(tm.simulate(loop, SHORT, params={"K_s": k}))
                   for k in (22.0, 36.0)]
        np.testing.assert_array_equal([r["IAE"] for r in res.rows],
                                      by_hand)
    assert a.rows[0]["IAE"] != b.rows[0]["IAE"]
    store = tmp_path / "s"
    sw.sweep(fast, SHORT, space, store=store, **kw)
    for other in (slow, tm.pid_loop()):
        with pytest.raises(ValueError, match=r"belongs to a different sweep "
                           r"\(differs in controllers\)"):
            sw.sweep(other, SHORT, space, store=store, resume=True, **kw)


def test_killed_in_the_middle_of_a_part_write_then_resume(tmp_path):
    """SIGKILL while a part's bytes are in its temporary file (before the
    rename): no half part is read, the temporary is removed by the next
    open, and the resume gives the uninterrupted table."""
    store = tmp_path / "store"
    script = textwrap.dedent(f"""
        import os, signal
        import twomass_ctrl as tm
        from twomass_ctrl.studies import sweeps as sw
        real, calls = os.fsync, []

        def fsync(fd):
            calls.append(fd)
            if len(calls) == 4:       # sweep.json, then parts 1-2, then 3
                os.kill(os.getpid(), signal.SIGKILL)
            real(fd)
        os.fsync = fsync
        sw.sweep(tm.pid_loop(), tm.scenario("ks22", t_final=0.3),
                 {{"K_s": sw.Uniform(21.0, 39.0)}}, 12, chunk_size=2,
                 workers=1, store={str(store)!r}, progress=False,
                 metrics=["IAE"])
    """)
    proc = subprocess.run([sys.executable, "-c", script], timeout=300,
                          capture_output=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()[-2000:]
    names = os.listdir(store)
    assert len([n for n in names if n.startswith("part-")]) == 2
    assert len([n for n in names if n.endswith(".tmp")]) == 1
    kw = dict(chunk_size=2, workers=1, progress=False, metrics=["IAE"])
    sc, space = tm.scenario("ks22", t_final=0.3), {
        "K_s": sw.Uniform(21.0, 39.0)}
    resumed = sw.sweep(tm.pid_loop(), sc, space, 12, store=store,
                       resume=True, **kw)
    assert not [n for n in os.listdir(store) if n.endswith(".tmp")]
    _same(resumed, sw.sweep(tm.pid_loop(), sc, space, 12, **kw))
