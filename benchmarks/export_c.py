"""C export benchmark: the cost of one ``<prefix>_step`` and the code size.

Run:  python benchmarks/export_c.py [--Ts 1e-4] [--n 2000000]

For each controller (the paper's and the tuned SMC, PID, RRC) and each
real type, the exported C is compiled with ``cc -O2`` (the export's
flags) together with a small driver that calls ``<prefix>_step`` ``--n``
times on varying inputs and times the loop with ``clock_gettime``; the
figure is nanoseconds per call on this machine, the budget of a drive's
interrupt at the chosen Ts. Also printed: the size of the generated
source and of the compiled step's object code (``size``'s text).
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
from pathlib import Path

from twomass_ctrl.control.registry import build_loop
from twomass_ctrl.core.export import export_c
from twomass_ctrl.core.sil import C_FLAGS
from twomass_ctrl.model.drive import DriveSpec

DRIVER = r"""
#include <stdio.h>
#include <time.h>
#include "PREFIX.h"
int main(void) {
    PREFIX_params p; PREFIX_state s; PREFIX_inputs in; PREFIX_outputs out;
    PREFIX_real *v = (PREFIX_real *)&in;
    long i, n = N;
    unsigned j, m = sizeof(in) / sizeof(PREFIX_real);
    struct timespec a, b;
    double sink = 0.0;
    PREFIX_params_default(&p);
    PREFIX_init(&s, &p);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (i = 0; i < n; i++) {
        for (j = 0; j < m; j++)
            v[j] = (PREFIX_real)(1e-3 * (double)((i + j) % 1000));
        PREFIX_step(&s, &p, &in, &out);
        sink += *(PREFIX_real *)&out;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.2f %g\n", ((b.tv_sec - a.tv_sec) * 1e9
                          + (b.tv_nsec - a.tv_nsec)) / n, sink);
    return 0;
}
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--Ts", type=float, default=1e-4)
    ap.add_argument("--n", type=int, default=2_000_000)
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="twomass_ctrl-bench-c-"))
    print(f"one step at Ts = {args.Ts:g} s, {args.n} calls, cc -O2")
    print(f"{'controller':10} {'real':6} {'ns/step':>8} {'% of Ts':>8} "
          f"{'source':>8} {'text':>7}")
    for c in ("smc", "smc-tuned", "pid", "rrc"):
        for real in ("double", "float"):
            prefix = f"b_{c.replace('-', '_')}_{real}"
            ex = export_c(build_loop(c, drive=DriveSpec(Ts=args.Ts)),
                          args.Ts, tmp, prefix=prefix, real=real)
            drv = tmp / f"{prefix}_main.c"
            drv.write_text(DRIVER.replace("PREFIX", prefix).replace(
                "N;", f"{args.n}L;"))
            exe = tmp / prefix
            subprocess.run(["cc", *[f for f in C_FLAGS if f != "-pedantic"],
                            "-D_POSIX_C_SOURCE=199309L", str(ex.source),
                            str(drv), "-o", str(exe), "-lm"], check=True)
            obj = tmp / f"{prefix}.o"
            subprocess.run(["cc", *C_FLAGS, "-c", str(ex.source), "-o",
                            str(obj)], check=True)
            text = subprocess.run(["size", str(obj)], capture_output=True,
                                  text=True, check=True).stdout.split(
                                      "\n")[1].split()[0]
            ns = float(subprocess.run([str(exe)], capture_output=True,
                                      text=True, check=True).stdout.split()[0])
            print(f"{c:10} {real:6} {ns:8.1f} {ns * 1e-9 / args.Ts:8.3%} "
                  f"{ex.source.stat().st_size:8d} {text:>7}")


if __name__ == "__main__":
    main()
