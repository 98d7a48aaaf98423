"""The code passes the project's linter: ``ruff check`` with the
configuration in pyproject.toml ([tool.ruff]: pyflakes, pycodestyle, import
order, complexity at most 15 and at most 8 parameters a function, or a
reason and a noqa) over the package, the tests, the benchmarks and the examples, so
that ``.ci/run`` fails on a lint error; and no function of the package is
over 60 lines without a ``Length:`` paragraph in its docstring saying
why."""

import ast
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
        pytest.skip("ruff is in the test extra: pip install -e '.[test]'")
    res = subprocess.run([ruff, "check", "--no-cache", "twomass_ctrl",
                          "tests", "benchmarks", "examples"], cwd=ROOT,
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]


def test_the_size_limits_catch_a_new_function(tmp_path):
    ruff = shutil.which("ruff") or shutil.which(
        "ruff", path=str(Path(sys.executable).parent))
    if ruff is None:
        pytest.skip("ruff is in the test extra: pip install -e '.[test]'")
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


#: The longest a function's body may be (lines after its docstring) without
#: a ``Length:`` paragraph in its docstring that says why.
MAX_LINES = 60


def long_functions(root):
    """``[(path:line, name, body lines)]`` of the functions under ``root``
    whose body is over :data:`MAX_LINES` lines and whose docstring gives
    no reason (a paragraph starting ``Length:``)."""
    found = []
    for path in sorted(Path(root).rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            doc = ast.get_docstring(node)
            first = node.body[0]
            start = first.end_lineno + 1 if doc is not None else first.lineno
            length = node.end_lineno - start + 1
            if length > MAX_LINES and "Length:" not in (doc or ""):
                found.append((f"{path}:{node.lineno}", node.name, length))
    return found


def test_every_long_function_says_why():
    assert long_functions(ROOT / "twomass_ctrl") == []


def test_the_length_rule_catches_a_new_function(tmp_path):
    body = "\n".join(f"    x += {i}" for i in range(MAX_LINES))
    (tmp_path / "new.py").write_text(
        f'def long(x):\n    """Sums."""\n{body}\n    return x\n\n\n'
        f'def said(x):\n    """Sums.\n\n    Length: a table.\n    """\n'
        f"{body}\n    return x\n\n\n"
        f"def short(x):\n{body}\n")
    found = long_functions(tmp_path)
    assert [(name, n) for _, name, n in found] == [("long", MAX_LINES + 1)]
