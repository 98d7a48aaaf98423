"""Sampled-data benchmark: the sampled SMC loop against the continuous one.

Run:  python benchmarks/sampled.py [--repeat 5] [--python-horizon 0.5]

Side by side in one process, on ks22 (5 s, rtol 1e-6, atol 1e-8), for the
paper and the tuned SMC:

1. the continuous loop on the compiled engine (Radau), the
   reference of every ratio;
2. the loop sampled at Ts = 1e-4 s (50,000 samples) and 1e-3 s, on the
   compiled engine (the whole run in compiled code), with Radau and RK45;
3. the same sampled loops on the python engine (scipy between samples,
   python-control's interconnect), over ``--python-horizon`` seconds only
   (it costs milliseconds per sample), reported per sample and as the
   5 s equivalent.

4. the implicit laws (``discretization='implicit'``) against the explicit
   ones at the same gains, sampled at Ts = 1e-4 s (compiled, Radau), and
   on the reference drive (4 kHz, one sample of delay, 17-bit encoders,
   100 N m): the cost of the implicit step, as a ratio measured side by
   side.

Each figure is the best of ``--repeat`` runs after a warm-up run (so no
compilation is timed); the compiled runs of one preset are timed in turn,
one of each per round, so that the ratios compare runs of the same
minutes. The issue's budget: the compiled sampled run at
Ts = 1e-4 within 3x the continuous run of the same loop.

``--baseline REV`` also times the headline runs (both presets,
continuous and sampled at 1e-4, compiled Radau) for that git revision, in
a temporary worktree run by a child process with its own cache,
alternating with this tree in rounds (``--rounds``, default 3), and
prints each ratio this/REV.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

from _worktree import ROOT, tree_env, worktree

import twomass_ctrl as tm
from twomass_ctrl.run.simulate import RunWarning


def best(loop, scenario, repeat, **kw):
    """:func:`interleaved` of one run."""
    return interleaved({"": (loop, kw)}, scenario, repeat)[""]


def interleaved(runs, scenario, repeat):
    """The best time of each run of ``runs`` (``{label: (loop, kw)}``),
    timed in turn, one of each per round: this machine's speed moves by up
    to 1.7x from one minute to the next, and a ratio of two runs timed
    minutes apart measures that too."""
    for loop, kw in runs.values():
        tm.simulate(loop, scenario, **kw)
    out = dict.fromkeys(runs, float("inf"))
    for _ in range(repeat):
        for label, (loop, kw) in runs.items():
            t0 = time.perf_counter()
            tm.simulate(loop, scenario, **kw)
            out[label] = min(out[label], time.perf_counter() - t0)
    return out


#: The headline runs, timed by a child process of either tree (API that
#: every version has): best of ``repeat`` after a warm-up, in ms.
_HEADLINE = """
import json, time, warnings
import twomass_ctrl as tm
warnings.simplefilter("ignore")
sc = tm.scenario("ks22")
def best(loop):
    tm.simulate(loop, sc)
    ts = []
    for _ in range({repeat}):
        t = time.perf_counter(); tm.simulate(loop, sc)
        ts.append(time.perf_counter() - t)
    return 1e3 * min(ts)
print(json.dumps({{f"{{g}} {{w}}": best(tm.smc_loop(g, Ts=Ts))
                  for g in ("paper", "tuned")
                  for w, Ts in (("continuous", None), ("Ts=1e-4", 1e-4))}}))
"""


def _headline(tree, cache, repeat):
    out = subprocess.run([sys.executable, "-c",
                          _HEADLINE.format(repeat=repeat)],
                         env=tree_env(tree, cache), cwd=cache, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.splitlines()[-1])


def baseline_rounds(rev, repeat, rounds=3):
    """Alternate this tree's and ``rev``'s headline runs; print them."""
    with tempfile.TemporaryDirectory() as tmp, worktree(rev, tmp) as wt:
        mine, base = [], []
        for _ in range(rounds):
            mine.append(_headline(ROOT, Path(tmp) / "mine", repeat))
            base.append(_headline(wt, Path(tmp) / "base", repeat))
    print(f"\nside by side with {rev} (median of {rounds} rounds, each the "
          f"best of {repeat}), ks22 5 s, compiled Radau:")
    print(f"{'run':22} {'this tree':>10} {rev:>12} {'ratio':>7} "
          f"{'paired':>7}")
    for key in mine[0]:
        a = statistics.median(r[key] for r in mine)
        b = statistics.median(r[key] for r in base)
        # each round's two processes ran back to back: the median of their
        # ratios is less moved by the machine's slow spells
        paired = statistics.median(m[key] / o[key]
                                   for m, o in zip(mine, base))
        print(f"{key:22} {a:8.1f} ms {b:9.1f} ms {a / b:7.3f} "
              f"{paired:7.3f}")
    for g in ("paper", "tuned"):
        for name, rows in (("this tree", mine), (rev, base)):
            ratio = statistics.median(r[f"{g} Ts=1e-4"] /
                                      r[f"{g} continuous"] for r in rows)
            print(f"{g} sampled/continuous, {name}: {ratio:.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--python-horizon", type=float, default=0.5)
    ap.add_argument("--baseline", metavar="REV",
                    help="also time the headline runs of this git revision,"
                    " side by side")
    ap.add_argument("--baseline-only", action="store_true",
                    help="only the side-by-side headline runs")
    ap.add_argument("--rounds", type=int, default=3,
                    help="side-by-side rounds (each a new process per "
                    "tree: this machine's speed varies from process to "
                    "process by up to 1.7x)")
    args = ap.parse_args(argv)
    if args.baseline:
        baseline_rounds(args.baseline, args.repeat, args.rounds)
        if args.baseline_only:
            return
    # timing, not judging: the sampled tuned loops lose the load (the
    # study says so), which is not what is measured here
    warnings.simplefilter("ignore", RunWarning)
    sc = tm.scenario("ks22")
    short = dataclasses.replace(sc, t_final=args.python_horizon)
    print(f"ks22, 5 s, best of {args.repeat}; ratios to the continuous "
          "compiled run of the same gains")
    print(f"{'gains':7} {'run':34} {'time':>10} {'ratio':>7}")
    for gains in ("paper", "tuned"):
        loops = {Ts: tm.smc_loop(gains, drive=tm.DriveSpec(Ts=Ts))
                 for Ts in (1e-4, 1e-3)}
        runs = {"continuous, compiled (Radau)":
                (tm.smc_loop(gains), {"engine": "compiled"})}
        runs.update({f"Ts={Ts:g}, compiled, {method}":
                     (loop, {"engine": "compiled", "method": method})
                     for Ts, loop in loops.items()
                     for method in ("Radau", "RK45")})
        times = interleaved(runs, sc, args.repeat)
        cont = times["continuous, compiled (Radau)"]
        for label, t in times.items():
            print(f"{gains:7} {label:34} {t * 1e3:8.1f} ms "
                  f"{t / cont:7.2f}")
        for Ts, loop in loops.items():
            t = best(loop, short, 1, engine="python")
            n = round(args.python_horizon / Ts)
            per = t / n
            label = f"Ts={Ts:g}, python ({args.python_horizon:g} s)"
            print(f"{gains:7} {label:34} {t:8.2f} s  "
                  f"{per * 5 / Ts / cont:7.0f}  ({per * 1e3:.2f} ms/sample,"
                  f" 5 s ~ {per * 5 / Ts:.0f} s)")


    print("\nimplicit against explicit laws, same gains, compiled Radau, "
          "ks22 5 s")
    drives = {"Ts=1e-4": tm.DriveSpec(Ts=1e-4),
              "reference drive": tm.DriveSpec(
                  Ts=2.5e-4, delay=1, encoder_counts=2 ** 17, T_max=100.0)}
    for gains in ("paper", "tuned"):
        for label, drive in drives.items():
            t = interleaved({d: (tm.smc_loop(gains, drive=drive,
                                             discretization=d),
                                 {"engine": "compiled"})
                             for d in ("explicit", "implicit")},
                            sc, args.repeat)
            print(f"{gains:7} {label:16} explicit {t['explicit'] * 1e3:7.1f} "
                  f"ms  implicit {t['implicit'] * 1e3:7.1f} ms  ratio "
                  f"{t['implicit'] / t['explicit']:5.2f}")


if __name__ == "__main__":
    main()
