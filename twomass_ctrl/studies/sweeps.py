"""Monte Carlo and grid sweeps: many runs, metrics only, resumable.

:func:`sweep` draws parameter sets from a ``space`` of named
distributions, runs every controller on each (compiled engine), keeps only
the chosen metrics of each run (a row of well under 1 KB; the response is
dropped at once) and streams the rows into a store on disk as chunks
finish. ``resume=True`` after a crash or Ctrl-C runs only the runs the store
lacks. Execution is in-process threads (the compiled engine releases the
GIL), worker processes, or a ``dask.distributed`` cluster; the same sweep
gives the same table on each.

The store is a folder of Parquet files (``part-<first run>-<label>.parquet``, one per
finished chunk, each written whole and renamed into place) beside a
``sweep.json`` that records the sweep's definition. Parquet because the
result is a table of typed columns, appended by files, read by pandas,
pyarrow and dask alike; zarr's chunked n-d arrays fit fields, not records.
A store made by another definition is refused (the differing keys named),
so two sweeps are never mixed.

A run that diverges, fails in the solver or whose parameters are out of
range is a row with ``status`` ``'diverged'``, ``'failed'`` or
``'invalid'``, its failure time and message, and no metric values (NaN
there means "no value", never a measured number; every analysis method
leaves those rows out and counts them).

Each worker builds the compiled loop once (from the disk cache of generated
modules and numba's cache on *its* machine: a dask worker on another host
compiles on its first chunk, then reuses its own cache).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import warnings
from concurrent.futures import (
    FIRST_COMPLETED,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    wait,
)
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._version import __version__
from ..core.blocks import is_number
from ..core.engine import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, SimulationError
from ..core.engine.integrate import _runner, check_solver
from ..core.files import atomic_write, remove_leftovers
from ..paper import K_S_RANGE, TABLE2
from ..run.metrics import METRICS, load_error
from ..run.scenarios import as_scenario

__all__ = ["Uniform", "LogUniform", "Normal", "Choice", "Grid", "SAMPLERS",
           "samples", "sweep", "SweepResult", "parse_distribution",
           "default_space", "read_store"]

#: Samplers by name: a full factorial over Grid/Choice dimensions, seeded
#: Latin hypercube and scrambled Sobol (scipy.stats.qmc), plain random.
SAMPLERS = ("grid", "lhs", "sobol", "random")

#: Metrics a sweep keeps when none are named.
DEFAULT_METRICS = ("IAE", "RMS e_l", "peak|T_m|", "RMS T_sp")


#: The most runs a sweep draws or a grid spans: every parameter set is a
#: dict held in memory (and a row of the result), so beyond this a sweep
#: cannot be held (and would run for days).
MAX_RUNS = 10**7


def _finite(name, v):
    try:
        ok = is_number(v) and math.isfinite(v)
    except OverflowError:                  # an int beyond a float
        ok = False
    if not ok:
        raise ValueError(f"{name} = {v!r} must be a finite number")
    return float(v)


@dataclass(frozen=True)
class Uniform:
    """``low <= x < high``, uniform."""

    low: float
    high: float

    def __post_init__(self):
        lo, hi = _finite("low", self.low), _finite("high", self.high)
        if not lo < hi:
            raise ValueError(f"Uniform({lo:g}, {hi:g}): need low < high")
        if not math.isfinite(hi - lo):
            raise ValueError(f"Uniform({lo:g}, {hi:g}): high - low is "
                             "beyond the float range; narrow it")
        # floats, not the ints given (numpy makes an int beyond int64 an
        # object array)
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    def ppf(self, u):
        return self.low + (self.high - self.low) * np.asarray(u)

    def spec(self):
        return ["uniform", self.low, self.high]


@dataclass(frozen=True)
class LogUniform:
    """``log x`` uniform on ``[log low, log high)``, ``0 < low < high``."""

    low: float
    high: float

    def __post_init__(self):
        lo, hi = _finite("low", self.low), _finite("high", self.high)
        if not 0 < lo < hi:
            raise ValueError(f"LogUniform({lo:g}, {hi:g}): need 0 < low < "
                             "high")
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    def ppf(self, u):
        lo, hi = math.log(self.low), math.log(self.high)
        return np.exp(lo + (hi - lo) * np.asarray(u))

    def spec(self):
        return ["loguniform", self.low, self.high]


@dataclass(frozen=True)
class Normal:
    """Normal ``(mean, std)`` truncated to ``[low, high]``."""

    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self):
        _finite("mean", self.mean)
        if _finite("std", self.std) <= 0:
            raise ValueError(f"Normal: std = {self.std:g} must be > 0")
        lo = self.low if self.low == -math.inf else _finite("low", self.low)
        hi = self.high if self.high == math.inf else _finite("high",
                                                              self.high)
        if not lo < hi:
            raise ValueError(f"Normal: bounds [{lo:g}, {hi:g}] are empty or "
                             "inverted")
        for key, v in (("mean", float(self.mean)), ("std", float(self.std)),
                       ("low", float(lo)), ("high", float(hi))):
            object.__setattr__(self, key, v)

    def ppf(self, u):
        from scipy.stats import truncnorm
        a = (self.low - self.mean) / self.std
        b = (self.high - self.mean) / self.std
        return truncnorm.ppf(np.asarray(u), a, b, loc=self.mean,
                             scale=self.std)

    def spec(self):
        return ["normal", self.mean, self.std, self.low, self.high]


@dataclass(frozen=True)
class Choice:
    """One of ``values``, equally likely (a discrete dimension)."""

    values: tuple

    def __post_init__(self):
        if isinstance(self.values, (str, bytes)) or not hasattr(
                self.values, "__iter__"):
            raise ValueError(f"Choice: values = {self.values!r} must be a "
                             "sequence of numbers")
        vals = tuple(self.values)
        if not vals:
            raise ValueError("Choice: give at least one value")
        object.__setattr__(self, "values", tuple(_finite("value", v)
                                                 for v in vals))

    def ppf(self, u):
        k = len(self.values)
        idx = np.minimum((np.asarray(u) * k).astype(int), k - 1)
        return np.asarray(self.values)[idx]

    def spec(self):
        return ["choice", *self.values]


@dataclass(frozen=True)
class Grid(Choice):
    """Fixed levels: every one of them under the ``'grid'`` sampler."""

    def spec(self):
        return ["grid", *self.values]


_KINDS = {"uniform": Uniform, "loguniform": LogUniform, "normal": Normal,
          "choice": Choice, "grid": Grid}


def default_space():
    """The robustness question of a drive engineer, as a space: K_s over
    the paper's range, J_l +-30 %, B_m and B_l x0.5 to x2 (log-uniform)
    and the load torque's amplitude 0 to 2 N m."""
    return {"K_s": Uniform(*K_S_RANGE),
            "J_l": Uniform(0.7 * TABLE2["J_l"], 1.3 * TABLE2["J_l"]),
            "B_m": LogUniform(0.5 * TABLE2["B_m"], 2 * TABLE2["B_m"]),
            "B_l": LogUniform(0.5 * TABLE2["B_l"], 2 * TABLE2["B_l"]),
            "T_L_amplitude": Uniform(0.0, 2.0)}


def parse_distribution(text: str):
    """A distribution from ``'uniform:21:39'``, ``'loguniform:1e-4:1e-2'``,
    ``'normal:mean:std[:low:high]'``, ``'choice:a:b:...'``,
    ``'grid:a:b:...'`` or a bare number (fixed)."""
    if not isinstance(text, str):
        if is_number(text):                   # a bare number: fixed
            return Grid((_finite("value", text),))
        raise ValueError(f"distribution {text!r}: give a text such as "
                         "'uniform:21:39' or a number")
    parts = text.split(":")
    kind = parts[0].strip().lower()
    try:
        nums = [float(p) for p in parts[1:]]
        if kind not in _KINDS:
            return Grid((float(text),))
    except ValueError:
        raise ValueError(f"distribution {text!r}: give kind:number:... with "
                         f"a kind from {', '.join(_KINDS)}") from None
    cls = _KINDS[kind]
    if cls in (Choice, Grid):
        return cls(tuple(nums))
    try:
        return cls(*nums)
    except TypeError:
        raise ValueError(f"distribution {text!r}: wrong number of values "
                         f"for {kind}") from None


def _check_space(space):
    if not isinstance(space, dict) or not space:
        raise ValueError("space must be a non-empty dict of parameter name "
                         "to distribution")
    out = {}
    for k, d in space.items():
        try:
            if isinstance(d, str):
                d = parse_distribution(d)
            elif isinstance(d, (int, float)) and not isinstance(d, bool):
                d = Grid((d,))
        except ValueError as err:
            raise ValueError(f"space[{k!r}]: {err}") from None
        if not isinstance(d, (Uniform, LogUniform, Normal, Choice)):
            raise ValueError(f"space[{k!r}] = {d!r} is not a distribution "
                             "(Uniform, LogUniform, Normal, Choice, Grid)")
        out[str(k)] = d
    return out


def samples(space, n=None, sampler="lhs", seed=0) -> list:
    """The parameter sets of a sweep, in run order.

    Parameters
    ----------
    space : dict
        Parameter name -> distribution (or its text form, see
        :func:`parse_distribution`).
    n : int
        Number of runs (``'grid'``: None, the grid's size).
    sampler : {'grid', 'lhs', 'sobol', 'random'}
        How the unit cube is filled; the same seed gives the same sets on
        any machine.
    seed : int
        Seed of the sampler.

    Returns
    -------
    list of dict
    """
    space = _check_space(space)
    if sampler not in SAMPLERS:
        raise ValueError(f"sampler = {sampler!r}; choose one of "
                         f"{', '.join(SAMPLERS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
            or seed < 0:
        # the grid draws nothing, but a bad seed is refused all the same
        raise ValueError(f"seed = {seed!r} must be an integer >= 0")
    keys = list(space)
    if sampler == "grid":
        bad = [k for k, d in space.items() if not isinstance(d, Choice)]
        if bad:
            raise ValueError(f"the grid sampler needs Grid or Choice levels; "
                             f"{', '.join(bad)} are continuous")
        import itertools
        size = math.prod(len(space[k].values) for k in keys)
        if size > MAX_RUNS:
            raise ValueError(f"the grid has {size:.3g} points, more than "
                             f"MAX_RUNS = {MAX_RUNS:.0e}; use fewer levels or "
                             "a sampler")
        if n is not None and (isinstance(n, bool) or n != size):
            raise ValueError(f"n = {n!r}: the grid has {size} points "
                             "(leave n out)")
        combos = itertools.product(*(space[k].values for k in keys))
        return [dict(zip(keys, map(float, c))) for c in combos]
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or \
            not 0 < n <= MAX_RUNS:
        raise ValueError(f"n = {n!r} must be an integer > 0 (at most "
                         f"MAX_RUNS = {MAX_RUNS:.0e})")
    d = len(keys)
    from scipy.stats import qmc
    if sampler == "lhs":
        u = qmc.LatinHypercube(d=d, seed=int(seed)).random(int(n))
    elif sampler == "sobol":
        with warnings.catch_warnings():
            # a Sobol sequence is balanced at powers of 2; other n are
            # allowed (a prefix of the sequence), as scipy says
            warnings.simplefilter("ignore", UserWarning)
            u = qmc.Sobol(d=d, scramble=True, seed=int(seed)).random(int(n))
    else:
        u = np.random.default_rng(int(seed)).random((int(n), d))
    cols = {k: space[k].ppf(u[:, j]) for j, k in enumerate(keys)}
    for k, col in cols.items():
        # a normal of huge mean or std overflows
        if not np.all(np.isfinite(col)):
            raise ValueError(f"space[{k!r}] = {space[k]!r} draws values "
                             "beyond the float range; narrow it")
    return [{k: float(cols[k][i]) for k in keys} for i in range(int(n))]


def _param_hash(params) -> str:
    text = json.dumps({k: float(v).hex() for k, v in sorted(params.items())})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------ workers
_WORKER_RUNNERS: dict = {}


def _metric_functions(metrics):
    out = {}
    for m in metrics:
        if isinstance(m, str):
            if m not in METRICS:
                raise ValueError(f"unknown metric {m!r}; known: "
                                 f"{', '.join(METRICS)} (or give a function "
                                 "of a response)")
            out[m] = METRICS[m][0]
        elif callable(m):
            out[getattr(m, "__name__", "metric")] = m
        else:
            raise ValueError(f"metric {m!r} is neither a name nor a function")
    return out


def _run_chunk(payload, token, items, trace_signals=()):
    """Run ``items`` = [(run, controller, params)]; returns rows.

    ``payload`` is cloudpickle bytes of ``(loops, scenario, metrics,
    solver)`` (or the objects themselves in-process); the runner is built
    once per worker and token.
    """
    state = _WORKER_RUNNERS.get(token)
    if state is None:
        if isinstance(payload, bytes):
            import cloudpickle
            payload = cloudpickle.loads(payload)
        loops, scenario, metrics, solver = payload
        fns = _metric_functions(metrics)
        runners = {c: _runner(loop, scenario, "compiled")
                   for c, loop in loops.items()}
        state = (runners, scenario, fns, solver, loops)
        _WORKER_RUNNERS[token] = state
    runners, scenario, fns, solver, loops = state
    rows = []
    for run, controller, params in items:
        row = {"run": run, "controller": controller,
               "param_hash": _param_hash(params), **params,
               "status": "ok", "fail_time": math.nan, "message": ""}
        runner = runners[controller]
        try:
            resp = runner(scenario, params, None, solver["rtol"],
                          solver["atol"], solver["method"],
                          solver["max_steps"])
        except ValueError as err:
            row.update(status="invalid", message=str(err)[:200])
            resp = None
        except SimulationError as err:
            row.update(status="diverged" if "exceeded" in str(err) or
                       "diverged" in str(err) else "failed",
                       fail_time=float(err.time), message=str(err)[:200])
            resp = None
        for name, fn in fns.items():
            if resp is None:
                row[name] = math.nan
                continue
            try:
                row[name] = float(fn(resp))
            except ValueError as err:
                row.update(status="failed", message=f"metric {name}: "
                           f"{err}"[:200])
                row[name] = math.nan
        if resp is not None and trace_signals:
            step = max(1, resp.time.size // 200)
            # e_l: the true load error, as every metric reads it
            signals = {s: load_error(resp) if s == "e_l" else
                       resp.outputs[s] for s in trace_signals
                       if s in resp.output_labels}
            row["_trace"] = {"time": resp.time[::step].tolist(), **{
                s: np.asarray(v)[::step].tolist()
                for s, v in signals.items()}}
        rows.append(row)
    return rows


# -------------------------------------------------------------------- store
# PLR0913: the fields of a sweep's definition, as sweep() takes them
def _definition(loops, fingerprints, scenario, space, n, sampler, seed,  # noqa: PLR0913
                metrics, solver):
    return {
        "twomass_ctrl": __version__,
        # the fingerprint holds what the name and params do not (the
        # sample period, a smoothing, a sensor, a block): a store or a
        # worker's compiled runner is never reused for another loop
        "controllers": {c: {"name": loop.name,
                            "params": {k: repr(v) for k, v in
                                       sorted(loop.params.items())},
                            "fingerprint": fingerprints[c]}
                        for c, loop in loops.items()},
        "scenario": {"name": scenario.name, "t_final": scenario.t_final,
                     "dt": scenario.dt,
                     "params": {k: repr(v) for k, v in
                                sorted(scenario.params.items())}},
        "space": {k: d.spec() for k, d in space.items()}, "n": n,
        "sampler": sampler, "seed": seed,
        "metrics": [m if isinstance(m, str) else
                    getattr(m, "__name__", "metric") for m in metrics],
        "solver": solver,
    }


class _Store:
    """A folder of Parquet chunks and the sweep's definition."""

    def __init__(self, path, definition):
        self.path = Path(path)
        self.definition = definition

    def open(self, resume):
        meta = self.path / "sweep.json"
        remove_leftovers(self.path)
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(f"store {self.path}: exists and is not a "
                             "folder")
        if meta.exists():
            try:
                old = json.loads(meta.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise ValueError(f"store {self.path}: sweep.json cannot be "
                                 f"read ({err}); refusing to touch it") \
                    from None
            if old != self.definition:
                diff = sorted(k for k in set(old) | set(self.definition)
                              if old.get(k) != self.definition.get(k))
                raise ValueError(
                    f"store {self.path} belongs to a different sweep "
                    f"(differs in {', '.join(diff)}); use another store or "
                    "the same definition")
            if not resume and self.parts():
                raise ValueError(
                    f"store {self.path} already holds runs of this sweep; "
                    "pass resume=True (--resume) to run only the missing "
                    "ones, or use another store")
        else:
            if self.path.exists() and any(self.path.iterdir()):
                raise ValueError(f"store {self.path}: a folder with other "
                                 "files and no sweep.json; give an empty or "
                                 "new folder")
            self.path.mkdir(parents=True, exist_ok=True)
            atomic_write(meta, json.dumps(self.definition, indent=1),
                         "sweep store")

    def parts(self):
        return sorted(self.path.glob("part-*.parquet"))

    def read(self):
        import pyarrow.parquet as pq
        rows = []
        for p in self.parts():
            rows.extend(pq.read_table(p).to_pylist())
        return rows

    def write(self, rows):
        import pyarrow as pa
        import pyarrow.parquet as pq
        clean = [{k: v for k, v in r.items() if k != "_trace"} for r in rows]
        table = pa.Table.from_pylist(clean)
        first = min(r["run"] for r in rows)
        label = str(rows[0]["controller"])
        # readable, and injective in the label ('smc-x' and 'smc_x' would
        # read alike): the label's hash decides
        tag = "".join(ch if ch.isalnum() else "_" for ch in label)[:40]
        digest = hashlib.sha256(label.encode()).hexdigest()[:12]
        final = self.path / f"part-{first:09d}-{tag}-{digest}.parquet"
        buf = pa.BufferOutputStream()
        pq.write_table(table, buf)
        # whole or not at all, registered while it is written: a killed
        # or full-disk write leaves no part, and its temporary is removed
        # by the next open
        atomic_write(final, buf.getvalue().to_pybytes(), "sweep store part")


def read_store(path) -> list:
    """The rows a sweep store holds (for analysis without running again:
    ``SweepResult(read_store(path), ...)`` or ``pandas.DataFrame``)."""
    path = Path(path)
    if not (path / "sweep.json").is_file():
        raise ValueError(f"{path} is not a sweep store (no sweep.json)")
    return _Store(path, None).read()


# ------------------------------------------------------------------- result
@dataclass
class SweepResult:
    """What :func:`sweep` measured.

    Attributes
    ----------
    rows : list of dict
        One per run and controller: ``run``, ``controller``,
        ``param_hash``, the parameters, ``status``, ``fail_time``,
        ``message`` and the metrics (NaN where a run has no value).
    parameters, metrics : list of str
    traces : dict
        ``(run, controller) -> {signal: list}``: downsampled traces of the
        worst runs (see ``keep_worst``).
    wall_time : float
    """

    rows: list
    parameters: list
    metrics: list
    traces: dict = field(default_factory=dict)
    wall_time: float = 0.0
    store: Path | None = None

    def to_pandas(self):
        """The table as a DataFrame (needs pandas)."""
        import pandas as pd
        return pd.DataFrame(self.rows).sort_values(
            ["run", "controller"]).reset_index(drop=True)

    def _ok(self, controller=None):
        return [r for r in self.rows if r["status"] == "ok" and
                (controller is None or r["controller"] == controller)]

    @property
    def controllers(self):
        return list(dict.fromkeys(r["controller"] for r in self.rows))

    def counts(self) -> dict:
        """``controller -> {status: count}``."""
        out = {}
        for r in self.rows:
            d = out.setdefault(r["controller"], {})
            d[r["status"]] = d.get(r["status"], 0) + 1
        return out

    def percentiles(self, metric, q=(50, 90, 99)) -> dict:
        """``controller -> {q: value}`` over the successful runs."""
        self._metric(metric)
        out = {}
        for c in self.controllers:
            v = np.array([r[metric] for r in self._ok(c)], dtype=float)
            out[c] = {p: float(np.percentile(v, p)) if v.size else math.nan
                      for p in q}
        return out

    def worst(self, metric, k=5, controller=None) -> list:
        """The ``k`` runs with the largest ``metric`` (failed runs first:
        a failure is worse than any value)."""
        self._metric(metric)
        rows = [r for r in self.rows if controller is None or
                r["controller"] == controller]
        return sorted(rows, key=lambda r: (r["status"] == "ok",
                                           -(r[metric] if r["status"] ==
                                             "ok" else 0.0)))[:k]

    def sensitivity(self, metric) -> dict:
        """``controller -> {parameter: Spearman rank correlation}`` of each
        parameter with the metric, over the successful runs."""
        from scipy.stats import spearmanr
        self._metric(metric)
        out = {}
        for c in self.controllers:
            ok = self._ok(c)
            y = np.array([r[metric] for r in ok], dtype=float)
            out[c] = {}
            for p in self.parameters:
                x = np.array([r[p] for r in ok], dtype=float)
                if y.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
                    out[c][p] = math.nan
                else:
                    out[c][p] = float(spearmanr(x, y).statistic)
        return out

    def _metric(self, metric):
        if metric not in self.metrics:
            raise ValueError(f"metric {metric!r} was not kept by this "
                             f"sweep; kept: {', '.join(self.metrics)}")

    def summary(self) -> str:
        """One line: runs, failures per controller, wall time."""
        parts = []
        for c, d in self.counts().items():
            bad = sum(v for s, v in d.items() if s != "ok")
            parts.append(f"{c}: {d.get('ok', 0)} ok" +
                         (f", {bad} failed" if bad else ""))
        n = len({r["run"] for r in self.rows})
        return (f"{n} parameter sets x {len(self.controllers)} controllers "
                f"({'; '.join(parts)}) in {self.wall_time:.1f} s")

    def plot_cdf(self, metric, ax=None):
        """Empirical CDF of a metric per controller (log x)."""
        import matplotlib.pyplot as plt
        self._metric(metric)
        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        for c in self.controllers:
            v = np.sort([r[metric] for r in self._ok(c)])
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post",
                        label=f"{c} ({v.size} runs)")
        ax.set_xscale("log")
        _log_ticks(ax.xaxis)
        ax.set_xlabel(_label(metric))
        ax.set_ylabel("fraction of runs <= value")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        return ax

    def plot_worst(self, metric, controller=None, ax=None):
        """The metric against the parameter it correlates with most."""
        import matplotlib.pyplot as plt
        self._metric(metric)
        controller = controller or self.controllers[0]
        sens = self.sensitivity(metric)[controller]
        finite = {p: abs(v) for p, v in sens.items() if not math.isnan(v)}
        p = max(finite, key=finite.get) if finite else self.parameters[0]
        if ax is None:
            _, ax = plt.subplots(figsize=(7, 4), layout="constrained")
        ok = self._ok(controller)
        ax.semilogy([r[p] for r in ok], [r[metric] for r in ok], ".",
                    ms=4, label=controller)
        _log_ticks(ax.yaxis)
        ax.set_xlabel(f"{p} (rank correlation {sens[p]:+.2f})")
        ax.set_ylabel(_label(metric))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        return ax


def _label(metric):
    unit = METRICS[metric][1] if metric in METRICS else ""
    return f"{metric} ({unit})" if unit else metric


def _log_ticks(axis):
    # labels at 1, 2 and 5 per decade, none in between: a range of less
    # than a decade stays labelled, and minor labels never collide
    from matplotlib import ticker
    axis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0),
                                             numticks=30))
    axis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(ticker.NullFormatter())


# -------------------------------------------------------------------- sweep
def _chunks(items, size):
    for i in range(0, len(items), size):
        yield items[i:i + size]


# C901: the checks of a sweep's options, then its run; to split with the sweeps
# (issue 23, item 5)
# PLR0913: the checks of a sweep's options, then its run; to split with the
# sweeps (issue 23, item 5)
def sweep(loop, scenario, space, n=None, *, sampler="lhs", seed=0,  # noqa: C901, PLR0913
          metrics=DEFAULT_METRICS, store=None, resume=False,
          executor="threads", workers=None, client=None, chunk_size=None,
          keep_worst=None, progress=True, rtol=None, atol=None,
          method=None, max_steps=200_000) -> SweepResult:
    """Run a loop (or several) over sampled parameter sets, metrics only.

    Parameters
    ----------
    loop : IO system or dict of str to IO system
        The loop, or controllers by name (each gets every parameter set).
    scenario : Scenario or str
        The run every parameter set modifies.
    space : dict
        Parameter name -> distribution (:class:`Uniform`,
        :class:`LogUniform`, :class:`Normal`, :class:`Choice`,
        :class:`Grid`, or text such as ``'uniform:21:39'``). Any param of
        the loop: true plant (``K_s`` ...), nominal model (``K_s_n`` ...),
        gains, and the scenario's source params (``T_L_amplitude``, ...).
    n : int, optional
        Number of parameter sets (the grid sampler: its size).
    sampler : {'lhs', 'sobol', 'random', 'grid'}, optional
    seed : int, optional
    metrics : sequence of str or callable, optional
        Names from :data:`twomass_ctrl.run.metrics.METRICS` or functions of a
        response returning a float.
    store : str or Path, optional
        Folder of the Parquet store (rows written as chunks finish).
    resume : bool, optional
        Run only the runs the store lacks.
    executor : {'threads', 'processes', 'dask'}, optional
        Ignored when ``client`` is given (dask).
    workers : int, optional
        Threads or processes (default: the cores).
    client : dask.distributed.Client or str, optional
        A client, a scheduler address (``'tcp://host:port'``), or
        ``'local'`` for a ``LocalCluster`` of ``workers`` processes.
    chunk_size : int, optional
        Runs per task (default: about 4 tasks per worker, at most 500).
    keep_worst : (str, int), optional
        ``(metric, k)``: keep downsampled traces (200 points of ``e_l`` and
        ``T_m``) of the ``k`` worst runs by that metric.
    progress : bool, optional
        A tqdm bar with runs/s and ETA.
    rtol, atol, method, max_steps
        Solver settings (defaults of :func:`twomass_ctrl.run.simulate.simulate`, and a
        step limit so a runaway candidate fails instead of stalling).

    Returns
    -------
    SweepResult

    Notes
    -----
    Ctrl-C stops cleanly: the chunks that finished are in the store, and
    the ``KeyboardInterrupt`` carries a message saying how to resume.
    """
    start = time.perf_counter()
    loops = dict(loop) if isinstance(loop, dict) else {
        getattr(loop, "name", "loop"): loop}
    if not loops:
        raise ValueError("give at least one loop")
    scenario = as_scenario(scenario)
    space = _check_space(space)
    solver = {"rtol": DEFAULT_RTOL if rtol is None else rtol,
              "atol": DEFAULT_ATOL if atol is None else atol,
              "method": DEFAULT_METHOD if method is None else method,
              "max_steps": max_steps}
    check_solver(solver["rtol"], solver["atol"], solver["method"],
                 solver["max_steps"])
    for key, v in (("workers", workers), ("chunk_size", chunk_size)):
        if v is not None and (isinstance(v, bool) or not isinstance(
                v, (int, np.integer)) or v <= 0):
            raise ValueError(f"{key} = {v!r} must be an integer > 0 (or "
                             "None: the default)")
    if executor not in ("threads", "processes", "dask"):
        raise ValueError(f"executor = {executor!r}; choose 'threads', "
                         "'processes' or 'dask'")
    if client is not None and not isinstance(client, str) and not hasattr(
            client, "submit"):
        raise ValueError(f"client = {client!r} must be a dask.distributed "
                         "Client, a scheduler address or 'local'")
    metrics = list(metrics)
    if not metrics:
        raise ValueError("give at least one metric")
    fns = _metric_functions(metrics)
    sets = samples(space, n, sampler, seed)
    # every parameter must exist in every loop (closed with the scenario)
    fingerprints = {}
    for c, lp in loops.items():
        runner = _runner(lp, scenario, "compiled")
        fingerprints[c] = runner.flat.fingerprint()
        known = runner.closed.params
        unknown = sorted(set(space) - set(known))
        if unknown:
            raise ValueError(f"unknown parameter(s) {', '.join(unknown)} for "
                             f"controller {c!r}; known: "
                             f"{', '.join(sorted(known))}")
    if keep_worst is not None:
        if not (isinstance(keep_worst, (tuple, list)) and
                len(keep_worst) == 2):
            raise ValueError(f"keep_worst = {keep_worst!r} must be a "
                             "(metric, count) pair")
        k_metric, k_count = keep_worst
        if isinstance(k_count, bool) or not isinstance(
                k_count, (int, np.integer)) or k_count < 0:
            raise ValueError(f"keep_worst = {keep_worst!r}: the count must "
                             "be an integer >= 0")
        if k_metric not in fns:
            raise ValueError(f"keep_worst metric {k_metric!r} is not among "
                             f"the sweep's metrics {list(fns)}")
    definition = _definition(loops, fingerprints, scenario, space,
                             len(sets), sampler, seed, metrics, solver)
    st = None
    done = {}
    if store is not None:
        st = _Store(store, definition)
        st.open(resume)
        for r in st.read():
            done[(r["run"], r["controller"])] = r
    elif resume:
        raise ValueError("resume=True needs a store")
    items = [(i, c, p) for i, p in enumerate(sets) for c in loops
             if (i, c) not in done]
    # a stored row whose parameters differ from this sweep's would be a
    # mix of sweeps: the definition check makes it impossible, the hash
    # proves it
    for (i, c), r in done.items():
        if i >= len(sets) or r["param_hash"] != _param_hash(sets[i]):
            raise ValueError(f"store {store}: run {i} holds other parameters"
                             " than this sweep's; refusing to mix")
    n_workers = workers or os.cpu_count() or 1
    size = chunk_size or max(1, min(500, math.ceil(
        len(items) / (4 * n_workers)) if items else 1))
    # chunks of one controller each keep a part file's rows alike
    chunks = []
    for c in loops:
        mine = [it for it in items if it[1] == c]
        chunks.extend(_chunks(mine, size))
    token = hashlib.sha256(json.dumps(definition, sort_keys=True,
                                      default=str).encode()).hexdigest()
    trace_signals = ("e_l", "T_m") if keep_worst else ()
    payload = (loops, scenario, metrics, solver)
    rows = list(done.values())
    traces = {}

    from tqdm.auto import tqdm
    bar = tqdm(total=len(items), disable=not progress, unit="run",
               desc="sweep", smoothing=0.1)

    def take(chunk_rows):
        for r in chunk_rows:
            tr = r.pop("_trace", None)
            if tr is not None:
                traces[(r["run"], r["controller"])] = (r.get(k_metric), tr)
        if keep_worst:
            # keep only the k worst traces in memory
            best = sorted(traces.items(), key=lambda kv: -(
                kv[1][0] if kv[1][0] == kv[1][0] else math.inf))[:k_count]
            traces.clear()
            traces.update(best)
        if st is not None:
            st.write(chunk_rows)
        rows.extend(chunk_rows)
        bar.update(len(chunk_rows))

    try:
        if client is not None or executor == "dask":
            _run_dask(client, n_workers, payload, token, chunks,
                      trace_signals, take)
        elif executor == "processes":
            import cloudpickle
            blob = cloudpickle.dumps(payload)
            import multiprocessing
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(n_workers, mp_context=ctx) as pool:
                _drain(pool, [(blob, token, ch, trace_signals)
                              for ch in chunks], take)
        elif executor == "threads":
            with ThreadPoolExecutor(n_workers) as pool:
                _drain(pool, [(payload, token, ch, trace_signals)
                              for ch in chunks], take)
        else:
            raise ValueError(f"executor = {executor!r}; choose 'threads', "
                             "'processes' or 'dask'")
    except KeyboardInterrupt:
        bar.close()
        where = f" in {store}" if store is not None else ""
        raise KeyboardInterrupt(
            f"sweep interrupted: {len(rows)} runs finished{where}; "
            + ("run it again with resume=True (--resume) to finish it"
               if store is not None else "give a store to be able to "
               "resume")) from None
    bar.close()
    result = SweepResult(
        sorted(rows, key=lambda r: (r["run"], list(loops).index(
            r["controller"]))), list(space), list(fns),
        {k: v[1] for k, v in traces.items()},
        time.perf_counter() - start, Path(store) if store else None)
    return result


def _drain(pool, jobs, take):
    pending = {pool.submit(_run_chunk, *job) for job in jobs}
    try:
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            # every chunk that finished is stored before a failed one's
            # error goes up (nothing that ran is lost)
            failed = [f for f in finished if f.exception() is not None]
            for f in finished:
                if f.exception() is None:
                    take(f.result())
            if failed:
                raise failed[0].exception()
    except BaseException:
        for f in pending:
            f.cancel()
        raise


def _run_dask(client, n_workers, payload, token, chunks, trace_signals,
              take):
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:                        # pragma: no cover
        raise ValueError("the dask executor needs dask.distributed (pip "
                         "install 'dask[distributed]')") from None
    own = None
    if client is None or client == "local":
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        own = client = Client(cluster)
    elif isinstance(client, str):
        try:
            own = client = Client(client, timeout="10s")
        except (OSError, TimeoutError) as err:
            raise ValueError(f"scheduler {client!r} cannot be reached: "
                             f"{err}") from None
    import cloudpickle
    blob = cloudpickle.dumps(payload)
    try:
        futures = [client.submit(_run_chunk, blob, token, ch, trace_signals,
                                 pure=False) for ch in chunks]
        try:
            for f in as_completed(futures):
                take(f.result())
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        if own is not None:
            cluster = getattr(own, "cluster", None)
            own.close()
            if cluster is not None:
                cluster.close()
