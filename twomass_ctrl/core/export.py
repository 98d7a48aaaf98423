"""Export a sampled controller as portable C99, and run it in the loop.

:func:`export_c` writes ``<prefix>.h`` and ``<prefix>.c``: the sampled
blocks of a loop (the SMC's upper and lower laws, the SMPE, both SMDs; or
a PID's, an RRC's, a user's) as one discrete controller with a state
struct, a parameter struct initialised from the loop's values, and

* ``<prefix>_params_default(params *)``, ``<prefix>_init(state *, const
  params *)``;
* ``<prefix>_step(state *, const params *, const inputs *, outputs *)``:
  one sample, the two phases of one interrupt
  (:mod:`twomass_ctrl.core.engine.schedule`), no heap, no globals, no libc
  beyond ``<math.h>``, re-entrant.

The equations are not written again: every kernel function is translated
from its Python source (:mod:`twomass_ctrl.core.ctranslate`), the same source
numba compiles for both engines, and the discretisation rule and delay of
each block come from its :class:`~twomass_ctrl.core.sampled.SampledSystem`.
:func:`build_shared` compiles the pair with the system's ``cc`` and
:class:`CController` calls it through ctypes; :func:`sil_loop` puts the
compiled C controller back into the loop, in place of the sampled blocks
(software in the loop, on the python engine).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import re
import shutil
import stat
import subprocess
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from .._version import __version__
from .blocks import Kernel, jit, output_specs
from .ctranslate import TranslationError, Translator
from .engine.codegen import identifier as _c_name
from .engine.program import sample_program
from .engine.schedule import direct_inputs
from .engine.structure import EngineError, LoopStructure
from .files import atomic_write, check_file_target
from .sampled import SampledSystem

__all__ = ["CExport", "CController", "export_c", "build_shared",
           "sil_loop", "C_FLAGS"]

#: Flags of :func:`build_shared` (and of the test that the sources compile
#: without a warning).
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")

_HEAD = ("x", "u")


@dataclass
class CExport:
    """What :func:`export_c` wrote and how to call it.

    Attributes
    ----------
    header, source : Path
        The files.
    prefix, real : str
        C prefix and real type.
    Ts : float
        The sample period the code was generated for.
    states, params, inputs, outputs : list of (name, size)
        The struct members in order (all reals; ``size`` None for a
        scalar, else an array's length).
    param_values : ndarray
        The defaults of ``<prefix>_params_default``, in member order.
    blocks : list of str
        The sampled blocks, in state order.
    """

    header: Path
    source: Path
    prefix: str
    real: str
    Ts: float
    states: list
    params: list
    inputs: list
    outputs: list
    param_values: np.ndarray
    blocks: list


def _sampled_set(loop):
    """Structure, sampled leaves and their period, or ``ValueError``."""
    if isinstance(loop, str):
        # names are the registry's (twomass_ctrl.control.registry), which
        # sits above this layer: the exporter takes what it exports
        raise ValueError(
            f"controller = {loop!r}: give the loop, not its name, e.g. "
            f"tm.build_loop({loop!r}, drive=tm.DriveSpec(Ts=...)) (the "
            "command line, twomass-ctrl export-c and export-fmu, still takes "
            "names)")
    if not isinstance(loop, ct.InputOutputSystem):
        raise ValueError(f"controller = {loop!r} must be a loop (an "
                         "interconnect with sampled controller blocks)")
    s = LoopStructure.of(loop)
    sampled = [a for a, leaf in enumerate(s.leaves)
               if isinstance(leaf, SampledSystem)]
    if not sampled:
        raise ValueError(f"{loop.name!r} has no sampled controller block: "
                         "build it with Ts= (or tm.sampled) before "
                         "exporting")
    periods = {s.leaves[a].Ts for a in sampled}
    if len(periods) > 1:
        raise ValueError(f"{loop.name!r} has sampled blocks at several "
                         f"periods {sorted(periods)}; export_c writes one "
                         "interrupt at one period")
    for a in sampled:
        if s.leaves[a].kernel is None:
            raise ValueError(f"sampled block {s.leaves[a].name!r} wraps a "
                             "plain python-control system: no kernel to "
                             "translate")
    return s, sampled, periods.pop()


def export_c(controller, Ts=None, out_dir=".", prefix="twomass_smc",
             real="double"):
    """Write the sampled controller of a loop as a C99 ``.h``/``.c`` pair.

    Parameters
    ----------
    controller : IO system
        A loop whose sampled blocks (:func:`twomass_ctrl.core.sampled.sampled`)
        are the controller. A controller known by name is built first:
        ``build_loop(name, drive=DriveSpec(Ts=Ts))``
        (:func:`twomass_ctrl.control.registry.build_loop`).
    Ts : float, optional
        Sample period (s), checked against the loop's.
    out_dir : path, optional
        Folder of the two files (created if missing, as ``mkdir -p``). A
        symlink to a folder is followed: the files are written in the
        folder it points to. A dangling symlink, a FIFO or any other
        non-folder is refused.
    prefix : str, optional
        Prefix of the files and of every C name (a C identifier).
    real : {'double', 'float'}, optional
        The C type of every real.

    Returns
    -------
    CExport

    Raises
    ------
    ValueError
        For a continuous controller, a loop without sampled blocks, a
        prefix that is not a C identifier, an unwritable ``out_dir``, or a
        kernel outside the translatable subset.

    Notes
    -----
    The two files are written as :func:`twomass_ctrl.core.files.atomic_write`
    writes (whole or not at all), and both targets are checked before
    either is written: a FIFO, device, socket or folder at
    ``<prefix>.h``/``<prefix>.c`` (or one with other hard links) is never
    replaced, and a symlink there is refused too (it would make the
    export replace a file elsewhere, or create one through a dangling
    link); nothing is written then. An existing regular file is replaced
    (a new export of the same prefix). If writing ``<prefix>.c`` fails
    (a full disk), the old ``<prefix>.h`` is put back, so the pair never
    mixes two exports.
    """
    if not (isinstance(prefix, str) and re.fullmatch(r"[A-Za-z_]\w*",
                                                       prefix, re.ASCII)):
        raise ValueError(f"prefix = {prefix!r} is not a C identifier "
                         "(letters, digits and _, not starting with a digit)")
    if real not in ("double", "float"):
        raise ValueError(f"real = {real!r}; choose 'double' or 'float'")
    s, sampled, period = _sampled_set(controller)
    if Ts is not None and not np.isclose(Ts, period, rtol=1e-9, atol=0):
        raise ValueError(f"Ts = {Ts!r} is not the loop's sample period "
                         f"{period:g} s")
    out = _out_folder(out_dir)
    h, c = out / f"{prefix}.h", out / f"{prefix}.c"
    for target in (h, c):
        _check_target(target)
    try:
        code = _generate(controller, s, sampled, period, prefix, real)
    except TranslationError as err:
        raise ValueError(f"cannot export {controller.name!r}: {err}") \
            from None
    header, source, meta = code
    what = "export_c file"
    old_h = h.read_bytes() if h.exists() else None
    atomic_write(h, header, what)
    try:
        atomic_write(c, source, what)
    except BaseException:
        # the pair is one export: put the old header back (or none)
        with contextlib.suppress(OSError, ValueError):
            if old_h is None:
                h.unlink()
            else:
                atomic_write(h, old_h, what)
        raise
    return CExport(header=h, source=c, prefix=prefix, real=real, Ts=period,
                   **meta)


def _kind(path) -> str:
    """What a path that is not a folder is, in words."""
    mode = os.stat(path).st_mode
    for test, word in ((stat.S_ISREG, "a regular file"),
                       (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device")):
        if test(mode):
            return word
    return "not a folder"


def _out_folder(out_dir) -> Path:
    """``out_dir``, created if missing (a symlink to a folder is followed);
    ``ValueError`` naming it and what it is where it cannot hold the
    export."""
    out = Path(out_dir)
    if os.path.islink(out) and not out.exists():
        raise ValueError(f"out_dir = {str(out)!r} is a dangling symlink (to "
                         f"{os.readlink(out)!r}, which does not exist): "
                         "create the folder it points to, or give a folder "
                         "or a new path")
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir = {str(out)!r} is {_kind(out)}, not a "
                         "folder: give a folder or a new path (created)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        where = f" ({err.filename})" if err.filename and \
            str(err.filename) != str(out) else ""
        raise ValueError(f"out_dir = {str(out)!r} cannot be created: "
                         f"{err.strerror}{where}") from None
    if not out.is_dir():
        raise ValueError(f"out_dir = {str(out)!r} is not a folder")
    return out


def _check_target(path: Path) -> None:
    """``ValueError`` unless ``path`` may take an exported file: absent or
    a regular file of out_dir itself, never a symlink (module notes of
    :mod:`twomass_ctrl.core.files` for the rest)."""
    if os.path.islink(path):
        target = os.readlink(path)
        state = "" if path.exists() else ", which does not exist"
        raise ValueError(f"export_c file {path} is a symlink (to "
                         f"{target!r}{state}): export_c writes its files in "
                         "out_dir itself, never through a link that would "
                         "replace or create a file elsewhere; remove the "
                         "link or choose another prefix. Nothing was written")
    try:
        check_file_target(path, "export_c file")
    except ValueError as err:
        raise ValueError(f"{err}; choose another prefix or out_dir. Nothing "
                         "was written") from None


# C901: the C file, section by section (the declarations, the parameters'
# defaults, the sample program's C printer, the header)
def _generate(loop, s, sampled, period, prefix, real):  # noqa: C901
    leaves = s.leaves
    S = set(sampled)
    tr = Translator(prefix, real)
    R = f"{prefix}_real"
    lit = tr.literal
    # ---- external inputs: every term of a sampled block's input that
    # comes from outside the sampled set
    inputs, in_index = [], {}

    def source_name(kind, j):
        if kind == "u":
            return _c_name(s.system.input_labels[j])
        k, i = s.locate("output", j)
        return _c_name(leaves[k].output_labels[i])
    for a in sampled:
        for r in range(s.u_off[a], s.u_off[a + 1]):
            for kind, j, _ in s.input_terms(r):
                if kind == "Y" and s.locate("output", j)[0] in S:
                    continue
                key = (kind, j)
                if key not in in_index:
                    name = source_name(kind, j)
                    while name in {n for n, _ in inputs}:
                        name += "_"
                    in_index[key] = len(inputs)
                    inputs.append((name, None))
    # ---- states, params, outputs
    states, params, values, outputs, notes = [], [], [], [], []
    seen = {}
    x_off, srcs, calls, derives = {}, {}, {}, {}
    run_params = {**{k: v for a in sampled
                     for k, v in leaves[a].params.items()},
                  **dict(loop.params)}

    def member(name, value, size, note):
        """One params member (shared by name), its default and comment."""
        if name in seen:
            return
        v = np.atleast_1d(np.asarray(value, dtype=float))
        seen[name] = len(params)
        # arrays keep one slot at least (ISO C has no empty arrays); the
        # call passes their true length
        params.append((name, None if size is None else max(v.size, 1)))
        values.extend(v.tolist() if v.size else [0.0])
        notes.append(note)

    for a in sampled:
        leaf = leaves[a]
        bname = _c_name(leaf.name)
        x_off[a] = len(states)
        for label in leaf.state_labels:
            states.append((f"{bname}_{_c_name(label)}", None))
        k = leaf.kernel
        args = k.arguments(run_params)
        specs = getattr(leaf, "param_specs", {})
        derived = [n for n in k.arg_names if n not in k.constants]
        src = {}
        if k.derive is not None and k.derive_jit is not None:
            # the params are the toolbox's keys; the arguments are derived
            # in C by the translated derive_jit
            for key in k.param_names:
                spec = specs.get(key)
                member(_c_name(key), run_params[key], None,
                       f"{spec.doc} ({spec.unit})" if spec and spec.unit
                       else spec.doc if spec else key)
            fn = tr.function(k.derive_jit)
            derives[a] = (fn, [_c_name(key) for key in k.param_names],
                          len(derived))
            for i, n in enumerate(derived):
                src[n] = f"D_{bname}[{i}]"
        elif k.derive is None:
            for n in derived:
                spec = specs.get(n)
                member(_c_name(n), run_params[n], None,
                       f"{spec.doc} ({spec.unit})" if spec and spec.unit
                       else spec.doc if spec else n)
                src[n] = f"p->{_c_name(n)}"
        else:
            # a derive in Python only: its results, computed here
            for n in derived:
                name = f"{bname}_{_c_name(n)}"
                member(name, args[n], None, f"{leaf.name}'s argument {n}, "
                       f"derived from {', '.join(k.param_names)} in Python")
                src[n] = f"p->{name}"
        sizes = dict(k.layout())
        for n in k.constants:
            name = f"{bname}_{_c_name(n)}"
            member(name, k.constants[n], sizes[n],
                   f"{leaf.name}: fixed by the design ({n})")
            src[n] = f"p->{name}" if sizes[n] is None else \
                f"p->{name}, {sizes[n]}"
        srcs[a] = [src[n] for n in k.arg_names]
        for label in leaf.output_labels:
            outputs.append((f"{bname}_{_c_name(label)}", None))
        arrays = _HEAD + tuple(n for n, sz in k.layout() if sz is not None)
        calls[a] = (tr.function(k.output, arrays + ("y",)),
                    tr.function(k.update, arrays + ("dx", "xn"))
                    if k.update is not None and leaf.n_discrete else None)
    # the C printer of the sample program: the sampled blocks alone, the
    # others' signals being the controller's inputs
    program = sample_program(s, sampled,
                             [direct_inputs(leaf) for leaf in leaves],
                             evaluate=S)

    def arg_list(a):
        return ", ".join(srcs[a])

    def y_of(a):                      # held outputs of block a in the state
        leaf = leaves[a]
        return x_off[a] + leaf.n_discrete

    def u_expr(a, i):
        r = s.u_off[a] + i
        terms = []
        for kind, j, g in s.input_terms(r):
            if kind == "Y" and s.locate("output", j)[0] in S:
                b, m = s.locate("output", j)
                src = f"Y_{_c_name(leaves[b].name)}[{m}]"
            else:
                src = f"in->{inputs[in_index[(kind, j)]][0]}"
            terms.append(src if g == 1.0 else f"{lit(g)} * {src}")
        return " + ".join(terms) or lit(0.0)

    body = []
    for a in sampled:
        leaf = leaves[a]
        body.append(f"    {R} Y_{_c_name(leaf.name)}[{max(leaf.n_held, 1)}]"
                    f" = {{0}};  /* {leaf.name}'s outputs at this sample */")
        body.append(f"    {R} U_{_c_name(leaf.name)}[{max(leaf.ninputs, 1)}]"
                    " = {0};")
        body.append(f"    (void)Y_{_c_name(leaf.name)};  /* read only if "
                    "another block reads it */")
    nmax = max([1] + [leaves[a].n_discrete for a in sampled])
    ymax = max([1] + [leaves[a].n_held for a in sampled])
    body.append(f"    {R} XN[{nmax}] = {{0}};  /* a block's next state */")
    body.append(f"    {R} YK[{ymax}] = {{0}};  /* a block's output y_k */")
    body.append("    (void)XN;  /* unused where no block has a state */")
    body.append("    (void)YK;  /* unused where no block has a delay */")
    body.append("    int i;")
    for a, (fn, keys, n) in derives.items():
        b = _c_name(leaves[a].name)
        body.append(f"    {R} D_{b}[{n}];  /* {leaves[a].name}'s arguments, "
                    f"from its params ({fn.name}) */")
    for a, (fn, keys, n) in derives.items():
        b = _c_name(leaves[a].name)
        outs = ", ".join(f"&D_{b}[{i}]" for i in range(n))
        body.append(f"    {fn.c_name}({', '.join('p->' + k for k in keys)}, "
                    f"{outs});")
    body.append("    /* phase 1: the outputs this sample applies, in signal "
                "order */")
    for op in program.outputs:
        a, leaf, b = op.leaf, leaves[op.leaf], _c_name(op.name)
        out_fn, _ = calls[a]
        nd, ny, d = leaf.n_discrete, leaf.n_held, op.delay
        x0 = x_off[a]
        if d:
            lo = x0 + nd + d * ny
            body.append(f"    for (i = 0; i < {ny}; i++) Y_{b}[i] = "
                        f"s->x[{lo} + i];  /* {leaf.name}: y[k-{d}] */")
        else:
            for i in op.reads:
                body.append(f"    U_{b}[{i}] = {u_expr(a, i)};  /* "
                            f"{leaf.name}.{leaf.input_labels[i]} */")
            body.append(f"    {out_fn.c_name}(t, s->x + {x0}, {nd}, U_{b}, "
                        f"{leaf.ninputs}, Y_{b}, {ny}"
                        f"{', ' + arg_list(a) if srcs[a] else ''});")
    body.append("    /* phase 2: each block reads all its inputs and steps */")
    for op in program.steps:
        a, leaf, b = op.leaf, leaves[op.leaf], _c_name(op.name)
        out_fn, upd_fn = calls[a]
        nd, ny, d = op.n_discrete, op.n_held, op.delay
        x0 = x_off[a]
        body.append(f"    /* {leaf.name}: {leaf.rule_doc or leaf.rule} */")
        for i in range(op.n_inputs):
            body.append(f"    U_{b}[{i}] = {u_expr(a, i)};  /* "
                        f"{leaf.name}.{leaf.input_labels[i]} */")
        extra = f", {arg_list(a)}" if srcs[a] else ""
        if d:
            body.append(f"    {out_fn.c_name}(t, s->x + {x0}, {nd}, U_{b}, "
                        f"{op.n_inputs}, YK, {ny}{extra});")
        if op.rule is not None and upd_fn is not None:
            body.append(f"    {upd_fn.c_name}(t, s->x + {x0}, {nd}, U_{b}, "
                        f"{op.n_inputs}, XN, {nd}{extra});")
            if op.rule == "euler":
                body.append(f"    for (i = 0; i < {nd}; i++) s->x[{x0} + i] "
                            f"+= {lit(op.Ts)} * XN[i];  /* explicit Euler"
                            " */")
            else:
                body.append(f"    for (i = 0; i < {nd}; i++) s->x[{x0} + i] "
                            "= XN[i];  /* the step map */")
        held = x0 + nd
        if d == 0:
            # y_k is phase 1's: the law reads only the inputs it feeds
            # through, set to these values there, and the state before
            # this step (one call of the law a sample)
            body.append(f"    for (i = 0; i < {ny}; i++) s->x[{held} + i] = "
                        f"Y_{b}[i];  /* held output */")
        else:
            body.append(f"    for (i = 0; i < {ny}; i++) s->x[{held} + i] = "
                        f"s->x[{held + d * ny} + i];  /* y[k-{d}] applied */")
            for k in range(d, 1, -1):
                body.append(f"    for (i = 0; i < {ny}; i++) "
                            f"s->x[{held + k * ny} + i] = "
                            f"s->x[{held + (k - 1) * ny} + i];")
            body.append(f"    for (i = 0; i < {ny}; i++) s->x[{held + ny} + "
                        "i] = YK[i];  /* y[k] stored */")
    body.append("    /* the applied outputs */")
    for a in sampled:
        leaf, b = leaves[a], _c_name(leaves[a].name)
        held = x_off[a] + leaf.n_discrete
        for i, label in enumerate(leaf.output_labels):
            body.append(f"    out->{b}_{_c_name(label)} = s->x[{held + i}];")
    body.append("    s->k += 1;")

    nx = len(states)
    guard = f"{prefix.upper()}_H"
    equations = [f"/*   {f.name}: {f.doc}".replace("*/", "* /")[:200] + " */"
                 for f in tr.order if f.doc]

    def members(items, what):
        out = []
        for name, size in items:
            dim = "" if size is None else f"[{size}]"
            out.append(f"    {R} {name}{dim};  /* {what} */")
        return out or [f"    {R} unused_;  /* none */"]
    state_doc = [f"/*   x[{i}]: {name} */" for i, (name, _) in
                 enumerate(states)]
    header = "\n".join([
        f"/* {prefix}.h: a sampled controller exported by twomass_ctrl "
        f"{__version__} */",
        f"/* loop {loop.name!r}, sample period Ts = {period!r} s, reals: "
        f"{real} */",
        "/* blocks: " + ", ".join(leaves[a].name for a in sampled) + " */",
        "/* the equations, translated from the kernels' Python (each C",
        "   function is its Python function's translation): */",
        *equations,
        f"#ifndef {guard}", f"#define {guard}", "",
        f"typedef {real} {R};", "",
        f"#define {prefix.upper()}_TS {lit(period)}",
        f"#define {prefix.upper()}_NX {nx}", "",
        "/* the controller's state: every block's discrete states, held",
        "   outputs and delayed outputs, as the toolbox simulates them */",
        *state_doc,
        "typedef struct {",
        f"    {R} x[{max(nx, 1)}];",
        "    long k;  /* samples taken */",
        f"}} {prefix}_state;", "",
        "/* parameters: the toolbox's param keys (units in the comments),",
        "   shared by the blocks that read them, and each block's fixed",
        "   design constants; prefix_step derives the kernels' arguments",
        "   from them (e.g. a1n = -K_s_n/J_l_n) as the toolbox does */",
        "typedef struct {", *[line.replace("kernel argument", note)
                              for line, note in zip(
                                  members(params, "kernel argument"),
                                  notes)],
        f"}} {prefix}_params;", "",
        "typedef struct {", *members(inputs, "read at the sample"),
        f"}} {prefix}_inputs;", "",
        "typedef struct {", *members(outputs, "applied until the next "
                                     "sample"),
        f"}} {prefix}_outputs;", "",
        f"void {prefix}_params_default({prefix}_params *p);",
        f"void {prefix}_init({prefix}_state *s, const {prefix}_params *p);",
        f"void {prefix}_step({prefix}_state *s, const {prefix}_params *p, "
        f"const {prefix}_inputs *in, {prefix}_outputs *out);", "",
        f"#endif  /* {guard} */", ""])
    defaults = []
    k = 0
    for name, size in params:
        if size is None:
            defaults.append(f"    p->{name} = {lit(values[k])};")
            k += 1
        else:
            for i in range(size):
                defaults.append(f"    p->{name}[{i}] = {lit(values[k])};")
                k += 1
    source = "\n".join([
        f"/* {prefix}.c: generated by twomass_ctrl {__version__}; do not "
        "edit. Ts = " + repr(period) + " s. */",
        f'#include "{prefix}.h"', "#include <math.h>", "",
        tr.source(),
        f"void {prefix}_params_default({prefix}_params *p)", "{",
        *(defaults or ["    (void)p;"]), "}", "",
        f"void {prefix}_init({prefix}_state *s, const {prefix}_params *p)",
        "{", "    int i;", "    (void)p;",
        f"    for (i = 0; i < {max(nx, 1)}; i++) s->x[i] = {lit(0.0)};",
        "    s->k = 0;", "}", "",
        f"void {prefix}_step({prefix}_state *s, const {prefix}_params *p, "
        f"const {prefix}_inputs *in, {prefix}_outputs *out)", "{",
        f"    const {R} t = ({R})s->k * {prefix.upper()}_TS;",
        *body, "}", ""])
    meta = {"states": states, "params": params, "inputs": inputs,
            "outputs": outputs, "param_values": np.array(values),
            "blocks": [leaves[a].name for a in sampled]}
    return header, source, meta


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
        A loop with sampled blocks (as :func:`export_c` takes).
    export : CExport, optional
        Its export (default: :func:`export_c` of the loop into a temporary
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
