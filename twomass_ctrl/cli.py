"""The ``twomass-ctrl`` command (also ``python -m twomass_ctrl``).

A user mistake (unknown scenario, parameter out of range, unwritable file)
prints one line naming it and exits with status 2; nothing is half-written.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ._version import __version__
from .control.registry import CONTROLLERS, DEFAULT_CONTROLLERS, build_loop
from .core.engine import (
    DEFAULT_ATOL,
    DEFAULT_METHOD,
    DEFAULT_RTOL,
    EngineError,
    SimulationError,
)
from .core.export import export_c
from .core.files import atomic_write, check_file_target, check_output_folder
from .core.fmu import export_fmu
from .core.sil import build_shared
from .design.for_drive import (
    DRIVE_BUDGET,
    DRIVE_FAMILIES,
    DRIVE_SEEDS,
    design_for_drive,
    save_design,
)
from .design.search import DESIGN_T_MAX, design_search
from .design.smc_tuning import reaching_check, search
from .model.drive import DEFAULT_T_MAX, DriveSpec
from .run.drivefile import SHIPPED_DRIVES, load_drive_file, shipped_drive
from .run.metrics import format_time
from .run.scenarios import scenario, scenario_names
from .run.simulate import RunWarning, simulate
from .studies.drive_report import report_for_drive
from .studies.report import (
    DEFAULT_ROBUST_K_S,
    DEFAULT_SCENARIOS,
    REPORT_FILES,
    compare,
)
from .studies.reproduce import claims_markdown, reproduce
from .studies.sweeps import DEFAULT_METRICS, default_space, parse_distribution
from .studies.sweeps import sweep as run_sweep

__all__ = ["main", "write_csv"]


class UsageError(Exception):
    """A mistake in the command line, reported without a traceback."""


def _finite_float(text, zero_ok):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not zero_ok):
        raise argparse.ArgumentTypeError(
            f"{text} must be a finite number {'>=' if zero_ok else '>'} 0")
    return v


def _positive_float(text):
    return _finite_float(text, zero_ok=False)


def _nonneg_float(text):
    return _finite_float(text, zero_ok=True)


def write_csv(path, resp):
    """Write a response as CSV, whole or not at all.

    Parameters
    ----------
    path : str or Path
        Destination (see :func:`twomass_ctrl.core.files.atomic_write`: an
        existing file is replaced only by a complete one and keeps its
        mode; a symlink's target is written; a FIFO or device is refused).
    resp : control.TimeResponseData
        One column ``time``, then one per output, named by its label.
    """
    header = ",".join(["time", *resp.output_labels])
    data = np.column_stack([resp.time, resp.outputs.T])
    atomic_write(path, lambda fh: np.savetxt(
        fh, data, delimiter=",", header=header, comments="", fmt="%.10g"),
        "--csv")


def _check_writable_file(path, option="--csv"):
    try:
        check_file_target(path, option)
    except ValueError as err:
        raise UsageError(str(err)) from None


def _positive_int(text):
    v = _nonneg_int(text)
    if v == 0:
        raise argparse.ArgumentTypeError(f"{text} must be > 0")
    return v


def _nonneg_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") \
            from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text} must be >= 0")
    return v


def _add_drive_options(p, T_max=None):
    """The drive the controller runs on (:class:`twomass_ctrl.model.drive.DriveSpec`);
    without any, the ideal continuous loop of the paper (the report: its
    default torque limit ``T_max``)."""
    g = p.add_argument_group(
        "drive", "the implementation every controller runs on (default: "
        + ("ideal, continuous time)" if T_max is None else
           f"continuous time, exact states, T_max = {T_max:g} N m)"))
    g.add_argument("--Ts", type=_positive_float, metavar="SECONDS",
                   help="controller sample period (zero-order hold)")
    g.add_argument("--delay", type=_nonneg_int, default=0, metavar="N",
                   help="computation delay in samples (needs --Ts)")
    g.add_argument("--encoder-counts", type=_nonneg_int, metavar="N",
                   help="counts per revolution of both encoders; speeds are "
                   "then estimated from them (needs --Ts)")
    g.add_argument("--noise-std", type=_nonneg_float, default=0.0,
                   metavar="RAD", help="encoder noise per sample (needs --Ts)")
    g.add_argument("--seed", type=_nonneg_int, default=0,
                   help="noise seed (default 0)")
    g.add_argument("--speed-filter", type=_nonneg_float, default=5e-4,
                   metavar="SECONDS", help="speed estimators' filter time "
                   "constant (default 5e-4)")
    g.add_argument("--T-max", dest="T_max", type=_positive_float,
                   default=T_max, metavar="N_M",
                   help="actuator torque limit (every controller is told "
                   "it: saturation, anti-windup)" + (
                       "" if T_max is None else
                       f"; default {T_max:g} N m, see twomass_ctrl.model.drive."
                       "DEFAULT_T_MAX for the reasoning"))
    g.add_argument("--slew-rate", type=_positive_float, metavar="N_M_PER_S",
                   help="actuator slew-rate limit (needs --tau-torque)")
    g.add_argument("--tau-torque", type=_nonneg_float, default=0.0,
                   metavar="SECONDS", help="torque-loop time constant")


def drive_of(args):
    """The :class:`~twomass_ctrl.model.drive.DriveSpec` of parsed drive options (None
    for the ideal loop)."""
    import math

    if args.encoder_counts == 0:
        raise UsageError("--encoder-counts must be > 0 (omit it for exact "
                         "angles)")
    spec = DriveSpec(
        Ts=args.Ts, delay=args.delay, encoder_counts=args.encoder_counts,
        noise_std=args.noise_std, seed=args.seed,
        speed_filter=args.speed_filter,
        T_max=math.inf if args.T_max is None else args.T_max,
        slew_rate=math.inf if args.slew_rate is None else args.slew_rate,
        tau_torque=args.tau_torque)
    return None if spec.ideal else spec


def _add_run_options(p):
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
    parser = argparse.ArgumentParser(
        prog="twomass-ctrl",
        description="Back-stepping sliding-mode control of a two-mass "
        "drive: simulate the paper's scenarios, reproduce its figures and "
        "claims, tune gains.")
    parser.add_argument("--version", action="version",
                        version=f"twomass-ctrl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_simulate_command(sub)
    _add_report_command(sub)
    _add_reproduce_command(sub)
    _add_tune_command(sub)
    _add_design_command(sub)
    _add_drive_file_command(sub)
    _add_sweep_command(sub)
    _add_reaching_command(sub)
    _add_export_c_command(sub)
    _add_export_fmu_command(sub)
    return parser


def _add_simulate_command(sub):
    """The ``simulate`` command's options."""
    p = sub.add_parser("simulate", help="simulate one scenario, write a CSV",
                       description="Simulate one scenario and write every "
                       "signal of the loop as CSV (one row per time point, "
                       "'time' first).")
    p.add_argument("--scenario", default="ks22", metavar="NAME",
                   help=f"one of {', '.join(scenario_names())} "
                   "(default ks22)")
    p.add_argument("--controller", choices=list(CONTROLLERS),
                   default="smc", help="the paper's SMC (default, with "
                   "--gains), the tuned SMC, or a linear baseline: PID or "
                   "resonance-ratio control")
    p.add_argument("--gains", default=None, metavar="PRESET",
                   help="gain preset of --controller smc (default paper: "
                   "Table 3); refused for the other controllers")
    p.add_argument("--feedforward", choices=["on", "off"], default=None,
                   help="flatness feedforward of --controller pid or rrc "
                   "(default on); refused for the SMC")
    _add_run_options(p)
    _add_drive_options(p)
    p.add_argument("--csv", required=True, metavar="FILE",
                   help="output CSV file")
    p.add_argument("--accept-warnings", action="store_true",
                   help="exit 0 even when the run loses the load or lives "
                   "at the torque limit (by default the CSV is written, "
                   "the warning printed and the exit status is 3)")


def _add_report_command(sub):
    """The ``report`` command's options."""
    p = sub.add_parser(
        "report", help="baseline-vs-SMC comparison report (the main job)",
        description="Run every controller on every scenario and over a "
        "K_s grid, and write DIR/report.html (self-contained), "
        "DIR/metrics.csv and DIR/metrics.json.")
    p.add_argument("--out", default="report", metavar="DIR",
                   help="output folder (default ./report; created if "
                   "missing, existing files replaced whole)")
    p.add_argument("--controllers", default=None,
                   metavar="LIST", help="comma-separated, from "
                   f"{', '.join(CONTROLLERS)} (default "
                   f"{','.join(DEFAULT_CONTROLLERS)})")
    p.add_argument("--scenarios", default=None,
                   metavar="LIST", help="comma-separated scenario names, "
                   "each optionally modified as name:KEY=VALUE (e.g. "
                   f"ks22:K_s=24) (default {','.join(DEFAULT_SCENARIOS)})")
    p.add_argument("--K-s", dest="K_s", default=None, metavar="LIST",
        help="true stiffnesses of the robustness pass (default 10 values "
        "over [21, 39]); 'none' skips it")
    p.add_argument("--t-final", type=_positive_float, metavar="SECONDS",
                   help="horizon of every run (default the scenarios' 5 s; "
                   "at least 2 s with the robustness pass)")
    p.add_argument("--engine", choices=["auto", "python", "compiled"],
                   default="auto", help="simulation engine (default auto)")
    p.add_argument("--sweep-n", type=int, default=None, metavar="N",
                   help="parameter sets of the robustness sweep (default "
                   "24; 0 skips it)")
    p.add_argument("--drive", metavar="FILE", help="a drive file (TOML, "
                   "twomass_ctrl.run.drivefile) or a shipped one's name: every "
                   "family designed for that drive (design --drive, "
                   "cached) and judged on its duty by its requirements, "
                   "with the ideal drive's verdict beside it; --controllers "
                   "then adds registered controllers as shipped. Default "
                   "paper_reference (the paper's plant on the reference "
                   "drive) unless --controllers, --scenarios, --K-s, "
                   "--t-final, --sweep-n or a drive option asks for the "
                   "registered controllers on the paper's plant; 'ideal' "
                   "asks for those on the ideal drive")
    p.add_argument("--ideal", action="store_true",
                   help="with --drive: add the ideal drive's column for a "
                   "plant other than the paper's or a limit other than "
                   "100 N m (designs every family for it: continuous runs, "
                   "several minutes; cached)")
    p.add_argument("--budget", dest="design_budget", type=_nonneg_int,
                   default=None, metavar="N", help="with --drive: candidate "
                   "evaluations per family and seed (default 40)")
    _add_search_options(p)
    _add_drive_options(p, T_max=DEFAULT_T_MAX)


def _add_reproduce_command(sub):
    """The ``reproduce`` command's options."""
    p = sub.add_parser(
        "reproduce", help="the paper's Figs. 4-16 and its claims, measured",
        description="Simulate the paper's scenarios with Table 3's gains, "
        "write Figs. 4-16 (PNG and SVG) and the claims table (claims.md, "
        "claims.json), also measured with the tuned preset.")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created if missing)")
    p.add_argument("--presets", default="paper,tuned", metavar="LIST",
                   help="gain presets for the claims table (default "
                   "paper,tuned)")
    p.add_argument("--sign-horizon", type=_positive_float, default=0.5,
                   metavar="SECONDS", help="horizon of the arctan-vs-bare-"
                   "sign torque comparison (default 0.5 s)")


def _add_tune_command(sub):
    """The ``tune`` command's options."""
    p = sub.add_parser(
        "tune", help="worst-case gain search over the K_s range",
        description="Seeded (1+1)-ES on the SMC gains minimising the worst "
        "settling time of |e_l| <= 2e-4 rad over K_s in [21, 39] (7 values, "
        "ends included) on the paper's sine and load torque.")
    p.add_argument("--budget", type=int, default=60,
                   help="candidate evaluations (default 60)")
    p.add_argument("--seed", type=int, default=1, help="random seed")
    p.add_argument("--start", default="paper", metavar="PRESET",
                   help="starting gain preset (default paper)")
    p.add_argument("--T-max", dest="T_max", type=_positive_float,
                   default=float("inf"), metavar="NM",
                   help="motor torque limit in the loop (default none)")
    p.add_argument("--horizon", type=_positive_float, default=2.0,
                   metavar="SECONDS", help="simulated time per candidate")
    p.add_argument("--json", metavar="FILE",
                   help="write the result (gains, evaluation, history)")


def _add_design_command(sub):
    """The ``design`` command's options."""
    p = sub.add_parser(
        "design", help="equal-effort design search on the held-out "
        "objective", description="Search one controller family's design "
        "with the seeded (1+1)-ES every shipped design came from, on the "
        "held-out design scenarios (twomass_ctrl.design.search), under a torque "
        "limit; prints the values (the shipped presets: --budget 150 "
        "--seed 0).")
    p.add_argument("--family", choices=["smc", "pid", "rrc", "statefb"],
                   help="the family to search on the paper's plant "
                   "(without --drive)")
    p.add_argument("--drive", metavar="FILE", help="a drive file (TOML): "
                   "design every family for that drive at equal effort "
                   "(twomass_ctrl.design.for_drive; --families, --budget, "
                   "--seeds, --workers)")
    p.add_argument("--families", default=None, metavar="LIST",
                   help="with --drive: comma-separated (default "
                   "smc,pid,rrc,statefb)")
    _add_search_options(p)
    p.add_argument("--budget", type=_nonneg_int, default=None,
                   help="candidate evaluations (default 150; with --drive "
                   "per family and seed, default 40)")
    p.add_argument("--seed", type=_nonneg_int, default=0,
                   help="random seed (default 0; without --drive)")
    p.add_argument("--T-max", dest="T_max", type=_positive_float,
                   default=None, metavar="N_M",
                   help="torque limit (default the report's, 100 N m)")
    p.add_argument("--json", metavar="FILE",
                   help="write the result (values, scores, history)")
    p.add_argument("--save", metavar="DIR",
                   help="with --drive: also write the design into DIR "
                   "under the name the cache files it by (how the shipped "
                   "drives' designs are made)")


def _add_drive_file_command(sub):
    """The ``drive-file`` command's options."""
    p = sub.add_parser(
        "drive-file", help="print a shipped drive file (a start for yours)",
        description="Print one of the drive files that ship with the "
        "toolbox (twomass_ctrl.run.drivefile), e.g. twomass-ctrl drive-file "
        "conveyor_1khz > my.toml; without a name, list them.")
    p.add_argument("name", nargs="?", help="a shipped drive's name")


def _add_sweep_command(sub):
    """The ``sweep`` command's options."""
    p = sub.add_parser(
        "sweep", help="Monte Carlo / grid sweep: metrics only, resumable",
        description="Run controllers over sampled parameter sets, keep "
        "only the chosen metrics per run, stream them into a Parquet store "
        "(resumable), and print percentiles, failures and the worst runs.")
    p.add_argument("--controllers", default="smc,pid", metavar="LIST",
                   help=f"comma-separated, from {', '.join(CONTROLLERS)} "
                   "(default smc,pid)")
    p.add_argument("--scenario", default="ks22", metavar="NAME",
                   help="the run every parameter set modifies (default "
                   "ks22)")
    p.add_argument("--param", action="append", default=[],
                   metavar="NAME=DIST", help="a dimension, e.g. "
                   "K_s=uniform:21:39, B_m=loguniform:1e-3:4e-3, "
                   "T_L_amplitude=grid:0:1:2 (repeat; default: K_s over "
                   "[21, 39], J_l +-30 %%, B_m and B_l x0.5-x2, load "
                   "amplitude 0-2 N m)")
    p.add_argument("--n", type=int, default=None,
                   help="parameter sets (default 200; the grid sampler: "
                   "its size)")
    p.add_argument("--sampler", default="lhs",
                   choices=["lhs", "sobol", "random", "grid"])
    p.add_argument("--seed", type=_nonneg_int, default=0,
                   help="random seed (default 0)")
    p.add_argument("--metrics", default=None, metavar="LIST",
                   help="comma-separated metric names (default IAE, RMS "
                   "e_l, peak|T_m|, RMS T_sp)")
    p.add_argument("--store", metavar="DIR", help="Parquet store folder "
                   "(rows written as chunks finish)")
    p.add_argument("--resume", action="store_true",
                   help="run only what the store lacks")
    p.add_argument("--executor", default="threads",
                   choices=["threads", "processes"])
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="threads or processes (default: the cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a dask "
                   "scheduler (tcp://host:port), or 'local' for a "
                   "LocalCluster of --workers processes")
    p.add_argument("--t-final", type=_positive_float, metavar="SECONDS",
                   help="horizon of every run (default the scenario's)")


def _add_reaching_command(sub):
    """The ``reaching`` command's options."""
    p = sub.add_parser(
        "reaching", help="check the reaching condition Eq. (27) along runs",
        description="Simulate a gain preset over K_s values and report "
        "whether k_m > |delta_m| (Eq. 27) holds along each run.")
    p.add_argument("--gains", default="paper", metavar="PRESET")
    p.add_argument("--K-s", dest="K_s", default="21,30,39", metavar="LIST",
                   help="comma-separated true stiffnesses (default "
                   "21,30,39)")


def _add_export_c_command(sub):
    """The ``export-c`` command's options."""
    p = sub.add_parser(
        "export-c", help="export the sampled controller as portable C99",
        description="Write PREFIX.h and PREFIX.c in --out: one sample of "
        "the discrete controller (state and parameter structs, init, "
        "step), translated from the kernels the toolbox simulates.")
    _export_options(p)
    p.add_argument("--out", default=".", metavar="DIR",
                   help="output folder (default .)")
    p.add_argument("--prefix", default="twomass_smc",
                   help="file and C name prefix (a C identifier)")
    p.add_argument("--real", choices=["double", "float"], default="double")
    p.add_argument("--compile", action="store_true",
                   help="also compile it with cc (-std=c99 -Wall -Wextra "
                   "-Werror -pedantic) into PREFIX.so")


def _add_export_fmu_command(sub):
    """The ``export-fmu`` command's options."""
    p = sub.add_parser(
        "export-fmu", help="export the sampled controller as an FMI 2.0 "
        "co-simulation FMU",
        description="Write FILE.fmu: an FMI 2.0 co-simulation FMU of the "
        "discrete controller (modelDescription.xml with every input, output "
        "and parameter and its unit; the binary for this platform, compiled "
        "with cc; the C sources export-c writes, the FMI wrapper and the FMI "
        "headers). fmi2DoStep(t, h) takes the samples k Ts in [t, t + h); "
        "the outputs are then the last sample's, held (zero-order hold).")
    _export_options(p)
    p.add_argument("--out", default=None, metavar="FILE",
                   help="the FMU file (default CONTROLLER.fmu in the "
                   "current folder; replaced whole if it exists)")
    p.add_argument("--prefix", default=None,
                   help="C name prefix and modelIdentifier (a C identifier; "
                   "default: the file name, other characters as _)")
    p.add_argument("--model-name", default=None, metavar="NAME",
                   help="modelName (default: the controller's name)")



def _export_options(p):
    """The options export-c and export-fmu share: which controller (every
    registered one but the exported C itself), for which drive."""
    p.add_argument("--controller", default="smc",
                   choices=[c for c in CONTROLLERS if c != "smc-tuned-c"])
    p.add_argument("--gains", default=None, metavar="PRESET",
                   help="gain preset of --controller smc")
    p.add_argument("--Ts", type=_positive_float, required=True,
                   metavar="SECONDS", help="sample period")
    p.add_argument("--delay", type=_nonneg_int, default=0, metavar="N",
                   help="computation delay in samples")
    p.add_argument("--encoder-counts", type=_positive_int, default=None,
                   metavar="N", help="encoder counts per revolution (the "
                   "controller then reads encoders and estimated speeds; "
                   "smc-discrete is designed for them)")


def _export_loop(args):
    """The loop an export command exports."""
    return build_loop(args.controller, gains=args.gains,
                      drive=DriveSpec(Ts=args.Ts, delay=args.delay,
                                      encoder_counts=args.encoder_counts))


def _export_c(args):
    loop = _export_loop(args)
    ex = export_c(loop, args.Ts, args.out, prefix=args.prefix,
                  real=args.real)
    print(f"{args.controller} at Ts = {args.Ts:g} s -> {ex.header}, "
          f"{ex.source} ({len(ex.states)} states, {len(ex.inputs)} inputs, "
          f"{len(ex.outputs)} outputs)")
    if args.compile:
        print(f"compiled -> {build_shared(ex)}")
    return 0


def _export_fmu(args):
    out = args.out if args.out is not None else f"{args.controller}.fmu"
    # the target first: a mistake there costs no build
    _check_writable_file(out, "--out")
    loop = _export_loop(args)
    fx = export_fmu(loop, args.Ts, out, prefix=args.prefix,
                    model_name=args.model_name or args.controller)
    count = {c: len(fx.names(c)) for c in ("input", "output", "parameter")}
    print(f"{args.controller} at Ts = {args.Ts:g} s -> {fx.path} (FMI 2.0 "
          f"co-simulation, modelIdentifier {fx.model_identifier}, "
          f"binaries/{fx.platform}; {count['input']} inputs, "
          f"{count['output']} outputs, {count['parameter']} parameters)")
    return 0


def _float_list(text, option):
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"{option} {text!r}: give comma-separated "
                         "numbers") from None
    if not values or any(not np.isfinite(v) or v <= 0 for v in values):
        raise UsageError(f"{option} {text!r}: every value must be a finite "
                         "number > 0")
    return values


def _scenario_arg(text):
    """A ``--scenarios`` entry: a name, or ``name:KEY=VALUE[:KEY=VALUE]``
    for a modified scenario (true-plant keys such as ``K_s``, ``t_final``,
    ``dt``)."""
    name, *pairs = text.split(":")
    if not pairs:
        return name
    over = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        try:
            over[key.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--scenarios: {pair!r} in {text!r} is not "
                             "KEY=NUMBER (e.g. ks22:K_s=24)") from None
        if not sep:
            raise UsageError(f"--scenarios: {pair!r} in {text!r} is not "
                             "KEY=NUMBER (e.g. ks22:K_s=24)")
    try:
        return scenario(name, **over)
    except ValueError as err:
        raise UsageError(f"--scenarios {text!r}: {err}") from None


def _report_drive(args, out):
    names = [v.strip() for v in (args.controllers or "").split(",")
             if v.strip()]
    start = time.perf_counter()
    opts = _search_args(args)
    res = report_for_drive(args.drive, extra=names, budget=opts["budget"],
                           seeds=opts["seeds"], workers=opts["workers"],
                           progress=True, engine=args.engine,
                           ideal=True if args.ideal else None)
    path = res.write(out)
    print(res)
    runs = res.wall_time + (res.ideal.wall_time if res.ideal else 0.0)
    ideal = f" + {res.ideal.wall_time:.1f} s on the ideal drive" \
        if res.ideal else ""
    print(f"report: {path} (+ metrics.csv, metrics.json); runs "
          f"{res.wall_time:.1f} s{ideal} (as in the report, compiling "
          f"included), design and writing "
          f"{time.perf_counter() - start - runs:.1f} s")
    return 0


def _report(args):
    out = Path(args.out)
    try:
        check_output_folder(out, lambda n: n in REPORT_FILES, "--out")
    except ValueError as err:
        raise UsageError(str(err)) from None
    given = [k for k in ("scenarios", "t_final", "sweep_n")
             if getattr(args, k) is not None] + (
        ["K_s"] if args.K_s is not None else []) + _drive_given(args)
    if args.drive is None and not given and args.controllers is None:
        args.drive = "paper_reference"         # the default: a real drive
    if args.drive == "ideal":
        args.drive = None                      # the registered controllers
        if args.ideal:
            raise UsageError("--ideal goes with a drive file")
    elif args.drive is not None:
        if given:
            opts = ", ".join("--" + g.replace("_", "-") for g in given)
            raise UsageError(
                "--drive takes the plant, drive, duty and requirements from "
                f"the file: leave out {opts}")
        return _report_drive(args, out)
    if args.ideal:
        raise UsageError("--ideal goes with --drive")
    for opt in ("seeds", "workers", "design_budget"):
        if getattr(args, opt) is not None:
            raise UsageError(f"--{opt.replace('design_', '')} goes with "
                             "--drive")
    if args.controllers is None:
        args.controllers = ",".join(DEFAULT_CONTROLLERS)
    if args.scenarios is None:
        args.scenarios = ",".join(DEFAULT_SCENARIOS)
    if args.K_s is None:
        args.K_s = ",".join(f"{k:g}" for k in DEFAULT_ROBUST_K_S)
    names = lambda text: [v.strip() for v in text.split(",") if v.strip()]
    ks = [] if args.K_s.strip().lower() == "none" else \
        _float_list(args.K_s, "--K-s")
    start = time.perf_counter()
    sweep_n = {} if args.sweep_n is None else {"sweep_n": args.sweep_n}
    res = compare(names(args.controllers),
                  [_scenario_arg(v) for v in names(args.scenarios)],
                  robust_K_s=ks, t_final=args.t_final, engine=args.engine,
                  drive=drive_of(args) or DriveSpec(), **sweep_n)
    path = res.write(out)
    print(res)
    # one wall time: the report's (the runs), as in the HTML; writing apart
    print(f"report: {path} (+ metrics.csv, metrics.json); runs "
          f"{res.wall_time:.1f} s (as in the report), writing "
          f"{time.perf_counter() - start - res.wall_time:.1f} s")
    return 0


def _reproduce(args):
    start = time.perf_counter()
    rep = reproduce(args.out, presets=[p.strip() for p in
                                       args.presets.split(",") if p.strip()],
                    sign_horizon=args.sign_horizon,
                    progress=lambda msg: print(f"  simulating {msg}"))
    print(claims_markdown(rep.claims))
    n = sum(len(paths) for paths, _ in rep.figures.values())
    print(f"{n} figure files, claims.md and claims.json in {args.out} "
          f"({time.perf_counter() - start:.1f} s)")
    return 0


def _tune(args):
    if args.budget < 0:
        raise UsageError(f"--budget {args.budget}: must be >= 0")
    if args.json:
        _check_writable_file(args.json, "--json")
    start = time.perf_counter()
    res = search(budget=args.budget, seed=args.seed, start=args.start,
                 T_max=args.T_max, horizon=args.horizon,
                 progress=lambda i, best: print(
                     f"  {i:4d}/{args.budget}: worst settling "
                     f"{format_time(best, '.4f')}"))
    ev = res.evaluation
    print(f"worst-case settling time {format_time(ev.worst, '.4f')} "
          f"(peak |T_m| {ev.peak_torque:.1f} N m, "
          f"{time.perf_counter() - start:.0f} s)")
    for k, v in sorted(res.gains.items()):
        print(f"  {k:9s} = {v:.6g}")
    if args.json:
        atomic_write(args.json, res.to_json(), "--json")
    return 0


def _add_search_options(p):
    p.add_argument("--seeds", default=None, metavar="LIST",
                   help="with --drive: seeds of every family's search "
                   "(default 0,1,2)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   metavar="N", help="with --drive: processes (default the "
                   "CPUs)")
    p.add_argument("--no-cache", action="store_true",
                   help="with --drive: design again even if a design of "
                   "this file's content is cached")


def _search_args(args):
    budget = getattr(args, "design_budget", None)
    if budget is None:
        budget = DRIVE_BUDGET
    seeds = DRIVE_SEEDS if args.seeds is None else _seed_list(args.seeds)
    return {"budget": budget, "seeds": seeds, "workers": args.workers,
            "cache": not args.no_cache}


def _seed_list(text):
    try:
        seeds = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        seeds = []
    if not seeds or any(v < 0 for v in seeds):
        raise UsageError(f"--seeds {text!r}: give comma-separated whole "
                         "numbers >= 0, e.g. 0,1,2")
    return seeds


def _drive_given(args):
    # the drive options a user set (a drive file brings its own)
    defaults = {"Ts": None, "delay": 0, "encoder_counts": None,
                "noise_std": 0.0, "speed_filter": 5e-4,
                "T_max": DEFAULT_T_MAX, "slew_rate": None, "tau_torque": 0.0}
    return [k for k, v in defaults.items() if getattr(args, k) != v]


def _print_design(d):
    print(f"{d.drive_file.name}: {len(d.families)} families x "
          f"{len(d.seeds)} seeds x budget {d.budget}"
          + (" (from the cache)" if d.cached else f" in {d.seconds:.0f} s"))
    for row in d.table():
        print(f"  {row['family']:8s} objective {row['objective']:8.3f}  "
              f"(rule {row['start']:.3f}, spread over seeds "
              f"{row['spread']:.3f})")
        for k, v in row["values"].items():
            print(f"      {k:9s} = {v:.6g}")


def _design_drive(args):
    import json

    if args.json:
        _check_writable_file(args.json, "--json")
    fams = DRIVE_FAMILIES if args.families is None else [
        v.strip() for v in args.families.split(",") if v.strip()]
    opts = _search_args(args)
    if args.budget is not None:
        opts["budget"] = args.budget
    if args.save is not None and not Path(args.save).is_dir():
        raise UsageError(f"--save {args.save!r}: not a folder")
    d = design_for_drive(args.drive, fams, progress=True, **opts)
    _print_design(d)
    if args.json:
        atomic_write(args.json, json.dumps(d.to_dict(), indent=2), "--json")
    if args.save is not None:
        print(f"design written to {save_design(d, args.save)}")
    return 0


def _drive_file(args):
    if args.name is None:
        for name in SHIPPED_DRIVES:
            print(f"{name}: {load_drive_file(name).description}")
        return 0
    sys.stdout.write(shipped_drive(args.name).read_text(encoding="utf-8"))
    return 0


def _design(args):
    import json

    if args.save is not None and args.drive is None:
        raise UsageError("--save goes with --drive")
    if args.drive is not None:
        if args.family is not None or args.T_max is not None:
            raise UsageError("--drive designs every family for the file's "
                             "drive and limit: leave out --family and "
                             "--T-max (use --families)")
        return _design_drive(args)
    if args.family is None:
        raise UsageError("give --family (the paper's plant) or --drive FILE "
                         "(every family for that drive)")
    for opt in ("families", "seeds", "workers"):
        if getattr(args, opt) is not None:
            raise UsageError(f"--{opt} goes with --drive")
    if args.budget is None:
        args.budget = 150
    if args.json:
        _check_writable_file(args.json, "--json")
    T_max = DESIGN_T_MAX if args.T_max is None else args.T_max
    start = time.perf_counter()
    res = design_search(args.family, budget=args.budget, seed=args.seed,
                        T_max=T_max, progress=lambda i, best: print(
                            f"  {i:4d}/{args.budget}: objective {best:.4f}")
                        if i % 10 == 0 or i == args.budget else None)
    print(f"{args.family}: objective {res.worst:.4f} "
          f"({time.perf_counter() - start:.0f} s, T_max = {T_max:g} N m)")
    for k, v in res.values.items():
        print(f"  {k:9s} = {v!r}")
    if args.json:
        atomic_write(args.json, json.dumps(res.to_dict(), indent=2),
                     "--json")
    return 0


def _sweep(args):
    names = [v.strip() for v in args.controllers.split(",") if v.strip()]
    if not names:
        raise UsageError("--controllers: give at least one")
    space = {}
    for item in args.param:
        key, sep, dist = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--param {item!r}: give NAME=DIST, e.g. "
                             "K_s=uniform:21:39")
        space[key.strip()] = parse_distribution(dist)
    space = space or default_space()
    metrics = [m.strip() for m in args.metrics.split(",") if m.strip()] \
        if args.metrics else list(DEFAULT_METRICS)
    over = {} if args.t_final is None else {"t_final": args.t_final}
    sc = scenario(args.scenario, **over)
    n = args.n if args.n is not None or args.sampler == "grid" else 200
    loops = {c: build_loop(c) for c in names}
    res = run_sweep(loops, sc, space, n, sampler=args.sampler,
                    seed=args.seed, metrics=metrics, store=args.store,
                    resume=args.resume, executor=args.executor,
                    workers=args.workers, client=args.scheduler)
    for m in res.metrics:
        print(f"{m} percentiles (p50 / p90 / p99):")
        for c, q in res.percentiles(m).items():
            print(f"  {c:10s} " + " / ".join(f"{v:.4g}" for v in
                                              q.values()))
    m = res.metrics[0]
    for c in res.controllers:
        w = res.worst(m, 1, controller=c)[0]
        corner = ", ".join(f"{p} = {w[p]:.4g}" for p in res.parameters)
        val = f"{w[m]:.4g}" if w["status"] == "ok" else w["status"]
        print(f"worst {m} of {c}: {val} at {corner}")
    print(res.summary() + (f"; store {args.store}" if args.store else ""))
    return 0


def _reaching(args):
    ks = _float_list(args.K_s, "--K-s")
    for r in reaching_check(args.gains, ks):
        print(f"K_s = {r.K_s:g}: Eq. (27) {'holds' if r.holds else 'FAILS'}"
              f"; min(k_m - |delta_m|) = {r.min_margin:.4g} rad/s^2, "
              f"min k_m/|delta_m| = {r.min_ratio:.4g}")
    return 0


def _simulate(args):
    _check_writable_file(args.csv)
    overrides = {}
    if args.t_final is not None:
        overrides["t_final"] = args.t_final
    if args.K_s is not None:
        overrides["K_s"] = args.K_s
    sc = scenario(args.scenario, **overrides)
    drive = drive_of(args)
    loop = build_loop(args.controller, gains=args.gains,
                      feedforward=None if args.feedforward is None else
                      args.feedforward == "on", drive=drive)
    start = time.perf_counter()
    with warnings.catch_warnings():
        # said below, once, in the CLI's words
        warnings.simplefilter("ignore", RunWarning)
        resp = simulate(loop, sc, engine=args.engine, rtol=args.rtol,
                        atol=args.atol, method=args.method)
    wall = time.perf_counter() - start
    write_csv(args.csv, resp)
    print(f"{sc.name}: {resp.time.size} points x {len(resp.output_labels)} "
          f"signals -> {args.csv} ({wall:.2f} s)")
    if drive is not None:
        print(f"drive: {drive.describe()}")
        for note in loop.implementation_notes:
            if not note.startswith(("theta", "omega")):
                continue
            print(f"  reads {note}")
    for text in resp.warnings:
        print(f"twomass-ctrl simulate: warning: {args.controller} on "
              f"{sc.name}: {text}", file=sys.stderr)
    if resp.warnings and not args.accept_warnings:
        print("twomass-ctrl simulate: the run failed in all but name (exit "
              "3); --accept-warnings to exit 0 anyway", file=sys.stderr)
        return 3
    return 0


def main(argv=None):
    """Entry point; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return {"simulate": _simulate, "report": _report,
                "reproduce": _reproduce, "tune": _tune, "sweep": _sweep,
                "design": _design, "drive-file": _drive_file,
                "reaching": _reaching, "export-c": _export_c,
                "export-fmu": _export_fmu}[args.command](
                    args)
    except (UsageError, ValueError, EngineError, SimulationError) as err:
        print(f"twomass-ctrl {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        where = f" ({err.filename})" if getattr(err, "filename", None) and \
            str(err.filename) not in str(err) else ""
        print(f"twomass-ctrl {args.command}: error: {err}{where}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        print(f"twomass-ctrl {args.command}: "
              f"{str(err) or 'interrupted; nothing was written'}",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
