"""The exported C in the loop: compiled, called, simulated.

:func:`build_shared` compiles the pair with the system's ``cc`` and
:class:`CController` calls it through ctypes; :func:`sil_loop` puts the
compiled C controller back into the loop, in place of the sampled blocks
(software in the loop, on the python engine).

The C itself is :func:`twomass_ctrl.core.export.export_c`'s.
"""

from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
from pathlib import Path

import control as ct
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from .blocks import Kernel, jit, output_specs
from .engine.structure import EngineError
from .export import CExport, _sampled_set, export_c
from .sampled import SampledSystem

__all__ = ["CController", "build_shared", "sil_loop", "C_FLAGS"]


#: Flags of :func:`build_shared` (and of the test that the sources compile
#: without a warning).
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")


def build_shared(export: CExport, out=None) -> Path:
    """Compile an export into a shared library with the system's ``cc``
    (:data:`C_FLAGS`, ``-shared -fPIC``, ``-lm``).

    Raises
    ------
    EngineError
        If no C compiler is found, or it refuses the sources (its message).
    """
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise EngineError("no C compiler (cc, gcc or clang) on PATH")
    out = Path(out) if out is not None else export.source.with_suffix(".so")
    res = subprocess.run([cc, *C_FLAGS, "-shared", "-fPIC",
                          str(export.source), "-o", str(out), "-lm"],
                         capture_output=True, text=True)
    if res.returncode:
        raise EngineError(f"{cc} refused {export.source.name}:\n"
                          f"{res.stderr[-2000:]}")
    return out


class CController:
    """A compiled export, called through ctypes.

    Every struct of the export holds reals only, so each is a flat array
    of ``real`` (no padding between members of one type): the state,
    parameter, input and output structs are numpy arrays passed by
    pointer.

    Parameters
    ----------
    export : CExport
    library : path, optional
        The shared library (default: :func:`build_shared` of the export,
        into a temporary folder).
    """

    def __init__(self, export: CExport, library=None):
        import tempfile
        self.export = export
        if library is None:
            tmp = Path(tempfile.mkdtemp(prefix="twomass_ctrl-c-"))
            digest = hashlib.sha256(export.source.read_bytes()).hexdigest()
            library = build_shared(export, tmp / f"lib{digest[:12]}.so")
        self.lib = ctypes.CDLL(str(library))
        self.dtype = np.float64 if export.real == "double" else np.float32
        size = {"states": len(export.states),
                "params": sum(1 if n is None else n
                              for _, n in export.params),
                "inputs": len(export.inputs),
                "outputs": len(export.outputs)}
        self.sizes = size
        pre = export.prefix
        self._init = getattr(self.lib, f"{pre}_init")
        self._step = getattr(self.lib, f"{pre}_step")
        self._defaults = getattr(self.lib, f"{pre}_params_default")
        for fn in (self._init, self._step, self._defaults):
            fn.restype = None
        # the state struct: x[NX] then a long counter (aligned after reals)
        nbytes = max(size["states"], 1) * np.dtype(self.dtype).itemsize
        nbytes = -(-nbytes // 8) * 8 + 8
        self.state = np.zeros(nbytes, dtype=np.uint8)
        self.params = np.zeros(max(size["params"], 1), dtype=self.dtype)
        self.inputs = np.zeros(max(size["inputs"], 1), dtype=self.dtype)
        self.outputs = np.zeros(max(size["outputs"], 1), dtype=self.dtype)
        self._defaults(self._ptr(self.params))
        self.reset()

    @staticmethod
    def _ptr(a):
        return a.ctypes.data_as(ctypes.c_void_p)

    def reset(self):
        """``<prefix>_init``: every state zero, no sample taken."""
        self._init(self._ptr(self.state), self._ptr(self.params))

    def step(self, inputs) -> np.ndarray:
        """One ``<prefix>_step`` on ``inputs`` (in the export's input
        order); returns the outputs (a copy, in output order)."""
        self.inputs[:len(self.export.inputs)] = inputs
        self._step(self._ptr(self.state), self._ptr(self.params),
                   self._ptr(self.inputs), self._ptr(self.outputs))
        return self.outputs[:len(self.export.outputs)].copy()

    @property
    def x(self) -> np.ndarray:
        """The controller's state (a view of the state struct)."""
        n = self.sizes["states"]
        return self.state[:n * np.dtype(self.dtype).itemsize].view(
            self.dtype)


class _CBlock(SampledSystem):
    """The C controller as a sampled block. It holds a library loaded in
    this process (and, compiled, its step's address): it cannot travel to
    another process, so pickling it is refused rather than crashing
    there; run such loops on threads."""

    def __reduce__(self):
        raise TypeError("a software-in-the-loop block holds a C library "
                        "loaded in this process; run it here (threads), "
                        "not in worker processes")


@intrinsic
def _call_step(typingctx, address, state, params, inputs, outputs):
    """Call an exported ``prefix_step(state*, params*, inputs*, outputs*)``
    at ``address`` on four float64 arrays (a double export)."""
    sig = types.void(types.intp, state, params, inputs, outputs)

    def codegen(context, builder, signature, llargs):
        ptr = ir.DoubleType().as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr, ptr, ptr])
        fn = builder.inttoptr(llargs[0], fnty.as_pointer())
        data = [cgutils.create_struct_proxy(signature.args[i])(
            context, builder, value=llargs[i]).data for i in range(1, 5)]
        builder.call(fn, data)
        return context.get_dummy_value()
    return sig, codegen


@jit
def _c_sample(x, u, address, params, y):
    # the state struct is x[NX] then the long sample counter: one slot
    # more, zero (the exported controllers do not read the time)
    s = np.empty(x.size + 1)
    for i in range(x.size):
        s[i] = x[i]
    s[x.size] = 0.0
    _call_step(int(address), s, params, u, y)
    return s


@jit
def _c_output(t, x, u, y, address, params, n_out):
    _c_sample(x, u, address, params, y)


@jit
def _c_update(t, x, u, xn, address, params, n_out):
    y = np.empty(int(n_out))
    s = _c_sample(x, u, address, params, y)
    for i in range(x.size):
        xn[i] = s[i]


def sil_loop(loop, export: CExport = None, controller: CController = None,
             name=None):
    """The loop with its sampled controller replaced by the compiled C.

    Software in the loop: one :class:`~twomass_ctrl.core.sampled.SampledSystem`
    calls ``<prefix>_step`` through ctypes at every sample, against the
    loop's plant and every other block; the python engine runs it (the C
    is called from Python once per sample).

    Parameters
    ----------
    loop : IO system
        A loop with sampled blocks (as :func:`~.export_c` takes).
    export : CExport, optional
        Its export (default: :func:`~.export_c` of the loop into a temporary
        folder).
    controller : CController, optional
        The compiled export (default: built from ``export``).
    name : str, optional
        Name of the new loop (default ``'<loop>_sil'``).

    Returns
    -------
    control.InterconnectedSystem
        Same inputs and outputs as ``loop``.
    """
    import tempfile

    s, sampled, period = _sampled_set(loop)
    if export is None:
        export = export_c(loop, out_dir=tempfile.mkdtemp(
            prefix="twomass_ctrl-sil-"), prefix="sil")
    c = controller if controller is not None else CController(export)
    S = set(sampled)
    # the controller's outputs under their signal names (the plant's T_m)
    labels = [lab for a in sampled for lab in s.leaves[a].output_labels]
    outs = [lab if labels.count(lab) == 1 else member
            for lab, (member, _) in zip(labels, export.outputs)]
    nx = c.sizes["states"]

    def run(xd, u):
        c.x[:] = xd
        y = c.step(np.asarray(u, dtype=float))
        return c.x.astype(float).copy(), y.astype(float)

    def update(t, xd, u, params):
        return run(xd, u)[0]

    def output(t, xd, u, params):
        return run(xd, u)[1]
    doc = f"the exported C ({export.source.name}) at every sample"
    common = dict(inputs=[n for n, _ in export.inputs], outputs=outs,
                  states=[f"c{i}" for i in range(nx)], params={},
                  param_specs={}, name="c_controller", rule="discrete")
    if export.real == "double":
        # compiled: the generated loop calls prefix_step by its address
        address = ctypes.cast(c._step, ctypes.c_void_p).value
        kernel = Kernel(output=_c_output, update=_c_update, constants={
            "address": float(address), "params": c.params.astype(float),
            "n_out": float(len(export.outputs))}, feedthrough=True)
        if float(address) != address:
            raise EngineError("the C step's address does not fit a float64")
        block = _CBlock(kernel, period, rule_doc=doc + " (compiled)",
                        **common)
    else:
        block = _CBlock(None, period, python=(update, output),
                        rule_doc=doc + " (ctypes, python engine)", **common)
    block.c_controller = c            # keeps the library loaded
    # the exported inputs name plant signals and loop inputs as they are
    blocks = [leaf for a, leaf in enumerate(s.leaves) if a not in S] + \
        [block]
    return ct.interconnect(blocks, inplist=loop.input_labels,
                           inputs=loop.input_labels,
                           outlist=output_specs(blocks, loop.output_labels),
                           outputs=loop.output_labels, check_unused=False,
                           name=name or f"{loop.name}_sil")
