"""The default report's cost, warm, side by side with the old workload.

``python benchmarks/report.py [--repeat N]``

Each measurement is a fresh process (so the import is counted, as a user
pays it), run with warm compiled-code caches (one untimed run first):

- *new*: today's default ``twomass-ctrl report`` (seven controllers, the
  requirements, the frequency-domain section, the robustness pass and the
  24-set sweep), the robust PID/RRC designs shipped as numbers;
- *old workload*: what the report did before (four controllers, no
  frequency domain) *with* the robust designs run as rules at start-up
  (``tune_pid``'s and ``tune_rrc``'s Nelder-Mead, as every run did), in
  today's code.

Printed: seconds to the first progress bar (from process start), the whole
run including writing, and the ratios new/old. Both are measured in one
invocation, alternating, best of ``--repeat``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import textwrap

CHILD = textwrap.dedent("""
    import json, sys, time
    t0 = time.perf_counter()
    import tqdm.auto
    first = []
    _tqdm = tqdm.auto.tqdm
    def spy(*a, **k):
        if not first:
            first.append(time.perf_counter() - t0)
        return _tqdm(*a, **k)
    tqdm.auto.tqdm = spy
    import twomass_ctrl as tm
    from twomass_ctrl.control import pid, rrc
    from twomass_ctrl.control.linear import ROBUST_K_S
    mode, out = sys.argv[1], sys.argv[2]
    if mode == "old":
        pid._pid_rule({}, tuple(ROBUST_K_S))        # as every run did
        import math
        rrc._rrc_rule(math.sqrt(5), None, {}, tuple(ROBUST_K_S))
        res = tm.compare(["smc", "smc-tuned", "pid", "rrc"],
                         frequency=False, progress=True)
    else:
        res = tm.compare(progress=True)
    res.write(out)
    print(json.dumps({"first_bar": first[0] if first else None,
                      "total": time.perf_counter() - t0}))
""")


def run(mode):
    with tempfile.TemporaryDirectory() as tmp:
        p = subprocess.run([sys.executable, "-c", CHILD, mode, tmp + "/r"],
                           capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    run("new")                                     # warm the caches
    run("old")
    best = {"new": None, "old": None}
    for _ in range(args.repeat):
        for mode in ("new", "old"):
            r = run(mode)
            b = best[mode]
            if b is None or r["total"] < b["total"]:
                best[mode] = r
    n, o = best["new"], best["old"]
    print(f"{'':14s}{'first bar':>12s}{'whole run':>12s}")
    for mode in ("new", "old"):
        r = best[mode]
        print(f"{mode + ' report':14s}{r['first_bar']:>11.2f}s"
              f"{r['total']:>11.2f}s")
    print(f"ratio new/old: first bar {n['first_bar'] / o['first_bar']:.2f}, "
          f"whole run {n['total'] / o['total']:.2f}")


if __name__ == "__main__":
    main()
