"""Engine benchmark: the paper run through three paths, side by side.

Run:  python benchmarks/engine.py [--t-final 5] [--repeat-plain 1]

Prints the median wall time of one run (K_s = 22, sine reference, default
5 s) through

1. the plain ``interconnect`` of the blocks under ``input_output_response``
   (RK45, rtol 1e-6 -- python-control's default method);
2. the flattened loop under ``input_output_response`` (same settings);
3. the compiled engine (the same RK45, and the default Radau);

then the ratios, a batch of 100 runs over K_s in [21, 39], and the first-call
compile time measured in a fresh process with an empty cache. All in one
process, one after the other, so the ratios share the machine's state.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import twomass_ctrl as tm
from twomass_ctrl.engine import _close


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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=5.0)
    ap.add_argument("--repeat-plain", type=int, default=1)
    ap.add_argument("--repeat-flat", type=int, default=3)
    ap.add_argument("--repeat-compiled", type=int, default=21)
    args = ap.parse_args(argv)

    loop = tm.smc_loop()
    sc = tm.scenario("ks22", t_final=args.t_final)
    flat = tm.flatten(_close(loop, sc))
    rk45 = {"method": "RK45", "rtol": 1e-6, "atol": 1e-8}
    # warm every path (numba compilation, caches) before timing
    tm.simulate(loop, tm.scenario("ks22", t_final=0.01), engine="python")
    tm.simulate(flat, tm.scenario("ks22", t_final=0.01), engine="python")
    tm.simulate(loop, sc, engine="compiled", **rk45)
    tm.simulate(loop, sc, engine="compiled")

    print(f"paper run: K_s = 22, sin(2 pi t), {args.t_final:g} s, "
          f"{os.cpu_count()} cores")
    t_plain = _median_time(
        lambda: tm.simulate(loop, sc, engine="python", **rk45),
        args.repeat_plain)
    t_flat = _median_time(
        lambda: tm.simulate(flat, sc, engine="python", **rk45),
        args.repeat_flat)
    t_comp45 = _median_time(
        lambda: tm.simulate(loop, sc, engine="compiled", **rk45),
        args.repeat_compiled)
    t_comp = _median_time(lambda: tm.simulate(loop, sc, engine="compiled"),
                          args.repeat_compiled)
    rows = [("plain interconnect, input_output_response, RK45", t_plain),
            ("flattened loop, input_output_response, RK45", t_flat),
            ("compiled engine, RK45", t_comp45),
            ("compiled engine, Radau (default)", t_comp)]
    for label, t in rows:
        print(f"  {label:50s} {t * 1e3:10.1f} ms   x{t_plain / t:8.1f}")
    print(f"ratio plain / flattened          : {t_plain / t_flat:8.1f}"
          "  (target >= 10)")
    print(f"ratio plain / compiled (RK45)    : {t_plain / t_comp45:8.1f}")
    print(f"ratio plain / compiled (default) : {t_plain / t_comp:8.1f}"
          "  (target >= 500)")
    print(f"compiled per run (default)       : {t_comp * 1e3:8.1f} ms"
          "  (target <= 30 ms)")

    ks = np.linspace(21, 39, 100)
    start = time.perf_counter()
    res = tm.simulate_batch(loop, sc, [{"K_s": k} for k in ks])
    t_batch = time.perf_counter() - start
    worst = max(np.abs(r.outputs[r.output_labels.index("e_l")]).max()
                for r in res)
    print(f"batch of 100 runs, K_s in [21, 39]: {t_batch:.2f} s on "
          f"{os.cpu_count()} threads (target < 5 s); worst max|e_l| "
          f"{worst:.3f} rad")
    first, second = _compile_time()
    print(f"fresh process, empty cache: {first:.1f} s to import, compile and "
          f"run; second process (warm disk cache): {second:.1f} s")


if __name__ == "__main__":
    main()
