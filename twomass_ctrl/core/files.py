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
  where Linux offers it (two renames elsewhere);
* leftovers of killed runs are removed by the next run, and only those this
  module can prove it made: each temporary file or staging folder is
  registered, before any data goes into it, in a private folder of the
  toolbox's cache (``<cache>/pending/``, one entry per path, holding the
  path and the inode); an entry whose process is gone and whose path still
  holds the same inode is a leftover. Nothing is removed because of its
  name: a user's ``.draft.tmp`` or a look-alike ``.twomass_ctrl-*`` folder
  in an output's parent is never touched.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import hashlib
import json
import math
import os
import shutil
import stat
import tempfile
from pathlib import Path

from .cachedir import cache_dir, private_dir, trusted, write_private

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
    record = _register(Path(tmp))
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
    except OSError as err:
        # a full disk, a file-size limit: the error names the file (the
        # temporary's write alone would say "[Errno 28]" and nothing else)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if err.filename is not None:
            raise
        raise OSError(err.errno, f"{what} {path} could not be written "
                      f"({err.strerror or err}); it was left as it was") \
            from err
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    finally:
        _unregister(record)
    return real


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _registry() -> Path | None:
    """The private folder of pending temporaries, or None if the cache
    cannot hold one (then nothing is registered, and nothing removed)."""
    folder = cache_dir() / "pending"
    try:
        private_dir(folder)
    except OSError:
        return None
    return None if trusted(folder) else folder


def _register(path: Path) -> Path | None:
    """Record that this process made ``path`` (a temporary file or a
    staging folder); returns the record, to drop once ``path`` is gone or
    renamed into place."""
    reg = _registry()
    if reg is None:
        return None
    path = Path(os.path.abspath(path))
    try:
        ino = path.lstat().st_ino
        digest = hashlib.sha256(os.fsencode(path)).hexdigest()[:24]
        record = reg / f"{os.getpid()}-{digest}"
        write_private(record, json.dumps({"path": str(path), "ino": ino}))
        return record
    except OSError:
        return None


def _unregister(record: Path | None) -> None:
    if record is not None:
        with contextlib.suppress(OSError):
            record.unlink()


def remove_leftovers(folder) -> list:
    """Remove what killed runs of this toolbox left in ``folder``.

    Only the temporary files and staging folders registered by
    :func:`atomic_write` and :func:`output_folder` (module notes) whose
    process is gone and whose path still holds the registered inode are
    removed; a file is never removed for its name alone. Returns the paths
    removed.
    """
    folder = Path(os.path.abspath(folder))
    removed = []
    reg = _registry()
    if reg is None or not folder.is_dir():
        return removed
    for record in reg.iterdir():
        try:
            pid = int(record.name.split("-", 1)[0])
        except ValueError:
            continue
        if _alive(pid):
            continue
        try:
            entry = json.loads(record.read_text())
            p = Path(entry["path"])
            ino = int(entry["ino"])
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if p.parent != folder:
            continue
        try:
            st = p.lstat()
        except FileNotFoundError:
            _unregister(record)          # renamed into place or removed
            continue
        except OSError:
            continue
        if st.st_ino != ino:
            _unregister(record)          # the path now holds another file
            continue
        if stat.S_ISDIR(st.st_mode):
            shutil.rmtree(p, ignore_errors=True)
        elif stat.S_ISREG(st.st_mode):
            p.unlink(missing_ok=True)
        else:
            continue
        _unregister(record)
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
    records = [_register(stage)]
    try:
        os.chmod(stage, 0o777 & ~_umask())
        yield stage
        if out.exists():
            if _exchange(stage, out):
                # ``stage`` now holds the old content: a new inode there
                records.append(_register(stage))
            else:
                old = parent / f"{_PREFIX}{out.name}-{os.getpid()}-old"
                os.replace(out, old)
                records.append(_register(old))
                os.replace(stage, out)
                stage = old
            shutil.rmtree(stage, ignore_errors=True)
        else:
            os.replace(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    finally:
        for record in records:
            _unregister(record)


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
