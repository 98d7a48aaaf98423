"""The toolbox's cache folder, and numba's on-disk cache of the kernels.

numba caches each ``cache=True`` function's machine code keyed by *that
function's own file* (time stamp and size). Three things follow that
numba does not handle, and this module does, once per function and process,
before a kernel is first called:

* a kernel inlines the jit helpers it calls, from other modules too; when a
  helper changes, numba would still load the kernel's stale machine code.
  The sources of the kernel's whole jit call closure are hashed, the hash is
  recorded beside numba's index of the kernel (``<index>.deps``), and a
  changed or missing record flushes the cached index of every function in
  the closure, so they compile anew;
* a damaged index file (an emptied ``.nbi``, a killed write) makes every
  later call fail with a traceback. A cache index that cannot be read is
  flushed, with a warning, and the function compiles anew;
* a damaged data file (an emptied or cut ``.nbc``: numba renames its
  writes into place but never syncs them, so a crash can leave one empty)
  fails the same way, later: numba reads it when the function is first
  compiled in a process. :func:`guard_cache` (installed here on every
  function of the closure) makes an entry that cannot be loaded a cache
  miss, with a warning: the index is reset and the function compiled and
  cached anew.

Everything the toolbox writes here is private to the user (0700 folders,
0600 files), and a folder or file owned by another user or writable by
group or others is not trusted (:func:`trusted`), as ssh and pip do.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import stat
import threading
import warnings
from pathlib import Path

__all__ = ["CacheWarning", "cache_dir", "trusted", "private_dir",
           "write_private", "global_names", "jit_closure", "source_text",
           "refresh_kernel_caches", "guard_cache"]


class CacheWarning(UserWarning):
    """The disk cache could not be used as it is; what was done instead."""


def cache_dir() -> Path:
    """Folder of generated loop modules and the kernels' cache records.

    ``$TWOMASS_CTRL_CACHE`` if set, else ``$XDG_CACHE_HOME/twomass_ctrl``
    (``~/.cache/twomass_ctrl``).
    """
    env = os.environ.get("TWOMASS_CTRL_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "twomass_ctrl"


def trusted(path: Path) -> str | None:
    """Why ``path`` must not be trusted, or None if it may.

    A path is trusted when it is owned by this user (or root) and not
    writable by group or others; a symlink is judged by its target.
    """
    try:
        st = Path(path).stat()
    except FileNotFoundError:
        return None
    uid = os.getuid() if hasattr(os, "getuid") else None
    if uid is not None and st.st_uid not in (uid, 0):
        return f"{path} is owned by another user (uid {st.st_uid})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return (f"{path} is writable by group or others (mode "
                f"{stat.S_IMODE(st.st_mode):o})")
    return None


def private_dir(path: Path) -> None:
    """Create ``path`` (and missing parents) as 0700 folders, whatever the
    umask; raises ``OSError`` (with the path) if it cannot."""
    missing = []
    p = Path(path)
    while not p.exists():
        missing.append(p)
        p = p.parent
    for p in reversed(missing):
        try:
            p.mkdir(mode=0o700)
        except FileExistsError:
            pass
        os.chmod(p, 0o700)


def write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole, as a 0600 file (rename into place)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}"
                         ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.chmod(tmp, 0o600)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def global_names(py) -> list:
    """The global names a Python function's code (and the code nested in
    it) refers to."""
    names, codes = [], [py.__code__]
    while codes:
        code = codes.pop()
        codes.extend(c for c in code.co_consts if inspect.iscode(c))
        names.extend(code.co_names)
    return names


def jit_closure(fn) -> list:
    """``fn`` and every jit function it calls through its globals,
    recursively, as numba dispatchers (numba inlines them all)."""
    seen, todo, out = set(), [fn], []
    while todo:
        f = todo.pop()
        py = getattr(f, "py_func", None)
        if py is None or id(py) in seen:
            continue
        seen.add(id(py))
        out.append(f)
        for name in global_names(py):
            obj = py.__globals__.get(name)
            if hasattr(obj, "py_func"):
                todo.append(obj)
            elif inspect.ismodule(obj):
                todo.extend(v for v in vars(obj).values()
                            if hasattr(v, "py_func"))
    return out


def source_text(py) -> str:
    """A function's source, or its code object's bytes where it has none
    (a cache key either way)."""
    try:
        return inspect.getsource(py)
    except (OSError, TypeError):
        return repr((py.__code__.co_code, py.__code__.co_consts))


_DONE: set = set()
_LOCK = threading.Lock()


def _index_ok(dispatcher) -> bool:
    cache = getattr(dispatcher, "_cache", None)
    impl = getattr(cache, "_cache_file", None)
    if impl is None or not hasattr(impl, "_load_index"):
        return True
    try:
        impl._load_index()
        return True
    except Exception:
        return False


def _flush(dispatcher) -> None:
    cache = getattr(dispatcher, "_cache", None)
    if cache is not None and hasattr(cache, "flush"):
        try:
            cache.flush()
        except OSError:
            pass


def guard_cache(function) -> None:
    """Make a damaged disk-cache entry of a numba ``function`` (a dispatcher
    or a ``cfunc``) a cache miss: loading it warns (:class:`CacheWarning`),
    resets the function's cache index and returns nothing, so numba
    compiles the function and saves it anew (module notes). Idempotent."""
    cache = getattr(function, "_cache", None)
    load = getattr(cache, "load_overload", None)
    if load is None or getattr(cache, "_twomass_guarded", False):
        return
    name = getattr(getattr(function, "py_func", None), "__qualname__",
                   None) or getattr(function, "__qualname__", repr(function))

    def load_overload(sig, target_context):
        try:
            return load(sig, target_context)
        except Exception as err:          # an unreadable index or data file
            warnings.warn(
                f"numba's cache of {name!r} could not be loaded ("
                f"{type(err).__name__}: {err}); it was reset and the "
                "function compiles again", CacheWarning, stacklevel=2)
            _flush(function)
            return None
    cache.load_overload = load_overload
    cache._twomass_guarded = True


def refresh_kernel_caches(functions) -> None:
    """Make numba's disk cache of ``functions`` safe to load (module notes).

    Called by :class:`~twomass_ctrl.core.blocks.Kernel` for its functions; each function
    is handled once per process.
    """
    todo = []
    with _LOCK:
        for fn in functions:
            if fn is not None and hasattr(fn, "py_func") and \
                    id(fn) not in _DONE:
                _DONE.add(id(fn))
                todo.append(fn)
    for fn in todo:
        closure = jit_closure(fn)
        for d in closure:
            guard_cache(d)
            if not _index_ok(d):
                warnings.warn(
                    f"numba's cache index of {d.py_func.__qualname__!r} "
                    "could not be read (damaged); it was reset and the "
                    "function compiles again", CacheWarning, stacklevel=4)
                _flush(d)
        if len(closure) < 2:
            continue                 # no helper whose change numba misses
        digest = hashlib.sha256("\0".join(
            source_text(d.py_func) for d in closure).encode()).hexdigest()
        impl = getattr(getattr(fn, "_cache", None), "_cache_file", None)
        index = getattr(impl, "_index_path", None)
        if index is None:
            continue
        # the record lives beside the index it describes, so the two
        # always belong to the same numba cache folder
        record = Path(index + ".deps")
        try:
            old = record.read_text() if record.exists() else None
            if old == digest:
                continue
            for d in closure:
                _flush(d)
            write_private(record, digest)
        except OSError:
            # a cache folder that cannot be written: numba will not have
            # written its cache there either
            continue
