"""Kernel-backed IO systems: one compiled function per block, two engines.

Every block of the toolbox is a :class:`BlockSystem`, a
``control.NonlinearIOSystem`` whose update and output functions are thin
adapters around numba-compiled *kernels* with the signature
``kernel(t, x, u, out, *params)``, which write their result into ``out`` (so
the compiled engine evaluates a loop without allocating per block). The
parameters are named arguments: :class:`Kernel` maps python-control's params
dict onto them by name (through an optional ``derive`` step that does the
parameter-only arithmetic once per run), never by position.

python-control calls the kernels through the adapters; the compiled engine
(:mod:`twomass_ctrl.core.engine`) calls the very same kernels from generated
machine code. The mathematics therefore exists once.

Kernels and the equation functions they call are compiled with :data:`jit`;
a user's own kernel should be too.
"""

from __future__ import annotations

import inspect
import math
import numbers
import warnings
from dataclasses import dataclass, field
from typing import Callable, Mapping, NamedTuple

import control as ct
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from .cachedir import refresh_kernel_caches

# python-control 0.10.2 builds every static StateSpace (a gain, a summing
# junction, ``ct.ss([], [], [], D)``) by setting ``A.shape = (0, 0)`` on
# its own arrays (control/statesp.py, StateSpace.__init__), which numpy
# >= 2.5 deprecates: the warning names python-control's line, not the
# caller's, and no call of the toolbox or of a user can avoid it. This one
# filter (that message, that module) keeps it out of every loop build;
# tests/test_warnings.py checks that the toolbox's own calls raise no
# DeprecationWarning. Remove it with the python-control release that
# fixes the constructor.
warnings.filterwarnings(
    "ignore", message="Setting the shape on a NumPy array",
    category=DeprecationWarning, module=r"control\.statesp")

__all__ = ["ParamSpec", "Kernel", "BlockSystem", "EngineError",
           "check_params", "jit", "output_specs"]


class EngineError(ValueError):
    """A loop the engine cannot handle as asked (names the block)."""

# the options of every compiled kernel (the two decorators below)
_JIT_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}

#: Decorator of every kernel and equation function: ``njit`` cached on disk,
#: without the GIL, under numpy's error model. Python's error model checks
#: every division for zero and raises ``ZeroDivisionError``; those checks
#: and the error paths keep LLVM from inlining and optimising the kernels
#: into the generated loop, and made the right-hand side of the paper's loop
#: several times slower (see ``benchmarks/engine.py``). Under numpy's model a
#: division by zero gives inf or nan, which both engines' divergence checks
#: report as a failed run; the parameters that divide are range-checked to be
#: nonzero before any kernel runs.
jit = njit(**_JIT_OPTIONS)
#: :data:`jit` whose function numba inlines into its callers before they
#: are compiled, for a small kernel that must cost no call where it is
#: used (the references': :mod:`twomass_ctrl.model.signals`).
inline_jit = njit(**_JIT_OPTIONS, inline="always")


@intrinsic(prefer_literal=True)
def stack_empty(typingctx, size):
    """Pointer to ``size`` uninitialised float64 on the caller's stack.

    For scratch arrays of the generated right-hand side (wrap it with
    ``numba.carray``): the solver calls it tens of thousands of times per run
    and a heap allocation per call cost as much as the mathematics. ``size``
    must be a compile-time integer constant; the memory lives until the
    calling function returns.
    """
    if not isinstance(size, types.IntegerLiteral):
        return None

    def codegen(context, builder, signature, args):
        n = context.get_constant(types.intp, size.literal_value)
        return cgutils.alloca_once(builder, context.get_value_type(
            types.float64), size=n)
    return types.CPointer(types.float64)(size), codegen


@intrinsic(prefer_literal=True)
def span(typingctx, arr, start, size):
    """``arr[start:start + size]`` of a 1-d C-contiguous array, for the
    generated code's kernel arguments.

    The view numba's slice would give (same data, shape ``(size,)``), made
    without numba's general slicing code (bounds clipped, negative indices
    and steps handled, at run time) for spans the generator already knows
    to be in range: with it a generated module's bodies compile 20 to 40 %
    faster (``sample_c`` of the paper's loop at 0.1 ms: 1.1 s against
    1.8 s). ``start`` and ``size`` must be compile-time integer constants.
    The view holds no reference to ``arr``'s memory (as a ``numba.carray``
    of a pointer): it lives while ``arr`` does, as a call's argument does.
    """
    if not (isinstance(arr, types.Array) and arr.ndim == 1
            and arr.layout == "C" and isinstance(start, types.IntegerLiteral)
            and isinstance(size, types.IntegerLiteral)):
        return None
    view = types.Array(arr.dtype, 1, "C")

    def codegen(context, builder, signature, args):
        # numba's array internals, loaded with its CPU target when code
        # compiles (at the top they would add 80 ms to every import)
        from numba.np.arrayobj import make_array, populate_array
        src = make_array(arr)(context, builder, value=args[0])
        out = make_array(view)(context, builder)
        populate_array(
            out, data=builder.gep(src.data, [context.get_constant(
                types.intp, start.literal_value)]),
            shape=[context.get_constant(types.intp, size.literal_value)],
            strides=[src.itemsize], itemsize=src.itemsize, meminfo=None)
        return out._getvalue()
    return view(arr, start, size), codegen


class ParamSpec(NamedTuple):
    """Allowed range and meaning of one parameter.

    ``low``/``high`` bound the value; ``open_low``/``open_high`` say whether
    the bound itself is excluded.
    """

    low: float
    high: float
    open_low: bool
    open_high: bool
    unit: str
    doc: str

    def describe(self) -> str:
        lo = "(" if self.open_low else "["
        hi = ")" if self.open_high else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.doc} must lie in {lo}{self.low:g}, {self.high:g}{hi}{unit}"


def positive(unit: str, doc: str) -> ParamSpec:
    """Spec of a strictly positive, finite parameter."""
    return ParamSpec(0.0, math.inf, True, True, unit, doc)


def nonnegative(unit: str, doc: str) -> ParamSpec:
    """Spec of a non-negative, finite parameter."""
    return ParamSpec(0.0, math.inf, False, True, unit, doc)


def finite(unit: str, doc: str) -> ParamSpec:
    """Spec of any finite real parameter."""
    return ParamSpec(-math.inf, math.inf, True, True, unit, doc)


def is_number(value) -> bool:
    """Whether ``value`` is a real number: ints, floats and numpy's, not
    a bool (an int to Python) and not a string that would convert."""
    return isinstance(value, numbers.Real) and \
        not isinstance(value, (bool, np.bool_))


def check_value(name: str, value, spec: ParamSpec) -> float:
    """Return ``value`` as float or raise ``ValueError`` naming ``name``."""
    # bool is an int to Python and '22' converts with float(): both are
    # refused, a number is a number
    if not is_number(value):
        raise ValueError(
            f"parameter {name!r} = {value!r} is not a number; "
            f"{spec.describe()}")
    v = float(value)
    # +inf is allowed only where the range explicitly closes at +inf
    ok = math.isfinite(v) or (v == math.inf and spec.high == math.inf
                              and not spec.open_high)
    if ok:
        ok = (v > spec.low) if spec.open_low else (v >= spec.low)
    if ok:
        ok = (v < spec.high) if spec.open_high else (v <= spec.high)
    if not ok:
        raise ValueError(f"parameter {name!r} = {v:g} is out of range: "
                         f"{spec.describe()}")
    return v


def check_params(params: Mapping, specs: Mapping[str, ParamSpec],
                 where: str = "") -> dict:
    """Validate ``params`` against ``specs``; unknown keys are an error.

    Parameters
    ----------
    params : mapping
        Values to check (a subset of ``specs``).
    specs : mapping of str to ParamSpec
        The parameters that exist and their allowed ranges.
    where : str, optional
        Name of the system the parameters belong to, for the message.

    Returns
    -------
    dict
        The values converted to float.

    Raises
    ------
    ValueError
        If a key is unknown or a value is not a finite number in range.
    """
    out = {}
    for key, value in params.items():
        if key not in specs:
            close = sorted(k for k in specs if k.lower() == str(key).lower())
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            known = ", ".join(sorted(specs))
            raise ValueError(
                f"unknown parameter {key!r}{hint}"
                f"{' for ' + where if where else ''}; known parameters: "
                f"{known}")
        out[key] = check_value(key, value, specs[key])
    return out


def _arg_names(fn) -> tuple:
    """Names of a kernel function's parameter arguments (after the head)."""
    py = getattr(fn, "py_func", fn)
    try:
        sig = inspect.signature(py)
    except (TypeError, ValueError):
        raise ValueError(f"kernel function {fn!r} has no inspectable "
                         "signature") from None
    names = list(sig.parameters)
    kinds = {p.kind for p in sig.parameters.values()}
    if len(names) >= 5 and names[3] == "p":
        raise ValueError(
            f"kernel function {py.__qualname__!r} takes (t, x, u, p, out): "
            "parameters are named arguments now, (t, x, u, out, name1, "
            "name2, ...), and the Kernel maps the params dict onto them by "
            "name")
    if len(names) < 4 or names[:3] != ["t", "x", "u"]:
        raise ValueError(
            f"kernel function {py.__qualname__!r} must start with the "
            "arguments (t, x, u, out), then one argument per parameter; it "
            f"has ({', '.join(names)})")
    if kinds - {inspect.Parameter.POSITIONAL_OR_KEYWORD}:
        raise ValueError(f"kernel function {py.__qualname__!r}: only plain "
                         "positional arguments are allowed (no *args, "
                         "**kwargs or keyword-only arguments)")
    return tuple(names[4:])


@dataclass(frozen=True, eq=False)
class Kernel:
    """The compiled mathematics of one block, with named parameters.

    A kernel function has the signature ``f(t, x, u, out, *params)``: time,
    state, input and output arrays, then one argument per parameter, each
    *named*. It writes its result into ``out``: the outputs for
    ``output``, dx/dt for ``update``. Both functions take the same
    parameter arguments. Nothing reads a parameter by position: the engine
    and the python-control adapter pass every argument by its name, from
    :meth:`arguments`.

    Attributes
    ----------
    output : numba dispatcher
        ``output(t, x, u, y, *params)`` writes the outputs into ``y``.
    update : numba dispatcher or None
        ``update(t, x, u, dx, *params)`` writes dx/dt into ``dx``; None for
        a static block.
    param_names : tuple of str
        Keys of python-control's params dict that the block reads.
    derive_jit : jit function, optional
        The same arithmetic as ``derive``, compiled: ``derive_jit(*values)``
        with the params in ``param_names`` order, returning the non-constant
        kernel arguments in their order (a tuple). Given alone, it defines
        ``derive``; :func:`twomass_ctrl.core.export.export_c` translates it to C,
        so the exported parameters are the toolbox's param keys.
    derive : callable, optional
        ``derive(values) -> dict``: the kernel arguments computed from the
        params (``values`` maps each of ``param_names`` to its value).
        This is where parameter-only arithmetic lives (e.g. the nominal
        model's coefficients ``a1n = -K_s_n/J_l_n``), done once per run
        instead of at every evaluation. Default: each argument is the
        param of the same name.
    constants : dict of str to float or 1-D array
        Fixed arguments that are not user parameters (the matrices of an LTI
        block, the levels of a staircase, a smoothing choice).
    feedthrough : bool or tuple of int
        Whether ``output`` depends on ``u`` (True: on every input), or the
        indices of the inputs it depends on; decides evaluation order.
    breakpoints : tuple of float
        Times where the block's outputs jump or lose smoothness; both engines
        restart integration there.
    linear : bool
        Whether ``output`` and ``update`` are affine in the state and the
        input with coefficients that do not change with time: ``dx = A x +
        B u + c(t)`` and ``y = C x + D u + d(t)`` with ``A``, ``B``, ``C``,
        ``D`` constant for given parameters (only the free terms may
        depend on ``t``), for every parameter value. A time-varying
        ``A(t)`` does not qualify: the stepper keeps one Jacobian for the
        whole run. Declare it only where it holds: when
        every block a sampled loop integrates between samples is affine,
        the compiled engine's Radau solves each step's collocation system
        in one Newton iteration
        (:func:`~twomass_ctrl.core.engine.codegen.affine_between_samples`).
        Default False, which is always safe.
    """

    output: Callable
    update: Callable | None = None
    param_names: tuple = ()
    derive: Callable | None = None
    constants: Mapping = field(default_factory=dict)
    derive_jit: Callable | None = None
    feedthrough: bool | tuple = True
    breakpoints: tuple = ()
    linear: bool = False

    def __post_init__(self):
        if not callable(self.output):
            raise ValueError(f"Kernel(output={self.output!r}): give the "
                             "compiled output function")
        if not isinstance(self.linear, bool):
            raise ValueError(f"Kernel(linear={self.linear!r}): give True or "
                             "False")
        for fn in (self.output, self.update, self.derive_jit):
            if fn is not None and not hasattr(fn, "py_func"):
                raise ValueError(
                    f"kernel function {getattr(fn, '__qualname__', fn)!r} is "
                    "not compiled: decorate it with twomass_ctrl.core.blocks.jit")
        args = _arg_names(self.output)
        if self.update is not None and _arg_names(self.update) != args:
            raise ValueError(
                f"kernel functions {self.output.py_func.__qualname__!r} and "
                f"{self.update.py_func.__qualname__!r} must take the same "
                f"parameter arguments; they take {args} and "
                f"{_arg_names(self.update)}")
        object.__setattr__(self, "param_names", tuple(self.param_names))
        object.__setattr__(self, "_args", args)
        # numba's disk cache of these functions, made safe to load before
        # their first call (stale helpers, a damaged index)
        refresh_kernel_caches((self.output, self.update, self.derive_jit))
        consts = {}
        for key, value in dict(self.constants).items():
            v = np.asarray(value, dtype=float)
            if v.ndim > 1:
                raise ValueError(f"kernel constant {key!r} must be a scalar "
                                 "or a 1-D array (flatten matrices)")
            consts[key] = float(v) if v.ndim == 0 else \
                np.ascontiguousarray(v)
        object.__setattr__(self, "constants", consts)
        if self.derive_jit is not None and self.derive is None:
            object.__setattr__(self, "derive", _JitDerive(
                self.derive_jit, self.param_names,
                tuple(a for a in args if a not in consts)))
        unknown = sorted(set(consts) - set(args))
        if unknown:
            raise ValueError(f"kernel constants {unknown} are not arguments "
                             f"of {self.output.py_func.__qualname__!r}")
        if self.derive is None:
            missing = [a for a in args if a not in consts
                       and a not in self.param_names]
            if missing:
                raise ValueError(
                    f"kernel {self.output.py_func.__qualname__!r} takes "
                    f"{missing}, which are neither params "
                    f"({list(self.param_names)}) nor constants; give a "
                    "derive function")

    def __reduce__(self):
        # kernel functions travel by reference where they can be imported
        # (to worker processes, dask workers): the generated code imports
        # them by name, and a copy would be another object
        derive = None if isinstance(self.derive, _JitDerive) else \
            self.derive
        return (_rebuild_kernel, (_reference(self.output),
                                  _reference(self.update), self.param_names,
                                  derive, dict(self.constants),
                                  self.feedthrough, self.breakpoints,
                                  _reference(self.derive_jit), self.linear))

    @property
    def arg_names(self) -> tuple:
        """Names of the kernel functions' parameter arguments, in order."""
        return self._args

    def direct_inputs(self, n_inputs: int) -> tuple:
        """Indices of the inputs the output depends on directly."""
        if self.feedthrough is True:
            return tuple(range(n_inputs))
        if self.feedthrough is False:
            return ()
        return tuple(self.feedthrough)

    def arguments(self, params: Mapping) -> dict:
        """Every kernel argument by name, from a python-control params dict.

        Raises ``ValueError`` naming a missing parameter.
        """
        try:
            values = {k: params[k] for k in self.param_names}
        except KeyError as err:
            raise ValueError(
                f"missing parameter {err.args[0]!r}; this block needs "
                f"{', '.join(self.param_names)}") from None
        derived = dict(self.derive(values)) if self.derive is not None \
            else values
        out = {}
        for name in self.arg_names:
            if name in self.constants:
                out[name] = self.constants[name]
            elif name in derived:
                out[name] = derived[name]
            else:
                raise ValueError(
                    f"the derive function of "
                    f"{self.output.py_func.__qualname__!r} gives no "
                    f"argument {name!r}")
        return out

    def layout(self) -> list:
        """``(name, size)`` of each argument in the packed vector; size None
        marks a scalar (one slot, passed as a float), an int an array of
        that many slots (passed as a 1-D slice)."""
        out = []
        for name in self.arg_names:
            c = self.constants.get(name)
            out.append((name, c.size if isinstance(c, np.ndarray) else None))
        return out

    def pack(self, params: Mapping) -> list:
        """Flat parameter vector as a list: scalars one slot each, arrays
        in full (:meth:`layout`)."""
        args = self.arguments(params)
        out = []
        for name in self._args:
            v = args[name]
            if isinstance(v, np.ndarray):
                out.extend(v.tolist())
            else:
                out.append(float(v))
        return out

    def call_args(self, params: Mapping) -> tuple:
        """The parameter arguments as a tuple for a call from Python."""
        args = self.arguments(params)
        return tuple(args[n] if isinstance(args[n], np.ndarray)
                     else float(args[n]) for n in self.arg_names)


def _reference(fn):
    """``('ref', module, name)`` for an importable function, else ``fn``."""
    if fn is None:
        return None
    py = getattr(fn, "py_func", fn)
    mod, qual = getattr(py, "__module__", None), py.__qualname__
    if mod and "<" not in qual and "." not in qual:
        import sys
        if getattr(sys.modules.get(mod), qual, None) is fn:
            return ("ref", mod, qual)
    return fn


def _resolve(ref):
    if isinstance(ref, tuple) and len(ref) == 3 and ref[0] == "ref":
        import importlib
        return getattr(importlib.import_module(ref[1]), ref[2])
    return ref


class _JitDerive:
    """``derive`` of a kernel given by its ``derive_jit``."""

    def __init__(self, fn, param_names, arg_names):
        self.fn, self.param_names, self.arg_names = fn, param_names, \
            arg_names

    def __call__(self, values):
        out = self.fn(*(float(values[k]) for k in self.param_names))
        if not isinstance(out, tuple):
            out = (out,)
        return dict(zip(self.arg_names, out))


def _rebuild_kernel(output, update, param_names, derive, constants,  # noqa: PLR0913
                    feedthrough, breakpoints, derive_jit=None, linear=False):
    return Kernel(output=_resolve(output), update=_resolve(update),
                  param_names=param_names, derive=derive,
                  derive_jit=_resolve(derive_jit),
                  constants=constants, feedthrough=feedthrough,
                  breakpoints=breakpoints, linear=linear)


def kernel_arguments(kernel):
    """``args_of(params)``: the kernel's argument tuple for a params dict,
    computed once per dict. python-control passes the same dict to every
    call of one run; the (dict, arguments) pair is replaced as a whole, so
    another thread reads it atomically."""
    cache = [(None, ())]

    def args_of(params):
        last = cache[0]
        if last[0] is params:
            return last[1]
        args = kernel.call_args(params)
        cache[0] = (params, args)
        return args
    return args_of


def python_call(fn, size, args_of):
    """A kernel function as python-control calls a block's functions,
    ``f(t, x, u, params) -> array`` of ``size``. Contiguous copies: scipy
    may pass strided views, which numba would compile as a second
    specialisation of every kernel."""
    def call(t, x, u, params):
        out = np.empty(size)
        fn(float(t), np.ascontiguousarray(x, dtype=float),
           np.ascontiguousarray(u, dtype=float), out, *args_of(params))
        return out
    return call


def linearized_name(sys) -> str:
    """python-control's name of a linearised ``sys`` (its configured
    prefix and suffix, ``'<name>$linearized'`` by default)."""
    d = ct.config.defaults
    return (d["iosys.linearized_system_name_prefix"] + sys.name
            + d["iosys.linearized_system_name_suffix"])


def point_vector(value, n: int, what: str, sys) -> np.ndarray:
    """An operating point's ``x0`` or ``u0`` as ``n`` finite floats (a
    scalar, or None for zero, repeated), or ``ValueError`` naming it."""
    a = np.asarray(0.0 if value is None else value, dtype=float)
    a = np.full(n, float(a)) if a.ndim == 0 else a.reshape(-1)
    if a.size != n:
        raise ValueError(f"{what} has {a.size} entries; {sys.name!r} has "
                         f"{n}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} = {value!r} must be finite")
    return a


def numeric_jacobian(f, z, eps=1e-6):
    """Jacobian of ``f`` at ``z`` by central differences, each entry
    perturbed by ``eps * max(1, |z_i|)`` (exact for an affine ``f`` up to
    rounding)."""
    z = np.asarray(z, dtype=float)
    cols = []
    for i in range(z.size):
        h = eps * max(1.0, abs(z[i]))
        up, down = z.copy(), z.copy()
        up[i] += h
        down[i] -= h
        cols.append((np.asarray(f(up), dtype=float)
                     - np.asarray(f(down), dtype=float)) / (2 * h))
    n = np.asarray(f(z)).size if not cols else cols[0].size
    return np.column_stack(cols) if cols else np.zeros((n, 0))


class BlockSystem(ct.NonlinearIOSystem):
    """A ``NonlinearIOSystem`` backed by a :class:`twomass_ctrl.core.blocks.Kernel`.

    Parameters
    ----------
    kernel : Kernel
        The block's compiled mathematics.
    params : dict
        Default parameter values (python-control ``params``).
    param_specs : dict of str to ParamSpec
        Allowed range of every parameter in ``kernel.param_names``.
    inputs, outputs, states : list of str
        Signal names, python-control conventions.
    name : str
        System name.
    discrete : callable, optional
        ``discrete(Ts) -> (Kernel, description)``: the block's own discrete
        update for :func:`twomass_ctrl.core.sampled.sampled` (a kernel whose ``update``
        is the step map ``x_{k+1}``); without it a sampled block is stepped
        by explicit Euler.
    """

    def __init__(self, kernel: Kernel, *, params, param_specs, inputs,
                 outputs, states=(), name=None, discrete=None):
        if not isinstance(kernel, Kernel):
            raise ValueError(f"kernel = {kernel!r} must be a "
                             "twomass_ctrl.core.blocks.Kernel")
        missing = set(kernel.param_names) - set(param_specs)
        if missing:
            raise ValueError(f"no range given for {sorted(missing)}")
        self.kernel = kernel
        self.discrete = discrete
        self.param_specs = dict(param_specs)
        params = check_params(params, self.param_specs, where=name or "")
        args_of = kernel_arguments(kernel)
        outfcn = python_call(kernel.output, len(outputs), args_of)
        updfcn = None if kernel.update is None else \
            python_call(kernel.update, len(states), args_of)

        kwargs = {"states": list(states)} if states else {}
        super().__init__(updfcn, outfcn, params=params, inputs=list(inputs),
                         outputs=list(outputs), name=name, **kwargs)

    def linearize(self, x0, u0=None, t=0, params=None, eps=1e-6,
                  copy_names=True, **kwargs):
        """python-control's linearisation, the block's names kept.

        As ``NonlinearIOSystem.linearize`` but ``copy_names`` defaults to
        True: python-control's default drops the signal names whenever
        ``name=`` is given, and a block linearised without them can no
        longer be wired by name (``control.interconnect`` then fails with
        an ``IndexError``). ``copy_names=False`` gives python-control's
        behaviour.
        """
        return super().linearize(x0, u0, t=t, params=params, eps=eps,
                                 copy_names=copy_names, **kwargs)


def output_specs(blocks, names) -> list:
    """``outlist`` entries of ``control.interconnect`` for signal names.

    A block output by its name; else a block input (a loop input such as
    ``theta_ref`` is reported as the signal a block receives), as
    ``'block.signal'``. ``ValueError`` if no block has the signal.
    """
    specs = []
    for label in names:
        if any(label in b.output_labels for b in blocks):
            specs.append(label)
            continue
        owner = next((b for b in blocks if label in b.input_labels), None)
        if owner is None:
            raise ValueError(f"no block of the loop has a signal {label!r}")
        specs.append(f"{owner.name}.{label}")
    return specs
