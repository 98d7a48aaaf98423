"""The ``twomass-ctrl`` command (also ``python -m twomass_ctrl``).

A user mistake (unknown scenario, parameter out of range, unwritable file)
prints one line naming it and exits with status 2; nothing is half-written.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "make_loop", "write_csv"]


class UsageError(Exception):
    """A mistake in the command line, reported without a traceback."""


def _positive_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not np.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"{text} must be a finite number > 0")
    return v


def write_csv(path, resp):
    """Write a response as CSV, whole or not at all.

    Parameters
    ----------
    path : str or Path
        Destination; written through a temporary file in the same folder
        and renamed, so an existing file is replaced only by a complete one.
    resp : control.TimeResponseData
        One column ``time``, then one per output, named by its label.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    header = ",".join(["time", *resp.output_labels])
    data = np.column_stack([resp.time, resp.outputs.T])
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            np.savetxt(fh, data, delimiter=",", header=header, comments="",
                       fmt="%.10g")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _check_writable_file(path):
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UsageError(f"--csv {path}: is a directory; give a file name")
    if not folder.is_dir():
        raise UsageError(f"--csv {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"--csv {path}: folder {folder} is not writable")


def _add_run_options(p):
    from .engine import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL
    p.add_argument("--K-s", dest="K_s", type=_positive_float, metavar="VALUE",
                   help="true shaft stiffness in N m/rad (default: the "
                   "scenario's); the controller keeps its nominal 30")
    p.add_argument("--t-final", type=_positive_float, metavar="SECONDS",
                   help="simulated horizon in s (default: the scenario's, 5)")
    p.add_argument("--rtol", type=_positive_float, default=DEFAULT_RTOL,
                   help=f"relative tolerance (default {DEFAULT_RTOL:g})")
    p.add_argument("--atol", type=_positive_float, default=DEFAULT_ATOL,
                   help=f"absolute tolerance (default {DEFAULT_ATOL:g})")
    p.add_argument("--method", default=DEFAULT_METHOD,
                   help=f"integration method (default {DEFAULT_METHOD}; "
                   "also BDF, LSODA, RK45, RK23, DOP853)")
    p.add_argument("--engine", choices=["auto", "python", "compiled"],
                   default="auto", help="'python': python-control's "
                   "input_output_response; 'compiled': the flattened loop "
                   "under CyRK; 'auto' (default): compiled when possible")


def _parser():
    from .scenarios import scenario_names
    parser = argparse.ArgumentParser(
        prog="twomass-ctrl",
        description="Back-stepping sliding-mode control of a two-mass "
        "drive: simulate the paper's scenarios.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("simulate", help="simulate one scenario, write a CSV",
                       description="Simulate one scenario and write every "
                       "signal of the loop as CSV (one row per time point, "
                       "'time' first).")
    p.add_argument("--scenario", default="ks22", metavar="NAME",
                   help=f"one of {', '.join(scenario_names())} "
                   "(default ks22)")
    p.add_argument("--controller", choices=["smc", "pid", "rrc"],
                   default="smc", help="the paper's SMC (default), or a "
                   "linear baseline: PID or resonance-ratio control")
    p.add_argument("--gains", default="paper", metavar="PRESET",
                   help="SMC gain preset (default paper: Table 3)")
    p.add_argument("--feedforward", choices=["on", "off"], default="on",
                   help="baselines' flatness feedforward (default on)")
    _add_run_options(p)
    p.add_argument("--csv", required=True, metavar="FILE",
                   help="output CSV file")
    return parser


def _simulate(args):
    from .engine import simulate
    from .scenarios import scenario
    _check_writable_file(args.csv)
    overrides = {}
    if args.t_final is not None:
        overrides["t_final"] = args.t_final
    if args.K_s is not None:
        overrides["K_s"] = args.K_s
    sc = scenario(args.scenario, **overrides)
    loop = make_loop(args.controller, gains=args.gains,
                     feedforward=args.feedforward == "on")
    start = time.perf_counter()
    resp = simulate(loop, sc, engine=args.engine, rtol=args.rtol,
                    atol=args.atol, method=args.method)
    wall = time.perf_counter() - start
    write_csv(args.csv, resp)
    print(f"{sc.name}: {resp.time.size} points x {len(resp.output_labels)} "
          f"signals -> {args.csv} ({wall:.2f} s)")
    return 0


def make_loop(controller, gains="paper", feedforward=True):
    """The loop of a controller name: ``'smc'``, ``'pid'`` or ``'rrc'``."""
    from .baselines import pid_loop, rrc_loop
    from .loops import smc_loop
    if controller == "smc":
        return smc_loop(gains)
    if controller == "pid":
        return pid_loop(feedforward=feedforward)
    if controller == "rrc":
        return rrc_loop(feedforward=feedforward)
    raise ValueError(f"unknown controller {controller!r}; choose smc, pid "
                     "or rrc")


def main(argv=None):
    """Entry point; returns the exit status."""
    from .engine import EngineError, SimulationError
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return {"simulate": _simulate}[args.command](args)
    except (UsageError, ValueError, EngineError, SimulationError) as err:
        print(f"twomass-ctrl {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"twomass-ctrl {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
