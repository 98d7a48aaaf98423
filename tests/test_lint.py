"""The code passes the project's linter: ``ruff check`` with the
configuration in pyproject.toml ([tool.ruff]: pyflakes, pycodestyle, import
order, complexity at most 15 and at most 8 parameters a function, or a
reason and a noqa) over the package, the tests, the benchmarks and the examples, so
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


def test_the_size_limits_catch_a_new_function(tmp_path):
    ruff = shutil.which("ruff") or shutil.which(
        "ruff", path=str(Path(sys.executable).parent))
    if ruff is None:
        pytest.skip("ruff is in the test extra: pip install '.[test]'")
    branches = "\n".join(f"    if x == {i}:\n        return {i}"
                         for i in range(16))
    (tmp_path / "new.py").write_text(
        f"def tangled(x):\n{branches}\n    return -1\n\n\n"
        "def many(a, b, c, d, e, f, g, h, i):\n    return a\n")
    res = subprocess.run([ruff, "check", "--no-cache", "--config",
                          str(ROOT / "pyproject.toml"), "new.py"],
                         cwd=tmp_path, capture_output=True, text=True)
    assert "C901 `tangled` is too complex (17 > 15)" in res.stdout
    assert "PLR0913 Too many arguments" in res.stdout or \
        "PLR0913 Too many parameters" in res.stdout
