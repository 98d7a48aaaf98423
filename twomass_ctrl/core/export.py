"""Export a sampled controller as portable C99.

:func:`export_c` writes ``<prefix>.h`` and ``<prefix>.c``: the sampled
blocks of a loop (the SMC's upper and lower laws, the SMPE, both SMDs; or
a PID's, an RRC's, a user's) as one discrete controller with a state
struct, a parameter struct initialised from the loop's values, and

* ``<prefix>_params_default(params *)``, ``<prefix>_init(state *, const
  params *)``;
* ``<prefix>_step(state *, const params *, const inputs *, outputs *)``:
  one sample, the two phases of one interrupt
  (:mod:`twomass_ctrl.core.engine.program`), no heap, no globals, no libc
  beyond ``<math.h>``, re-entrant.

The equations are not written again: every kernel function is translated
from its Python source (:mod:`twomass_ctrl.core.ctranslate`), the same source
numba compiles for both engines, and the discretisation rule and delay of
each block come from its :class:`~twomass_ctrl.core.sampled.SampledSystem`.

The compiled C in the loop (``cc``, ctypes, software in the loop) is
:mod:`twomass_ctrl.core.sil`.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from .._version import __version__
from .ctranslate import TranslationError, Translator
from .engine.codegen import identifier as _c_name
from .engine.program import sample_program
from .engine.schedule import direct_inputs
from .engine.structure import LoopStructure
from .files import atomic_write, check_file_target
from .sampled import SampledSystem

__all__ = ["CExport", "export_c"]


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
                         "build it on a sampled drive, drive=tm."
                         "DriveSpec(Ts=...) (or sample its blocks with "
                         "tm.sampled), before exporting")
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



def _generate(loop, s, sampled, period, prefix, real):
    """``(header, source, meta)`` of the C controller: :class:`_CFile`."""
    c = _CFile(loop, s, sampled, period, prefix, real)
    return c.header(), c.source(), c.meta()


class _CFile:
    """The C file of a loop's sampled blocks, section by section: the
    controller's inputs (:meth:`_collect_inputs`), each block's states,
    parameters, outputs and translated functions (:meth:`_collect_block`),
    the step (the declarations, then the sample program's two phases, then
    the applied outputs: :meth:`_step_body`), the header and the source."""

    def __init__(self, loop, s, sampled, period, prefix, real):
        self.loop, self.s, self.sampled = loop, s, sampled
        self.period, self.prefix, self.real = period, prefix, real
        self.leaves = s.leaves
        self.S = set(sampled)
        self.tr = Translator(prefix, real)
        self.R = f"{prefix}_real"
        self.lit = self.tr.literal
        self.inputs, self.in_index = [], {}
        self.states, self.params, self.values = [], [], []
        self.outputs, self.notes = [], []
        self.seen = {}
        self.x_off, self.srcs, self.calls, self.derives = {}, {}, {}, {}
        self.run_params = {**{k: v for a in sampled
                              for k, v in self.leaves[a].params.items()},
                           **dict(loop.params)}
        self._collect_inputs()
        for a in sampled:
            self._collect_block(a)
        # the C printer of the sample program: the sampled blocks alone,
        # the others' signals being the controller's inputs
        self.program = sample_program(
            s, sampled, [direct_inputs(leaf) for leaf in self.leaves],
            evaluate=self.S)
        self.body = self._step_body()

    def _source_name(self, kind, j):
        s = self.s
        if kind == "u":
            return _c_name(s.system.input_labels[j])
        k, i = s.locate("output", j)
        return _c_name(self.leaves[k].output_labels[i])

    def _collect_inputs(self):
        """The external inputs: every term of a sampled block's input that
        comes from outside the sampled set."""
        s, inputs, in_index = self.s, self.inputs, self.in_index
        for a in self.sampled:
            for r in range(s.u_off[a], s.u_off[a + 1]):
                for kind, j, _ in s.input_terms(r):
                    if kind == "Y" and s.locate("output", j)[0] in self.S:
                        continue
                    key = (kind, j)
                    if key not in in_index:
                        name = self._source_name(kind, j)
                        while name in {n for n, _ in inputs}:
                            name += "_"
                        in_index[key] = len(inputs)
                        inputs.append((name, None))

    def _member(self, name, value, size, note):
        """One params member (shared by name), its default and comment."""
        if name in self.seen:
            return
        v = np.atleast_1d(np.asarray(value, dtype=float))
        self.seen[name] = len(self.params)
        # arrays keep one slot at least (ISO C has no empty arrays); the
        # call passes their true length
        self.params.append((name, None if size is None else max(v.size, 1)))
        self.values.extend(v.tolist() if v.size else [0.0])
        self.notes.append(note)

    def _collect_block(self, a):
        """Block ``a``'s states, its parameters (the toolbox's keys, or
        its arguments derived in Python) and constants, its outputs and
        its translated output and update functions."""
        leaf, run_params, member = self.leaves[a], self.run_params, \
            self._member
        bname = _c_name(leaf.name)
        self.x_off[a] = len(self.states)
        for label in leaf.state_labels:
            self.states.append((f"{bname}_{_c_name(label)}", None))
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
            fn = self.tr.function(k.derive_jit)
            self.derives[a] = (fn, [_c_name(key) for key in k.param_names],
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
        self.srcs[a] = [src[n] for n in k.arg_names]
        for label in leaf.output_labels:
            self.outputs.append((f"{bname}_{_c_name(label)}", None))
        arrays = _HEAD + tuple(n for n, sz in k.layout() if sz is not None)
        self.calls[a] = (self.tr.function(k.output, arrays + ("y",)),
                         self.tr.function(k.update, arrays + ("dx", "xn"))
                         if k.update is not None and leaf.n_discrete
                         else None)

    def _arg_list(self, a):
        return ", ".join(self.srcs[a])

    def _u_expr(self, a, i):
        """Input ``i`` of block ``a`` in C: its terms, each another sampled
        block's output of this sample or an external input."""
        s, leaves = self.s, self.leaves
        r = s.u_off[a] + i
        terms = []
        for kind, j, g in s.input_terms(r):
            if kind == "Y" and s.locate("output", j)[0] in self.S:
                b, m = s.locate("output", j)
                src = f"Y_{_c_name(leaves[b].name)}[{m}]"
            else:
                src = f"in->{self.inputs[self.in_index[(kind, j)]][0]}"
            terms.append(src if g == 1.0 else f"{self.lit(g)} * {src}")
        return " + ".join(terms) or self.lit(0.0)

    def _assign(self, a, i):
        """The line that sets block ``a``'s input ``i`` for its call."""
        leaf = self.leaves[a]
        return (f"    U_{_c_name(leaf.name)}[{i}] = {self._u_expr(a, i)};  "
                f"/* {leaf.name}.{leaf.input_labels[i]} */")

    def _call(self, fn, a, n_inputs, target, n_target):
        """The line that calls block ``a``'s translated ``fn`` (output or
        update) on its state and inputs, into ``target``."""
        b = _c_name(self.leaves[a].name)
        extra = f", {self._arg_list(a)}" if self.srcs[a] else ""
        return (f"    {fn.c_name}(t, s->x + {self.x_off[a]}, "
                f"{self.leaves[a].n_discrete}, U_{b}, {n_inputs}, {target}, "
                f"{n_target}{extra});")

    def _step_body(self):
        """The lines of ``prefix_step``: declarations, the derived
        arguments, the two phases, the applied outputs."""
        return (self._declarations() + self._phase_outputs()
                + self._phase_steps() + self._applied())

    def _declarations(self):
        R, leaves, sampled = self.R, self.leaves, self.sampled
        body = []
        for a in sampled:
            leaf = leaves[a]
            body.append(f"    {R} Y_{_c_name(leaf.name)}"
                        f"[{max(leaf.n_held, 1)}]"
                        f" = {{0}};  /* {leaf.name}'s outputs at this "
                        "sample */")
            body.append(f"    {R} U_{_c_name(leaf.name)}"
                        f"[{max(leaf.ninputs, 1)}] = {{0}};")
            body.append(f"    (void)Y_{_c_name(leaf.name)};  /* read only "
                        "if another block reads it */")
        nmax = max([1] + [leaves[a].n_discrete for a in sampled])
        ymax = max([1] + [leaves[a].n_held for a in sampled])
        body.append(f"    {R} XN[{nmax}] = {{0}};  /* a block's next state */")
        body.append(f"    {R} YK[{ymax}] = {{0}};  /* a block's output y_k */")
        body.append("    (void)XN;  /* unused where no block has a state */")
        body.append("    (void)YK;  /* unused where no block has a delay */")
        body.append("    int i;")
        for a, (fn, keys, n) in self.derives.items():
            b = _c_name(leaves[a].name)
            body.append(f"    {R} D_{b}[{n}];  /* {leaves[a].name}'s "
                        f"arguments, from its params ({fn.name}) */")
        for a, (fn, keys, n) in self.derives.items():
            b = _c_name(leaves[a].name)
            outs = ", ".join(f"&D_{b}[{i}]" for i in range(n))
            body.append(f"    {fn.c_name}({', '.join('p->' + k for k in keys)}"
                        f", {outs});")
        return body

    def _phase_outputs(self):
        """Phase 1: the outputs this sample applies, in signal order (a
        delayed block's from its delay line)."""
        leaves = self.leaves
        body = ["    /* phase 1: the outputs this sample applies, in signal "
                "order */"]
        for op in self.program.outputs:
            a, leaf, b = op.leaf, leaves[op.leaf], _c_name(op.name)
            out_fn, _ = self.calls[a]
            nd, ny, d = leaf.n_discrete, leaf.n_held, op.delay
            x0 = self.x_off[a]
            if d:
                lo = x0 + nd + d * ny
                body.append(f"    for (i = 0; i < {ny}; i++) Y_{b}[i] = "
                            f"s->x[{lo} + i];  /* {leaf.name}: y[k-{d}] */")
            else:
                body += [self._assign(a, i) for i in op.reads]
                body.append(self._call(out_fn, a, leaf.ninputs, f"Y_{b}", ny))
        return body

    def _phase_steps(self):
        """Phase 2: each due block reads all its inputs, steps (explicit
        Euler or its step map), and holds its output or shifts its delay
        line."""
        leaves, lit = self.leaves, self.lit
        body = ["    /* phase 2: each block reads all its inputs and "
                "steps */"]
        for op in self.program.steps:
            a, leaf, b = op.leaf, leaves[op.leaf], _c_name(op.name)
            out_fn, upd_fn = self.calls[a]
            nd, ny, d = op.n_discrete, op.n_held, op.delay
            x0 = self.x_off[a]
            body.append(f"    /* {leaf.name}: {leaf.rule_doc or leaf.rule} */")
            body += [self._assign(a, i) for i in range(op.n_inputs)]
            if d:
                body.append(self._call(out_fn, a, op.n_inputs, "YK", ny))
            if op.rule is not None and upd_fn is not None:
                body.append(self._call(upd_fn, a, op.n_inputs, "XN", nd))
                if op.rule == "euler":
                    body.append(f"    for (i = 0; i < {nd}; i++) "
                                f"s->x[{x0} + i] += {lit(op.Ts)} * XN[i];  "
                                "/* explicit Euler */")
                else:
                    body.append(f"    for (i = 0; i < {nd}; i++) "
                                f"s->x[{x0} + i] = XN[i];  /* the step map "
                                "*/")
            body += self._hold(x0 + nd, ny, d, b)
        return body

    @staticmethod
    def _hold(held, ny, d, b):
        """The held output: phase 1's ``y_k`` without delay (the law reads
        only the inputs it feeds through, set to these values there, and
        the state before this step: one call of the law a sample), else
        the delay line shifted by one sample."""
        if d == 0:
            return [f"    for (i = 0; i < {ny}; i++) s->x[{held} + i] = "
                    f"Y_{b}[i];  /* held output */"]
        body = [f"    for (i = 0; i < {ny}; i++) s->x[{held} + i] = "
                f"s->x[{held + d * ny} + i];  /* y[k-{d}] applied */"]
        for k in range(d, 1, -1):
            body.append(f"    for (i = 0; i < {ny}; i++) "
                        f"s->x[{held + k * ny} + i] = "
                        f"s->x[{held + (k - 1) * ny} + i];")
        body.append(f"    for (i = 0; i < {ny}; i++) s->x[{held + ny} + "
                    "i] = YK[i];  /* y[k] stored */")
        return body

    def _applied(self):
        """The applied outputs, read from the held states."""
        body = ["    /* the applied outputs */"]
        for a in self.sampled:
            leaf, b = self.leaves[a], _c_name(self.leaves[a].name)
            held = self.x_off[a] + leaf.n_discrete
            for i, label in enumerate(leaf.output_labels):
                body.append(f"    out->{b}_{_c_name(label)} = "
                            f"s->x[{held + i}];")
        body.append("    s->k += 1;")
        return body

    def _members(self, items, what):
        out = []
        for name, size in items:
            dim = "" if size is None else f"[{size}]"
            out.append(f"    {self.R} {name}{dim};  /* {what} */")
        return out or [f"    {self.R} unused_;  /* none */"]

    def header(self):
        """The header's text: the equations' list, the state, params,
        inputs and outputs structs, the three functions."""
        prefix, R, lit, members = self.prefix, self.R, self.lit, self._members
        nx = len(self.states)
        guard = f"{prefix.upper()}_H"
        equations = [f"/*   {f.name}: {f.doc}".replace("*/", "* /")[:200]
                     + " */" for f in self.tr.order if f.doc]
        state_doc = [f"/*   x[{i}]: {name} */" for i, (name, _) in
                     enumerate(self.states)]
        return "\n".join([
            f"/* {prefix}.h: a sampled controller exported by twomass_ctrl "
            f"{__version__} */",
            f"/* loop {self.loop.name!r}, sample period Ts = "
            f"{self.period!r} s, reals: {self.real} */",
            "/* blocks: " + ", ".join(self.leaves[a].name
                                      for a in self.sampled) + " */",
            "/* the equations, translated from the kernels' Python (each C",
            "   function is its Python function's translation): */",
            *equations,
            f"#ifndef {guard}", f"#define {guard}", "",
            f"typedef {self.real} {R};", "",
            f"#define {prefix.upper()}_TS {lit(self.period)}",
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
                                      members(self.params, "kernel argument"),
                                      self.notes)],
            f"}} {prefix}_params;", "",
            "typedef struct {", *members(self.inputs, "read at the sample"),
            f"}} {prefix}_inputs;", "",
            "typedef struct {", *members(self.outputs, "applied until the "
                                         "next sample"),
            f"}} {prefix}_outputs;", "",
            f"void {prefix}_params_default({prefix}_params *p);",
            f"void {prefix}_init({prefix}_state *s, const {prefix}_params *p);",
            f"void {prefix}_step({prefix}_state *s, const {prefix}_params *p, "
            f"const {prefix}_inputs *in, {prefix}_outputs *out);", "",
            f"#endif  /* {guard} */", ""])

    def source(self):
        """The source's text: the translated functions, the parameters'
        defaults, ``init`` and ``step``."""
        prefix, R, lit = self.prefix, self.R, self.lit
        defaults = []
        k = 0
        for name, size in self.params:
            if size is None:
                defaults.append(f"    p->{name} = {lit(self.values[k])};")
                k += 1
            else:
                for i in range(size):
                    defaults.append(f"    p->{name}[{i}] = "
                                    f"{lit(self.values[k])};")
                    k += 1
        nx = len(self.states)
        return "\n".join([
            f"/* {prefix}.c: generated by twomass_ctrl {__version__}; do not "
            "edit. Ts = " + repr(self.period) + " s. */",
            f'#include "{prefix}.h"', "#include <math.h>", "",
            self.tr.source(),
            f"void {prefix}_params_default({prefix}_params *p)", "{",
            *(defaults or ["    (void)p;"]), "}", "",
            f"void {prefix}_init({prefix}_state *s, const {prefix}_params *p)",
            "{", "    int i;", "    (void)p;",
            f"    for (i = 0; i < {max(nx, 1)}; i++) s->x[i] = {lit(0.0)};",
            "    s->k = 0;", "}", "",
            f"void {prefix}_step({prefix}_state *s, const {prefix}_params *p, "
            f"const {prefix}_inputs *in, {prefix}_outputs *out)", "{",
            f"    const {R} t = ({R})s->k * {prefix.upper()}_TS;",
            *self.body, "}", ""])

    def meta(self):
        """What the Python side needs of the file: the members' names and
        the parameters' defaults."""
        return {"states": self.states, "params": self.params,
                "inputs": self.inputs, "outputs": self.outputs,
                "param_values": np.array(self.values),
                "blocks": [self.leaves[a].name for a in self.sampled]}
