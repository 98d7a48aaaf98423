"""Monte Carlo and grid sweeps: many runs, metrics only, resumable.

:func:`sweep` draws parameter sets from a ``space`` of named
distributions, runs every controller on each (compiled engine), keeps only
the chosen metrics of each run (a row of well under 1 KB; the response is
dropped at once) and streams the rows into a store on disk as chunks
finish. ``resume=True`` after a crash or Ctrl-C runs only the runs the store
lacks. Execution is in-process threads (the compiled engine releases the
GIL), worker processes, or a ``dask.distributed`` cluster; the same sweep
gives the same table on each.

The store (:mod:`~twomass_ctrl.studies.sweep_store`) is a folder of
Parquet files beside the sweep's definition; a failed run is a row with
its status and no metric values (:mod:`~twomass_ctrl.studies.sweep_result`).

Each worker builds the compiled loop once (from the disk cache of generated
modules and numba's cache on *its* machine: a dask worker on another host
compiles on its first chunk, then reuses its own cache).

The sweep is four modules: :mod:`~twomass_ctrl.studies.sweep_space` (the
distributions and samplers), :mod:`~twomass_ctrl.studies.sweep_store` (the
store), :mod:`~twomass_ctrl.studies.sweep_result` (the table and its
analyses) and this one (the runs and their executors), which gathers the
others' names.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import time
from concurrent.futures import (
    FIRST_COMPLETED,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    wait,
)
from pathlib import Path

import cloudpickle
import numpy as np
from tqdm.auto import tqdm

from ..core.engine import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, SimulationError
from ..core.engine.integrate import check_solver, loop_runner
from ..run.metrics import METRICS, load_error
from ..run.scenarios import as_scenario
from ..run.simulate import precompile
from .sweep_result import SweepResult
from .sweep_space import (
    MAX_RUNS,
    SAMPLERS,
    Choice,
    Grid,
    LogUniform,
    Normal,
    Uniform,
    _check_space,
    default_space,
    parse_distribution,
    samples,
)
from .sweep_store import _definition, _param_hash, _Store, read_store

__all__ = ["Uniform", "LogUniform", "Normal", "Choice", "Grid", "SAMPLERS",
           "samples", "sweep", "SweepResult", "parse_distribution",
           "default_space", "read_store", "MAX_RUNS"]


#: Metrics a sweep keeps when none are named.
DEFAULT_METRICS = ("IAE", "RMS e_l", "peak|T_m|", "RMS T_sp")
#: How long a sweep given a scheduler's address waits for it before it
#: says the scheduler cannot be reached (dask's ``Client(timeout=...)``).
SCHEDULER_TIMEOUT = "10s"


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
            payload = cloudpickle.loads(payload)
        loops, scenario, metrics, solver = payload
        fns = _metric_functions(metrics)
        runners = {c: loop_runner(loop, scenario, "compiled")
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


# -------------------------------------------------------------------- sweep
def _chunks(items, size):
    for i in range(0, len(items), size):
        yield items[i:i + size]


# PLR0913: a sweep's options, each named, checked in turn before its
# run (the space, store, result and executors are modules of their own)
def sweep(loop, scenario, space, n=None, *, sampler="lhs", seed=0,  # noqa: PLR0913
          metrics=DEFAULT_METRICS, store=None, resume=False,
          executor="threads", workers=None, client=None, chunk_size=None,
          keep_worst=None, progress=True, rtol=None, atol=None,
          method=None, max_steps=200_000) -> SweepResult:
    """Run a loop (or several) over sampled parameter sets, metrics only.

    Length: the sweep's steps in order (each check, the store, the plan and the
    executors are functions of their own); ``take`` collects each finished
    chunk's rows, traces and store writes.

    Parameters
    ----------
    loop : IO system or dict of str to IO system
        The loop, or controllers by name (each gets every parameter set).
    scenario : Scenario or str
        The run every parameter set modifies.
    space : dict
        Parameter name -> distribution (:class:`~.Uniform`,
        :class:`~.LogUniform`, :class:`~.Normal`, :class:`~.Choice`,
        :class:`~.Grid`, or text such as ``'uniform:21:39'``). Any param of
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
    _check_execution(workers, chunk_size, executor, client)
    metrics = list(metrics)
    if not metrics:
        raise ValueError("give at least one metric")
    fns = _metric_functions(metrics)
    sets = samples(space, n, sampler, seed)
    # several controllers: their code at once, over the CPUs, before the
    # loops are built one by one below (one module per structure; a
    # sampled loop's stepper beside them). One loop has nothing to share
    # out, and closing it twice would cost every small sweep.
    if len(loops) > 1:
        precompile(loops.values(), [scenario], progress=progress)
    fingerprints = _fingerprints(loops, scenario, space)
    _check_keep_worst(keep_worst, fns)
    definition = _definition(loops, fingerprints, scenario, space,
                             len(sets), sampler, seed, metrics, solver)
    st, done = _stored(store, resume, definition, sets)
    items = [(i, c, p) for i, p in enumerate(sets) for c in loops
             if (i, c) not in done]
    n_workers = workers or os.cpu_count() or 1
    chunks = _plan(loops, items, n_workers, chunk_size)
    token = hashlib.sha256(json.dumps(definition, sort_keys=True,
                                      default=str).encode()).hexdigest()
    trace_signals = ("e_l", "T_m") if keep_worst else ()
    payload = (loops, scenario, metrics, solver)
    rows = list(done.values())
    traces = {}
    bar = tqdm(total=len(items), disable=not progress, unit="run",
               desc="sweep", smoothing=0.1)

    def take(chunk_rows):
        for r in chunk_rows:
            tr = r.pop("_trace", None)
            if tr is not None:
                traces[(r["run"], r["controller"])] = (
                    r.get(keep_worst[0]), tr)
        if keep_worst:
            # keep only the k worst traces in memory
            best = sorted(traces.items(), key=lambda kv: -(
                kv[1][0] if kv[1][0] == kv[1][0] else math.inf))[
                    :keep_worst[1]]
            traces.clear()
            traces.update(best)
        if st is not None:
            st.write(chunk_rows)
        rows.extend(chunk_rows)
        bar.update(len(chunk_rows))

    try:
        _execute(client, executor, n_workers, payload, token, chunks,
                 trace_signals, take)
    except KeyboardInterrupt:
        bar.close()
        where = f" in {store}" if store is not None else ""
        raise KeyboardInterrupt(
            f"sweep interrupted: {len(rows)} runs finished{where}; "
            + ("run it again with resume=True (--resume) to finish it"
               if store is not None else "give a store to be able to "
               "resume")) from None
    bar.close()
    return SweepResult(
        sorted(rows, key=lambda r: (r["run"], list(loops).index(
            r["controller"]))), list(space), list(fns),
        {k: v[1] for k, v in traces.items()},
        time.perf_counter() - start, Path(store) if store else None)


def _check_execution(workers, chunk_size, executor, client):
    """The executor, its workers, the chunk size and the dask client."""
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


def _fingerprints(loops, scenario, space):
    """``{controller: fingerprint}`` of each loop's compiled code, every
    parameter of ``space`` checked to exist in every loop (closed with the
    scenario)."""
    fingerprints = {}
    for c, lp in loops.items():
        runner = loop_runner(lp, scenario, "compiled")
        fingerprints[c] = runner.flat.fingerprint()
        known = runner.closed.params
        unknown = sorted(set(space) - set(known))
        if unknown:
            raise ValueError(f"unknown parameter(s) {', '.join(unknown)} for "
                             f"controller {c!r}; known: "
                             f"{', '.join(sorted(known))}")
    return fingerprints


def _check_keep_worst(keep_worst, fns):
    """``keep_worst``: None, or a (metric of the sweep, count >= 0) pair."""
    if keep_worst is None:
        return
    if not (isinstance(keep_worst, (tuple, list)) and len(keep_worst) == 2):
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


def _stored(store, resume, definition, sets):
    """``(store, {(run, controller): row})``: the opened store (None for
    none) and the rows it already holds, each proven to be this sweep's."""
    if store is None:
        if resume:
            raise ValueError("resume=True needs a store")
        return None, {}
    st = _Store(store, definition)
    st.open(resume)
    done = {(r["run"], r["controller"]): r for r in st.read()}
    # a stored row whose parameters differ from this sweep's would be a
    # mix of sweeps: the definition check makes it impossible, the hash
    # proves it
    for (i, c), r in done.items():
        if i >= len(sets) or r["param_hash"] != _param_hash(sets[i]):
            raise ValueError(f"store {store}: run {i} holds other parameters"
                             " than this sweep's; refusing to mix")
    return st, done


def _plan(loops, items, n_workers, chunk_size):
    """The runs to do in chunks of one controller each (so a part file's
    rows are alike), about 4 per worker and at most 500 runs each unless
    ``chunk_size`` says."""
    size = chunk_size or max(1, min(500, math.ceil(
        len(items) / (4 * n_workers)) if items else 1))
    chunks = []
    for c in loops:
        mine = [it for it in items if it[1] == c]
        chunks.extend(_chunks(mine, size))
    return chunks


# PLR0913: the run's parts, each handed to the executor's workers
def _execute(client, executor, n_workers, payload, token, chunks,  # noqa: PLR0913
             trace_signals, take):
    """Run the chunks on the executor (dask when a client is given),
    handing each chunk's rows to ``take`` as it finishes."""
    if client is not None or executor == "dask":
        _run_dask(client, n_workers, payload, token, chunks,
                  trace_signals, take)
    elif executor == "processes":
        blob = cloudpickle.dumps(payload)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(n_workers, mp_context=ctx) as pool:
            _drain(pool, [(blob, token, ch, trace_signals)
                          for ch in chunks], take)
    else:
        with ThreadPoolExecutor(n_workers) as pool:
            _drain(pool, [(payload, token, ch, trace_signals)
                          for ch in chunks], take)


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
            own = client = Client(client, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError) as err:
            raise ValueError(f"scheduler {client!r} cannot be reached: "
                             f"{err}") from None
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
