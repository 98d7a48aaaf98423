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

numba's cache of a generated module may be damaged too (an emptied index
or data file, see the private ``twomass_ctrl._cachedir``): its ``cfunc``
entries load while the module is imported, so an import that fails inside
numba's cache removes that module's cache files (and no other's), warns
and imports it once more, compiling anew; its jit functions load later,
and ``_cachedir.guard_cache`` turns a damaged entry of one into a miss.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
import threading
import traceback
import warnings
from pathlib import Path

from .._cachedir import (
    CacheWarning,
    cache_dir,
    guard_cache,
    jit_closure,
    private_dir,
    source_text,
    trusted,
    write_private,
)

__all__ = ["cache_dir", "load_module", "kernel_sources", "trusted",
           "CacheWarning"]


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


def kernel_sources(functions) -> list:
    """Source text of kernel functions defined outside this package and of
    the jit helpers they call (part of the cache key)."""
    pkg = Path(__file__).resolve().parent.parent
    out = []
    for fn in functions:
        for py in (d.py_func for d in jit_closure(fn)):
            try:
                f = Path(inspect.getsourcefile(py)).resolve()
            except TypeError:               # no source file at all
                out.append(source_text(py))
                continue
            if pkg not in f.parents:
                out.append(source_text(py))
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
                write_private(path, source)
        except OSError as err:
            warnings.warn(f"twomass_ctrl cache file {path} not written: "
                          f"{err.strerror or err}; compiling in a private "
                          "temporary folder instead", CacheWarning,
                          stacklevel=4)
            path = _fallback_dir() / path.name
            write_private(path, source)
        modname = f"twomass_ctrl_loop_{key}"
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
                          "loop compiles again", CacheWarning, stacklevel=4)
            module = _new_module(modname, path)
            _exec(modname, module)
        for obj in vars(module).values():
            guard_cache(obj)
        _MODULES[key] = module
        return module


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
