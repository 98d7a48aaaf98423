"""The disk cache of generated loop modules, and what may be trusted in it.

A generated module is written to ``cache_dir()/loops/loop_<key>.py``, where
``key`` (:func:`module_key`) hashes what its machine code depends on and
nothing else: its code without comments (so loops that differ only in
names, ``pid`` and ``pid-fast``, share one module), the source files of
every kernel and jit helper it calls with the values of the globals they
freeze, and the numba version. An edit elsewhere in the package (a report,
a plot) keeps every compiled loop. numba caches the machine code beside
the file, so a second process does not compile again; :func:`precompile_modules`
compiles several modules at once in parallel processes.

Importing a file runs it. So, as ssh and pip do, the cache is created
private (0700 folders, 0600 files, whatever the umask) and a folder or file
owned by another user or writable by group or others is refused: the loop
is then compiled from a fresh private temporary folder, with a warning
that says why. Any ``OSError`` of the cache (read-only, full, not a
folder) takes the same way out, named as the cache's.

numba's cache of a generated module may be damaged too (an emptied index
or data file, see the private ``twomass_ctrl.core.cachedir``): its ``cfunc``
entries load while the module is imported, so an import that fails inside
numba's cache removes that module's cache files (and no other's), warns
and imports it once more, compiling anew; its jit functions load later,
and ``cachedir.guard_cache`` turns a damaged entry of one into a miss.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import inspect
import io
import os
import subprocess
import sys
import tempfile
import threading
import tokenize
import traceback
import warnings
from pathlib import Path

import numpy as np

from ..cachedir import (
    CacheWarning,
    cache_dir,
    global_names,
    guard_cache,
    jit_closure,
    private_dir,
    source_text,
    trusted,
    write_private,
)

__all__ = ["cache_dir", "load_module", "module_key", "code_text",
           "dependency_texts", "precompile_modules", "trusted",
           "CacheWarning"]

_BLOCKS = Path(__file__).resolve().parent.parent / "blocks.py"


_MODULES = {}
_LOCK = threading.Lock()
_FALLBACK = None
_FILES: dict = {}


@functools.lru_cache(maxsize=256)
def code_text(source: str) -> str:
    """The code of a generated module without its comments: the tokens it
    compiles to, one per line (comments and blank lines dropped).
    Memoised: a report keys the same few modules for every run, and
    tokenizing them each time cost it seconds."""
    toks = tokenize.generate_tokens(io.StringIO(source).readline)
    return "\n".join(f"{t.type} {t.string}" for t in toks
                     if t.type not in (tokenize.COMMENT, tokenize.NL))


def _file_text(path: Path) -> bytes:
    """A source file's bytes, read once per change of its time stamp."""
    st = path.stat()
    stamp = (st.st_mtime_ns, st.st_size)
    hit = _FILES.get(path)
    if hit is None or hit[0] != stamp:
        hit = (stamp, path.read_bytes())
        _FILES[path] = hit
    return hit[1]


def _frozen(value):
    """A global's value as numba freezes it into machine code, as text
    (None for what numba does not freeze: modules, functions, classes)."""
    if isinstance(value, (bool, int, float, complex, str, bytes)):
        return repr(value)
    if isinstance(value, tuple) and all(_frozen(v) is not None
                                        for v in value):
        return repr(value)
    if isinstance(value, np.ndarray):
        return f"{value.dtype}{value.shape}{value.tobytes().hex()}"
    return None


def dependency_texts(functions) -> list:
    """What the machine code of a module that calls ``functions`` depends
    on besides its own text: the source file of every jit function in
    their call closure (whole, so a helper or constant beside a kernel
    counts), the values of the globals those functions freeze, the
    toolbox's block layer (its ``jit`` settings and ``stack_empty``) and
    numba's version. Sorted, so the order of the blocks does not matter."""
    import numba
    texts = {"numba " + numba.__version__,
             "blocks " + hashlib.sha256(_file_text(_BLOCKS)).hexdigest()}
    for fn in functions:
        for d in jit_closure(fn):
            py = d.py_func
            try:
                f = Path(inspect.getsourcefile(py)).resolve()
                texts.add(f"file {f.name} "
                          + hashlib.sha256(_file_text(f)).hexdigest())
            except (TypeError, OSError):     # no source file at all
                texts.add("code " + source_text(py))
            for name in global_names(py):
                if name in py.__globals__:
                    value = _frozen(py.__globals__[name])
                    if value is not None:
                        texts.add(f"global {py.__module__}.{name} = "
                                  f"{value}")
    return sorted(texts)


def module_key(source: str, functions) -> str:
    """The disk cache's key of a generated module: a hash of its code
    without comments (:func:`code_text`) and of
    :func:`dependency_texts` of the kernels it calls."""
    h = hashlib.sha256(code_text(source).encode())
    for text in dependency_texts(functions):
        h.update(b"\0" + text.encode())
    return h.hexdigest()[:20]


def _fallback_dir() -> Path:
    global _FALLBACK
    if _FALLBACK is None:
        _FALLBACK = Path(tempfile.mkdtemp(prefix="twomass_ctrl-"))
    return _FALLBACK


def _folder() -> Path:
    """The loops folder to use: the cache's if it is usable and trusted,
    else a private temporary one (with a warning saying why)."""
    root = cache_dir()
    folder = root / "loops"
    numba_dir = os.environ.get("NUMBA_CACHE_DIR")
    why = numba_dir and trusted(Path(numba_dir))
    if why:
        # numba reads machine code from there and the toolbox cannot keep
        # it from doing so: say it
        warnings.warn(f"NUMBA_CACHE_DIR is not private: {why}; another "
                      "user could plant compiled code there", CacheWarning,
                      stacklevel=5)
    try:
        private_dir(folder / "__pycache__")       # numba's, beside it
        for p in (root, folder, folder / "__pycache__"):
            why = trusted(p)
            if why:
                raise PermissionError(why)
        return folder
    except OSError as err:
        why = err.strerror or str(err)
        where = f" ({err.filename})" if err.filename else ""
        warnings.warn(f"twomass_ctrl cache {folder} not used: {why}{where};"
                      " compiling in a private temporary folder instead "
                      "(set TWOMASS_CTRL_CACHE to a folder of your own)",
                      CacheWarning, stacklevel=5)
        return _fallback_dir()


def _write(source: str, key: str) -> Path:
    """The module file of ``key``, written unless one with the same code
    is there (its comments may name another loop of the same structure:
    rewriting it would make numba's cache of it stale)."""
    folder = _folder()
    path = folder / f"loop_{key}.py"
    try:
        if not path.exists() or trusted(path) or \
                code_text(path.read_text()) != code_text(source):
            write_private(path, source)
    except OSError as err:
        warnings.warn(f"twomass_ctrl cache file {path} not written: "
                      f"{err.strerror or err}; compiling in a private "
                      "temporary folder instead", CacheWarning,
                      stacklevel=5)
        path = _fallback_dir() / path.name
        write_private(path, source)
    return path


def load_module(source: str, functions=()):
    """Import a generated module, from the disk cache when possible.

    Parameters
    ----------
    source : str
        The module's text (:func:`~twomass_ctrl.core.engine.codegen.generate`).
    functions : sequence of jit functions
        The kernels it calls (their call closure is part of the key).

    Returns
    -------
    module
        One per key and process: loops of one structure share it. Its
        ``cfunc`` entries (the right-hand side the solver calls, most of
        the compile time) compile while it is imported, under a lock that
        makes another process needing the same new module wait and load
        this one's machine code instead of compiling it too; the rest
        compiles on first call (a loop run only by python-control never
        compiles the engine's output grid).
    """
    key = module_key(source, functions)
    with _LOCK:
        if key in _MODULES:
            return _MODULES[key]
        path = _write(source, key)
        modname = f"twomass_ctrl_loop_{key}"
        with _compiling(path):
            module = _import(modname, path)
        if not _ready(path).exists():
            _mark(path)          # compiled: precompile leaves it alone
        _MODULES[key] = module
        return module


def _import(modname: str, path: Path):
    """Import a module file, once more after removing numba's cache of it
    if that is what failed (module notes)."""
    module = _new_module(modname, path)
    try:
        _exec(modname, module)
    except Exception as err:
        removed = _damaged_cache_files(err, module, path)
        if not removed:
            raise
        warnings.warn(f"numba's cache of the generated loop module "
                      f"{path.name} could not be loaded ("
                      f"{type(err).__name__}: {err}); its "
                      f"{len(removed)} cache files were removed and the "
                      "loop compiles again", CacheWarning, stacklevel=5)
        module = _new_module(modname, path)
        _exec(modname, module)
    for obj in vars(module).values():
        guard_cache(obj)
    return module


@contextlib.contextmanager
def _compiling(path: Path):
    """Hold an exclusive lock on ``<module>.lock`` while a module is
    imported and compiled: two processes that need one new module (two
    test workers, a report and a notebook) compile it once; the second
    waits, then loads the first's machine code from the cache. The lock
    goes with the process that holds it, killed or not. Where ``fcntl``
    or the lock file is not available, no lock (each compiles)."""
    try:
        import fcntl
        fd = os.open(path.with_suffix(".lock"), os.O_RDWR | os.O_CREAT,
                     0o600)
    except (ImportError, OSError):
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _ready(path: Path) -> Path:
    """The mark a compiling process leaves beside a module it compiled."""
    return path.with_suffix(".ready")


def _importable(source: str) -> bool:
    """Whether a fresh process can import every module the generated
    ``source`` imports from (not ``__main__``, a notebook's or another
    module without a file)."""
    for line in source.splitlines():
        if line.startswith("from ") and line.endswith("import ("):
            name = line.split()[1]
            mod = sys.modules.get(name)
            if name == "__main__" or mod is None or \
                    not getattr(mod, "__file__", None):
                return False
    return True


def precompile_modules(items, workers=None, progress=None,
                       extra=()) -> int:
    """Compile generated modules in parallel processes, into the cache.

    Parameters
    ----------
    items : iterable of (source, functions)
        What :func:`load_module` takes, one pair per loop; pairs with one
        key count once.
    workers : int, optional
        Processes to use (default: the CPUs this process may run on);
        1 compiles here, one module after the other.
    progress : callable, optional
        Called as ``progress(done, total)`` before the first module and
        after each (``total``: the modules to compile).
    extra : sequence of (str, float)
        Other compiles to spread with the modules, when there are modules
        to compile: ``("package.module:function", weight)``, a function
        without arguments that compiles into numba's cache (or loads from
        it), and its cost in modules (the shares are balanced by it). One
        that has not run yet with this source of its module (a mark
        beside numba's cache says it has) is a job of its weight, spread
        with the modules (the heaviest job goes to this process, which has
        the package imported, unless it has modules only it can import);
        one that has only loads, here, after the modules.

    Returns
    -------
    int
        How many modules were compiled (those already compiled in the
        cache or imported here are not).

    Notes
    -----
    This process compiles a share itself; each other share goes to a
    child process that imports the module files (importing compiles the
    C functions the compiled engine calls, :mod:`.codegen`), so numba
    writes the machine code to its cache, and leaves a mark. A
    later :func:`load_module` here loads it from the cache. A module whose
    kernels a fresh process cannot import (defined in ``__main__`` or a
    notebook) is compiled here; a child that fails leaves its modules to
    be compiled here when they are used, so nothing is lost but time.
    """
    todo, seen = [], set()
    for source, functions in items:
        key = module_key(source, functions)
        if key in seen or key in _MODULES:
            continue
        seen.add(key)
        with _LOCK:
            path = _write(source, key)
        if not _ready(path).exists():
            todo.append((source, functions, path))
    if not todo:
        return 0
    if progress is not None:
        progress(0, len(todo))
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(
            os, "sched_getaffinity") else (os.cpu_count() or 1)
    mine = [t for t in todo if not _importable(t[0])]
    shared = [t for t in todo if _importable(t[0])]
    # an extra compile that is in numba's cache already would cost a child
    # its start for a load: it runs here
    fresh = [e for e in extra if not _extra_mark(e[0]).exists()]
    n = max(1, min(int(workers), len(shared) + bool(mine) + len(fresh)))
    shares = _shares(mine, shared, fresh, n)
    shares[0] += [e[0] for e in extra if e not in fresh]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    import numba
    env["NUMBA_CACHE_DIR"] = str(numba.config.CACHE_DIR or "")
    if not env["NUMBA_CACHE_DIR"]:
        env.pop("NUMBA_CACHE_DIR")
    children = [subprocess.Popen(
        [sys.executable, "-c", _CHILD] + [_job_arg(t) for t in share],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for share in shares[1:] if share]
    done = 0
    try:
        for job in shares[0]:
            if isinstance(job, str):
                _call(job)
                continue
            source, functions, _ = job
            load_module(source, functions)        # which marks it compiled
            done += 1
            if progress is not None:
                progress(done, len(todo))
        for child, share in zip(children, [s for s in shares[1:] if s]):
            child.wait()
            done += sum(not isinstance(job, str) for job in share)
            if progress is not None:
                progress(done, len(todo))
    finally:
        for child in children:                 # interrupted: stop them
            if child.poll() is None:
                child.kill()
                child.wait()
    # what a child left unmarked (it failed) compiles here when used
    return sum(_ready(t[2]).exists() for t in todo)


def _shares(mine, shared, extra, n) -> list:
    """The jobs of ``n`` processes, share 0 this one's: the modules that
    only this process can import, then every job by weight, heaviest first,
    each to the least loaded share (this process first at equal load: the
    heaviest, the stepper's compile, then runs here, where the package is
    imported already, while a child pays its import of about 2 s for the
    modules: a first ``tm.simulate`` waits for the stepper's compile, not
    for an import and the compile). This process's extras run after its
    modules."""
    shares = [list(mine)] + [[] for _ in range(n - 1)]
    loads = [float(len(mine))] + [0.0] * (n - 1)
    order = list(range(n))
    jobs = sorted([(float(w), target) for target, w in extra],
                  key=lambda j: -j[0]) + [(1.0, t) for t in shared]
    for weight, job in jobs:
        k = min(order, key=lambda i: loads[i])
        shares[k].append(job)
        loads[k] += weight
    shares[0].sort(key=lambda job: isinstance(job, str))
    return shares


def _job_arg(job) -> str:
    """A child's command-line argument for a job: a module file's path, or
    ``call:package.module:function``."""
    return f"call:{job}" if isinstance(job, str) else str(job[2])


def _call(target: str) -> None:
    """Run the compile ``package.module:function`` (an ``extra`` job),
    and leave its mark (:func:`_extra_mark`)."""
    module, _, function = target.partition(":")
    getattr(importlib.import_module(module), function)()
    with contextlib.suppress(OSError):
        write_private(_extra_mark(target), "")


def _extra_mark(target: str) -> Path:
    """The mark that the extra compile ``target`` has run into numba's
    cache with this source of its module, this numba and this Python (one
    that has not is a compile to spread over the processes; one that has,
    only a load here).

    It lives beside what it marks: in ``NUMBA_CACHE_DIR`` where that is
    set, is a folder this user may write and is trusted (as the loops
    folder must be: :func:`~twomass_ctrl.core.cachedir.trusted`), so that
    a new loops folder over a warm numba cache (a new
    ``TWOMASS_CTRL_CACHE``) starts no process only to load the stepper,
    and an emptied numba cache takes its marks with it; else in the loops
    folder (numba then caches beside the package's sources, or in a
    folder of its own choosing)."""
    import numba
    module = target.partition(":")[0]
    origin = Path(importlib.util.find_spec(module).origin)
    # numba's cache of it is keyed by the file's time and lives in its
    # cache folder: a new time or folder is a new compile
    h = hashlib.sha256(origin.read_bytes())
    h.update(f"\0{target}\0{numba.__version__}\0{sys.version}\0"
             f"{origin.stat().st_mtime_ns}\0{numba.config.CACHE_DIR}"
             .encode())
    name = f"extra_{h.hexdigest()[:20]}.ready"
    if numba.config.CACHE_DIR:
        folder = Path(numba.config.CACHE_DIR)
        if folder.is_dir() and os.access(folder, os.W_OK) and \
                trusted(folder) is None:
            return folder / name
    return _folder() / name


def _mark(path: Path) -> None:
    try:
        write_private(_ready(path), "")
    except OSError:
        pass


# what a compiling child process runs: import each module file given and
# compile it (the parent set its cache folders and sys.path)
_CHILD = """
import sys
from pathlib import Path
from twomass_ctrl.core.engine.cache import _call, _compile_file
for arg in sys.argv[1:]:
    if arg.startswith("call:"):
        _call(arg[len("call:"):])
    else:
        _compile_file(Path(arg))
"""


def _compile_file(path: Path) -> None:
    """In a compiling child: import one module file and compile it."""
    modname = "twomass_ctrl_loop_" + path.stem[len("loop_"):]
    with _compiling(path):
        _import(modname, path)
    _mark(path)


def _new_module(modname: str, path: Path):
    spec = importlib.util.spec_from_file_location(modname, path)
    return importlib.util.module_from_spec(spec)


def _exec(modname: str, module) -> None:
    sys.modules[modname] = module
    try:
        module.__spec__.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(modname, None)
        raise


def _numba_folder(path: Path):
    """The folder where numba caches the functions of the file ``path``
    (found by numba's own locators, as for a function defined there), or
    None. The first function of a generated module compiles while the
    module is imported, before any of its functions can be asked."""
    try:
        from numba.core.caching import CompileResultCacheImpl
        namespace: dict = {}
        exec(compile("def probe():\n    pass\n", str(path), "exec"),
             namespace)
        return CompileResultCacheImpl(namespace["probe"])._locator \
            .get_cache_path()
    except Exception:                        # pragma: no cover
        return None


def _damaged_cache_files(err: BaseException, module, path: Path) -> list:
    """If ``err`` rose from numba's cache while ``module`` (of file
    ``path``) was imported, remove numba's cache files of that module (its
    functions defined so far name the folder) and return them, else []."""
    frames = traceback.extract_tb(err.__traceback__)
    if not any(Path(f.filename).match("numba/core/caching.py")
               for f in frames):
        return []
    folders = {getattr(getattr(obj, "_cache", None), "cache_path", None)
               for obj in list(vars(module).values())}
    folders.add(_numba_folder(path))
    removed = []
    for folder in folders - {None}:
        for f in Path(folder).glob(f"{path.stem}.*"):
            if f.suffix in (".nbi", ".nbc"):
                try:
                    f.unlink()
                except OSError:
                    continue
                removed.append(f)
    return removed
