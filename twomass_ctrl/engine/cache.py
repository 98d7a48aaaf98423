"""The disk cache of generated loop modules, and what may be trusted in it.

A generated module is written to ``cache_dir()/loops/loop_<key>.py``, where
``key`` hashes its source, the package's kernel sources, user kernels'
sources (with the jit helpers they call) and the numba version; numba
caches its machine code beside it, so a second process does not compile
again.

Importing a file runs it. So, as ssh and pip do, the cache is created
private (0700 folders, 0600 files, whatever the umask) and a folder or file
owned by another user or writable by group or others is refused: the loop
is then compiled from a fresh private temporary folder, with a warning
that says why. Any ``OSError`` of the cache (read-only, full, not a
folder) takes the same way out, named as the cache's.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import stat
import sys
import tempfile
import threading
import warnings
from pathlib import Path

__all__ = ["cache_dir", "load_module", "kernel_sources", "trusted",
           "CacheWarning"]


class CacheWarning(UserWarning):
    """The disk cache could not be used as it is; what was done instead."""


def cache_dir() -> Path:
    """Folder of generated loop modules and numba's cache for them.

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
        st = path.stat()
    except FileNotFoundError:
        return None
    uid = os.getuid() if hasattr(os, "getuid") else None
    if uid is not None and st.st_uid not in (uid, 0):
        return f"{path} is owned by another user (uid {st.st_uid})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return (f"{path} is writable by group or others (mode "
                f"{stat.S_IMODE(st.st_mode):o})")
    return None


def _private_dir(path: Path) -> None:
    """Create ``path`` (and parents) as 0700 folders, umask or not."""
    missing = []
    p = path
    while not p.exists():
        missing.append(p)
        p = p.parent
    for p in reversed(missing):
        try:
            p.mkdir(mode=0o700)
        except FileExistsError:
            pass
        os.chmod(p, 0o700)


def _write_private(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole, as a 0600 file (rename into place)."""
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


_SALT = None
_MODULES = {}
_LOCK = threading.Lock()
_FALLBACK = None


def _salt() -> str:
    """Hash of the package's sources and numba's version.

    numba's cache checks only a file's own time stamp, so a changed kernel
    elsewhere must give the generated file a new name.
    """
    global _SALT
    if _SALT is None:
        import numba
        h = hashlib.sha256(numba.__version__.encode())
        pkg = Path(__file__).resolve().parent.parent
        for path in sorted(pkg.rglob("*.py")):
            h.update(path.relative_to(pkg).as_posix().encode())
            h.update(path.read_bytes())
        _SALT = h.hexdigest()
    return _SALT


def _jit_closure(fn) -> list:
    """``fn`` and every jit function it calls through its globals,
    recursively (numba inlines them, so all of their sources matter)."""
    seen, todo, out = set(), [fn], []
    while todo:
        f = todo.pop()
        py = getattr(f, "py_func", None)
        if py is None or id(py) in seen:
            continue
        seen.add(id(py))
        out.append(py)
        codes = [py.__code__]
        while codes:
            code = codes.pop()
            codes.extend(c for c in code.co_consts
                         if inspect.iscode(c))
            for name in code.co_names:
                obj = py.__globals__.get(name)
                if hasattr(obj, "py_func"):
                    todo.append(obj)
                elif inspect.ismodule(obj):
                    todo.extend(v for v in vars(obj).values()
                                if hasattr(v, "py_func"))
    return out


def kernel_sources(functions) -> list:
    """Source text of kernel functions defined outside this package and of
    the jit helpers they call (part of the cache key)."""
    pkg = Path(__file__).resolve().parent.parent
    out = []
    for fn in functions:
        for py in _jit_closure(fn):
            try:
                f = Path(inspect.getsourcefile(py)).resolve()
            except TypeError:               # no source file at all
                out.append(repr((py.__code__.co_code, py.__code__.co_consts)))
                continue
            if pkg in f.parents:
                continue
            try:
                out.append(inspect.getsource(py))
            except OSError:
                out.append(repr((py.__code__.co_code,
                                 py.__code__.co_consts)))
    return out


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
    try:
        _private_dir(folder / "__pycache__")       # numba's, beside it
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


def load_module(source: str, extra_sources=()):
    """Import a generated module, from the disk cache when possible.

    Returns the module; the same source is imported once per process.
    """
    h = hashlib.sha256((_salt() + source).encode())
    for src in extra_sources:
        h.update(src.encode())
    key = h.hexdigest()[:20]
    with _LOCK:
        if key in _MODULES:
            return _MODULES[key]
        folder = _folder()
        path = folder / f"loop_{key}.py"
        try:
            if not path.exists() or trusted(path) or \
                    path.read_text() != source:
                _write_private(path, source)
        except OSError as err:
            warnings.warn(f"twomass_ctrl cache file {path} not written: "
                          f"{err.strerror or err}; compiling in a private "
                          "temporary folder instead", CacheWarning,
                          stacklevel=4)
            path = _fallback_dir() / path.name
            _write_private(path, source)
        modname = f"twomass_ctrl_loop_{key}"
        spec = importlib.util.spec_from_file_location(modname, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[modname] = module
        try:
            spec.loader.exec_module(module)
        except Exception:
            sys.modules.pop(modname, None)
            raise
        _MODULES[key] = module
        return module
