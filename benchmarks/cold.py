"""Cold start: what a new user waits for, side by side with another revision.

Run:  python benchmarks/cold.py [--baseline REV] [--rounds 1] [--skip-report]

Each measurement is a fresh process with empty compiled-code caches (its
own ``TWOMASS_CTRL_CACHE`` and ``NUMBA_CACHE_DIR``), as on a new machine:

1. ``tm.simulate(tm.smc_loop(), "ks22")``: the first simulation (the
   import timed apart);
2. ``tm.simulate`` of the tuned SMC on a drive sampled at 0.1 ms, in a
   fresh process of its own: the first sampled run (it compiles the
   sampled-data stepper too);
3. the same sampled loop once more in a fresh process whose loop cache is
   empty but whose numba cache is the one the run before filled: what a
   new loop structure costs once the kernels and the stepper are compiled
   (the generated module alone);
4. ``twomass-ctrl report`` on its defaults (the reference drive with the
   ideal drive beside it): the whole command, and the runs as the report
   counts them (compiling included), then the same command once more on
   the warm caches.

With ``--baseline REV`` the same is measured for that git revision (in a
temporary worktree, run from a child process), alternating with this
tree round by round, and each figure is printed with its ratio this/REV.
The machine should be otherwise idle: every figure is a compile, and
compiles use the CPUs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _worktree import ROOT, tree_env, worktree

_FIRST = """
import time
t0 = time.perf_counter()
import twomass_ctrl as tm
t1 = time.perf_counter()
{build}
t2 = time.perf_counter()
tm.simulate(loop, "ks22")
t3 = time.perf_counter()
print(t1 - t0, t3 - t2)
"""
_CONTINUOUS = "loop = tm.smc_loop()"
# tm.DriveSpec: the front door of every version (the child runs either tree)
_SAMPLED = ("loop = tm.smc_loop('tuned', drive=tm.DriveSpec(Ts=1e-4, "
            "T_max=100.0))")


def _env(tree: Path, cache: Path) -> dict:
    return {**tree_env(tree, cache), "MPLBACKEND": "Agg"}


def _run_first(tree: Path, build: str, env: dict, cwd) -> tuple:
    out = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", _FIRST.format(build=build)],
        env=env, cwd=cwd, check=True, capture_output=True,
        text=True).stdout.split()
    return float(out[-2]), float(out[-1])


def _first(tree: Path, build: str, tmp: Path) -> tuple:
    """(import, first simulate) seconds in a fresh process, empty caches."""
    with tempfile.TemporaryDirectory(dir=tmp) as cache:
        return _run_first(tree, build, _env(tree, Path(cache)), cache)


def _module_only(tree: Path, build: str, tmp: Path) -> tuple:
    """(first simulate with empty caches, first simulate of the same loop
    in a fresh process with an empty loop cache and the numba cache the
    first left): the second is the generated module's compile alone."""
    with tempfile.TemporaryDirectory(dir=tmp) as cache:
        env = _env(tree, Path(cache))
        _, first = _run_first(tree, build, env, cache)
        other = Path(cache) / "other"
        other.mkdir()
        _, module = _run_first(tree, build, {
            **env, "TWOMASS_CTRL_CACHE": str(other)}, cache)
    return first, module


def _report(tree: Path, tmp: Path) -> tuple:
    """(wall cold, runs cold, wall warm) seconds of the default report."""
    with tempfile.TemporaryDirectory(dir=tmp) as cache:
        env = _env(tree, Path(cache))
        walls, runs = [], []
        for _ in range(2):
            out = Path(cache) / "report"
            start = time.perf_counter()
            res = subprocess.run(
                [sys.executable, "-m", "twomass_ctrl", "report", "--out",
                 str(out)], env=env, cwd=cache, check=True,
                capture_output=True, text=True)
            walls.append(time.perf_counter() - start)
            m = re.search(r"runs ([0-9.]+) s \+ ([0-9.]+) s", res.stdout)
            runs.append(float(m.group(1)) + float(m.group(2)) if m else
                        float("nan"))
    return walls[0], runs[0], walls[1]


def _measure(tree: Path, tmp: Path, report: bool) -> dict:
    imp, first = _first(tree, _CONTINUOUS, tmp)
    sampled, module = _module_only(tree, _SAMPLED, tmp)
    out = {"import": imp, "first simulate": first,
           "first sampled simulate": sampled,
           "sampled module, kernels cached": module}
    if report:
        wall, runs, warm = _report(tree, tmp)
        out.update({"report, cold": wall, "report's runs, cold": runs,
                    "report, warm": warm})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", metavar="REV",
                    help="also measure this git revision, side by side")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--skip-report", action="store_true",
                    help="only the first simulations (seconds, not minutes)")
    args = ap.parse_args(argv)
    print(f"cold start, {os.cpu_count()} cores, empty caches per process")
    with tempfile.TemporaryDirectory() as tmp, \
            contextlib.ExitStack() as stack:
        tmp = Path(tmp)
        trees = {"this tree": ROOT}
        if args.baseline:
            trees[args.baseline] = stack.enter_context(
                worktree(args.baseline, tmp))
        rows = {name: [] for name in trees}
        for _ in range(args.rounds):
            for name, tree in trees.items():
                rows[name].append(_measure(tree, tmp, not args.skip_report))
    names = list(trees)
    keys = list(rows[names[0]][0])
    head = "".join(f"{n:>16}" for n in names)
    print(f"{'seconds (median of rounds)':30}{head}" +
          ("       ratio" if len(names) > 1 else ""))
    for key in keys:
        vals = [statistics.median(r[key] for r in rows[n]) for n in names]
        line = f"{key:30}" + "".join(f"{v:16.1f}" for v in vals)
        if len(vals) > 1:
            line += f"{vals[0] / vals[1]:12.2f}"
        print(line)


if __name__ == "__main__":
    main()
