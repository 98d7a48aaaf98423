"""Kernel-backed IO systems: one compiled function per block, two engines.

Every block of the toolbox is a :class:`BlockSystem`, a
``control.NonlinearIOSystem`` whose update and output functions are thin
adapters around numba-compiled *kernels* with the fixed signature
``kernel(t, x, u, p, out)``, which writes its result into ``out`` (so the
compiled engine evaluates a loop without allocating per block). ``p`` is the
block's parameter vector:
the values of :attr:`Kernel.param_names` taken from python-control's params
dict, followed by the block's fixed :attr:`Kernel.constants`.

python-control calls the kernels through the adapters; the compiled engine
(:mod:`twomass_ctrl.engine`) calls the very same kernels from generated
machine code. The mathematics therefore exists once.

Kernels and the equation functions they call are compiled with :data:`jit`;
a user's own kernel should be too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, NamedTuple

import control as ct
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["ParamSpec", "Kernel", "BlockSystem", "check_params", "jit"]

#: Decorator of every kernel and equation function: ``njit`` cached on disk,
#: without the GIL, under numpy's error model. Python's error model checks
#: every division for zero and raises ``ZeroDivisionError``; those checks
#: and the error paths keep LLVM from inlining and optimising the kernels
#: into the generated loop, and made the right-hand side of the paper's loop
#: several times slower (see ``benchmarks/engine.py``). Under numpy's model a
#: division by zero gives inf or nan, which both engines' divergence checks
#: report as a failed run; the parameters that divide are range-checked to be
#: nonzero before any kernel runs.
jit = njit(cache=True, nogil=True, error_model="numpy")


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


def check_value(name: str, value, spec: ParamSpec) -> float:
    """Return ``value`` as float or raise ``ValueError`` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"parameter {name!r} = {value!r} is not a number; "
            f"{spec.describe()}") from None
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


@dataclass(frozen=True, eq=False)
class Kernel:
    """The compiled mathematics of one block.

    Attributes
    ----------
    output : numba dispatcher
        ``output(t, x, u, p, y)`` writes the outputs into ``y``.
    update : numba dispatcher or None
        ``update(t, x, u, p, dx)`` writes dx/dt into ``dx``; None for a
        static block.
    param_names : tuple of str
        Keys of python-control's params dict that form the head of ``p``.
    constants : ndarray
        Fixed numbers appended to ``p`` (matrices of an LTI block, the
        levels of a staircase); not user parameters.
    feedthrough : bool or tuple of int
        Whether ``output`` depends on ``u`` (True: on every input), or the
        indices of the inputs it depends on; decides evaluation order.
    breakpoints : tuple of float
        Times where the block's outputs jump or lose smoothness; both engines
        restart integration there.
    """

    output: Callable
    update: Callable | None = None
    param_names: tuple = ()
    constants: np.ndarray = field(default_factory=lambda: np.zeros(0))
    feedthrough: bool | tuple = True
    breakpoints: tuple = ()

    def direct_inputs(self, n_inputs: int) -> tuple:
        """Indices of the inputs the output depends on directly."""
        if self.feedthrough is True:
            return tuple(range(n_inputs))
        if self.feedthrough is False:
            return ()
        return tuple(self.feedthrough)

    def pack(self, params: Mapping) -> np.ndarray:
        """Parameter vector ``p`` from a python-control params dict."""
        try:
            head = [params[k] for k in self.param_names]
        except KeyError as err:
            raise ValueError(
                f"missing parameter {err.args[0]!r}; this block needs "
                f"{', '.join(self.param_names)}") from None
        return np.concatenate((np.asarray(head, dtype=float), self.constants))


class BlockSystem(ct.NonlinearIOSystem):
    """A ``NonlinearIOSystem`` backed by a :class:`Kernel`.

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
    """

    def __init__(self, kernel: Kernel, *, params, param_specs, inputs,
                 outputs, states=(), name=None):
        missing = set(kernel.param_names) - set(param_specs)
        if missing:
            raise ValueError(f"no range given for {sorted(missing)}")
        self.kernel = kernel
        self.param_specs = dict(param_specs)
        params = check_params(params, self.param_specs, where=name or "")
        pack = kernel.pack
        out_k, upd_k = kernel.output, kernel.update
        n_out, n_states = len(outputs), len(states)

        # contiguous copies: scipy may pass strided views, which numba would
        # compile as a second specialisation of every kernel
        def outfcn(t, x, u, params):
            y = np.empty(n_out)
            out_k(float(t), np.ascontiguousarray(x, dtype=float),
                  np.ascontiguousarray(u, dtype=float), pack(params), y)
            return y

        if upd_k is None:
            updfcn = None
        else:
            def updfcn(t, x, u, params):
                dx = np.empty(n_states)
                upd_k(float(t), np.ascontiguousarray(x, dtype=float),
                      np.ascontiguousarray(u, dtype=float), pack(params), dx)
                return dx

        kwargs = {"states": list(states)} if states else {}
        super().__init__(updfcn, outfcn, params=params, inputs=list(inputs),
                         outputs=list(outputs), name=name, **kwargs)
