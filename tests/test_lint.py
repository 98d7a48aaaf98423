"""The project's lint: ruff with the configuration in pyproject.toml, over
the package, the tests, the examples and the benchmarks (notebooks are
excluded there). A lint error fails the suite, and so ``.ci/run``."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_ruff_finds_nothing():
    pytest.importorskip("ruff", reason="ruff is in the test extra")
    exe = shutil.which("ruff") or shutil.which("ruff", path=str(
        Path(sys.executable).parent))
    cmd = [exe] if exe else [sys.executable, "-m", "ruff"]
    res = subprocess.run([*cmd, "check", "--no-cache", str(ROOT)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
