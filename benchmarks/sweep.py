"""Sweep benchmark: metrics-only sweeps against full responses, side by side.

Run:  python benchmarks/sweep.py [--n 10000] [--n-old 1000] [--no-cluster]

The paper loop (5 s, Radau, rtol 1e-6) over a 6-parameter space (the
default robustness space: K_s, J_l, B_m, B_l, load amplitude; and the
reference amplitude), on this machine's cores:

1. the old path: ``simulate_batch`` keeping every full response
   (``--n-old`` runs), its time and the memory it holds;
2. ``tm.sweep`` on threads for ``--n-old`` and for ``--n`` runs, each in a
   fresh child process so that its peak RSS is its own (memory flat in n is
   the claim);
3. the same ``--n-old`` sweep on a 2-worker dask ``LocalCluster``, as a
   ratio to the threads run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

_CHILD = """
import json, resource, sys, time
import twomass_ctrl as tm
from twomass_ctrl.studies import sweeps as sw
n, client = int(sys.argv[1]), (sys.argv[2] if len(sys.argv) > 2 else None)
space = {**sw.default_space(), "ref_amplitude": sw.Uniform(0.5, 1.5)}
loop = tm.smc_loop()
sw.sweep(loop, "ks22", space, 8, progress=False)            # warm
t = time.perf_counter()
res = sw.sweep(loop, "ks22", space, n, seed=1, progress=False,
               client=client, metrics=["IAE", "max|e_l| t>=2s",
                                       "peak|T_m|", "RMS T_sp"])
wall = time.perf_counter() - t
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
ok = sum(r["status"] == "ok" for r in res.rows)
print(json.dumps({"n": n, "wall": wall, "rss_mb": rss, "ok": ok}))
"""


def _child(n, client=None):
    argv = [sys.executable, "-c", _CHILD, str(n)] + ([client] if client
                                                     else [])
    out = subprocess.run(argv, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _old_path(n):
    import resource

    import twomass_ctrl as tm
    from twomass_ctrl.studies import sweeps as sw
    space = {**sw.default_space(), "ref_amplitude": sw.Uniform(0.5, 1.5)}
    loop = tm.smc_loop()
    sets = sw.samples(space, n, "lhs", seed=1)
    tm.simulate_batch(loop, "ks22", sets[:8])
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t = time.perf_counter()
    runs = tm.simulate_batch(loop, "ks22", sets, errors="return")
    wall = time.perf_counter() - t
    held = sum(r.outputs.nbytes + r.states.nbytes + r.time.nbytes
               for r in runs if hasattr(r, "outputs"))
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return wall, held / n, after - before


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--n-old", type=int, default=1_000)
    ap.add_argument("--no-cluster", action="store_true")
    args = ap.parse_args(argv)
    print(f"paper loop, 5 s runs, 6-parameter space, {os.cpu_count()} "
          "cores")
    wall, per_run, grown = _old_path(args.n_old)
    print(f"  old: simulate_batch, full responses, {args.n_old} runs: "
          f"{wall:.1f} s ({args.n_old / wall:.0f} runs/s), "
          f"{per_run / 1e6:.2f} MB held per run, RSS +{grown:.0f} MB")
    small = _child(args.n_old)
    print(f"  new: sweep on threads, {small['n']} runs: {small['wall']:.1f} "
          f"s ({small['n'] / small['wall']:.0f} runs/s), peak RSS "
          f"{small['rss_mb']:.0f} MB; ratio old/new "
          f"{wall / small['wall']:.2f}")
    big = _child(args.n)
    print(f"  new: sweep on threads, {big['n']} runs: {big['wall']:.1f} s "
          f"({big['n'] / big['wall']:.0f} runs/s; target <= 60 s), peak "
          f"RSS {big['rss_mb']:.0f} MB ({big['ok']} ok)")
    if not args.no_cluster:
        cl = _child(args.n_old, "local")
        print(f"  new: sweep on a 2-worker LocalCluster, {cl['n']} runs: "
              f"{cl['wall']:.1f} s; ratio cluster/threads "
              f"{cl['wall'] / small['wall']:.2f}")


if __name__ == "__main__":
    main()
