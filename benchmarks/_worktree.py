"""Another git revision beside this tree, for the benchmarks' side-by-side
measurements (``--baseline REV``): its checkout and a child process's
environment that runs its code with a compiled-code cache of its own."""

from __future__ import annotations

import contextlib
import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def worktree(rev: str, where):
    """``rev`` checked out (detached) under the folder ``where`` for the
    ``with`` block, removed after it."""
    wt = Path(where) / "baseline"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "-q",
                    "--detach", str(wt), rev], check=True)
    try:
        yield wt
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove",
                        "--force", str(wt)], check=False)


def tree_env(tree, cache) -> dict:
    """The environment of a child process that imports ``tree``'s
    twomass_ctrl, with its caches in the folder ``cache`` (made here)."""
    cache = Path(cache)
    cache.mkdir(parents=True, exist_ok=True)
    return {**os.environ, "PYTHONPATH": str(tree),
            "TWOMASS_CTRL_CACHE": str(cache),
            "NUMBA_CACHE_DIR": str(cache / "numba")}
