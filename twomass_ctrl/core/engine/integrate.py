"""Running a closed loop on a run description, on two engines.

:func:`run` takes a loop and a *scenario*: any object with ``name``,
``sources()`` (source blocks without inputs), ``source_key`` (hashable,
equal for equal sources: the compiled loop is reused for it), ``params``,
``time_grid()``, ``x0`` and ``optional_params`` (keys that a loop without
the matching block may ignore). :class:`twomass_ctrl.run.scenarios.Scenario`
is one; the engine knows nothing else of the domain.

* ``engine='python'`` closes the loop with the sources and calls
  ``control.input_output_response`` (scipy's ``solve_ivp``);
* ``engine='compiled'`` integrates the flattened loop, calling its
  disk-cached right-hand side: with Radau (the default) on the engine's own
  stepper (:mod:`.stepper`, the one integrator of sampled and continuous
  runs: the output grid from its dense output), with another method on
  CyRK's C++ solvers (:mod:`.solvers`).

Both restart the integrator at the sources' breakpoints (steps of a
staircase), evaluate the sources exactly at every solver time, stop at a
step limit and where the step size collapses, and report a failure as
:class:`SimulationError`, never as NaN.
"""

from __future__ import annotations

import math
import os
import threading
import warnings
import weakref
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor

import control as ct
import numpy as np

from ..blocks import BlockSystem, check_params, is_number, jit
from . import ctlapi
from .flat import FlatSystem, flatten, not_compilable, precompile
from .schedule import direct_inputs, python_sample, sample_plan, stops
from .solvers import METHODS, solve
from .stepper import (
    COLLAPSE_PROJECTED,
    COLLAPSE_STEPS,
    outputs_grid,
    run_sampled,
    stop_loop_compiled,
)
from .stepper import METHODS as SAMPLED_METHODS
from .structure import (
    EngineError,
    LoopStructure,
    close_loop,
    leaf_systems,
    param_specs,
    unconnected_inputs,
)

__all__ = ["SimulationError", "DEFAULT_METHOD", "DEFAULT_RTOL",
           "DEFAULT_ATOL", "DIVERGENCE_LIMIT", "run", "run_batch",
           "closed_loop", "choose_engine", "check_solver", "check_memory",
           "atol_vector", "loop_runner"]

#: Default solver of both engines. The loop is stiff: the 1 ms filters, the
#: observers' injection slopes (k_o gamma up to 7500 1/s) and the lower
#: loop's smoothed switching (k_m q_m 2/pi, ~2e4 1/s) force an explicit
#: RK45 to steps of ~0.1 ms (58,000 steps for 5 s at rtol 1e-6), and the
#: error accumulated over those steps is larger than Radau's (measured on
#: ks22 against DOP853 at rtol 1e-12: RK45 at rtol 1e-6 is off by 1e-5 rad
#: in theta_l and 1e-2 N m in T_m; Radau at rtol 1e-6 by 1e-7 rad and 8e-5
#: N m, in 2,800 steps). The implicit Radau IIA (order 5) of both scipy and
#: the compiled stepper estimates its 10x10 Jacobian by finite differences,
#: which is cheap.
DEFAULT_METHOD = "Radau"
#: Default relative tolerance of both engines (with :data:`DEFAULT_METHOD`).
DEFAULT_RTOL = 1e-6
#: Default absolute tolerance of every state (a mapping given as ``atol``
#: overrides the states it names, :func:`atol_vector`).
DEFAULT_ATOL = 1e-8
#: A state beyond this magnitude counts as diverged.
DIVERGENCE_LIMIT = 1e8
#: CyRK keeps the whole solution in memory and aborts the process when an
#: allocation fails; a run whose storage would exceed this is refused first.
SOLVER_RAM_MB = 2000


class SimulationError(RuntimeError):
    """The solver failed or the states diverged; ``time`` says when."""

    def __init__(self, message, time):
        super().__init__(message)
        self.time = time


# ----------------------------------------------------------------- checks
def check_solver(rtol, atol, method, max_steps) -> None:
    """Refuse bad solver settings with a ``ValueError`` naming them.

    ``atol`` is a number, or a mapping from state labels to numbers (the
    labels are checked against the loop by :func:`atol_vector`)."""
    items = [("rtol", rtol)]
    if isinstance(atol, Mapping):
        if not atol:
            raise ValueError("atol = {} names no state; give a number or "
                             "{state label: atol}")
        items += [(f"atol[{k!r}]", v) for k, v in atol.items()]
    else:
        items.append(("atol", atol))
    for key, v in items:
        if not (is_number(v) and math.isfinite(v) and 0 < v < 1):
            raise ValueError(f"{key} = {v!r} must lie in (0, 1)")
    if method not in METHODS:
        raise ValueError(f"method={method!r}; choose one of "
                         f"{', '.join(METHODS)}")
    if max_steps is not None and not (
            isinstance(max_steps, (int, np.integer)) and
            not isinstance(max_steps, bool) and max_steps > 0):
        raise ValueError(f"max_steps = {max_steps!r} must be an integer > 0 "
                         "(or None: no limit)")


def atol_vector(system, atol):
    """The absolute tolerance as the solvers take it: ``atol`` itself if it
    is a number (every state), else one value per state of ``system`` from
    a mapping ``{state label: atol}``, :data:`DEFAULT_ATOL` for the states
    it does not name.

    Per-state tolerances are for states whose size is not that of the
    plant's: the tuned SMC's second differentiator output ``smd3_v`` (the
    estimate of ``u_l''``, hundreds of rad/s^2, with 60 us filter
    transients) held to the plant's 1e-8 makes every method resolve those
    transients: at rtol 1e-8, 15 times the steps at 1e-6 on the engine's
    Radau (43 on CyRK's); ``{"smd3_v": 1e-3}`` gives the plant's states
    the same accuracy with the rtol 1e-6 step count
    (``docs/engines-measured.md``).

    Raises
    ------
    ValueError
        Naming a label that is not a state of ``system``, with the states.
    """
    if not isinstance(atol, Mapping):
        return atol
    labels = list(system.state_labels)
    unknown = [k for k in atol if k not in labels]
    if unknown:
        raise ValueError(
            f"atol names {', '.join(map(repr, unknown))}, not a state of "
            f"{system.name!r}; its states: {', '.join(labels)}")
    return np.array([float(atol.get(k, DEFAULT_ATOL)) for k in labels])


def _initial_state(system, x0):
    x = np.zeros(system.nstates)
    if x0 is None:
        return x
    if isinstance(x0, dict):
        for key, value in x0.items():
            if key not in system.state_labels:
                raise ValueError(f"initial state {key!r} is not a state of "
                                 f"{system.name!r}; states: "
                                 f"{', '.join(system.state_labels)}")
            if not is_number(value):
                raise ValueError(f"initial state {key!r} = {value!r} is not "
                                 "a number")
            x[system.state_labels.index(key)] = value
    else:
        arr = np.asarray(x0)
        if arr.ndim != 1 or arr.dtype.kind not in "iuf":
            raise ValueError(f"x0 must be a 1-D array of numbers (or a dict "
                             f"by state name); got shape {arr.shape}, dtype "
                             f"{arr.dtype}")
        x = arr.astype(float)
        if x.size != system.nstates:
            raise ValueError(f"x0 has {x.size} entries; {system.name!r} has "
                             f"{system.nstates} states")
    if not np.all(np.isfinite(x)):
        raise ValueError("x0 must be finite")
    return x


def _available_memory() -> float:
    """Bytes this process may still allocate: the smaller of the system's
    MemAvailable and what RLIMIT_AS leaves; inf where neither is known."""
    limit = math.inf
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    limit = min(limit, float(line.split()[1]) * 1024)
    except OSError:
        pass
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm") as fh:
                pages = float(fh.read().split()[0])
            limit = min(limit, soft - pages * os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, ImportError, AttributeError):
        pass
    return limit


def check_memory(n_points, nstates, noutputs, what) -> None:
    """Refuse a run whose arrays would not fit, before allocating them."""
    per_point = 8.0 * (2 * (nstates + 1) + 2 * noutputs + nstates)
    need = n_points * per_point
    # CyRK stores time and state per output point in vectors that grow by
    # doubling: up to twice that at the last reallocation
    solver = 2 * n_points * 8.0 * (nstates + 1) / 2**20
    if solver > SOLVER_RAM_MB:
        raise ValueError(
            f"{what}: {n_points} output points would need {solver:.0f} MB "
            f"of solver storage (limit {SOLVER_RAM_MB} MB); shorten t_final "
            "or use a larger dt")
    avail = _available_memory()
    if need > 0.8 * avail:
        raise ValueError(
            f"{what}: {n_points} output points need about "
            f"{need / 2**20:.0f} MB, more than the {avail / 2**20:.0f} MB "
            "this process can allocate; shorten t_final or use a larger dt")


# --------------------------------------------------------------- segments
def _segments(T, breakpoints):
    """Split the output grid at breakpoints inside ``(T[0], T[-1])``.

    Returns ``(t_start, t_end, grid)`` triples; ``grid`` holds the output
    times in ``[t_start, t_end)`` (the last segment includes its end), so a
    point at a breakpoint is reported from the right, after the jump.
    """
    cuts = [b for b in breakpoints if T[0] < b < T[-1]]
    edges = [T[0], *cuts, T[-1]]
    out = []
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        last = k == len(edges) - 2
        sel = (T >= a) & ((T <= b) if last else (T < b))
        out.append((a, b, T[sel]))
    return out


def _continuous_stops(T, breakpoints):
    """The stepper's stops and dense output times of a continuous run:
    :func:`_segments`' cuts as stops (a fresh first step after each),
    an output time on a stop recorded there, every other one given by
    the collocation polynomial of the step that passes it.

    Returns ``((stop_t, stop_tick, stop_row, stop_reset), (dense_t,
    dense_row))``: the stop arrays of :func:`.schedule.stops` (no sample
    at any: ticks -1) and the dense output's.
    """
    segs = _segments(T, breakpoints)
    stop_t = [a for a, _, _ in segs] + ([T[-1]] if T[-1] > T[0] else [])
    stop_t = np.array(stop_t, dtype=float)
    idx = np.minimum(np.searchsorted(T, stop_t), T.size - 1)
    hit = T[idx] == stop_t
    stop_row = np.where(hit, idx, -1).astype(np.int64)
    dense = np.ones(T.size, bool)
    dense[idx[hit]] = False
    stop_reset = np.zeros(stop_t.size, np.int64)
    stop_reset[1:len(segs)] = 1
    stop_tick = np.full(stop_t.size, -1, np.int64)
    return ((stop_t, stop_tick, stop_row, stop_reset),
            (np.ascontiguousarray(T[dense]),
             np.flatnonzero(dense).astype(np.int64)))


@jit
def _first_bad_row(A, limit):
    # index of the first row of A with a non-finite entry or one beyond
    # +-limit (``not abs <= limit`` is true for nan); -1 if none
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            if not abs(A[i, j]) <= limit:
                return i
    return -1


def _solver_failure(status, message, when):
    what = {-52: "step limit reached", -54: "step size collapsed"}.get(
        status, "solver failure")
    return SimulationError(f"simulation stopped at t = {when:.6g} s: {what}"
                           f" ({message})", when)


# the step-size collapse (:data:`.stepper.COLLAPSE_STEPS`): the python
# engine watches for it as the compiled stepper does


class _StepWatch:
    """A terminal ``solve_ivp`` event, evaluated once per accepted step:
    the step limit and the step-size collapse, made continuous in t (zero
    half way into the first step past the limit), so scipy's root search
    on it is well posed. ``reason`` says which stopped the run."""

    terminal = True

    def __init__(self, a, b, max_steps):
        self.max_steps, self.b = max_steps, b
        self.times, self.stop, self.reason = [a], None, None

    def __call__(self, t, x):
        if self.stop is None:
            times = self.times
            if t <= times[-1]:
                return 1.0                 # the root search inside a step
            if self.max_steps is not None and len(times) > self.max_steps:
                self.reason = (-52, f"more than {self.max_steps} steps")
            elif len(times) > COLLAPSE_STEPS and (self.b - t) * \
                    COLLAPSE_STEPS > COLLAPSE_PROJECTED * (
                        t - times[-COLLAPSE_STEPS]):
                mean = (t - times[-COLLAPSE_STEPS]) / COLLAPSE_STEPS
                self.reason = (-54, f"mean step {mean:.2g} s over the last "
                               f"{COLLAPSE_STEPS}; the remaining "
                               f"{self.b - t:.3g} s would take more than "
                               f"{COLLAPSE_PROJECTED:.0e} steps")
            else:
                times.append(t)
                if len(times) > 2 * COLLAPSE_STEPS and \
                        self.max_steps is None:
                    del times[:COLLAPSE_STEPS]
                return 1.0
            self.stop = 0.5 * (times[-1] + t)
        return self.stop - t

    def failure(self, when):
        return _solver_failure(*self.reason, when)


# PLR0913: one run's settings, handed on from run()
def _python_segment(system, a, b, grid, x, params, method, rtol, atol,  # noqa: PLR0913
                    max_steps):
    t_eval = np.unique(np.concatenate(([a], grid, [b])))

    def diverged(t, x):
        return DIVERGENCE_LIMIT - np.max(np.abs(x), initial=0.0)
    diverged.terminal = True
    watch = _StepWatch(a, b, max_steps)
    resp = ct.input_output_response(
        system, t_eval, 0, x, params=params, solve_ivp_method=method,
        solve_ivp_kwargs={"rtol": rtol, "atol": atol,
                          "events": [diverged, watch]},
        ignore_errors=True)
    if not resp.success or resp.time[-1] < b:
        when = resp.time[-1] if resp.time.size else a
        if watch.reason is not None:
            raise watch.failure(when)
        why = resp.message or "a state exceeded %g" % DIVERGENCE_LIMIT
        raise SimulationError(f"simulation stopped at t = {when:.6g} s: "
                              f"{why}", when)
    keep = np.isin(resp.time, grid)
    # a loop without states (a static block on a source) has x = None
    Xall = np.zeros((0, resp.time.size)) if resp.x is None else \
        np.asarray(resp.x).reshape(system.nstates, -1)
    X = Xall[:, keep]
    Y = np.asarray(resp.y).reshape(system.noutputs, -1)[:, keep]
    bad = _first_bad_row(np.ascontiguousarray(np.vstack([X, Y]).T),
                         DIVERGENCE_LIMIT)
    if bad >= 0:
        raise SimulationError(f"simulation diverged at t = {grid[bad]:.6g} s"
                              " (a signal left finite values)", grid[bad])
    return X, Y, Xall[:, -1]


# PLR0913: one run's settings, handed on from run()
def _python_sampled(closed, cidx, sample, x, T, stop_t, stop_tick, stop_row,  # noqa: PLR0913
                    stop_reset, method, rtol, atol, max_steps):
    """The python engine's sampled-data run: scipy's ``solve_ivp`` on the
    continuous states between samples, python-control's interconnect for
    the right-hand side and the outputs (:mod:`.ctlapi`), the samples
    by :func:`~.schedule.python_sample`. Returns ``(X, Y)`` on ``T``.

    Length: scipy's ``solve_ivp`` between the stops, the samples at them and
    the outputs on the grid, in one loop as the compiled stepper walks it.
    """
    import scipy.integrate
    x = np.array(x, dtype=float)
    u0 = np.zeros(closed.ninputs)
    X = np.zeros((closed.nstates, T.size))
    Y = np.zeros((closed.noutputs, T.size))
    steps = [0]

    def full(z):
        xx = x.copy()
        xx[cidx] = z
        return xx

    def fun(t, z):
        return np.asarray(ctlapi.rhs(closed, t, full(z), u0))[cidx]

    def diverged(t, z):
        steps[0] += 1
        return DIVERGENCE_LIMIT - np.max(np.abs(z), initial=0.0)
    diverged.terminal = True

    def record(rows, times, Z):
        for r, t, z in zip(rows, times, Z.T):
            xx = full(z)
            X[:, r] = xx
            Y[:, r] = np.asarray(ctlapi.out(closed, t, xx, u0)).reshape(-1)

    hard = np.nonzero((stop_tick >= 0) | (stop_reset == 1))[0]
    bounds = sorted({0, stop_t.size - 1, *hard.tolist()})
    for k0, k1 in zip(bounds[:-1], bounds[1:]):
        a, b = float(stop_t[k0]), float(stop_t[k1])
        if stop_tick[k0] >= 0:
            x = sample(a, x, int(stop_tick[k0]))
            if not np.all(np.abs(x) <= DIVERGENCE_LIMIT):
                raise SimulationError(f"simulation diverged at t = {a:.6g} "
                                      "s (a sampled state left finite "
                                      "values)", a)
        last = k1 == stop_t.size - 1
        sel = np.arange(k0, k1 + 1 if last else k1)
        sel = sel[stop_row[sel] >= 0]
        if cidx.size == 0:
            record(stop_row[sel], stop_t[sel], np.zeros((0, sel.size)))
            continue
        watch = _StepWatch(a, b, None)
        sol = scipy.integrate.solve_ivp(
            fun, (a, b), x[cidx], method=method, rtol=rtol,
            atol=atol if np.ndim(atol) == 0 else atol[cidx],
            t_eval=np.unique(np.concatenate((stop_t[sel], [b]))),
            events=[diverged, watch])
        if sol.status != 0 or sol.t[-1] < b:
            when = float(sol.t[-1]) if sol.t.size else a
            if watch.reason is not None:
                raise watch.failure(when)
            raise SimulationError(f"simulation stopped at t = {when:.6g} s: "
                                  f"{sol.message or 'a state diverged'}",
                                  when)
        if max_steps is not None and steps[0] > max_steps:
            raise _solver_failure(-52, f"more than {max_steps} steps", b)
        keep = np.isin(sol.t, stop_t[sel])
        record(stop_row[sel], sol.t[keep], sol.y[:, keep])
        x[cidx] = sol.y[:, -1]
    bad = _first_bad_row(np.ascontiguousarray(np.vstack([X, Y]).T),
                         DIVERGENCE_LIMIT)
    if bad >= 0:
        raise SimulationError(f"simulation diverged at t = {T[bad]:.6g} s "
                              "(a signal left finite values)", T[bad])
    return X, Y


# PLR0913: one run's settings, handed on from run()
def _compiled_segment(flat, a, b, grid, x, p, method, rtol, atol,  # noqa: PLR0913
                      max_steps):
    if flat.nstates == 0:
        # nothing to integrate (CyRK aborts on an empty state)
        X = np.zeros((grid.size, 0))
    else:
        # grid lies in [a, b], sorted; the solver must also stop exactly
        # at b
        ends_at_b = grid.size and grid[-1] == b
        t_eval = grid if ends_at_b else np.append(grid, b)
        sol = solve(flat.module.rhs_c.address, a, b, x, p, method=method,
                    rtol=rtol, atol=atol, t_eval=t_eval,
                    max_steps=max_steps or 0, max_ram_mb=SOLVER_RAM_MB)
        bad = _first_bad_row(sol.y, DIVERGENCE_LIMIT)
        if bad >= 0:
            when = sol.t[bad]
            raise SimulationError(
                f"simulation stopped at t = {when:.6g} s: a state exceeded "
                f"{DIVERGENCE_LIMIT:g} or left finite values", when)
        if not sol.success or sol.t.size != t_eval.size:
            when = sol.t[-1] if sol.t.size else a
            raise _solver_failure(sol.status, sol.message, when)
        X = sol.y[:grid.size]
        x = sol.y[-1]
    Y = _outputs_on(flat.module, np.ascontiguousarray(grid), X, p)
    bad = _first_bad_row(Y, DIVERGENCE_LIMIT)
    if bad >= 0:
        raise SimulationError(f"simulation diverged at t = {grid[bad]:.6g} s "
                              "(an output left finite values)", grid[bad])
    return X.T, Y.T, x


def _outputs_on(module, T, X, p):
    """The loop's outputs at the times ``T``, one row of ``X`` each: the
    generated module's ``rhs_c`` (its outputs) into a new row-major array."""
    Y = np.empty((T.size, module.NY_OUT))
    outputs_grid(module.rhs_c.address, T, X, p, Y)
    return Y


# ------------------------------------------------------------ the runner
def _check_algebraic_loops(closed) -> None:
    """Refuse a loop whose feedthrough blocks form an algebraic loop (both
    engines: python-control's fixed-point iteration either fails without
    naming the blocks or, for a singular loop, returns one of many
    solutions)."""
    s = LoopStructure.of(closed)
    s.evaluation_order([direct_inputs(leaf) for leaf in s.leaves])


class _Runner:
    """Integrates one closed loop, segment by segment, on one engine."""

    def __init__(self, closed, engine):
        self.closed, self.engine = closed, engine
        self.specs = param_specs(closed)
        self.breaks = tuple(sorted({
            b for leaf in leaf_systems(closed)
            for b in (leaf.breakpoints if isinstance(leaf, FlatSystem) else
                      leaf.kernel.breakpoints if isinstance(leaf, BlockSystem)
                      else ())}))
        # python-control keeps a run's params on the system object: one
        # python run at a time per closed loop (the GIL serialises them
        # anyway); compiled runs share nothing and run in parallel
        self.lock = threading.Lock()
        self.structure = None
        self._stops = (None, None)
        if engine == "compiled":
            self.flat = closed if isinstance(closed, FlatSystem) else \
                flatten(closed)
            self.plan = self.flat.plan
        elif isinstance(closed, FlatSystem):
            self.plan = closed.plan
        else:
            _check_algebraic_loops(closed)
            self.structure = LoopStructure.of(closed)
            self.plan = sample_plan(self.structure)

    def params(self, scenario, params):
        closed = self.closed
        if params is not None and not isinstance(params, dict):
            raise ValueError(f"params must be a dict of parameter values "
                             f"(got {type(params).__name__})")
        optional = set(getattr(scenario, "optional_params", ()))
        # a scenario's optional keys (the true plant's) do not apply to a
        # loop without that block (a test rig, a bare filter)
        preset = {k: v for k, v in scenario.params.items()
                  if k in closed.params or k not in optional}
        merged = {**preset, **(params or {})}
        unknown = sorted(set(merged) - set(closed.params))
        if unknown:
            raise ValueError(
                f"unknown parameter(s) {', '.join(map(repr, unknown))} for "
                f"{closed.name!r}; known: {', '.join(sorted(closed.params))}")
        checked = {k: v for k, v in merged.items() if k in self.specs}
        # a plain python-control block's params have no declared range:
        # they pass as given, as python-control would take them
        return {**merged, **check_params(checked, self.specs,
                                         where=closed.name)}

    def __call__(self, scenario, params, x0, rtol, atol, method,
                 max_steps=None):
        closed = self.closed
        run_params = self.params(scenario, params)
        atol = atol_vector(closed, atol)
        x = _initial_state(closed, x0 if x0 is not None else scenario.x0)
        T = scenario.time_grid()
        check_memory(T.size, closed.nstates, closed.noutputs,
                     f"scenario {scenario.name!r}")
        Xs, Ys = [], []
        if self.plan is not None:
            X, Y = self._sampled(T, x, run_params, method, rtol, atol,
                                 max_steps)
            Xs, Ys = [X], [Y]
        elif self.engine == "compiled" and method == "Radau" and \
                self.flat.nstates:
            X, Y = self._compiled_continuous(T, x, run_params, rtol, atol,
                                             max_steps)
            Xs, Ys = [X], [Y]
        elif self.engine == "compiled":
            p = self.flat.pack({**self.flat.params, **run_params})
            for a, b, grid in _segments(T, self.breaks):
                Xk, Yk, x = _compiled_segment(self.flat, a, b, grid, x, p,
                                              method, rtol, atol, max_steps)
                Xs.append(Xk)
                Ys.append(Yk)
        else:
            with self.lock:
                for a, b, grid in _segments(T, self.breaks):
                    Xk, Yk, x = _python_segment(
                        closed, a, b, grid, x, run_params, method, rtol,
                        atol, max_steps)
                    Xs.append(Xk)
                    Ys.append(Yk)
        # every segment has checked its states and outputs
        X, Y = (Xs[0], Ys[0]) if len(Xs) == 1 else (np.hstack(Xs),
                                                    np.hstack(Ys))
        return ct.TimeResponseData(
            T, Y, X, None, issiso=False, output_labels=closed.output_labels,
            state_labels=closed.state_labels, sysname=closed.name,
            title=f"{closed.name} on {scenario.name} ({self.engine})",
            params={**closed.params, **run_params}, plot_inputs=False)


    def _stops_of(self, T, make):
        """``make(T, breakpoints)``, the stops of the grid ``T``, made once
        for every run of a scenario (the same grid) and read only; a
        runner is either sampled or continuous, so one slot serves."""
        # one tuple read once: another thread may replace it meanwhile
        key, cached = hash(T.tobytes()), self._stops
        if cached[0] != key:
            cached = (key, make(T, self.breaks))
            self._stops = cached
        return cached[1]

    def _stepper_run(self, T, x, params, solver, stop_arrays, dense=None):
        """States and outputs on ``T`` by :func:`~.stepper.run_sampled`:
        the whole run in compiled code, then the outputs on ``T``.
        ``solver`` is ``(method, rtol, atol, max_steps)``, ``dense`` the
        dense output's ``(times, rows)``."""
        method, rtol, atol, max_steps = solver
        stop_t, stop_tick, stop_row, stop_reset = stop_arrays
        flat, sampled = self.flat, self.plan is not None
        p = flat.pack({**flat.params, **params})
        X = np.zeros((T.size, flat.nstates))
        info = np.zeros(4)
        dense_t, dense_row = dense if dense is not None else (None, None)
        run_sampled(flat.module.rhs_c.address,
                    flat.module.sample_c.address if sampled else 0,
                    x.copy(), p, 0,
                    flat.cidx, stop_t, stop_tick, stop_row, stop_reset,
                    self.plan.periods if sampled else np.zeros(0, np.int64),
                    SAMPLED_METHODS[method], float(rtol),
                    np.ascontiguousarray(np.broadcast_to(
                        np.asarray(atol, dtype=float),
                        (flat.nstates,))[flat.cidx]),
                    int(max_steps or 0), X, info,
                    # the one-iteration Newton of an affine right-hand
                    # side, for sampled runs only (where it was measured):
                    # a continuous loop keeps the full Newton, so that it
                    # runs the same whether or not a clip that never binds
                    # makes it non-affine
                    affine=flat.affine and sampled,
                    dense_t=dense_t, dense_row=dense_row)
        status, when = int(info[0]), float(info[1])
        if status:
            why = {1: f"a state exceeded {DIVERGENCE_LIMIT:g} or left "
                      "finite values",
                   2: f"step limit reached (more than {max_steps} "
                      "steps)",
                   3: "step size collapsed",
                   4: "singular Newton matrix"}[status]
            raise SimulationError(f"simulation stopped at t = "
                                  f"{when:.6g} s: {why}", when)
        Y = _outputs_on(flat.module, T, X, p)
        bad = _first_bad_row(Y, DIVERGENCE_LIMIT)
        if bad >= 0:
            raise SimulationError(
                f"simulation diverged at t = {T[bad]:.6g} s (an output "
                "left finite values)", T[bad])
        return X.T, Y.T

    def _compiled_continuous(self, T, x, params, rtol, atol, max_steps):
        """A continuous loop's run with Radau on the compiled engine: the
        sampled runs' stepper (:func:`~.stepper.run_sampled`) with no
        sample, stopping at the sources' breakpoints only, the output grid
        from its dense output. One integrator for both kinds of run; its
        Newton (:func:`~.stepper._radau_newton`) copes with the rounding
        of a stiff loop's right-hand side where CyRK's, as scipy's, halves
        the step over and over (the tuned SMC on the ideal drive's
        staircase at K_s = 27: 143,920 steps against 8,510)."""
        stop_arrays, dense = self._stops_of(T, _continuous_stops)
        return self._stepper_run(T, x, params,
                                 ("Radau", rtol, atol, max_steps),
                                 stop_arrays, dense)

    # ------------------------------------------------------ sampled data
    def _compiled_sampled(self, T, x, params, solver, stop_arrays):
        """:meth:`_sampled` on the compiled engine (:meth:`_stepper_run`).
        ``solver`` is ``(method, rtol, atol, max_steps)``."""
        method = solver[0]
        if method not in SAMPLED_METHODS:
            raise ValueError(
                f"method={method!r} is not available for a sampled-data "
                f"loop on the compiled engine; choose "
                f"{' or '.join(SAMPLED_METHODS)}, or engine='python'")
        return self._stepper_run(T, x, params, solver, stop_arrays)

    def _sampled(self, T, x, params, method, rtol, atol, max_steps):
        """States and outputs on ``T`` of a loop with sampled blocks."""
        plan = self.plan
        arrays = self._stops_of(T, lambda T, breaks: stops(plan, T, breaks))
        stop_t, stop_tick, stop_row, stop_reset = arrays
        if self.engine == "compiled":
            return self._compiled_sampled(
                T, x, params, (method, rtol, atol, max_steps), arrays)
        closed = self.closed
        if isinstance(closed, FlatSystem):
            p = closed.pack({**closed.params, **params})
            cidx = closed.cidx

            def sample(t, x, tick):
                x = np.array(x, dtype=float)
                closed.module.sample_into(float(t), x, p, plan.due(tick))
                return x
        else:
            s = self.structure
            held = {i for a in plan.leaves
                    for i in range(s.x_off[a], s.x_off[a + 1])}
            cidx = np.array([i for i in range(closed.nstates)
                             if i not in held], dtype=np.int64)

            def sample(t, x, tick):
                return python_sample(s, plan, t, x, tick)
        with self.lock:
            # as input_output_response does: the params set once per run,
            # then python-control's own right-hand side and outputs
            ctlapi.set_params(closed, params)
            return _python_sampled(closed, cidx, sample, x, T, stop_t,
                                   stop_tick, stop_row, stop_reset, method,
                                   rtol, atol, max_steps)


def closed_loop(loop, scenario):
    """The loop closed with the scenario's sources.

    Raises ``ValueError`` if an input of the loop is left undriven, if a
    block's input that the scenario provides (``T_L`` say) is connected to
    nothing, so the scenario's signal would be silently dropped, or if any
    other block input is driven by nothing (python-control would read it
    as zero: a missing estimator's estimate).
    """
    if not isinstance(loop, ct.InputOutputSystem):
        raise ValueError(f"loop must be a python-control input/output "
                         f"system (got {type(loop).__name__})")
    if isinstance(loop, ct.TransferFunction):
        # the engine simulates state-space systems (a TransferFunction has
        # neither states nor params); its realisation keeps the names
        loop = ct.tf2ss(loop, inputs=loop.input_labels,
                        outputs=loop.output_labels, name=loop.name)
    sources = scenario.sources()
    closed = close_loop(loop, *sources)
    if closed.ninputs:
        raise ValueError(
            f"the loop's input(s) {', '.join(closed.input_labels)} are not "
            f"driven by scenario {scenario.name!r}'s sources (which give "
            f"{', '.join(y for s in sources for y in s.output_labels)})")
    given = {y for s in sources for y in s.output_labels}
    if not isinstance(closed, FlatSystem):
        undriven = unconnected_inputs(LoopStructure.of(closed))
        dropped = [(b, i) for b, i in undriven if i in given]
        if dropped:
            names = ", ".join(f"{b}.{i}" for b, i in dropped)
            raise ValueError(
                f"input(s) {names} of {loop.name!r} are connected to "
                f"nothing, so scenario {scenario.name!r}'s "
                f"{', '.join(sorted({i for _, i in dropped}))} would be "
                "dropped; make them inputs of the loop (inplist/inputs of "
                "control.interconnect)")
        if undriven:
            # python-control holds an undriven input at zero without a
            # word: an estimate that is never computed reads as 0
            names = ", ".join(f"{b}.{i}" for b, i in undriven)
            raise ValueError(
                f"input(s) {names} of {loop.name!r} are driven by nothing "
                "(python-control would hold them at zero); connect the "
                "block that gives each (e.g. tm.smpe() for delta_l_hat; "
                "for a signal that is zero on purpose, a block whose "
                "output is 0)")
    return closed


def choose_engine(closed, engine):
    """``'python'`` or ``'compiled'`` for a closed loop and a request."""
    if engine not in ("python", "compiled", "auto"):
        raise ValueError(f"engine={engine!r}; choose 'python', 'compiled' "
                         "or 'auto'")
    err = not_compilable(closed)
    if err is None:
        return "python" if engine == "python" else "compiled"
    if engine == "compiled":
        raise EngineError(f"{err}; use engine='python' (or 'auto') for "
                          "this loop")
    if engine == "auto":
        warnings.warn(f"{err}; simulating on the slower python engine",
                      stacklevel=5)
    return "python"


_RUNNERS = weakref.WeakKeyDictionary()
_RUNNERS_LOCK = threading.Lock()


def loop_runner(loop, scenario, engine):
    """The closed (and flattened) loop for ``(loop, sources, engine)``, as
    a callable ``(scenario, params, x0, rtol, atol, ...)`` that
    :func:`run` calls (and a sweep's workers, many times each).

    Kept per loop object (weakly) so repeated runs skip the interconnect
    and code generation; the key includes the loop's params, so editing
    ``loop.params`` between runs is honoured.
    """
    if not isinstance(loop, ct.InputOutputSystem):
        raise ValueError(f"loop must be a python-control input/output "
                         f"system (got {type(loop).__name__})")
    # an LTI system (a TransferFunction) has no params
    key = (scenario.source_key, engine,
           tuple(sorted((k, repr(v)) for k, v in
                        getattr(loop, "params", {}).items())))
    with _RUNNERS_LOCK:
        per_loop = _RUNNERS.setdefault(loop, {})
        if key in per_loop:
            return per_loop[key]
    closed = closed_loop(loop, scenario)
    engine = choose_engine(closed, engine)
    if engine == "compiled" and not stop_loop_compiled():
        # this process's first compiled run: the stepper, if numba's
        # cache lacks it (the longest compile of all), compiles here while
        # a new module compiles in a process of its own
        precompile([closed])
    runner = _Runner(closed, engine)
    with _RUNNERS_LOCK:
        return per_loop.setdefault(key, runner)


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def run(loop, scenario, *, engine="auto", params=None, x0=None,  # noqa: PLR0913
        rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, method=DEFAULT_METHOD,
        max_steps=None):
    """Run a loop on a scenario object (see the module notes).

    The arguments are those of :func:`twomass_ctrl.run.simulate.simulate`, which also
    accepts a scenario's name.
    """
    check_solver(rtol, atol, method, max_steps)
    return loop_runner(loop, scenario, engine)(scenario, params, x0, rtol,
                                               atol, method, max_steps)


# PLR0913: keyword options of a public entry point, each named and defaulted
# (python-control's style)
def run_batch(loop, scenario, params_list, *, workers=None,  # noqa: PLR0913
              rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, method=DEFAULT_METHOD,
              errors="raise", max_steps=None):
    """Many parameter sets of one loop on the compiled engine, on threads.

    The arguments are those of :func:`twomass_ctrl.run.simulate.simulate_batch`.
    """
    check_solver(rtol, atol, method, max_steps)
    if errors not in ("raise", "return"):
        raise ValueError(f"errors={errors!r}; choose 'raise' or 'return'")
    if isinstance(params_list, dict) or not hasattr(params_list, "__iter__"):
        raise ValueError("params_list must be a sequence of dicts, one per "
                         "run")
    params_list = list(params_list)
    if workers is not None and not (
            isinstance(workers, (int, np.integer)) and
            not isinstance(workers, bool) and workers > 0):
        raise ValueError(f"workers = {workers!r} must be an integer > 0")
    runner = loop_runner(loop, scenario, "compiled")
    checked = []
    for i, params in enumerate(params_list):
        try:
            checked.append(runner.params(scenario, params))
        except ValueError as err:
            if errors == "raise":
                raise ValueError(f"params_list[{i}]: {err}") from None
            checked.append(ValueError(f"params_list[{i}]: {err}"))

    def one(item):
        if isinstance(item, Exception):
            return item
        try:
            return runner(scenario, item, None, rtol, atol, method,
                          max_steps)
        except SimulationError as err:
            if errors == "raise":
                raise
            return err
    with ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1) \
            as pool:
        return list(pool.map(one, checked))


