"""A loop flattened into one compiled ``NonlinearIOSystem``.

python-control's interconnect re-evaluates every block up to n+1 times per
call until its signals settle; the flattened loop evaluates each block once,
in dependency order, inside one numba-compiled function generated for that
loop's structure (:mod:`.codegen`) and cached on disk (:mod:`.cache`).
"""

from __future__ import annotations

import hashlib
import numbers
import sys

import control as ct
import numpy as np

from ..blocks import BlockSystem, Kernel
from ..cachedir import jit_closure, source_text
from ..lti import lti_kernel
from ..sampled import SampledSystem
from .cache import load_module, precompile_modules
from .codegen import KernelRef, affine_between_samples, generate
from .schedule import sample_plan
from .stepper import compile_stop_loop, stop_loop_compiled
from .structure import EngineError, LoopStructure, leaf_systems, param_specs

__all__ = ["FlatSystem", "flatten", "precompile", "kernel_of",
           "not_compilable"]


def kernel_of(leaf) -> Kernel:
    """The compiled kernel of one block.

    Raises
    ------
    EngineError
        Naming the block, if it has none the generated code can import.
    """
    if isinstance(leaf, SampledSystem) and leaf.kernel is None:
        raise EngineError(
            f"sampled block {leaf.name!r} has no compiled kernel (its "
            "samples run Python code); simulate with engine='python'")
    if isinstance(leaf, (BlockSystem, SampledSystem)):
        for fn in (leaf.kernel.output, leaf.kernel.update):
            if fn is not None:
                ref = KernelRef.of(fn, leaf.name)
                found = getattr(sys.modules.get(ref.module),
                                ref.name, None)
                if found is not fn:
                    raise EngineError(
                        f"kernel {ref.name!r} of block {leaf.name!r} cannot "
                        f"be imported as {ref.module}.{ref.name}; define "
                        "kernels at the top level of a module or notebook "
                        "cell")
        return leaf.kernel
    if isinstance(leaf, ct.StateSpace):
        return lti_kernel(leaf)
    raise EngineError(
        f"block {leaf.name!r} ({type(leaf).__name__}) has no compiled kernel;"
        " build it as a twomass_ctrl BlockSystem or a python-control LTI "
        "system, or simulate with engine='python'")


def not_compilable(loop):
    """The ``EngineError`` of the first block without a usable kernel, or
    None if every block has one."""
    if isinstance(loop, FlatSystem):
        return None
    for leaf in leaf_systems(loop):
        try:
            kernel_of(leaf)
        except EngineError as err:
            return err
    return None


class FlatSystem(ct.NonlinearIOSystem):
    """A loop flattened into one compiled ``NonlinearIOSystem``.

    Same inputs, outputs, states and params as the loop it came from.
    ``module`` is the generated code (read its source with
    ``inspect.getsource(flat.module)``), ``breakpoints`` the times where
    the sources jump, ``plan`` the loop's
    :class:`~twomass_ctrl.core.engine.schedule.SamplePlan` (None without sampled
    blocks) and ``cidx`` the indices of the states that are integrated
    (the sampled blocks' states change at samples only). ``affine`` says
    whether the right-hand side is affine in those states
    (:func:`~.codegen.affine_between_samples`): a sampled run then solves
    each Radau step in one Newton iteration.
    """

    def __init__(self, structure: LoopStructure, kernels, module, p_off,
                 name, code_digest=""):
        loop = structure.system
        self.kernels, self.module = list(kernels), module
        self._code_digest = code_digest
        self.plan = sample_plan(structure)
        sampled = [] if self.plan is None else list(self.plan.leaves)
        self._periods = [structure.leaves[a].Ts for a in sampled]
        held = {i for a in sampled
                for i in range(structure.x_off[a], structure.x_off[a + 1])}
        self.cidx = np.array([i for i in range(structure.x_off[-1])
                              if i not in held], dtype=np.int64)
        self.affine = affine_between_samples(structure, kernels)
        self.param_specs = param_specs(loop)
        self.breakpoints = tuple(sorted({b for k in kernels
                                         for b in k.breakpoints}))
        self._p_off = tuple(p_off)
        # (params dict, vector) replaced as a whole: python-control passes
        # one dict to every call of a run, and another thread reads the
        # tuple atomically
        self._last = (None, None)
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

    def fingerprint(self, params=None) -> str:
        """What this loop computes, as a hash: the generated code, the
        sources of every kernel and jit helper it calls, the breakpoints
        and the packed parameter vector (kernel constants, derived
        arguments and sample periods included) for ``params`` (default:
        the loop's own).

        Two loops with one fingerprint give the same run for the same
        params; caches and result stores keyed by it cannot confuse a
        loop with another of the same name and params (another sample
        period, smoothing, sensor or block).
        """
        h = hashlib.sha256(self._code_digest.encode())
        h.update(repr(self.breakpoints).encode())
        if self.affine:             # a Radau run's Newton depends on it
            h.update(b"affine")
        h.update(self.pack({**self.params, **(params or {})}).tobytes())
        return h.hexdigest()[:24]

    def pack(self, params) -> np.ndarray:
        """The flat parameter vector of the generated code.

        Each block's arguments by name
        (:meth:`twomass_ctrl.core.blocks.Kernel.pack`), including the
        parameter-only arithmetic of its ``derive`` step, once per params
        dict; then the sample periods, and the generated ``rhs_c``'s
        outputs flag, 0 (its right-hand side).
        """
        last = self._last
        if last[0] is params:
            return last[1]
        # (stepper.outputs_at and outputs_grid set the flag in a copy)
        p = np.array([v for k in self.kernels for v in k.pack(params)]
                     + self._periods + [0.0], dtype=float)
        self._last = (params, p)
        return p


def _generated(loop):
    """A loop's structure, kernels, parameter offsets, generated source and
    the kernel functions it calls."""
    structure = LoopStructure.of(loop)
    kernels = [kernel_of(leaf) for leaf in structure.leaves]
    sizes = [sum(1 if size is None else size for _, size in k.layout())
             for k in kernels]
    p_off = np.concatenate(([0], np.cumsum(sizes))).astype(int).tolist()
    source = generate(structure, kernels, p_off)
    fns = [f for k in kernels for f in (k.output, k.update) if f is not None]
    return structure, kernels, p_off, source, fns


#: The compile of the Radau stepper (sampled and continuous runs), as
#: :func:`precompile` hands it to a compiling process, and its cost in
#: modules: its stop loop, with RK45's step in it then, took 12.7 s to
#: compile against about 3 s for a new sampled loop's module with its
#: kernels cached (numba's compile events, the paper loop at 0.1 ms, this
#: project's 2-core machine); without it about a quarter less.
STOP_LOOP = f"{compile_stop_loop.__module__}:{compile_stop_loop.__name__}"
STOP_LOOP_WEIGHT = 4.0


def precompile(loops, workers=None, progress=False) -> int:
    """Compile the loops' modules into the disk cache, in parallel.

    Loops of one structure (``pid`` and ``pid-fast``: other gains, same
    code) share one module and compile once; the distinct ones are split
    over ``workers`` processes (default: the CPUs available), this one
    among them. A later :func:`flatten` of any of them loads the machine
    code from the cache. Loops without compiled kernels are skipped (they
    run on the python engine). When there are modules to compile, the
    stepper that runs them with Radau (:func:`~.stepper.compile_stop_loop`,
    the same for every loop, sampled or continuous) compiles beside them in
    one of the processes that compile them, unless this process has it
    already.

    Parameters
    ----------
    loops : iterable of control.InputOutputSystem
        The loops (interconnects, or already flattened ones, which are
        skipped).
    workers : int, optional
        Processes, this one included; 1 compiles here only.
    progress : bool, optional
        Show a tqdm bar that says "compiling".

    Returns
    -------
    int
        The number of modules compiled (0 when all were in the cache).
    """
    if workers is not None and (not isinstance(workers, numbers.Integral)
                                or isinstance(workers, bool) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got "
                         f"{workers!r}")
    items = []
    for loop in loops:
        if isinstance(loop, FlatSystem) or not_compilable(loop) is not None:
            continue
        structure, _, _, source, fns = _generated(loop)
        items.append((source, fns))
    if not items:
        return 0
    # the stepper is one compile for every loop that Radau runs, and the
    # longest (STOP_LOOP_WEIGHT modules' worth): beside the modules
    extra = [] if stop_loop_compiled() else [(STOP_LOOP, STOP_LOOP_WEIGHT)]
    from tqdm.auto import tqdm
    bar = tqdm(desc="compiling", unit="loop", disable=not progress,
               leave=False)

    def show(done, total):
        bar.total = total
        bar.update(done - bar.n)

    try:
        done = precompile_modules(items, workers, show, extra)
    finally:
        bar.close()
    return done


def flatten(loop, name=None) -> FlatSystem:
    """Flatten an interconnect into one compiled :class:`FlatSystem`.

    Parameters
    ----------
    loop : control.InputOutputSystem
        An (optionally nested) interconnect of
        :class:`twomass_ctrl.core.blocks.BlockSystem` blocks and continuous-time
        python-control LTI systems (``ss``, ``tf``, summing junctions, static
        gains).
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
    The generated module is written to
    ``twomass_ctrl.core.engine.cache_dir()`` under a name that hashes its code
    (without comments: loops of one structure share it) and the source
    files of the kernels it calls; numba caches its machine code beside
    it, so a second process does not compile again.
    """
    structure, kernels, p_off, source, fns = _generated(loop)
    module = load_module(source, fns)
    closure = {id(d.py_func): d.py_func for f in fns + [
        k.derive_jit for k in kernels if k.derive_jit is not None]
        for d in jit_closure(f)}
    digest = hashlib.sha256("\0".join(
        [source] + sorted(source_text(py) for py in closure.values()))
        .encode()).hexdigest()
    return FlatSystem(structure, kernels, module, p_off, name or loop.name,
                      digest)
