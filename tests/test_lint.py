"""The code passes the project's linter: ``ruff check`` with the
configuration in pyproject.toml ([tool.ruff]: pyflakes, pycodestyle, import
order) over the package, the tests, the benchmarks and the examples, so
that ``.ci/run`` fails on a lint error."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_ruff_finds_nothing():
    ruff = shutil.which("ruff") or shutil.which(
        "ruff", path=str(Path(sys.executable).parent))
    if ruff is None:
        pytest.skip("ruff is in the test extra: pip install '.[test]'")
    res = subprocess.run([ruff, "check", "--no-cache", "twomass_ctrl",
                          "tests", "benchmarks", "examples"], cwd=ROOT,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
