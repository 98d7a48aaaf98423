"""Flattening and simulation of closed loops, on two engines.

:func:`flatten` turns an interconnect of kernel blocks (:class:`BlockSystem`)
and python-control LTI blocks into one ``NonlinearIOSystem`` whose update
evaluates each block's output once, in dependency order, inside one
numba-compiled function generated for that loop's structure.
python-control's own interconnect instead re-evaluates every block up to
n+1 times per call until its signals settle.

:func:`simulate` runs a loop on a :class:`~twomass_ctrl.scenarios.Scenario`:

* ``engine='python'`` closes the loop with the scenario's source blocks and
  calls ``control.input_output_response`` (scipy's ``solve_ivp``);
* ``engine='compiled'`` integrates the flattened loop with CyRK's C++
  solver (the same RK45/DOP853/... methods as scipy, dense output on the
  grid), calling a disk-cached numba ``cfunc`` right-hand side. CyRK's
  numba entry point ``nbsolve2_ivp`` cannot be cached on disk (it holds
  ctypes pointers) and costs ~14 s of compilation per process, and its older
  ``nbsolve_ivp`` interpolates ``t_eval`` linearly; so the solver is called
  through the same C API that ``nbsolve2_ivp`` uses, from Python, which also
  releases the GIL for batches on threads.

Both engines restart the integrator at the sources' breakpoints (steps of a
staircase) and evaluate the sources exactly at every solver time.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import warnings
import weakref
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import control as ct
import numpy as np
from ._blocks import BlockSystem, Kernel, check_params, jit
from .loops import close_loop, leaf_systems, param_specs
from .plant import PLANT_SPECS

__all__ = ["EngineError", "SimulationError", "FlatSystem", "flatten",
           "simulate", "simulate_batch", "compiled_available", "cache_dir",
           "DEFAULT_RTOL", "DEFAULT_ATOL", "DEFAULT_METHOD"]

#: Default solver of both engines. The loop is stiff: the 1 ms filters, the
#: observers' injection slopes (k_o gamma up to 7500 1/s) and the lower
#: loop's smoothed switching (k_m q_m 2/pi, ~2e4 1/s) force an explicit
#: RK45 to steps of ~0.1 ms (58,000 steps for 5 s at rtol 1e-6), and the
#: error accumulated over those steps is larger than Radau's (measured on
#: ks22 against DOP853 at rtol 1e-12: RK45 at rtol 1e-6 is off by 1e-5 rad
#: in theta_l and 1e-2 N m in T_m; Radau at rtol 1e-6 by 1e-7 rad and 8e-5
#: N m, in 2,800 steps). The implicit Radau IIA (order 5) of both scipy and
#: CyRK estimates its 10x10 Jacobian by finite differences, which is cheap.
DEFAULT_METHOD = "Radau"
DEFAULT_RTOL = 1e-6
DEFAULT_ATOL = 1e-8
#: A state beyond this magnitude counts as diverged.
DIVERGENCE_LIMIT = 1e8


class EngineError(ValueError):
    """A loop the compiled engine cannot flatten (names the block)."""


class SimulationError(RuntimeError):
    """The solver failed or the states diverged; ``time`` says when."""

    def __init__(self, message, time):
        super().__init__(message)
        self.time = time


# --------------------------------------------------------------- LTI kernels
@jit
def _affine(M, off, rows, x, N, off2, u, out):
    # out = M x + N u with M, N stored row-major in p at off, off2
    nx, nu = x.size, u.size
    for i in range(rows):
        acc = 0.0
        for j in range(nx):
            acc += M[off + i * nx + j] * x[j]
        for j in range(nu):
            acc += N[off2 + i * nu + j] * u[j]
        out[i] = acc


@jit
def _lti_output(t, x, u, p, y):
    # p = [q, A (n*n), B (n*m), C (q*n), D (q*m)]
    n, m, q = x.size, u.size, int(p[0])
    c = 1 + n * n + n * m
    _affine(p, c, q, x, p, c + q * n, u, y)


@jit
def _lti_update(t, x, u, p, dx):
    n = x.size
    _affine(p, 1, n, x, p, 1 + n * n, u, dx)


def _lti_kernel(ss):
    A, B, C, D = (np.asarray(M, dtype=float) for M in (ss.A, ss.B, ss.C,
                                                         ss.D))
    consts = np.concatenate(([ss.noutputs], A.ravel(), B.ravel(), C.ravel(),
                             D.ravel()))
    return Kernel(output=_lti_output,
                  update=_lti_update if ss.nstates else None,
                  constants=consts,
                  feedthrough=tuple(np.nonzero(np.any(D != 0, axis=0))[0]))


def _ref(fn):
    py = getattr(fn, "py_func", fn)
    return py.__module__, py.__qualname__


def _check_importable(fn, block):
    """The generated module imports each kernel by module and name."""
    mod, qual = _ref(fn)
    found = getattr(sys.modules.get(mod or ""), qual, None) \
        if "<locals>" not in qual else None
    if found is not fn:
        raise EngineError(
            f"kernel {qual!r} of block {block!r} cannot be imported as "
            f"{mod}.{qual}; define kernels at the top level of a module or "
            "notebook cell")


def _kernel_of(leaf):
    if isinstance(leaf, BlockSystem):
        for fn in (leaf.kernel.output, leaf.kernel.update):
            if fn is not None:
                _check_importable(fn, leaf.name)
        return leaf.kernel
    if isinstance(leaf, ct.StateSpace):
        if not leaf.isctime():
            raise EngineError(f"block {leaf.name!r} is discrete-time; the "
                              "compiled engine handles continuous time only")
        return _lti_kernel(leaf)
    raise EngineError(
        f"block {leaf.name!r} ({type(leaf).__name__}) has no compiled kernel;"
        " build it as a twomass_ctrl BlockSystem or a python-control LTI "
        "system, or simulate with engine='python'")


# ----------------------------------------------------------- structure maps
def _maps(sys):
    """Leaves and linear maps of a (nested) interconnect.

    Returns ``(leaves, MY, MU, NY, NU)`` with leaf inputs
    ``U = MY @ Y + MU @ u`` and outputs ``y = NY @ Y + NU @ u``, ``Y`` the
    stacked leaf outputs and ``u`` the system's inputs.
    """
    if not isinstance(sys, ct.InterconnectedSystem):
        m, q = sys.ninputs, sys.noutputs
        return [sys], np.zeros((m, q)), np.eye(m), np.eye(q), np.zeros((q, m))
    parts = [_maps(s) for s in sys.syslist]
    leaves = [leaf for p in parts for leaf in p[0]]
    MYb, MUb, NYb, NUb = (_block_diag([p[i] for p in parts])
                          for i in range(1, 5))
    Cm, Bin = sys.connect_map, sys.input_map
    n_sub_out = Cm.shape[1]
    lhs = np.eye(Cm.shape[0]) - Cm @ NUb
    try:
        solve = np.linalg.solve(lhs, np.hstack([Cm @ NYb, Bin]))
    except np.linalg.LinAlgError:
        raise EngineError(f"{sys.name!r}: an algebraic loop of direct "
                          "connections has no unique solution") from None
    nY = NYb.shape[1]
    Usub_Y, Usub_u = solve[:, :nY], solve[:, nY:]
    MY = MYb + MUb @ Usub_Y
    MU = MUb @ Usub_u
    O1, O2 = sys.output_map[:, :n_sub_out], sys.output_map[:, n_sub_out:]
    NY = O1 @ (NYb + NUb @ Usub_Y) + O2 @ Usub_Y
    NU = O1 @ NUb @ Usub_u + O2 @ Usub_u
    return leaves, MY, MU, NY, NU


def _block_diag(mats):
    rows = sum(m.shape[0] for m in mats)
    cols = sum(m.shape[1] for m in mats)
    out = np.zeros((rows, cols))
    r = c = 0
    for m in mats:
        out[r:r + m.shape[0], c:c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


def _order(leaves, kernels, MY, in_off, out_off):
    """Topological order of the leaves' output evaluations."""
    n = len(leaves)
    deps = []
    for a in range(n):
        direct = kernels[a].direct_inputs(in_off[a + 1] - in_off[a])
        rows = MY[[in_off[a] + i for i in direct]]
        deps.append({b for b in range(n)
                     if np.any(rows[:, out_off[b]:out_off[b + 1]] != 0)})
    done, order = set(), []
    while len(order) < n:
        ready = [a for a in range(n) if a not in done and deps[a] <= done]
        if not ready:
            stuck = [leaves[a].name for a in range(n) if a not in done]
            raise EngineError("algebraic loop through the feedthrough "
                              f"blocks: {', '.join(stuck)}")
        for a in ready:
            done.add(a)
            order.append(a)
    return order


# ------------------------------------------------------------ code generator
def _expr(coeffs, symbol):
    terms = []
    for j in np.nonzero(coeffs)[0]:
        c = float(coeffs[j])
        terms.append(f"{symbol}[{j}]" if c == 1.0 else f"{c!r} * {symbol}[{j}]")
    return terms


def _generate(kernels, order, MY, MU, NY, NU, offs):
    x_off, in_off, out_off, p_off = offs
    imports, names = {}, {}
    # in block order (not a set's, which follows memory addresses): the
    # same loop must give the same source, hence the same cache file
    fns = [f for k in kernels for f in (k.output, k.update) if f is not None]
    for fn in {id(f): f for f in fns}.values():
        mod, qual = _ref(fn)
        alias = f"_k{len(names)}"
        names[id(fn)] = alias
        imports.setdefault(mod, []).append(f"{qual} as {alias}")
    lines = ["# generated by twomass_ctrl.engine.flatten; do not edit",
             "import numpy as np",
             "from numba import cfunc, carray, types",
             "from twomass_ctrl._blocks import jit, stack_empty"]
    for mod, items in sorted(imports.items()):
        lines.append(f"from {mod} import {', '.join(sorted(items))}")
    nX, nU, nY, nUext = x_off[-1], in_off[-1], out_off[-1], MU.shape[1]
    lines += [f"NX, NU_LEAF, NY_LEAF, NU_EXT, NP = {nX}, {nU}, {nY}, "
              f"{nUext}, {p_off[-1]}", ""]

    def leaf_inputs(a, direct):
        """Assignments of leaf ``a``'s direct (or other) inputs."""
        out = []
        chosen = set(kernels[a].direct_inputs(in_off[a + 1] - in_off[a]))
        for i in range(in_off[a + 1] - in_off[a]):
            if (i in chosen) != direct:
                continue
            r = in_off[a] + i
            terms = _expr(MY[r], "Y") + _expr(MU[r], "u")
            out.append(f"    U[{r}] = {' + '.join(terms) if terms else '0.0'}")
        return out

    def call(fn, a, out):
        return (f"    {names[id(fn)]}(t, x[{x_off[a]}:{x_off[a + 1]}], "
                f"U[{in_off[a]}:{in_off[a + 1]}], "
                f"p[{p_off[a]}:{p_off[a + 1]}], {out})")

    # signals(t, x, u, p, Y, U): every leaf's inputs U and outputs Y
    # (U starts at zero: an output never reads an input it does not depend
    # on before that input is set, but an LTI kernel multiplies it by 0)
    body = ["@jit",
            "def signals(t, x, u, p, Y, U):"]
    for a in order:
        body += leaf_inputs(a, direct=True)
        body.append(call(kernels[a].output, a,
                         f"Y[{out_off[a]}:{out_off[a + 1]}]"))
    for a in order:
        body += leaf_inputs(a, direct=False)
    body += ["    return", ""]

    # scratch on the stack: the solver calls this ~10^4 times per run
    scratch = ["    Y = carray(stack_empty(NY_LEAF), (NY_LEAF,))",
               "    U = carray(stack_empty(NU_LEAF), (NU_LEAF,))",
               "    U[:] = 0.0",
               "    signals(t, x, u, p, Y, U)"]
    body += ["@jit",
             "def rhs_into(t, x, u, p, dx):", *scratch]
    for a, k in enumerate(kernels):
        if k.update is not None:
            body.append(call(k.update, a, f"dx[{x_off[a]}:{x_off[a + 1]}]"))
    body += ["    return", ""]

    body += ["@jit",
             "def rhs(t, x, u, p):",
             "    dx = np.empty(NX)",
             "    rhs_into(t, x, u, p, dx)",
             "    return dx", ""]

    body += ["@jit",
             "def outputs_into(t, x, u, p, y):", *scratch]
    for r in range(NY.shape[0]):
        terms = _expr(NY[r], "Y") + _expr(NU[r], "u")
        body.append(f"    y[{r}] = {' + '.join(terms) if terms else '0.0'}")
    body += ["    return", ""]

    body += ["@jit",
             "def outputs(t, x, u, p):",
             f"    y = np.empty({NY.shape[0]})",
             "    outputs_into(t, x, u, p, y)",
             "    return y", ""]

    # X is (len(T), NX) row-major, as the solver stores it; out is
    # (len(T), noutputs), so every row is contiguous
    body += ["@jit",
             "def outputs_grid(T, X, p):",
             "    u = np.zeros(NU_EXT)",
             f"    out = np.empty((T.size, {NY.shape[0]}))",
             "    for i in range(T.size):",
             "        outputs_into(T[i], X[i], u, p, out[i])",
             "    return out", ""]

    body += ["_SIG = types.void(types.CPointer(types.float64), types.float64,",
             "                  types.CPointer(types.float64),",
             "                  types.CPointer(types.float64))",
             "",
             "# the solver's loop is closed (NU_EXT = 0); a writable empty u",
             "# (not a global, which numba freezes read-only) lets this share",
             "# rhs_into's machine code with the python path's calls",
             "@cfunc(_SIG, cache=True, nogil=True, error_model='numpy')",
             "def rhs_c(dy, t, y, args):",
             "    u = carray(stack_empty(1), (NU_EXT,))",
             "    rhs_into(t, carray(y, (NX,)), u, carray(args, (NP,)),",
             "             carray(dy, (NX,)))",
             ""]
    return "\n".join(lines + body)


def cache_dir():
    """Folder of generated loop modules and numba's cache for them.

    ``$TWOMASS_CTRL_CACHE`` if set, else ``$XDG_CACHE_HOME/twomass_ctrl``
    (``~/.cache/twomass_ctrl``).
    """
    env = os.environ.get("TWOMASS_CTRL_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "twomass_ctrl"


_SALT = None


def _salt():
    """Hash of the kernel sources and library versions.

    numba's cache checks only the generated file's own time stamp, so a
    changed kernel elsewhere must give the generated file a new name.
    """
    global _SALT
    if _SALT is None:
        import numba
        h = hashlib.sha256(numba.__version__.encode())
        for path in sorted(Path(__file__).parent.glob("*.py")):
            h.update(path.read_bytes())
        _SALT = h.hexdigest()
    return _SALT


_MODULES = {}


def _load(source, extra_sources):
    h = hashlib.sha256((_salt() + source).encode())
    for src in extra_sources:
        h.update(src.encode())
    key = h.hexdigest()[:20]
    if key in _MODULES:
        return _MODULES[key]
    folder = cache_dir() / "loops"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"loop_{key}.py"
    if not path.exists() or path.read_text() != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    modname = f"twomass_ctrl_loop_{key}"
    spec = importlib.util.spec_from_file_location(modname, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    spec.loader.exec_module(module)
    _MODULES[key] = module
    return module


def _user_sources(kernels):
    """Source text of kernels defined outside this package (cache key)."""
    own = Path(__file__).parent
    out = []
    for k in kernels:
        for fn in (k.output, k.update):
            if fn is None:
                continue
            py = getattr(fn, "py_func", fn)
            try:
                f = Path(inspect.getsourcefile(py))
            except TypeError:               # no source file at all
                out.append(repr((py.__code__.co_code, py.__code__.co_consts)))
                continue
            if f.parent == own:
                continue
            # the whole file covers helpers the kernel calls; a kernel
            # defined in a notebook cell has no file, only its own source
            out.append(f.read_text() if f.is_file() else inspect.getsource(py))
    return out


# -------------------------------------------------------------- flat system
class FlatSystem(ct.NonlinearIOSystem):
    """A loop flattened into one compiled ``NonlinearIOSystem``.

    Same inputs, outputs, states and params as the loop it came from.
    Attributes ``leaves`` (the blocks, in state order), ``breakpoints``
    and ``module`` (the generated code) support the compiled engine.
    """

    def __init__(self, loop, leaves, kernels, module, p_off, name):
        self.leaves, self.kernels, self.module = leaves, kernels, module
        self.source_loop = loop
        self.param_specs = param_specs(loop)
        self.breakpoints = tuple(sorted({b for k in kernels
                                         for b in k.breakpoints}))
        template = np.concatenate(
            [np.concatenate((np.zeros(len(k.param_names)), k.constants))
             for k in kernels]) if kernels else np.zeros(0)
        idx, keys = [], []
        for a, k in enumerate(kernels):
            for i, key in enumerate(k.param_names):
                idx.append(p_off[a] + i)
                keys.append(key)
        self._template, self._pidx, self._pkeys = template, np.array(
            idx, dtype=np.intp), keys
        self._last_params, self._last_p = None, None
        rhs, out = module.rhs, module.outputs
        pack = self.pack

        # contiguous, as the compiled engine passes them: one specialisation
        # of the generated code serves both engines
        def updfcn(t, x, u, params):
            return rhs(float(t), np.ascontiguousarray(x, dtype=float),
                       np.ascontiguousarray(u, dtype=float), pack(params))

        def outfcn(t, x, u, params):
            return out(float(t), np.ascontiguousarray(x, dtype=float),
                       np.ascontiguousarray(u, dtype=float), pack(params))

        super().__init__(updfcn, outfcn, params=dict(loop.params),
                         inputs=loop.input_labels, outputs=loop.output_labels,
                         states=loop.state_labels, name=name)

    def pack(self, params):
        """The flat parameter vector of the generated code.

        python-control passes the same params dict to every call of one
        simulation (``_update_params`` builds a fresh one per run), so the
        vector of the last dict is reused; the reference held to that dict
        keeps its identity from being recycled.
        """
        if params is self._last_params:
            return self._last_p
        p = self._template.copy()
        try:
            p[self._pidx] = [params[k] for k in self._pkeys]
        except KeyError as err:
            raise ValueError(f"missing parameter {err.args[0]!r}") from None
        self._last_params, self._last_p = params, p
        return p


def flatten(loop, name=None):
    """Flatten an interconnect into one compiled :class:`FlatSystem`.

    Parameters
    ----------
    loop : control.InputOutputSystem
        An (optionally nested) interconnect of :class:`BlockSystem` blocks
        and continuous-time python-control LTI systems (``ss``, ``tf``,
        summing junctions, static gains).
    name : str, optional
        Name of the result (default: the loop's).

    Returns
    -------
    FlatSystem
        ``control.input_output_response`` on it gives the same response as
        on ``loop``.

    Raises
    ------
    EngineError
        If a block has no compiled kernel (the message names it) or the
        feedthrough blocks form an algebraic loop (it names them).

    Notes
    -----
    The generated module is written to :func:`cache_dir` under a name that
    hashes the loop's structure and the kernels' sources; numba caches its
    machine code beside it, so a second process does not compile again.
    """
    leaves, MY, MU, NY, NU = _maps(loop)
    kernels = [_kernel_of(leaf) for leaf in leaves]
    x_off = np.concatenate(([0], np.cumsum([leaf.nstates for leaf in leaves])))
    in_off = np.concatenate(([0], np.cumsum([leaf.ninputs for leaf in leaves])))
    out_off = np.concatenate(([0], np.cumsum([leaf.noutputs for leaf in leaves])))
    p_off = np.concatenate(([0], np.cumsum(
        [len(k.param_names) + k.constants.size for k in kernels])))
    order = _order(leaves, kernels, MY, in_off, out_off)
    source = _generate(kernels, order, MY, MU, NY, NU,
                       (x_off, in_off, out_off, p_off))
    module = _load(source, _user_sources(kernels))
    return FlatSystem(loop, leaves, kernels, module, p_off,
                      name or loop.name)


def _not_compilable(loop):
    """``(block name, EngineError)`` of the first block without a usable
    kernel, or None if every block has one."""
    if isinstance(loop, FlatSystem):
        return None
    for leaf in leaf_systems(loop):
        try:
            _kernel_of(leaf)
        except EngineError as err:
            return leaf.name, err
    return None


def compiled_available(loop):
    """Name of the first block without a kernel, or None if all have one."""
    found = _not_compilable(loop)
    return found and found[0]


# ---------------------------------------------------------------- simulate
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


def _check_params(system, params, specs):
    unknown = sorted(set(params) - set(system.params))
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(map(repr, unknown))} for "
            f"{system.name!r}; known: {', '.join(sorted(system.params))}")
    return check_params(params, specs, where=system.name)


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
            x[system.state_labels.index(key)] = value
    else:
        x = np.asarray(x0, dtype=float).ravel()
        if x.size != system.nstates:
            raise ValueError(f"x0 has {x.size} entries; {system.name!r} has "
                             f"{system.nstates} states")
    if not np.all(np.isfinite(x)):
        raise ValueError("x0 must be finite")
    return x


@jit
def _first_bad_row(A, limit):
    # index of the first row of A with a non-finite entry or one beyond
    # +-limit (``not abs <= limit`` is true for nan); -1 if none
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            if not abs(A[i, j]) <= limit:
                return i
    return -1


def _divergence(T, X):
    """Time of the first non-finite or diverged state, or None.

    ``X`` holds one column per time of ``T``.
    """
    i = _first_bad_row(np.ascontiguousarray(X.T), DIVERGENCE_LIMIT)
    return T[i] if i >= 0 else None


def _python_segment(system, a, b, grid, x, params, method, rtol, atol):
    t_eval = np.unique(np.concatenate(([a], grid, [b])))

    def diverged(t, x):
        return DIVERGENCE_LIMIT - np.max(np.abs(x), initial=0.0)
    diverged.terminal = True
    resp = ct.input_output_response(
        system, t_eval, 0, x, params=params, solve_ivp_method=method,
        solve_ivp_kwargs={"rtol": rtol, "atol": atol, "events": diverged},
        ignore_errors=True)
    if not resp.success or resp.time[-1] < b:
        when = resp.time[-1] if resp.time.size else a
        why = resp.message or "a state exceeded %g" % DIVERGENCE_LIMIT
        raise SimulationError(f"simulation stopped at t = {when:.6g} s: "
                              f"{why}", when)
    keep = np.isin(resp.time, grid)
    # a loop without states (a static block on a source) has x = None
    Xall = np.zeros((0, resp.time.size)) if resp.x is None else \
        np.asarray(resp.x).reshape(system.nstates, -1)
    X, Y = Xall[:, keep], np.asarray(resp.y).reshape(system.noutputs, -1)[
        :, keep]
    when = _divergence(grid, np.vstack([X, Y]))
    if when is not None:
        raise SimulationError(f"simulation diverged at t = {when:.6g} s "
                              "(a signal left finite values)", when)
    return X, Y, Xall[:, -1]


# CyRK's C API, the one ``CyRK.nbsolve2_ivp`` calls (see the module notes).
def _cyrk():
    import CyRK.nb.numba_solver as ns
    from CyRK.cy.pyhelpers import find_ode_method_int
    return ns, find_ode_method_int


def _compiled_segment(flat, a, b, grid, x, p, method, rtol, atol,
                      max_steps=0):
    ns, method_int = _cyrk()
    # grid lies in [a, b], sorted; the solver must also stop exactly at b
    ends_at_b = grid.size and grid[-1] == b
    t_eval = np.ascontiguousarray(grid if ends_at_b else
                                  np.append(grid, b), dtype=float)
    y0 = np.ascontiguousarray(x, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    rt, at = np.array([rtol]), np.array([atol])
    ptr = ns.c_numba_cysolve_ivp(
        flat.module.rhs_c.address, float(a), float(b), y0.ctypes.data,
        y0.size, method_int(method), 0, 0, p.ctypes.data, p.size * 8,
        int(max_steps), 2000, False, t_eval.ctypes.data, t_eval.size, None, None, 0,
        rt.ctypes.data, 1, at.ctypes.data, 1, ns.MAX_SIZE, 0.0, True)
    try:
        ok = ns.c_get_success(ptr)
        n, ny = ns.c_get_size(ptr), ns.c_get_num_dy(ptr)
        t = np.ctypeslib.as_array(ns.c_get_t_ptr(ptr), (n,)).copy() \
            if n else np.zeros(0)
        # one row per time, as the solver stores it
        X = np.ctypeslib.as_array(ns.c_get_y_ptr(ptr), (n, ny))[
            :, :flat.nstates].copy() if n else np.zeros((0, x.size))
        status = ns.c_get_status(ptr)
    finally:
        ns.c_free(ptr)
    bad = _first_bad_row(X, DIVERGENCE_LIMIT)
    if not ok or bad >= 0 or t.size != t_eval.size:
        when = t[bad] if bad >= 0 else t[-1] if t.size else a
        raise SimulationError(
            f"simulation stopped at t = {when:.6g} s: CyRK status {status}"
            + (f", a state exceeded {DIVERGENCE_LIMIT:g}" if ok else
               " (solver failure)"), when)
    Xg = X[:grid.size]
    Y = flat.module.outputs_grid(t[:grid.size], Xg, p)
    bad = _first_bad_row(Y, DIVERGENCE_LIMIT)
    if bad >= 0:
        raise SimulationError(f"simulation diverged at t = {t[bad]:.6g} s "
                              "(an output left finite values)", t[bad])
    return Xg.T, Y.T, X[-1]


def _close(loop, scenario):
    closed = close_loop(loop, *scenario.sources())
    if closed.ninputs:
        raise ValueError(
            f"the loop's input(s) {', '.join(closed.input_labels)} are not "
            f"driven by scenario {scenario.name!r}'s sources (which give "
            "theta_ref and its derivatives, and T_L)")
    return closed


def _choose_engine(closed, engine):
    if engine not in ("python", "compiled", "auto"):
        raise ValueError(f"engine={engine!r}; choose 'python', 'compiled' "
                         "or 'auto'")
    found = _not_compilable(closed)
    if found is None:
        return "python" if engine == "python" else "compiled"
    why = found[1]                  # names the block
    if engine == "compiled":
        raise EngineError(f"{why}; use engine='python' (or 'auto') for "
                          "this loop")
    if engine == "auto":
        warnings.warn(f"{why}; simulating on the slower python engine",
                      stacklevel=4)
    return "python"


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
        if engine == "compiled":
            self.flat = closed if isinstance(closed, FlatSystem) else \
                flatten(closed)

    def __call__(self, scenario, params, x0, rtol, atol, method,
                 max_steps=None):
        closed = self.closed
        # a scenario's true-plant keys do not apply to a loop without the
        # plant (a test rig, a bare filter); anything else must exist
        preset = {k: v for k, v in scenario.params.items()
                  if k in closed.params or k not in PLANT_SPECS}
        run_params = _check_params(closed, {**preset, **(params or {})},
                                   self.specs)
        x = _initial_state(closed, x0 if x0 is not None else scenario.x0)
        T = scenario.time_grid()
        if self.engine == "compiled":
            p = self.flat.pack({**self.flat.params, **run_params})
        Xs, Ys = [], []
        for a, b, grid in _segments(T, self.breaks):
            if self.engine == "compiled":
                Xk, Yk, x = _compiled_segment(self.flat, a, b, grid, x, p,
                                              method, rtol, atol,
                                              max_steps or 0)
            else:
                Xk, Yk, x = _python_segment(closed, a, b, grid, x,
                                            run_params, method, rtol, atol)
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


def _as_scenario(scenario):
    from .scenarios import Scenario, scenario as get_scenario
    return scenario if isinstance(scenario, Scenario) else \
        get_scenario(scenario)


def _tolerances(rtol, atol, method):
    for key, v in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(v, (int, float)) and np.isfinite(v) and 0 < v < 1):
            raise ValueError(f"{key} = {v!r} must lie in (0, 1)")
    methods = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")
    if method not in methods:
        raise ValueError(f"method={method!r}; choose one of "
                         f"{', '.join(methods)}")


def simulate(loop, scenario, *, engine="auto", params=None, x0=None,
             rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL, method=DEFAULT_METHOD,
             max_steps=None):
    """Simulate a loop on a scenario.

    Parameters
    ----------
    loop : control.InputOutputSystem
        A loop with inputs ``theta_ref``, ``theta_ref_dot``,
        ``theta_ref_ddot``, ``T_L`` (and optionally ``theta_ref_d3``,
        ``theta_ref_d4``), e.g. from :func:`~twomass_ctrl.loops.smc_loop`.
    scenario : Scenario or str
        The run (sources, true parameters, grid, initial state), or the
        name of a built-in one.
    engine : {'auto', 'python', 'compiled'}, optional
        ``'python'``: ``control.input_output_response`` on the closed loop.
        ``'compiled'``: the flattened loop under CyRK's C++ integrator.
        ``'auto'`` (default): compiled when every block has a kernel, else
        python with a warning naming the block.
    params : dict, optional
        Parameter overrides on top of the scenario's (checked: an unknown
        key or a value out of range is a ``ValueError``).
    x0 : dict or array_like, optional
        Initial state (by state name, or a full vector); default the
        scenario's (at rest).
    rtol, atol : float, optional
        Solver tolerances (see :data:`DEFAULT_RTOL`).
    method : {'Radau', 'BDF', 'LSODA', 'RK45', 'RK23', 'DOP853'}, optional
        Integration method, the same algorithm on both engines (scipy's and
        CyRK's implementations); see :data:`DEFAULT_METHOD`.
    max_steps : int, optional
        Compiled engine only: give up (``SimulationError``) after this many
        solver steps in one segment, e.g. to bound the cost of a candidate
        in a search. Default: no limit.

    Returns
    -------
    control.TimeResponseData
        Outputs and states on the scenario's grid, with named signals.

    Raises
    ------
    SimulationError
        If the solver fails or a state diverges; ``err.time`` is when.
    """
    scenario = _as_scenario(scenario)
    _tolerances(rtol, atol, method)
    runner = _runner(loop, scenario, engine)
    _check_max_steps(max_steps, runner.engine)
    return runner(scenario, params, x0, rtol, atol, method, max_steps)


def _check_max_steps(max_steps, engine):
    if max_steps is None:
        return
    if not (isinstance(max_steps, int) and max_steps > 0):
        raise ValueError(f"max_steps = {max_steps!r} must be an integer > 0")
    if engine != "compiled":
        raise ValueError("max_steps applies to the compiled engine only")


_RUNNERS = weakref.WeakKeyDictionary()


def _runner(loop, scenario, engine):
    """The closed, flattened loop for ``(loop, scenario sources, engine)``.

    Kept per loop object (weakly) so repeated runs skip the interconnect
    and code generation; the key includes the loop's params, so editing
    ``loop.params`` between runs is honoured.
    """
    key = (scenario.reference, scenario.load_torque, engine,
           tuple(sorted(loop.params.items())))
    per_loop = _RUNNERS.setdefault(loop, {})
    if key not in per_loop:
        closed = _close(loop, scenario)
        per_loop[key] = _Runner(closed, _choose_engine(closed, engine))
    return per_loop[key]


def simulate_batch(loop, scenario, params_list, *, workers=None,
                   rtol=DEFAULT_RTOL, atol=DEFAULT_ATOL,
                   method=DEFAULT_METHOD, errors="raise", max_steps=None):
    """Simulate one loop over many parameter sets on the compiled engine.

    Parameters
    ----------
    loop, scenario
        As in :func:`simulate`.
    params_list : sequence of dict
        One parameter override dict per run (e.g. ``[{'K_s': k} for k in
        ...]``).
    workers : int, optional
        Threads (default: the machine's cores). CyRK's solver releases the
        GIL, so the runs proceed in parallel; the kernels are compiled once.
    errors : {'raise', 'return'}, optional
        On a failed run, raise its :class:`SimulationError`, or put the
        exception in its place in the result list.
    max_steps : int, optional
        Step limit per segment (see :func:`simulate`).

    Returns
    -------
    list of control.TimeResponseData (or SimulationError)
        One per parameter set, in input order.
    """
    scenario = _as_scenario(scenario)
    _tolerances(rtol, atol, method)
    if errors not in ("raise", "return"):
        raise ValueError(f"errors={errors!r}; choose 'raise' or 'return'")
    runner = _runner(loop, scenario, "compiled")
    _check_max_steps(max_steps, "compiled")
    workers = workers or os.cpu_count() or 1

    def one(params):
        try:
            return runner(scenario, params, None, rtol, atol, method,
                          max_steps)
        except SimulationError as err:
            if errors == "raise":
                raise
            return err
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one, list(params_list)))
