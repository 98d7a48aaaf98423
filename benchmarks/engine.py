"""Engine benchmark: the paper run through three paths, side by side.

Run:  python benchmarks/engine.py [--t-final 5] [--baseline REV]

Prints the median wall time of one run (K_s = 22, sine reference, default
5 s) through

1. the plain ``interconnect`` of the blocks under ``input_output_response``
   (RK45, rtol 1e-6 -- python-control's default method);
2. the flattened loop under ``input_output_response`` (same settings);
3. the compiled engine (the same RK45, and the default Radau);

then the ratios, a batch of 100 runs over K_s in [21, 39], and the first-call
compile time measured in a fresh process with an empty cache. All in one
process, one after the other, so the ratios share the machine's state.

``--baseline REV`` also times the compiled default run of an older commit
(checked out in a temporary git worktree), alternating with this tree's in
rounds, each side in a child process with its own cache running the same
code, and prints the ratio:
the side-by-side measure of an engine change. ``--skip-plain`` leaves out
the slow python-control paths.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _worktree import ROOT, tree_env, worktree

import twomass_ctrl as tm
from twomass_ctrl.core.engine import flatten

#: Times ``repeat`` default runs of the paper loop in a child process and
#: prints their median (ms); it uses only API that every version has.
_CHILD = """
import statistics, sys, time
import twomass_ctrl as tm
loop, sc = tm.smc_loop(), tm.scenario("ks22", t_final={t_final})
tm.simulate(loop, sc)
ts = []
for _ in range({repeat}):
    t = time.perf_counter(); tm.simulate(loop, sc)
    ts.append(time.perf_counter() - t)
print(1e3 * statistics.median(ts))
"""


def _median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _compile_time():
    code = ("import time; t = time.perf_counter(); import twomass_ctrl as tm;"
            "tm.simulate(tm.smc_loop(), tm.scenario('ks22', t_final=0.01));"
            "print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "TWOMASS_CTRL_CACHE": tmp,
               "NUMBA_CACHE_DIR": os.path.join(tmp, "numba")}
        runs = [float(subprocess.run([sys.executable, "-c", code], env=env,
                                     check=True, capture_output=True,
                                     text=True).stdout.split()[-1])
                for _ in range(2)]
    return runs


def _baseline_rounds(rev, t_final, rounds=3, repeat=21):
    """Alternate rounds of this tree's and ``rev``'s compiled default run,
    each in a child process of its own running the same code (timed in
    this process, this tree's run came out 0.81x of the same commit's in a
    child); returns (this, baseline) medians in ms over all rounds."""
    with tempfile.TemporaryDirectory() as tmp, worktree(rev, tmp) as wt:
        code = _CHILD.format(t_final=t_final, repeat=repeat)
        envs = {"mine": tree_env(ROOT, Path(tmp) / "mine"),
                "base": tree_env(wt, Path(tmp) / "base")}
        times = {"mine": [], "base": []}
        for _ in range(rounds):
            for side, env in envs.items():
                out = subprocess.run([sys.executable, "-c", code], env=env,
                                     cwd=tmp, check=True,
                                     capture_output=True, text=True)
                times[side].append(float(out.stdout.split()[-1]))
    return statistics.median(times["mine"]), statistics.median(times["base"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=5.0)
    ap.add_argument("--repeat-plain", type=int, default=1)
    ap.add_argument("--repeat-flat", type=int, default=3)
    ap.add_argument("--repeat-compiled", type=int, default=21)
    ap.add_argument("--baseline", metavar="REV",
                    help="also time the compiled run of this git revision, "
                    "side by side")
    ap.add_argument("--skip-plain", action="store_true",
                    help="leave out the python-control paths (minutes)")
    args = ap.parse_args(argv)

    loop = tm.smc_loop()
    sc = tm.scenario("ks22", t_final=args.t_final)
    rk45 = {"method": "RK45", "rtol": 1e-6, "atol": 1e-8}
    print(f"paper run: K_s = 22, sin(2 pi t), {args.t_final:g} s, "
          f"{os.cpu_count()} cores")
    tm.simulate(loop, sc, engine="compiled", **rk45)
    tm.simulate(loop, sc, engine="compiled")
    t_comp45 = _median_time(
        lambda: tm.simulate(loop, sc, engine="compiled", **rk45),
        args.repeat_compiled)
    t_comp = _median_time(lambda: tm.simulate(loop, sc, engine="compiled"),
                          args.repeat_compiled)
    rows = [("compiled engine, RK45", t_comp45),
            ("compiled engine, Radau (default)", t_comp)]
    if not args.skip_plain:
        flat = flatten(sc.close(loop))
        # warm both python paths (numba compilation) before timing
        tm.simulate(loop, tm.scenario("ks22", t_final=0.01), engine="python")
        tm.simulate(flat, tm.scenario("ks22", t_final=0.01), engine="python")
        t_plain = _median_time(
            lambda: tm.simulate(loop, sc, engine="python", **rk45),
            args.repeat_plain)
        t_flat = _median_time(
            lambda: tm.simulate(flat, sc, engine="python", **rk45),
            args.repeat_flat)
        rows = [("plain interconnect, input_output_response, RK45", t_plain),
                ("flattened loop, input_output_response, RK45", t_flat),
                *rows]
    ref = rows[0][1]
    for label, t in rows:
        print(f"  {label:50s} {t * 1e3:10.1f} ms   x{ref / t:8.1f}")
    if not args.skip_plain:
        print(f"ratio plain / flattened          : {t_plain / t_flat:8.1f}"
              "  (target >= 10)")
        print(f"ratio plain / compiled (default) : {t_plain / t_comp:8.1f}"
              "  (target >= 500)")
    print(f"compiled per run (default)       : {t_comp * 1e3:8.1f} ms")

    if args.baseline:
        mine, base = _baseline_rounds(args.baseline, args.t_final)
        print(f"side by side, compiled default run: this tree {mine:.2f} ms,"
              f" {args.baseline} {base:.2f} ms, ratio {mine / base:.3f}")

    ks = np.linspace(21, 39, 100)
    start = time.perf_counter()
    res = tm.simulate_batch(loop, sc, [{"K_s": k} for k in ks])
    t_batch = time.perf_counter() - start
    worst = max(np.abs(r.outputs["e_l"]).max() for r in res)
    print(f"batch of 100 runs, K_s in [21, 39]: {t_batch:.2f} s on "
          f"{os.cpu_count()} threads (target < 5 s); worst max|e_l| "
          f"{worst:.3f} rad")
    first, second = _compile_time()
    print(f"fresh process, empty cache: {first:.1f} s to import, compile and "
          f"run; second process (warm disk cache): {second:.1f} s")


if __name__ == "__main__":
    main()
