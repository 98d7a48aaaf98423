"""A translator from the kernels' restricted Python to C99.

The C that :func:`twomass_ctrl.core.export.export_c` writes is not a second copy
of the equations: it is this module's translation of the very functions the
numba kernels run (``upper_law``, ``smd_rates``, ``lowpass_step`` ...), read
with ``inspect.getsource``. A change to an equation changes the C.

The kernels are written in a small subset of Python, and the translator
accepts exactly that subset (anything else is an error naming the function
and the line):

* scalar arithmetic, comparisons, ``and``/``or``/``not``, ``a if c else b``;
* ``math`` functions and ``math.pi``, ``np.abs``/``abs``, ``min``/``max``,
  ``float``/``int``;
* ``if``/``elif``/``else``, ``for i in range(...)``, ``return`` of a value,
  a tuple (written to out-pointers) or nothing;
* 1-D arrays indexed by integers and their ``.size`` (every array argument
  travels with its length, ``name_n``), and the scratch
  ``carray(stack_empty(n), (n,))``, a local array of ``n`` reals;
* calls of other jit functions, with tuple results unpacked in place.

Every real is ``<prefix>_real`` (``double`` or ``float``); loop counters,
array lengths and ``int(...)`` are ``int``.
"""

from __future__ import annotations

import ast
import inspect
import re
import textwrap

__all__ = ["TranslationError", "Translator"]

_MATH = {"atan": "atan", "tanh": "tanh", "exp": "exp", "expm1": "expm1",
         "sqrt": "sqrt", "floor": "floor", "log": "log", "sin": "sin",
         "cos": "cos", "atan2": "atan2", "fabs": "fabs", "hypot": "hypot"}
_BINOP = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
_CMP = {ast.Gt: ">", ast.GtE: ">=", ast.Lt: "<", ast.LtE: "<=",
        ast.Eq: "==", ast.NotEq: "!="}


class TranslationError(ValueError):
    """A kernel uses Python the translator does not take (names it)."""


class _Func:
    """One translated function: its C signature and body."""

    def __init__(self, name, params, arrays, n_returns, returns_value,
                 written=()):
        self.name, self.params, self.arrays = name, params, arrays
        self.written = set(written)
        self.n_returns, self.returns_value = n_returns, returns_value
        self.c_name = None
        self.lines = []


class Translator:
    """Translate jit functions (and what they call) to static C functions.

    Parameters
    ----------
    prefix : str
        C identifier prefix of every generated name.
    real : {'double', 'float'}
        The C type of every real.
    """

    def __init__(self, prefix, real="double"):
        self.prefix, self.real = prefix, real
        self.rtype = f"{prefix}_real"
        self.funcs = {}                      # python function -> _Func
        self.order = []                      # callees before callers

    # ------------------------------------------------------------ public
    def function(self, fn, arrays=()):
        """Translate ``fn`` (a numba dispatcher or a function); ``arrays``
        names its parameters that are arrays (found from use otherwise).
        Returns its translated function (name, C name, parameters,
        arrays, results)."""
        py = getattr(fn, "py_func", fn)
        if py in self.funcs:
            return self.funcs[py]
        try:
            src = textwrap.dedent(inspect.getsource(py))
        except (OSError, TypeError):
            raise TranslationError(f"no source for {py.__qualname__!r}") \
                from None
        tree = ast.parse(src).body[0]
        if not isinstance(tree, ast.FunctionDef):
            raise TranslationError(f"{py.__qualname__!r} is not a function")
        params = [a.arg for a in tree.args.args]
        used = _array_names(tree) | set(arrays)
        # arrays passed on to callees at their array positions
        env = py.__globals__
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                callee = _resolve(node.func, env)
                if callee is not None and hasattr(callee, "py_func"):
                    sub = self.function(callee)
                    for pos, arg in enumerate(node.args):
                        if isinstance(arg, ast.Name) and pos < len(
                                sub.params) and sub.params[pos] in sub.arrays:
                            used.add(arg.id)
        n_ret, value = _returns(tree)
        written = _written_names(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                callee = _resolve(node.func, env)
                if callee is not None and hasattr(callee, "py_func"):
                    sub = self.funcs[getattr(callee, "py_func", callee)]
                    for pos, arg in enumerate(node.args):
                        if isinstance(arg, ast.Name) and pos < len(
                                sub.params) and sub.params[pos] in \
                                sub.written:
                            written.add(arg.id)
        f = _Func(py.__qualname__, params, [p for p in params if p in used],
                  n_ret, value, written)
        f.doc = " ".join((inspect.getdoc(py) or "").split("\n\n")[0]
                         .split())
        f.c_name = f"{self.prefix}_{_ident(py.__module__)}_{py.__name__}"
        self.funcs[py] = f
        _Body(self, f, tree, env, py.__qualname__).emit()
        self.order.append(f)
        return f

    def signature(self, f) -> str:
        """The C prototype of a translated function."""
        args = []
        for p in f.params:
            if p in f.arrays:
                const = "" if p in f.written else "const "
                args += [f"{const}{self.rtype} *{p}", f"int {p}_n"]
            else:
                args.append(f"{self.rtype} {p}")
        args += [f"{self.rtype} *ret{i}" for i in range(f.n_returns)]
        ret = self.rtype if f.returns_value else "void"
        return f"static {ret} {f.c_name}({', '.join(args) or 'void'})"

    def source(self) -> str:
        """Every translated function, callees first, with prototypes."""
        out = [self.signature(f) + ";" for f in self.order]
        out.append("")
        for f in self.order:
            doc = f": {f.doc}" if f.doc else ""
            out.append(f"/* {f.name}{doc.replace('*/', '* /')} */")
            out.append("/* (translated from the kernel's Python) */")
            out.append(self.signature(f))
            out.append("{")
            out += f.lines
            out.append("}")
            out.append("")
        return "\n".join(out)

    def literal(self, value) -> str:
        """A real constant in C."""
        text = repr(float(value))
        if "e" not in text and "." not in text and "inf" not in text:
            text += ".0"
        if text in ("inf", "-inf"):
            big = "HUGE_VALF" if self.real == "float" else "HUGE_VAL"
            return big if text == "inf" else f"(-{big})"
        return text + ("f" if self.real == "float" else "")

    def math(self, name) -> str:
        return _MATH[name] + ("f" if self.real == "float" else "")


def _ident(text):
    return "".join(c if c.isalnum() else "_" for c in text)


def _resolve(node, env):
    """The object a call's ``func`` names, in the function's globals."""
    if isinstance(node, ast.Name):
        return env.get(node.id, __builtins__.get(node.id) if isinstance(
            __builtins__, dict) else getattr(__builtins__, node.id, None))
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        base = env.get(node.value.id)
        return getattr(base, node.attr, None) if base is not None else None
    return None


def _array_names(tree) -> set:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript) and isinstance(node.value,
                                                          ast.Name):
            out.add(node.value.id)
        if isinstance(node, ast.Attribute) and node.attr == "size" and \
                isinstance(node.value, ast.Name):
            out.add(node.value.id)
    return out


def _written_names(tree) -> set:
    """Arrays the function writes into (``a[i] = ...``, ``a[i] += ...``,
    or as part of a tuple target)."""
    out = set()
    for node in ast.walk(tree):
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, ast.AugAssign) else []
        for t in targets:
            elts = t.elts if isinstance(t, ast.Tuple) else [t]
            for e in elts:
                if isinstance(e, ast.Subscript) and isinstance(e.value,
                                                               ast.Name):
                    out.add(e.value.id)
    return out


def _returns(tree):
    """(number of tuple elements returned, whether a value is returned)."""
    n, value = 0, False
    for node in ast.walk(tree):
        if isinstance(node, ast.Return) and node.value is not None:
            if isinstance(node.value, ast.Tuple):
                n = max(n, len(node.value.elts))
            else:
                value = True
    if n and value:
        raise TranslationError(f"{tree.name!r} returns a tuple in one place "
                               "and a value in another")
    return n, value


class _Body:
    """Statements of one function, as C lines."""

    def __init__(self, tr, f, tree, env, where):
        self.tr, self.f, self.tree, self.env, self.where = tr, f, tree, env, \
            where
        self.declared = set(f.params)
        self.ints, self.local_arrays = set(), {}
        self.tmp = 0

    def fail(self, node, what):
        line = getattr(node, "lineno", "?")
        raise TranslationError(f"{self.where}, line {line} of its source: "
                               f"{what} is not in the translatable subset")

    def emit(self):
        body = self.tree.body
        if body and isinstance(body[0], ast.Expr) and isinstance(
                body[0].value, ast.Constant):
            body = body[1:]                    # the docstring
        decl_at = len(self.f.lines)
        self.block(body, 1)
        # declarations first (C99 allows mixing, but one place reads better)
        decls = []
        for name in sorted(self.declared - set(self.f.params)
                           - set(self.local_arrays)):
            t = "int" if name in self.ints else self.tr.rtype
            decls.append(f"    {t} {name};")
        for name, size in self.local_arrays.items():
            decls.append(f"    {self.tr.rtype} {name}[{size}];")
            decls.append(f"    const int {name}_n = {size};")
        self.f.lines[decl_at:decl_at] = decls
        # C warns of unused parameters: say they are unused on purpose
        text = "\n".join(self.f.lines[decl_at:])
        names = [p for p in self.f.params] + \
            [p + "_n" for p in self.f.arrays]
        unused = [n for n in names if not re.search(rf"\b{n}\b", text)]
        unused += [n for n in sorted(self.declared) if n.startswith("unused")]
        self.f.lines[decl_at:decl_at] = [f"    (void){n};" for n in unused
                                         if not n.startswith("unused")]
        for n in unused:
            if n.startswith("unused"):
                self.f.lines.append(f"    (void){n};")

    def out(self, depth, text):
        self.f.lines.append("    " * depth + text)

    # --------------------------------------------------------- statements
    def block(self, stmts, depth):
        for s in stmts:
            self.stmt(s, depth)

    def stmt(self, s, depth):
        if isinstance(s, ast.Assign) and len(s.targets) == 1:
            self.assign(s.targets[0], s.value, depth, s)
        elif isinstance(s, ast.AugAssign) and type(s.op) in _BINOP:
            target = self.target(s.target)
            self.out(depth, f"{target} {_BINOP[type(s.op)]}= "
                     f"{self.expr(s.value)};")
        elif isinstance(s, ast.Expr) and isinstance(s.value, ast.Call):
            self.out(depth, self.call(s.value, ()) + ";")
        elif isinstance(s, ast.If):
            self.out(depth, f"if ({self.expr(s.test)}) {{")
            self.block(s.body, depth + 1)
            orelse = s.orelse
            while len(orelse) == 1 and isinstance(orelse[0], ast.If):
                self.out(depth, f"}} else if ({self.expr(orelse[0].test)}) {{")
                self.block(orelse[0].body, depth + 1)
                orelse = orelse[0].orelse
            if orelse:
                self.out(depth, "} else {")
                self.block(orelse, depth + 1)
            self.out(depth, "}")
        elif isinstance(s, ast.For):
            self.loop(s, depth)
        elif isinstance(s, ast.Return):
            self.ret(s, depth)
        elif isinstance(s, ast.Pass):
            pass
        else:
            self.fail(s, type(s).__name__)

    def loop(self, s, depth):
        it = s.iter
        if not (isinstance(s.target, ast.Name) and isinstance(it, ast.Call)
                and isinstance(it.func, ast.Name) and it.func.id == "range"
                and 1 <= len(it.args) <= 2 and not s.orelse):
            self.fail(s, "a loop other than 'for i in range(a[, b])'")
        i = s.target.id
        self.declared.add(i)
        self.ints.add(i)
        lo, hi = ("0", self.expr(it.args[0])) if len(it.args) == 1 else \
            (self.expr(it.args[0]), self.expr(it.args[1]))
        self.out(depth, f"for ({i} = {lo}; {i} < {hi}; {i}++) {{")
        self.block(s.body, depth + 1)
        self.out(depth, "}")

    def ret(self, s, depth):
        if s.value is None:
            self.out(depth, "return;")
        elif isinstance(s.value, ast.Tuple):
            for k, e in enumerate(s.value.elts):
                self.out(depth, f"*ret{k} = {self.expr(e)};")
            self.out(depth, "return;")
        else:
            self.out(depth, f"return {self.expr(s.value)};")

    def assign(self, target, value, depth, node):
        # scratch array: carray(stack_empty(n), (n,))
        if isinstance(target, ast.Name) and isinstance(value, ast.Call) and \
                isinstance(value.func, ast.Name) and \
                value.func.id == "carray":
            size = value.args[0].args[0]
            if not isinstance(size, ast.Constant):
                self.fail(node, "a scratch array of non-constant size")
            self.local_arrays[target.id] = int(size.value)
            self.declared.add(target.id)
            return
        if isinstance(target, ast.Tuple):
            names = [self.target(t, declare=True) for t in target.elts]
            if isinstance(value, ast.Call):
                self.out(depth, self.call(value, names) + ";")
                return
            if isinstance(value, ast.Tuple) and len(value.elts) == len(names):
                tmps = []
                for e in value.elts:
                    self.tmp += 1
                    t = f"tmp{self.tmp}"
                    self.declared.add(t)
                    tmps.append(t)
                    self.out(depth, f"{t} = {self.expr(e)};")
                for n, t in zip(names, tmps):
                    self.out(depth, f"{n} = {t};")
                return
            self.fail(node, "this tuple assignment")
        self.out(depth, f"{self.target(target, declare=True)} = "
                 f"{self.expr(value)};")

    def target(self, t, declare=False):
        if isinstance(t, ast.Name):
            if t.id == "_":
                self.tmp += 1
                name = f"unused{self.tmp}"
                self.declared.add(name)
                return name
            if declare:
                self.declared.add(t.id)
            return t.id
        if isinstance(t, ast.Subscript):
            return self.expr(t)
        self.fail(t, "this assignment target")

    # -------------------------------------------------------- expressions
    # C901: one case per kind of Python expression the translator accepts
    def expr(self, e) -> str:  # noqa: C901
        tr = self.tr
        if isinstance(e, ast.Constant):
            if isinstance(e.value, bool):
                return "1" if e.value else "0"
            if isinstance(e.value, int):
                return str(e.value)
            if isinstance(e.value, float):
                return tr.literal(e.value)
            self.fail(e, f"the constant {e.value!r}")
        if isinstance(e, ast.Name):
            if e.id in self.declared:
                return e.id
            val = self.env.get(e.id)
            if isinstance(val, (int, float)) and not isinstance(val, bool):
                return tr.literal(val) if isinstance(val, float) else \
                    str(val)
            self.fail(e, f"the name {e.id!r}")
        if isinstance(e, ast.Attribute):
            if e.attr == "size" and isinstance(e.value, ast.Name):
                return f"{e.value.id}_n"
            if isinstance(e.value, ast.Name) and e.value.id == "math" and \
                    e.attr == "pi":
                return tr.literal(3.141592653589793)
            val = _resolve(e, self.env)
            if isinstance(val, float):
                return tr.literal(val)
            self.fail(e, f"the attribute {ast.unparse(e)!r}")
        if isinstance(e, ast.Subscript):
            return f"{self.expr(e.value)}[{self.index(e.slice)}]"
        if isinstance(e, ast.BinOp):
            a, b = self.expr(e.left), self.expr(e.right)
            if type(e.op) in _BINOP:
                return f"({a} {_BINOP[type(e.op)]} {b})"
            if isinstance(e.op, ast.Pow):
                if isinstance(e.right, ast.Constant) and e.right.value == 2:
                    return f"({a} * {a})"
                return f"pow{'f' if tr.real == 'float' else ''}({a}, {b})"
            self.fail(e, type(e.op).__name__)
        if isinstance(e, ast.UnaryOp):
            if isinstance(e.op, ast.USub):
                return f"(-{self.expr(e.operand)})"
            if isinstance(e.op, ast.UAdd):
                return self.expr(e.operand)
            if isinstance(e.op, ast.Not):
                return f"(!{self.expr(e.operand)})"
            self.fail(e, type(e.op).__name__)
        if isinstance(e, ast.Compare) and len(e.ops) == 1 and \
                type(e.ops[0]) in _CMP:
            return (f"({self.expr(e.left)} {_CMP[type(e.ops[0])]} "
                    f"{self.expr(e.comparators[0])})")
        if isinstance(e, ast.BoolOp):
            op = " && " if isinstance(e.op, ast.And) else " || "
            return "(" + op.join(self.expr(v) for v in e.values) + ")"
        if isinstance(e, ast.IfExp):
            return (f"({self.expr(e.test)} ? {self.expr(e.body)} : "
                    f"{self.expr(e.orelse)})")
        if isinstance(e, ast.Call):
            return self.call(e, None)
        self.fail(e, type(e).__name__)

    def index(self, e) -> str:
        if isinstance(e, ast.Constant) and isinstance(e.value, int):
            return str(e.value)
        return f"(int)({self.expr(e)})"

    def call(self, e, outs) -> str:
        tr = self.tr
        f = e.func
        args = e.args
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) \
                and f.value.id in ("math", "np") and f.attr in _MATH:
            return f"{tr.math(f.attr)}({', '.join(map(self.expr, args))})"
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) \
                and f.value.id == "np" and f.attr == "abs" or \
                isinstance(f, ast.Name) and f.id == "abs":
            return f"{tr.math('fabs')}({self.expr(args[0])})"
        if isinstance(f, ast.Name) and f.id in ("min", "max") and \
                len(args) == 2:
            fn = ("fmin" if f.id == "min" else "fmax") + \
                ("f" if tr.real == "float" else "")
            return f"{fn}({self.expr(args[0])}, {self.expr(args[1])})"
        if isinstance(f, ast.Name) and f.id == "float":
            return f"(({tr.rtype})({self.expr(args[0])}))"
        if isinstance(f, ast.Name) and f.id == "int":
            return f"((int)({self.expr(args[0])}))"
        callee = _resolve(f, self.env)
        if callee is None or not hasattr(callee, "py_func"):
            self.fail(e, f"the call of {ast.unparse(f)!r}")
        sub = tr.function(callee)
        parts = []
        for pos, a in enumerate(args):
            p = sub.params[pos]
            if p in sub.arrays:
                if not isinstance(a, ast.Name):
                    self.fail(a, "an array argument that is not a name")
                parts += [a.id, f"{a.id}_n"]
            else:
                parts.append(self.expr(a))
        if sub.n_returns:
            if not outs or len(outs) != sub.n_returns:
                self.fail(e, f"a call of {sub.name!r} whose {sub.n_returns} "
                          "results are not unpacked")
            parts += [f"&{o}" for o in outs]
        return f"{sub.c_name}({', '.join(parts)})"
