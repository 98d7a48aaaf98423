"""Files written whole or not at all, and folders switched as a whole.

The one home of "write a file atomically" for the CLI, the report, the
reproduction and the sweep store; usable for a user's own outputs too.
The rules:

* a file is written to a temporary file beside it, flushed to disk and
  renamed over the target, so a reader sees the old file or the new one,
  never half of one;
* a new file gets the user's umask (as ``open()`` would give it), an
  existing one keeps its mode;
* a symlink is followed: its target is replaced, the link stays;
* a FIFO, a device, a socket or a folder is never replaced (``ValueError``),
  nor a file with other hard links (renaming would break them, writing in
  place would not be atomic);
* an output folder (a report, the reproduction) is built as a hidden sibling
  and exchanged with the old one in one ``renameat2(RENAME_EXCHANGE)``
  where Linux offers it (two renames elsewhere); leftovers of killed runs
  are removed by the next run.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import json
import math
import os
import shutil
import stat
import tempfile
from pathlib import Path

__all__ = ["check_file_target", "atomic_write", "check_output_folder",
           "strict_json", "json_default",
           "output_folder", "remove_leftovers"]

_PREFIX = ".twomass_ctrl-"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_file_target(path, what="output file") -> Path:
    """The real path a file will be written to; ``ValueError`` if it must
    not be (a folder, a non-regular file, a missing or unwritable folder,
    several hard links)."""
    path = Path(path)
    real = Path(os.path.realpath(path))
    folder = real.parent
    if real.exists():
        st = real.stat()
        if stat.S_ISDIR(st.st_mode):
            raise ValueError(f"{what} {path}: is a directory; give a file "
                             "name")
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"{what} {path}: is not a regular file (a "
                             "FIFO, device or socket); it is never replaced")
        if st.st_nlink > 1:
            raise ValueError(f"{what} {path}: has {st.st_nlink} hard links; "
                             "replacing it would break them: remove it or "
                             "write elsewhere")
    if not folder.is_dir():
        raise ValueError(f"{what} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path}: folder {folder} is not writable")
    return real


def atomic_write(path, data, what="output file") -> Path:
    """Write ``data`` to ``path`` whole or not at all (see the module notes).

    Parameters
    ----------
    path : str or Path
        Destination.
    data : str, bytes or callable
        The content, or ``writer(fh)`` that writes it to a text file handle.
    what : str, optional
        How the file is named in error messages.

    Returns
    -------
    Path
        The path written (a symlink's target).
    """
    real = check_file_target(path, what)
    mode = stat.S_IMODE(real.stat().st_mode) if real.exists() else \
        0o666 & ~_umask()
    binary = isinstance(data, bytes)
    fd, tmp = tempfile.mkstemp(dir=real.parent, prefix=f".{real.name}.",
                               suffix=".tmp")
    try:
        with os.fdopen(fd, "wb" if binary else "w", newline=None if binary
                       else "") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, real)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return real


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_leftovers(folder) -> list:
    """Remove what killed runs left in ``folder``: hidden staging folders
    and ``*.tmp`` files of this module whose process is gone. Returns the
    paths removed."""
    folder = Path(folder)
    removed = []
    if not folder.is_dir():
        return removed
    for p in folder.iterdir():
        name = p.name
        if name.startswith(_PREFIX):
            # "<prefix><out name>-<pid>-<random or 'old'>"
            try:
                pid = int(name[len(_PREFIX):].rsplit("-", 2)[1])
            except (IndexError, ValueError):
                continue
            if not _alive(pid):
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else \
                    p.unlink(missing_ok=True)
                removed.append(p)
        elif name.startswith(".") and name.endswith(".tmp") and p.is_file():
            # atomic_write's temporaries: ".<name>.<random>.tmp"; none is
            # in use for long, so one an hour old belongs to a killed run
            import time
            if time.time() - p.stat().st_mtime > 3600:
                p.unlink(missing_ok=True)
                removed.append(p)
    return removed


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2); False if unsupported."""
    libc_name = ctypes.util.find_library("c")
    if not libc_name:
        return False
    libc = ctypes.CDLL(libc_name, use_errno=True)
    fn = getattr(libc, "renameat2", None)
    if fn is None:
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    res = fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b),
             RENAME_EXCHANGE)
    if res != 0:
        err = ctypes.get_errno()
        if err in (22, 38, 95):        # EINVAL, ENOSYS, EOPNOTSUPP
            return False
        raise OSError(err, os.strerror(err), str(b))
    return True


def check_output_folder(out, own, what="output folder") -> Path:
    """The real path of an output folder that :func:`output_folder` may
    (re)place; ``ValueError`` naming the problem otherwise (checked before
    any work is done)."""
    out = Path(os.path.realpath(out))
    if out.exists():
        if not out.is_dir():
            raise ValueError(f"{what} {out}: exists and is not a folder")
        foreign = sorted(p.name for p in out.iterdir() if not own(p.name))
        if foreign:
            shown = ", ".join(foreign[:5]) + (" ..." if len(foreign) > 5
                                              else "")
            raise ValueError(f"{what} {out}: holds files this command did "
                             f"not write ({shown}); give an empty or new "
                             "folder")
    ancestor = out.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"{what} {out}: {ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {out}: {ancestor} is not writable")
    return out


@contextlib.contextmanager
def output_folder(out, own, what="output folder"):
    """Build a folder's new content beside it, then switch it in whole.

    Parameters
    ----------
    out : str or Path
        The folder to (re)place.
    own : callable
        ``own(name) -> bool``: whether a file name in an existing ``out`` is
        one this writer makes. A folder holding anything else is refused
        (``ValueError``), so nothing of the user's is lost.
    what : str, optional
        How the folder is named in error messages.

    Yields
    ------
    Path
        The staging folder to write into; on a clean exit it becomes
        ``out`` (the old content is removed), on an error it is removed and
        ``out`` is left as it was.
    """
    out = check_output_folder(out, own, what)
    parent = out.parent
    parent.mkdir(parents=True, exist_ok=True)
    remove_leftovers(parent)
    stage = Path(tempfile.mkdtemp(dir=parent,
                                  prefix=f"{_PREFIX}{out.name}-{os.getpid()}-"))
    try:
        os.chmod(stage, 0o777 & ~_umask())
        yield stage
        if out.exists():
            if not _exchange(stage, out):
                old = parent / f"{_PREFIX}{out.name}-{os.getpid()}-old"
                os.replace(out, old)
                os.replace(stage, out)
                stage = old
            shutil.rmtree(stage, ignore_errors=True)
        else:
            os.replace(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def _finite(obj):
    """``obj`` with every non-finite float replaced by None (JSON null)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def json_default(v):
    """``json.dumps``'s ``default``: a numpy scalar as a Python number,
    anything else as its text."""
    item = getattr(v, "item", None)
    return item() if callable(item) else str(v)


def strict_json(obj) -> str:
    """JSON that strict parsers accept: every ``inf`` and ``nan`` (which
    Python writes as bare ``Infinity``/``NaN``) becomes ``null``; numpy
    scalars become numbers."""
    return json.dumps(_finite(json.loads(json.dumps(obj, default=json_default))),
                      indent=2, allow_nan=False)
