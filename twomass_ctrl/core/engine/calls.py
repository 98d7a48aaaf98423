"""Calls into a generated loop module's compiled entries by their address.

A generated module compiles each of its bodies once, as a C function
(``rhs_c``, ``outputs_c``, ``sample_c``: :mod:`.codegen`). Everything
else reaches them through their addresses, with the intrinsics and the
small functions here, which are compiled once for every loop:

* the integrators (:mod:`.stepper`, and CyRK, which takes ``rhs_c``'s
  address itself);
* the grid of outputs after a run (:func:`outputs_grid`);
* the python path's single calls (:func:`rhs_at`, :func:`outputs_at`,
  :func:`sample_at`: python-control's ``updfcn``/``outfcn`` and the python
  engine's samples).

numba compiles a function that another one calls in the callee's own
module, links it into the caller's and optimises and emits its machine
code there once more; a generated function that called its body's
``@jit`` twin paid for the body twice. A call through an address is not
inlined, which costs a few nanoseconds per call against the tens to
hundreds of nanoseconds of the body.
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["call_rhs", "call_at", "outputs_grid", "rhs_at", "outputs_at",
           "sample_at"]


def _data(context, builder, arrty, value):
    return cgutils.create_struct_proxy(arrty)(context, builder,
                                              value=value).data


@intrinsic
def call_rhs(typingctx, address, dy, t, y, args):
    """Call a generated ``rhs_c(dy, t, y, args)`` at ``address`` (a C
    function pointer) on arrays (CyRK's signature: the derivative first)."""
    sig = types.void(types.intp, dy, types.float64, y, args)

    def codegen(context, builder, signature, llargs):
        ptr = ir.DoubleType().as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ir.DoubleType(), ptr,
                                               ptr])
        fn = builder.inttoptr(llargs[0], fnty.as_pointer())
        a = signature.args
        builder.call(fn, [_data(context, builder, a[1], llargs[1]),
                          llargs[2],
                          _data(context, builder, a[3], llargs[3]),
                          _data(context, builder, a[4], llargs[4])])
        return context.get_dummy_value()
    return sig, codegen


@intrinsic
def call_at(typingctx, address, t, x, p, z):
    """Call a generated ``f(t, x, p, z)`` at ``address`` on arrays, each
    passed as a pointer to its data: ``outputs_c`` (``z`` the outputs) and
    ``sample_c`` (``z`` the int64 due flags)."""
    sig = types.void(types.intp, types.float64, x, p, z)

    def codegen(context, builder, signature, llargs):
        a = signature.args
        fnty = ir.FunctionType(ir.VoidType(), [ir.DoubleType()] + [
            context.get_value_type(arr.dtype).as_pointer()
            for arr in a[2:]])
        fn = builder.inttoptr(llargs[0], fnty.as_pointer())
        builder.call(fn, [llargs[1]] + [
            _data(context, builder, arr, v)
            for arr, v in zip(a[2:], llargs[2:])])
        return context.get_dummy_value()
    return sig, codegen


# compiled once for every loop (numba's cache keeps them with this file)
_jit = njit(cache=True, nogil=True, error_model="numpy")


@_jit
def outputs_grid(address, T, X, p, out):
    """The outputs at every row of ``X`` (one per time of ``T``) into the
    rows of ``out``, by the generated ``outputs_c`` at ``address``."""
    for i in range(T.size):
        call_at(address, T[i], X[i], p, out[i])


@_jit
def rhs_at(address, t, x, p, dx):
    """``dx`` at ``(t, x)`` by the generated ``rhs_c`` at ``address``."""
    call_rhs(address, dx, t, x, p)


@_jit
def outputs_at(address, t, x, p, y):
    """The outputs ``y`` at ``(t, x)`` by ``outputs_c`` at ``address``."""
    call_at(address, t, x, p, y)


@_jit
def sample_at(address, t, x, p, due):
    """The due samples at ``t``, in place on ``x``, by ``sample_c``."""
    call_at(address, t, x, p, due)
